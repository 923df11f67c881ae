"""A small planned mission flown in ArduCopter SITL: every photo taken, where and how the plan says.

Skipped unless ``MISSIONPLAN_SITL_ARDUCOPTER`` names an executable ``arducopter`` built for the
sitl board (research/ardupilot_sitl.md section 7.1 builds one; it never belongs in the repository
or CI). For each ``mission.pointing`` (``stop``, ``approach``) and gimbal type (tilt-only,
pan-tilt) it plans a small structure (a 6 m slab on two legs, the shape of a bridge span: 13 poses,
about three simulated minutes) with ``missionplan plan``, flies every sortie with
benchmarks/_sitl.py (a fresh simulator each, servo gimbal and servo camera as in section 2) and
checks: every photo item fired once, the photo within 0.1 m of its viewpoint, the camera axis within
1.5 deg of the planned direction, the landing within 0.5 m of home, and the flown time (arming to
disarm, simulated) within 10 % of the planner's estimate.

Nothing here depends on how fast the machine is: the flight runs until the vehicle disarms, all
times are the autopilot's, and the guard (three times the estimate, at least 600 simulated
seconds) only turns a hung flight into a failure.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from e2e_util import describe, run_cli, to_toml, write_boxes_mesh
from sitl_module import load_sitl


sitl = load_sitl()
BINARY = sitl.sitl_binary()

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(BINARY is None, reason=f"no ArduCopter SITL: set {sitl.SITL_ENV} to an executable "
                                              "arducopter built for the sitl board (research/ardupilot_sitl.md 7.1)"),
]

#: a 6 m slab 2.6 m above the ground on two legs (as tests/missionplan/planning/test_gimbal_limits.py)
TABLE = (((-2.6, 0.0, 1.3), (0.6, 3.0, 2.6)), ((2.6, 0.0, 1.3), (0.6, 3.0, 2.6)),
         ((0.0, 0.0, 2.9), (6.0, 3.0, 0.6)))
SPEEDUP = 10.0
POS_MAX_M = 0.1
AXIS_MAX_DEG = 1.5
LANDING_MAX_M = 0.5
TIME_TOL = 0.10


def _plan(folder: Path, pointing: str, gimbal: str, **extra: Any) -> Path:
    write_boxes_mesh(folder / "table.obj", TABLE)
    data = {"name": "table", "seed": 5,
            "model": {"source": "table.obj", "units": "m", "remesh_max_edge_m": 0.7, "segments": 1},
            "takeoff": {"position_m": [-8.0, 0.0, 0.0]}, "grid": {"interval_m": 1.0, "min_height_m": 0.5},
            "coverage": {"target": 0.6}, "optimizer": {"method": "cover_tour"},
            "mission": {"pointing": pointing, "gimbal": gimbal, **extra.pop("mission", {})}, **extra}
    (folder / "site.toml").write_text(to_toml(data), encoding="utf-8")
    out = folder / "out"
    proc = run_cli(["plan", "site.toml", "--out", out, "--quiet", "--no-report"], cwd=folder)
    assert proc.returncode == 0, describe(proc)
    return out


def _summary(r: dict[str, Any]) -> str:
    keep = {k: v for k, v in r.items() if k not in ("per_photo", "statustext")}
    worst = sorted(r["per_photo"], key=lambda p: -p["axis_err_deg"])[:3]
    return json.dumps({"figures": keep, "worst photos": worst}, indent=1, default=str)


@pytest.mark.parametrize("gimbal", ["tilt", "pan_tilt"])
@pytest.mark.parametrize("pointing", ["stop", "approach"])
def test_sitl_flight__photos_pointing_time_landing(tmp_path: Path, pointing: str, gimbal: str) -> None:
    out = _plan(tmp_path, pointing, gimbal)
    results = sitl.fly_output_folder(out, binary=BINARY, gimbal=gimbal, speedup=SPEEDUP)
    assert results
    for r in results:                             # one line a sortie, shown with -rA / -s
        print(f"{pointing}/{gimbal} sortie {r['sortie']}/{r['of']}: photos {r['photos']}/{r['expected']}, "
              f"pos max {r['pos_err_max_m']:.3f} m mean {r['pos_err_mean_m']:.3f}, axis max "
              f"{r['axis_err_max_deg']:.2f} deg mean {r['axis_err_mean_deg']:.2f}, v max {r['speed_max_m_s']:.2f} m/s, "
              f"flown {r['flown_s']:.1f} s / estimate {r['estimate_s']:.1f} s ({r['time_ratio']:.3f}), "
              f"landing {r['landing_m']:.3f} m")
    for r in results:
        s = _summary(r)
        assert r["ok"], f"sortie {r['sortie']} did not fly, land and disarm: {r['failure']}\n{s}"
        assert r["expected"] > 0, s
        assert r["photos"] == r["expected"] and not r["missing_items"] and not r["extra_photos"], s
        assert r["pos_err_max_m"] <= POS_MAX_M, s
        assert r["axis_err_max_deg"] <= AXIS_MAX_DEG, s
        assert r["landing_m"] <= LANDING_MAX_M, s
        assert abs(r["time_ratio"] - 1.0) <= TIME_TOL, s


def test_sitl_flight__sorties_from_a_second_launch_point(tmp_path: Path) -> None:
    """[[takeoff]] with two points (the first 22 m farther), free moves, a 2 min battery: three sorties fly from the
    near one, each homed, climbing and landing there."""
    out = _plan(tmp_path, "approach", "tilt", takeoff=[{"position_m": [-30.0, 0.0, 0.0]}, {"position_m": [8.0, 0.0, 0.0]}],
                mission={"relocation_s": 0.0, "battery_time_s": 120.0})
    plan = json.loads((out / "plan.json").read_text())
    assert len(plan["sorties"]) >= 2 and {so["launch"] for so in plan["sorties"]} == {1}
    results = sitl.fly_output_folder(out, binary=BINARY, gimbal="tilt", speedup=SPEEDUP)
    assert len(results) == len(plan["sorties"])
    for r in results:
        s = _summary(r)
        assert r["ok"], f"sortie {r['sortie']} did not fly, land and disarm: {r['failure']}\n{s}"
        assert r["photos"] == r["expected"] > 0 and not r["missing_items"] and not r["extra_photos"], s
        assert r["pos_err_max_m"] <= POS_MAX_M and r["axis_err_max_deg"] <= AXIS_MAX_DEG, s
        assert r["landing_m"] <= LANDING_MAX_M and abs(r["time_ratio"] - 1.0) <= TIME_TOL, s


def test_sitl_flight__photos_in_motion_within_their_modelled_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                                                   ) -> None:
    """The error model of mission.capture = 'fly_through', flown: the plan is made with the model switched off (so
    that the recount keeps poses in motion although the poses have no slack for it), then every photo in motion
    must land within the model's bound for its speed (0.10 m + 0.35 s * v, the SITL camera exposes at the
    trigger) and axis error, every stop within the stop limits, the flight within 10 % of its estimate."""
    import numpy as np

    import missionplan
    from exporters.readers import read_mission_file
    from missionplan.planning import fly_through as F

    axis_max_deg = F.AXIS_ERROR_DEG
    e0, lag = F.TRACK_ERROR_M, F.TRACK_LAG_S     # the model's constants, before the plan switches them off
    write_boxes_mesh(tmp_path / "table.obj", TABLE)
    data = {"name": "table", "seed": 5,
            "model": {"source": "table.obj", "units": "m", "remesh_max_edge_m": 0.7, "segments": 1},
            "takeoff": {"position_m": [-8.0, 0.0, 0.0]}, "grid": {"interval_m": 1.0, "min_height_m": 0.5},
            "coverage": {"target": 0.6}, "optimizer": {"method": "cover_tour"},
            "camera": {"exposure_s": 0.00025, "trigger_latency_s": 0.0},
            "mission": {"pointing": "approach", "gimbal": "tilt", "capture": "fly_through"}}
    (tmp_path / "site.toml").write_text(to_toml(data), encoding="utf-8")
    monkeypatch.setattr(F, "TRACK_ERROR_M", 0.0)
    monkeypatch.setattr(F, "TRACK_LAG_S", 0.0)
    monkeypatch.setattr(F, "AXIS_ERROR_DEG", 0.0)
    plan = missionplan.plan(missionplan.load_site(tmp_path / "site.toml"))
    monkeypatch.undo()
    out = tmp_path / "out"
    plan.save(out, missions=True)
    speeds = {tuple(np.round(plan.poses.position_m[k], 3)): float(plan.poses.speed_m_s[k])
              for k in range(len(plan.poses)) if plan.poses.capture[k] == "fly_through"}
    assert speeds, "no pose was planned in motion"
    results = sitl.fly_output_folder(out, binary=BINARY, gimbal="tilt", speedup=SPEEDUP)
    moving = 0
    for r in results:
        s = _summary(r)
        assert r["ok"] and r["photos"] == r["expected"] > 0 and not r["missing_items"], s
        m = read_mission_file(out / f"mission_sortie{r['sortie']}of{r['of']}.plan")
        seqs = {seq: it for seq, it in m.enumerated()}
        for ph in r["per_photo"]:
            nav = next(seqs[k] for k in range(ph["seq"] - 1, -1, -1) if seqs[k].command in (16, 22))
            want = np.asarray(ph["at_local_m"]) - np.asarray(ph["pos_err_local_m"])
            if nav.command == 16 and nav.param1 == 0.0 and ph["speed_m_s"] > 0.05:
                moving += 1
                near = min(speeds, key=lambda p: float(np.linalg.norm(np.subtract(p, want))))
                bound = e0 + speeds[near] * lag
                print(f"photo in motion: {ph['pos_err_m']:.3f} m (bound {bound:.3f} at {speeds[near]:.2f} m/s), "
                      f"axis {ph['axis_err_deg']:.2f} deg")
                assert ph["pos_err_m"] <= bound and ph["axis_err_deg"] <= axis_max_deg, (ph, s)
            else:
                assert ph["pos_err_m"] <= POS_MAX_M and ph["axis_err_deg"] <= AXIS_MAX_DEG, (ph, s)
        assert r["landing_m"] <= LANDING_MAX_M and abs(r["time_ratio"] - 1.0) <= TIME_TOL, s
    assert moving > 0, "no photo was taken in motion"
