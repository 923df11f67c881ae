"""The cover-and-tour solver's objective: flight time (poses first) against length (points first)."""

from __future__ import annotations

from pathlib import Path

import pytest

import missionplan
from missionplan.errors import ConfigError
from missionplan.optimise.solver.config import CoverTourConfig
from missionplan.poses.coverage import coverage_by_poses
from test_gimbal_limits import _table_site


@pytest.fixture(scope="module")
def table_site(tmp_path_factory):  # type: ignore[no-untyped-def]
    return _table_site(tmp_path_factory.mktemp("table_objective"), coverage={"target": 0.8})


@pytest.fixture(scope="module")
def plans(table_site: Path):  # type: ignore[no-untyped-def]
    out = {}
    for objective in ("flight_time", "length"):
        site = missionplan.load_site(table_site, overrides={"optimizer.cover_tour.objective": objective})
        out[objective] = missionplan.plan(site, progress=None)
    return out


def test_flight_time__fewer_poses_and_less_time_with_the_target_met(plans) -> None:  # type: ignore[no-untyped-def]
    ft, ln = plans["flight_time"], plans["length"]
    assert ft.optimiser["objective"] == "flight_time" and ln.optimiser["objective"] == "length"
    for plan in (ft, ln):
        assert plan.complete
        assert plan.coverage.achieved_by_poses >= plan.coverage.target_absolute - 1e-12
    assert ft.summary.n_poses < ln.summary.n_poses
    assert ft.summary.estimated_flight_time_s < ln.summary.estimated_flight_time_s


def test_flight_time__poses_recounted_from_their_directions_meet_the_target(plans) -> None:  # type: ignore[no-untyped-def]
    from missionplan.planning.pipeline import prepare

    plan = plans["flight_time"]
    problem = prepare(plan.site).problem
    # independent recount: what each pose sees recomputed from its node and the direction that will fly
    cov, _ = coverage_by_poses(problem, plan.poses, plan.site.camera)
    assert cov >= plan.coverage.target_absolute - 1e-12
    assert len(plan.poses) == plan.summary.n_poses


def test_length__the_paper_rule_gives_a_pose_to_everything_the_path_sees(plans) -> None:  # type: ignore[no-untyped-def]
    plan = plans["length"]
    assert plan.coverage.achieved_by_poses == pytest.approx(plan.coverage.achieved, abs=1e-12)


def test_pose_cover_over_its_work_limit_plans_by_length_and_says_so(table_site: Path) -> None:
    site = missionplan.load_site(table_site, overrides={"optimizer.cover_tour.pose_cover_max_view_tests": 1})
    plan = missionplan.plan(site, progress=None)
    assert plan.optimiser["objective"] == "length"
    assert any("pose_cover_max_view_tests" in n for n in plan.summary.notes)
    assert plan.complete


@pytest.mark.parametrize("bad, match", [({"objective": "time"}, "objective must be one of 'flight_time', 'length'"),
                                        ({"pose_cover_max_view_tests": 0}, "pose_cover_max_view_tests = 0")])
def test_bad_objective_settings_are_refused(bad: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        CoverTourConfig(**bad)
