"""One sweep run: generations to plateau, run keys, determinism, results of summaries and fingerprints."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from missionplan.sweep.results import problem_fingerprint, site_fingerprint, summarise
from missionplan.sweep.runs import comparable, generations_to_plateau, run_key, run_task


def test_generations_to_plateau__hand_worked() -> None:
    cov = np.array([0.3, 0.96, 0.96, 0.97, 0.97, 0.97])
    length = np.array([50.0, 120.0, 110.0, 102.0, 100.5, 100.0])
    # feasible from generation 1; within 1 % of the final 100 m (<= 101) first at generation 4
    assert generations_to_plateau(length, cov, 0.95, 0.01) == 4
    assert generations_to_plateau(length, cov, 0.95, 0.05) == 3          # <= 105
    assert generations_to_plateau(length, cov, 0.95, 0.0) == 5
    # the short infeasible initial path does not count
    assert generations_to_plateau(np.array([10.0, 100.0]), np.array([0.5, 0.95]), 0.95) == 1
    assert generations_to_plateau(length, cov, 0.98) is None            # never met
    assert generations_to_plateau(np.array([]), np.array([]), 0.5) is None


def test_run_key__stable_and_sensitive() -> None:
    ga = {"ier": 0.75, "population": 250}
    cam = {"fov_deg": 90.0}
    k = run_key(ga, 0.95, cam, 3)
    assert k == run_key(dict(reversed(list(ga.items()))), 0.95, cam, 3) and len(k) == 16
    assert len({k, run_key(ga, 0.95, cam, 4), run_key(ga, 0.9, cam, 3), run_key({**ga, "ier": 0.5}, 0.95, cam, 3),
                run_key(ga, 0.95, {"fov_deg": 60.0}, 3)}) == 5


def test_run_task__deterministic_and_reproduces_plan_seeding(make_sweep, tmp_path) -> None:
    from missionplan.optimise.ga.engine import GeneticPlanner
    from missionplan.optimise.ga.config import GAConfig

    sw = make_sweep(tmp_path / "s")
    task = sw.tasks[0]
    a = run_task(sw.prep.problem, task)
    b = run_task(sw.prep.problem, task)
    assert comparable(a) == comparable(b)
    assert a["setting"] == "baseline" and a["seed"] == sw.site.seed
    # the GA's generator is drawn as `missionplan plan --seed S` draws it
    rng = np.random.default_rng(np.random.SeedSequence(task.seed).spawn(2)[0])
    prob = dataclasses.replace(sw.prep.problem, coverage_target=task.coverage_target)
    res = GeneticPlanner(GAConfig(**task.ga)).run(prob, rng)
    assert res.best_length_m == a["length_m"] and [int(x) for x in res.best_path] == a["path"]
    assert len(a["history"]["best_length_m"]) == task.ga["generations"] + 1
    assert a["success"] == (a["coverage_achieved"] >= a["coverage_target"])


def test_fingerprints__problem_target_excluded_geometry_included(make_sweep, tmp_path) -> None:
    sw = make_sweep(tmp_path / "s")
    p = sw.prep.problem
    fp = problem_fingerprint(p)
    assert problem_fingerprint(dataclasses.replace(p, coverage_target=0.1)) == fp
    pts = p.points_m.copy()
    pts[0, 0] += 1e-9
    assert problem_fingerprint(dataclasses.replace(p, points_m=pts)) != fp
    from missionplan.site import load_site

    a = load_site(sw.site.source_path, {"preset": "paper"})
    assert site_fingerprint(a) == sw.site_fp
    assert site_fingerprint(load_site(sw.site.source_path, {"preset": "paper", "optimizer.ga.ier": 0.2,
                                                            "camera.fov_deg": 60.0})) == sw.site_fp
    assert site_fingerprint(load_site(sw.site.source_path, {"preset": "paper", "grid.interval_m": 0.9})) != sw.site_fp
    assert site_fingerprint(load_site(sw.site.source_path, {"preset": "paper", "grid.memory_budget_mb": 500.0})) \
        == sw.site_fp


def test_summarise__hand_worked(make_sweep, tmp_path) -> None:
    sw = make_sweep(tmp_path / "s")
    base = sw.settings[0]

    def row(length: float, ok: bool, plateau: int | None, poses: int) -> dict:
        return {"length_m": length, "success": ok, "generations_to_plateau": plateau, "n_poses": poses,
                "coverage_achieved": 0.6 if ok else 0.3, "coverage_target": 0.5, "cpu_s": 1.0, "wall_s": 2.0}

    rows = {base.label: [row(10.0, True, 4, 5), row(14.0, True, 6, 7), row(3.0, False, None, 2)]}
    (s, *rest) = summarise(sw.settings, [1, 2, 3, 4], rows, {sw.settings[1].label: "not run: x"})
    assert s["runs"] == 3 and s["planned"] == 4 and s["successes"] == 2
    assert s["success_rate"] == pytest.approx(2 / 3)
    assert s["length_mean_m"] == 12.0 and s["length_sd_m"] == pytest.approx(math.sqrt(8.0))
    assert (s["length_min_m"], s["length_max_m"]) == (10.0, 14.0)
    assert s["plateau_mean"] == 5.0 and s["poses_mean"] == 6.0
    assert s["coverage_achieved_mean"] == pytest.approx(0.5)
    assert s["status"] == "incomplete: 3 of 4 runs"
    assert rest[0]["status"] == "not run: x" and rest[0]["runs"] == 0 and math.isnan(rest[0]["length_mean_m"])
