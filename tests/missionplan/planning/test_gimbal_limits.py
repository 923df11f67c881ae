"""Gimbal pitch limits: one inclusive rule from pose choice to validation, every limit plans.

A pose chosen AT a limit (ArduPilot's default MNT1_PITCH_MAX of +20 deg, say) went through a
unit vector and back and came out 1e-13 deg above it, which the exporter refused with a strict
comparison. These tests pin the shared rule (``MissionConfig.pitch_allowed``) and sweep the
upper limit from +90 down to -90 deg in 5 deg steps through the whole API on a small structure
with an underside (a slab on two legs, the shape of a bridge span), where limits bite.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from e2e_util import to_toml, write_boxes_mesh

import missionplan
from exporters import MissionConfig
from exporters.errors import ExportError
from exporters.profiles import ARDUPILOT, PX4
from geo import GeoAnchor, LocalFrame
from missionplan.poses.greedy import clamp_to_pitch_range

#: a 6 m slab 2.6 m above the ground on two legs: its underside is only seen looking up
TABLE = (((-2.6, 0.0, 1.3), (0.6, 3.0, 2.6)), ((2.6, 0.0, 1.3), (0.6, 3.0, 2.6)),
         ((0.0, 0.0, 2.9), (6.0, 3.0, 0.6)))


def _table_site(folder: Path, **extra: object) -> Path:
    write_boxes_mesh(folder / "table.obj", TABLE)
    data = {"name": "table", "seed": 5,
            "model": {"source": "table.obj", "units": "m", "remesh_max_edge_m": 0.7, "segments": 1},
            "takeoff": {"position_m": [-8.0, 0.0, 0.0]}, "grid": {"interval_m": 1.0, "min_height_m": 0.5},
            "coverage": {"target": 0.6}, "optimizer": {"method": "cover_tour"}}
    data.update(extra)
    (folder / "site.toml").write_text(to_toml(data), encoding="utf-8")
    return folder / "site.toml"


# ------------------------------------------------------------------ the rule itself

def test_pitch_allowed__inclusive_with_the_round_trip_tolerance() -> None:
    cfg = MissionConfig(pitch_min_deg=-90.0, pitch_max_deg=20.0)
    assert cfg.pitch_allowed(20.0) and cfg.pitch_allowed(-90.0)
    assert cfg.pitch_allowed(20.0 + 1e-12)                      # a limit pose after a vector round trip
    assert not cfg.pitch_allowed(20.001) and not cfg.pitch_allowed(-90.01) and not cfg.pitch_allowed(float("nan"))
    got = cfg.pitch_allowed(np.array([19.0, 20.0 + 1e-9, 21.0]))
    assert got.tolist() == [True, True, False]


@pytest.mark.parametrize("profile", [ARDUPILOT, PX4], ids=lambda p: p.name)
def test_flown_pose_angles__a_pose_at_the_limit_flies_at_the_limit(profile) -> None:  # type: ignore[no-untyped-def]
    frame = LocalFrame.from_anchor(GeoAnchor(lat_deg=40.0, lon_deg=-88.0, alt_amsl_m=200.0, heading_deg=17.0))
    cfg = MissionConfig(pitch_max_deg=20.0, pitch_min_deg=-35.0)
    d = frame.yaw_pitch_to_direction(np.array([33.0, 250.0]), np.array([20.0, -35.0]))
    yaw, pitch = frame.direction_to_yaw_pitch(d)              # ~1e-13 deg off the limits
    p, y = profile.flown_pose_angles(pitch, yaw, cfg)
    assert np.all(p <= 20.0) and np.all(p >= -35.0)
    assert p.tolist() == [20.0, -35.0]
    with pytest.raises(ExportError, match=r"camera\.pitch_min_deg / camera\.pitch_max_deg"):
        profile.flown_pose_angles(20.5, 0.0, cfg)


def test_clamp_to_pitch_range__keeps_yaw_and_clamps_pitch() -> None:
    v = np.array([[1.0, 1.0, 3.0], [0.0, -2.0, -0.1], [0.0, 0.0, -1.0]])
    out = clamp_to_pitch_range(v, -30.0, 20.0)
    assert np.allclose(np.linalg.norm(out, axis=1), 1.0)
    pitch = np.degrees(np.arcsin(out[:, 2]))
    assert np.allclose(pitch, [20.0, np.degrees(np.arctan2(-0.1, 2.0)), -30.0])
    assert np.allclose(np.arctan2(out[0, 1], out[0, 0]), np.pi / 4)      # yaw kept
    assert np.allclose(out[1], v[1] / np.linalg.norm(v[1]))              # inside: only normalised


# ------------------------------------------------------------------ every limit plans (small structure)

@pytest.fixture(scope="module")
def table_site(tmp_path_factory):  # type: ignore[no-untyped-def]
    return _table_site(tmp_path_factory.mktemp("table"))


@pytest.mark.parametrize("pitch_max_deg", list(range(90, -95, -5)))
def test_every_upper_limit_plans_and_its_missions_validate(table_site: Path, pitch_max_deg: int) -> None:
    site = missionplan.load_site(table_site, overrides={"camera.pitch_max_deg": float(pitch_max_deg)})
    plan = missionplan.plan(site, progress=None)
    pitches = np.asarray(plan.poses.pitch_deg)
    assert np.all(pitches <= pitch_max_deg) and np.all(pitches >= -90.0)
    if plan.complete:
        assert plan.coverage.achieved_by_poses >= plan.coverage.target_absolute - 1e-12
    else:
        # only the gimbal may stop it, and then it says so, naming the keys
        assert "camera.pitch_max_deg" in plan.incomplete_reason
        assert plan.coverage.achieved_by_poses < plan.coverage.target_absolute
    missions = plan.missions()                                 # validated against the scene on the way
    assert missions
    assert all(site.mission.pitch_allowed(it.param1) for m in missions for it in m.items if it.command == 1000)


def test_limit_below_what_the_target_needs_is_an_incomplete_plan_with_exit_3(tmp_path: Path) -> None:
    from e2e_util import run_cli

    site = _table_site(tmp_path)
    proc = run_cli(["plan", str(site), "--out", str(tmp_path / "out"), "--quiet",
                    "--set", "camera.pitch_max_deg=-90"], cwd=tmp_path)
    assert proc.returncode == 3, proc.stderr
    assert "gimbal pitch range [-90, -90] deg (camera.pitch_min_deg / camera.pitch_max_deg)" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert sorted(p.name for p in (tmp_path / "out").glob("*_INCOMPLETE.waypoints"))


@pytest.mark.parametrize("pointing", ["stop", "approach"])
def test_validator_accepts_a_whole_degree_pose_at_the_limit(table_site: Path, pointing: str) -> None:
    site = missionplan.load_site(table_site, overrides={"camera.pitch_max_deg": 20.0, "mission.pointing": pointing})
    plan = missionplan.plan(site, progress=None)
    missions = plan.missions()                      # validated on the way: the poses at the limit pass
    if pointing == "stop":
        at_limit = [it for m in missions for it in m.items if it.command == 1000 and it.param1 == 20.0]
    else:
        # the ROI direction from the stored waypoint, within the storage quantisation of the limit
        from missionplan.testing import mission_photos

        pitches = np.concatenate([np.degrees(np.arcsin(np.clip(mission_photos(m, plan.frame)[1][:, 2], -1, 1)))
                                  for m in missions])
        assert np.all(pitches <= 20.0 + 0.01)
        at_limit = pitches[np.abs(pitches - 20.0) <= 0.01]
    assert len(at_limit), "the table's underside should need poses at the +20 deg limit"
