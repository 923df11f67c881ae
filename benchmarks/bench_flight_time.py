"""Flight time of the same plan flown with each pointing pattern and gimbal type (issue 15).

Run::

    /work/venv/bin/python benchmarks/bench_flight_time.py [--sites bridge beamslab] [--json FILE]

For each site it prepares ONCE and optimises once per solver objective (``flight_time``, the default,
and ``length``, the length-only baseline; default settings otherwise, the site's seed), then builds the
poses, sorties and missions for every combination of ``mission.pointing`` (stop, approach) and
``mission.gimbal`` (tilt, pan_tilt), and ``mission.capture = "fly_through"`` with approach pointing
(one path per objective and gimbal: the flight-time objective prices a
pose by the gimbal), and prints per combination: estimated
time, sorties, flown length, mission items, stops (waypoints with a hold: poses and held corners),
the mean hold a pose, and the time split between holds and legs (``exporters.timing.item_times_s``). The
"vs length" column is time / the time of the length objective at the same pointing and gimbal (the gain of
the flight-time objective). beamslab takes several minutes to optimise on two cores.

Coverage by poses is the same in every row (the poses do not depend on the pattern): it is printed
once per site.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SITES = {"bridge": None, "beamslab": ROOT / "examples" / "beamslab.toml", "truss": ROOT / "examples" / "truss.toml"}
COMBOS = [("stop", "tilt", "stop"), ("approach", "tilt", "stop"), ("approach", "tilt", "fly_through"),
          ("stop", "pan_tilt", "stop"), ("approach", "pan_tilt", "stop"), ("approach", "pan_tilt", "fly_through")]
#: the solver's objectives: the issue's (flight time) and the length-only baseline it is measured against
OBJECTIVES = ("flight_time", "length")


def _breakdown(plan) -> dict:  # type: ignore[no-untyped-def]
    from exporters.profiles import CMD
    from exporters.timing import item_times_s

    cfg = plan.site.mission
    hold = legs = 0.0
    stops = photos = in_motion = 0
    for m in plan.missions():
        t = item_times_s(m, cfg)
        for k, (it, s) in enumerate(zip(m.items, t)):
            if it.command == CMD.IMAGE_START_CAPTURE:
                nav = next(x for x in reversed(m.items[:k]) if x.command in (CMD.NAV_WAYPOINT, CMD.NAV_TAKEOFF))
                in_motion += nav.command == CMD.NAV_WAYPOINT and float(nav.param1) == 0.0 and "arrive" not in nav.label
            if it.command == CMD.NAV_WAYPOINT:
                h = float(it.param1)
                hold += h
                legs += float(s) - h
                stops += h > 0                     # every waypoint with a hold is a stop (poses, held corners)
            elif it.command in (CMD.NAV_TAKEOFF, CMD.NAV_LAND):
                legs += float(s)
            photos += it.command == CMD.IMAGE_START_CAPTURE
    return {"hold_s": hold, "legs_s": legs, "photos": photos, "stops": stops, "in_motion": in_motion}


def _with_objective(site, objective: str):  # type: ignore[no-untyped-def]
    opt = site.optimizer
    return dataclasses.replace(site, optimizer=dataclasses.replace(
        opt, cover_tour=dataclasses.replace(opt.cover_tour, objective=objective)))


def run_site(name: str) -> list[dict]:
    import missionplan
    from missionplan.planning.pipeline import prepare
    from missionplan.planning.run import build_plan, frame_of, optimise

    site0 = missionplan.load_site(SITES[name])
    prep0 = prepare(site0)
    frame = frame_of(site0)
    rows = []
    for objective in OBJECTIVES:
        site = _with_objective(site0, objective)
        outcomes = {}
        for pointing, gimbal, capture in COMBOS:
            mcfg = dataclasses.replace(site.mission, pointing=pointing, gimbal=gimbal, capture=capture)
            if gimbal not in outcomes:         # the pose prices depend on the gimbal: one path per gimbal
                t0 = time.perf_counter()
                site_g = dataclasses.replace(site, mission=mcfg)
                outcomes[gimbal] = (optimise(dataclasses.replace(prep0, site=site_g)), time.perf_counter() - t0)
            outcome, t_opt = outcomes[gimbal]
            prep = dataclasses.replace(prep0, site=site)
            site2 = dataclasses.replace(site, mission=mcfg)
            prep2 = dataclasses.replace(prep, site=site2)
            t1 = time.perf_counter()
            plan = build_plan(prep2, outcome, frame, {})
            sm, L = plan.summary, plan.lengths
            b = _breakdown(plan)
            ft = sm.fly_through or {}
            rows.append({"site": name, "objective": objective, "pointing": pointing, "gimbal": gimbal,
                         "capture": capture, "in_motion": int(b["in_motion"]),
                         "coverage_as_flown": ft.get("coverage_as_flown", plan.coverage.achieved_by_poses),
                         "minutes": sm.estimated_flight_time_s / 60, "sorties": sm.n_sorties, "flown_m": L.total,
                         "inspection_m": L.inspection, "items": sm.mission_items, "poses": sm.n_poses,
                         "stops": b["stops"], "hold_s": b["hold_s"], "legs_s": b["legs_s"],
                         "coverage_by_poses": plan.coverage.achieved_by_poses, "build_s": time.perf_counter() - t1,
                         "optimise_s": t_opt})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sites", nargs="+", default=["bridge"], choices=sorted(SITES))
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    every = []
    for name in args.sites:
        rows = run_site(name)
        every += rows
        base = {(r["pointing"], r["gimbal"], r["capture"]): r["minutes"] for r in rows if r["objective"] == "length"}
        for objective in OBJECTIVES:
            sub = [r for r in rows if r["objective"] == objective]
            print(f"\n== {name}, objective {objective}: optimised in {sub[0]['optimise_s']:.0f} s a gimbal")
            print("   pointing  gimbal   capture       min  vs length  sorties  flown m  items  poses  in motion  stops  "
                  "hold/pose s  holds min  legs min  insp m  by poses  as flown")
            for r in sub:
                print(f"   {r['pointing']:<9} {r['gimbal']:<8} {r['capture']:<11} {r['minutes']:5.1f}  "
                      f"{r['minutes'] / base[(r['pointing'], r['gimbal'], r['capture'])]:9.2f}  "
                      f"{r['sorties']:7d}  {r['flown_m']:7.1f}  {r['items']:5d}  {r['poses']:5d}  {r['in_motion']:9d}  "
                      f"{r['stops']:5d}  "
                      f"{r['hold_s'] / max(r['poses'], 1):11.2f}  {r['hold_s'] / 60:9.1f}  {r['legs_s'] / 60:8.1f}  "
                      f"{r['inspection_m']:6.1f}  {r['coverage_by_poses'] * 100:7.2f}%  "
                      f"{r['coverage_as_flown'] * 100:7.2f}%")
    if args.json:
        args.json.write_text(json.dumps(every, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
