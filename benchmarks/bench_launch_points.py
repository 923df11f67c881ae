"""Sorties from one launch point against two (issue 15 item 5): sorties, time, transit share, moves.

Run::

    /work/venv/bin/python benchmarks/bench_launch_points.py [--site beamslab] [--second X Y Z]
        [--relocation-s 600] [--json FILE]

The site is prepared ONCE with both launch points (its own ``[takeoff]`` first, then ``--second``;
default for beamslab: the mirror of its takeoff past the east abutment, [70, -20, 0]) and optimised
once (default settings: the solver tours from the first point either way). Its sorties are then
split twice from that same path: with the first launch point only (what the site file alone plans)
and with both (``mission.relocation_s`` per move). Printed per row: sorties, estimated flight time,
the ground time the split also counts (battery swaps and moves), flown length, the transit share
of it, and the moves. The baseline is the one-point row; "ratio" is flown time / baseline.
beamslab takes 10-15 minutes on two cores (most of it the pose cover of the flight-time objective).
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
SECOND = {"beamslab": (70.0, -20.0, 0.0), "bridge": (31.0, 0.0, 0.0), "truss": (40.0, 0.0, 0.0)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--site", default="beamslab", choices=sorted(SITES))
    ap.add_argument("--second", nargs=3, type=float, metavar=("X", "Y", "Z"))
    ap.add_argument("--relocation-s", type=float, default=None, help="mission.relocation_s (default: the site's)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)

    import missionplan
    from missionplan.planning.pipeline import prepare
    from missionplan.planning.run import build_plan, frame_of, optimise
    from missionplan.site import TakeoffConfig

    site = missionplan.load_site(SITES[args.site])
    if not site.takeoff.position_m:          # several points need explicit positions: the default one, written out
        from missionplan.planning.pipeline import default_takeoff_m, prepare_structure_only

        first = tuple(float(x) for x in default_takeoff_m(prepare_structure_only(site)))
        site = dataclasses.replace(site, takeoff=TakeoffConfig(position_m=first))
    second = tuple(args.second) if args.second else SECOND[args.site]
    site = dataclasses.replace(site, more_takeoffs=(TakeoffConfig(position_m=second),))
    if args.relocation_s is not None:
        site = dataclasses.replace(site, mission=dataclasses.replace(site.mission, relocation_s=args.relocation_s))
    t0 = time.perf_counter()
    prep = prepare(site)
    outcome = optimise(prep)
    t_opt = time.perf_counter() - t0
    frame = frame_of(site)
    rows = []
    for name, n_points in (("one point", 1), ("two points", 2)):
        space = dataclasses.replace(prep.space, launches=prep.space.launch_points()[:n_points])
        site_n = site if n_points == 2 else dataclasses.replace(site, more_takeoffs=())
        plan = build_plan(dataclasses.replace(prep, space=space, site=site_n), outcome, frame, {})
        L, sm, mc = plan.lengths, plan.summary, site_n.mission
        transit = L.outbound + L.return_
        rows.append({"case": name, "sorties": sm.n_sorties, "minutes": sm.estimated_flight_time_s / 60,
                     "ground_min": (mc.battery_swap_s * max(sm.n_sorties - 1, 0) + mc.relocation_s * sm.relocations) / 60,
                     "flown_m": L.total, "transit_share": transit / max(L.total, 1e-9), "moves": sm.relocations,
                     "launches": [so.launch for so in plan.sorties], "poses": sm.n_poses})
    print(f"\n== {args.site}: prepared and optimised once in {t_opt:.0f} s ({rows[0]['poses']} poses); second launch "
          f"point {list(second)}, mission.relocation_s = {site.mission.relocation_s:g} s")
    print("   case        sorties    min  ratio  ground min  flown m  transit share  moves  launch per sortie")
    base = rows[0]["minutes"]
    for r in rows:
        print(f"   {r['case']:<11} {r['sorties']:7d}  {r['minutes']:5.1f}  {r['minutes'] / base:5.2f}  "
              f"{r['ground_min']:10.1f}  {r['flown_m']:7.0f}  {r['transit_share'] * 100:12.1f}%  {r['moves']:5d}  "
              f"{''.join(str(x + 1) for x in r['launches'])}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
