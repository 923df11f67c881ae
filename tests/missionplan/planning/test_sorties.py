"""Sorties: the optimal split by dynamic programming, each sortie a complete flight of its own share."""

from __future__ import annotations

from paths import DATA

import dataclasses
import itertools
from pathlib import Path

import math

import numpy as np
import pytest

from exporters import MissionConfig
from exporters.build import build_missions
from exporters.profiles import CMD
from exporters.timing import estimated_flight_time_s
from exporters.validate import validate_mission
from missionplan.errors import InfeasiblePlanError
from missionplan.optimise.graph import shortest_path_nodes
from missionplan.planning.run import flown_direction_map
from missionplan.poses.greedy import greedy_poses
from missionplan.space.safety import SafetyChecker
from missionplan.site import load_site
from missionplan.planning.sorties import _split, plan_sorties, sortie_dicts
from missionplan.planning.transit import TransitPlanner

TINY = DATA / "e2e" / "tiny" / "site.toml"


# ------------------------------------------------------------------ the split alone, against brute force

def _brute(m, share, t_out, t_ret, i_out, i_ret, tl, il, swap):  # type: ignore[no-untyped-def]
    best = (np.inf, 0, None)
    for k in range(0, m):
        for cuts in itertools.combinations(range(1, m), k):
            bounds = [0, *cuts, m]
            segs = [(bounds[q], bounds[q + 1] - 1) for q in range(len(bounds) - 1)]
            total = 0.0
            for a, b in segs:
                items, secs = share(a, b)
                tt, ii = t_out[a] + secs + t_ret[b], i_out[a] + items + i_ret[b]
                if tt > tl or ii > il:
                    break
                total += tt + swap
            else:
                if total < best[0] - 1e-9 or (abs(total - best[0]) <= 1e-9 and len(segs) < best[1]):
                    best = (total, len(segs), segs)
    return best


@pytest.mark.parametrize("seed", range(12))
def test_split__optimal_against_every_split(seed: int) -> None:
    rng = np.random.default_rng(seed)
    m = int(rng.integers(2, 9))
    dwell = rng.uniform(5, 60, m)
    leg = rng.uniform(1, 40, m)
    items = rng.integers(5, 40, m)
    t_out, t_ret = rng.uniform(10, 80, m), rng.uniform(10, 80, m)
    i_out, i_ret = rng.integers(3, 8, m), rng.integers(3, 8, m)
    swap = float(rng.choice([0.0, 30.0]))

    def share(a: int, b: int) -> tuple[int, float]:
        return int(items[a:b + 1].sum()), float(dwell[a] + (leg + dwell)[a + 1:b + 1].sum())

    one = max(t_out[a] + share(a, a)[1] + t_ret[a] for a in range(m))
    tl = float(rng.uniform(one, one + dwell.sum() + leg.sum()))
    il = int(max(i_out[a] + items[a] + i_ret[a] for a in range(m)) + rng.integers(0, 60))
    total, n, segs = _brute(m, share, t_out, t_ret, i_out, i_ret, tl, il, swap)
    got = _split(m, share, t_out, t_ret, i_out, i_ret, tl, il, swap)
    assert all(L == 0 for _, _, L in got)
    got_total = sum(t_out[a] + share(a, b)[1] + t_ret[b] + swap for a, b, _ in got)
    assert got_total == pytest.approx(total, abs=1e-6)
    assert len(got) == n
    assert got[0][0] == 0 and got[-1][1] == m - 1
    assert all(got[k][1] + 1 == got[k + 1][0] for k in range(len(got) - 1))


@pytest.mark.parametrize("seed", range(16))
def test_split__launch_points_optimal_against_every_split_and_assignment(seed: int) -> None:
    """Two or three launch points: the DP's total (flown + swaps + moves) equals the brute-force optimum."""
    import itertools

    rng = np.random.default_rng(100 + seed)
    m = int(rng.integers(2, 7))
    n_launch = int(rng.integers(2, 4))
    dwell, leg, items = rng.uniform(5, 60, m), rng.uniform(1, 40, m), rng.integers(5, 40, m)
    t_out, t_ret = rng.uniform(10, 120, (n_launch, m)), rng.uniform(10, 120, (n_launch, m))
    i_out, i_ret = rng.integers(3, 8, (n_launch, m)), rng.integers(3, 8, (n_launch, m))
    swap, move = float(rng.choice([0.0, 30.0])), float(rng.choice([0.0, 20.0, 200.0]))

    def share(a: int, b: int) -> tuple[int, float]:
        return int(items[a:b + 1].sum()), float(dwell[a] + (leg + dwell)[a + 1:b + 1].sum())

    one = max(min(t_out[L, a] + share(a, a)[1] + t_ret[L, a] for L in range(n_launch)) for a in range(m))
    tl = float(rng.uniform(one, one + dwell.sum() + leg.sum()))
    il = int(max(i_out[:, a].max() + items[a] + i_ret[:, a].max() for a in range(m)) + rng.integers(0, 60))
    best = math.inf
    for mask in range(1 << (m - 1)):
        cuts = [0] + [k + 1 for k in range(m - 1) if mask >> k & 1] + [m]
        segs = [(cuts[k], cuts[k + 1] - 1) for k in range(len(cuts) - 1)]
        for ls in itertools.product(range(n_launch), repeat=len(segs)):
            total = 0.0
            for k, ((a, b), L) in enumerate(zip(segs, ls)):
                it, secs = share(a, b)
                tt, ii = t_out[L, a] + secs + t_ret[L, b], i_out[L, a] + it + i_ret[L, b]
                if tt > tl or ii > il:
                    break
                total += tt + swap + (move if k and ls[k - 1] != L else 0.0)
            else:
                best = min(best, total)
    got = _split(m, share, t_out, t_ret, i_out, i_ret, tl, il, swap, move)
    got_total = sum(t_out[L, a] + share(a, b)[1] + t_ret[L, b] + swap for a, b, L in got)
    got_total += move * sum(got[k][2] != got[k + 1][2] for k in range(len(got) - 1))
    assert got_total == pytest.approx(best, abs=1e-6)
    assert got[0][0] == 0 and got[-1][1] == m - 1
    assert all(got[k][1] + 1 == got[k + 1][0] for k in range(len(got) - 1))


# ------------------------------------------------------------------ on a real scene

@pytest.fixture(scope="module")
def tiny():  # type: ignore[no-untyped-def]
    from geo import GeoAnchor, LocalFrame
    from missionplan.planning.pipeline import prepare

    site = load_site(TINY)
    prep = prepare(site)
    pb = prep.problem
    # a path through the 16 nodes that see most, in angular order around the structure, from the takeoff node
    counts = np.diff(pb.vis_indptr)
    pts = pb.points_m
    centre = pts[counts > 0].mean(axis=0)
    top = np.argsort(-counts, kind="stable")[:60]
    ang = np.arctan2(pts[top, 1] - centre[1], pts[top, 0] - centre[0])
    chosen = top[np.argsort(ang, kind="stable")][::4]
    path = [int(pb.takeoff_node)]
    for v in chosen:
        seg = shortest_path_nodes(pb, path[-1], int(v))
        path += [int(x) for x in seg[1:]]
    path = np.asarray(path, np.int32)
    g = site.geo
    frame = LocalFrame.from_anchor(GeoAnchor(lat_deg=g.lat_deg, lon_deg=g.lon_deg, alt_amsl_m=g.alt_amsl_m,
                                             heading_deg=g.heading_deg))
    checker = SafetyChecker.from_structure(prep.structure, site.no_fly_zones, site.grid.safety_distance_m)
    return site, prep, path, frame, checker


def _core(site, prep, path, frame):  # type: ignore[no-untyped-def]
    poses = greedy_poses(prep.problem, path, site.camera, direction_map=flown_direction_map(frame, site.mission))
    yaw, _ = frame.direction_to_yaw_pitch(poses.direction)
    pose_list = [{"path_index": int(poses.path_index[k]), "pitch_deg": float(poses.pitch_deg[k]),
                  "yaw_north_deg": float(yaw[k])} for k in range(poses.n_poses)]
    return {"takeoff": {"local_m": prep.takeoff_m}, "path": {"local_m": prep.problem.points_m[path]},
            "poses": pose_list}


def test_sorties__each_flies_its_own_share_with_two_transits(tiny):  # type: ignore[no-untyped-def]
    site, prep, path, frame, checker = tiny
    # a small battery forces several sorties
    cfg = dataclasses.replace(site.mission, battery_time_s=100.0, battery_reserve=0.2, battery_swap_s=0.0)
    core = _core(site, prep, path, frame)
    tp = TransitPlanner(prep.problem, prep.space, checker, prep.takeoff_m, cfg.transit_height_m)
    sp = plan_sorties(core, path, tp, frame, cfg, checker=checker)
    assert len(sp.sorties) >= 2
    pts = prep.problem.points_m[path]
    pose_idx = sorted({p["path_index"] for p in core["poses"]})
    covered: list[int] = []
    for s in sp.sorties:
        share = pts[s.path_start:s.path_end + 1]
        share_len = float(np.linalg.norm(np.diff(share, axis=0), axis=1).sum())
        out_len = float(np.linalg.norm(np.diff(s.outbound_m, axis=0), axis=1).sum())
        ret_len = float(np.linalg.norm(np.diff(s.return_m, axis=0), axis=1).sum())
        # the flown length is its share plus its two transits, nothing else
        assert s.lengths_m["total"] == pytest.approx(share_len + out_len + ret_len, rel=1e-12)
        assert s.lengths_m["inspection"] == pytest.approx(share_len, rel=1e-12)
        assert np.allclose(s.outbound_m[-1], pts[s.path_start]) and np.allclose(s.return_m[0], pts[s.path_end])
        assert np.allclose(s.outbound_m[0], prep.takeoff_m) and np.allclose(s.return_m[-1], prep.takeoff_m)
        assert s.path_start in pose_idx and s.path_end in pose_idx
        covered += [i for i in pose_idx if s.path_start <= i <= s.path_end]
        assert s.time_s <= cfg.battery_time_s * (1 - cfg.battery_reserve) + 1e-9
        assert s.battery_share == pytest.approx(s.time_s / cfg.battery_time_s)
    assert covered == pose_idx                                      # every viewpoint in exactly one sortie
    assert all(a.path_end < b.path_start for a, b in zip(sp.sorties[:-1], sp.sorties[1:]))
    # the built missions: what the split measured, each validated, photos = poses
    plan = dict(core, sorties=sortie_dicts(sp.sorties))
    missions = build_missions(plan, frame, cfg, checker=checker)
    assert sum(sum(it.command == CMD.IMAGE_START_CAPTURE for it in m) for m in missions) == len(core["poses"])
    for s, m in zip(sp.sorties, missions):
        assert len(m) == s.items and s.photos == sum(it.command == CMD.IMAGE_START_CAPTURE for it in m)
        assert estimated_flight_time_s(m, cfg, frame=frame) == pytest.approx(s.time_s)
        assert validate_mission(m, frame, checker, cfg, prep.takeoff_m).ok


def test_sorties__capacity_bounds_every_sortie(tiny):  # type: ignore[no-untyped-def]
    site, prep, path, frame, checker = tiny
    core = _core(site, prep, path, frame)
    tp = TransitPlanner(prep.problem, prep.space, checker, prep.takeoff_m, site.mission.transit_height_m)
    whole = plan_sorties(core, path, tp, frame, site.mission, checker=checker)
    assert len(whole.sorties) == 1
    rows = whole.sorties[0].items * 2 // 3 + 1                       # two thirds of the one-sortie mission + home
    cfg = dataclasses.replace(site.mission, max_items=rows)
    sp = plan_sorties(core, path, tp, frame, cfg, checker=checker)
    assert len(sp.sorties) >= 2 and all(s.items <= rows - 1 for s in sp.sorties)


def test_sorties__one_pose_over_the_battery_or_capacity_is_refused(tiny):  # type: ignore[no-untyped-def]
    site, prep, path, frame, checker = tiny
    core = _core(site, prep, path, frame)
    tp = TransitPlanner(prep.problem, prep.space, checker, prep.takeoff_m, site.mission.transit_height_m)
    with pytest.raises(InfeasiblePlanError, match=r"alone needs .* min with its transits, more than one battery "
                                                  r"allows .* raise mission.battery_time_s"):
        plan_sorties(core, path, tp, frame, dataclasses.replace(site.mission, battery_time_s=40.0), checker=checker)
    with pytest.raises(InfeasiblePlanError, match=r"alone needs \d+ mission items .* raise mission.max_items "
                                                  r"\(ArduPilot: BRD_SD_MISSION"):
        plan_sorties(core, path, tp, frame, dataclasses.replace(site.mission, max_items=12), checker=checker)


def test_sorties__battery_reserve_of_100_percent_is_refused() -> None:
    from exporters.errors import ExportConfigError

    with pytest.raises(ExportConfigError, match=r"mission.battery_reserve = 1.0 is out of range: allowed \[0, 1\)"):
        MissionConfig(battery_reserve=1.0)
