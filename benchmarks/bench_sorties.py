"""Benchmark of the field-ready missions: sorties, flown length, flight time, items, transit waypoints.

Run::

    /work/venv/bin/python benchmarks/bench_sorties.py [--sites bridge beamslab truss] [--reuse DIR]

For each site it plans with the default settings (``missionplan plan SITE --no-report``; beamslab
takes several minutes on two cores) and prints, per sortie: estimated time and battery share,
flown length with its two transits, items (the default ArduPilot capacity is 649 + home), photos,
and the transit waypoints of the graph route before shortcutting against those flown after it.
Totals compare the flown length with the issue's bound: 1.15 x (inspection path + one out-and-back
transit per sortie). It also prints the flight-time model against the SITL figures it was
calibrated on (tests/data/sitl). ``--reuse DIR`` reads ``DIR/<site>/plan.json`` from an earlier run
instead of planning.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SITES = {"bridge": None, "beamslab": ROOT / "examples" / "beamslab.toml", "truss": ROOT / "examples" / "truss.toml"}


def plan_site(name: str, out: Path) -> tuple[dict, float]:
    cmd = [sys.executable, "-m", "missionplan.cli", "plan"]
    if SITES[name] is not None:
        cmd.append(str(SITES[name]))
    cmd += ["--out", str(out), "-q", "--no-report"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{name}: plan failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    return json.loads((out / "plan.json").read_text()), dt


def report(name: str, plan: dict, seconds: float | None) -> None:
    L, sm = plan["lengths_m"], plan["summary"]
    so = plan["sorties"]
    print(f"\n== {name}: {len(so)} sorties, {sm['estimated_flight_time_s'] / 60:.1f} min, {L['total']:.1f} m flown, "
          f"{sm['mission_items']} items, {sm['n_poses']} poses" + (f"  (planned in {seconds:.0f} s)" if seconds else ""))
    print(f"   limits per sortie: {sm['sortie_time_limit_s'] / 60:.1f} min, {sm['sortie_item_limit']} items")
    print("   sortie   min  battery   flown m  out m  back m  items  photos  transit wps route -> flown (out / back)")
    before = after = 0
    for s in so:
        Ls = s["lengths_m"]
        before += s["outbound_route_points"] + s["return_route_points"]
        after += s["outbound_waypoints"] + s["return_waypoints"]
        print(f"   {s['index']:>3}/{s['of']:<3} {s['time_s'] / 60:5.1f}  {s['battery_share'] * 100:5.1f} %  {Ls['total']:8.1f} "
              f"{Ls['outbound']:6.1f} {Ls['return']:7.1f} {s['items']:6d} {s['photos']:7d}   "
              f"{s['outbound_route_points']:>3} -> {s['outbound_waypoints']:<2} / {s['return_route_points']:>3} -> "
              f"{s['return_waypoints']:<2}")
    transits = L["outbound"] + L["return"]
    bound = 1.15 * (L["inspection"] + transits)
    print(f"   inspection path {L['inspection']:.1f} m, inspected {L['inspected']:.1f} m, transits {transits:.1f} m; "
          f"flown {L['total']:.1f} m <= 1.15 x (path + transits) = {bound:.1f} m: {'yes' if L['total'] <= bound else 'NO'}")
    print(f"   transit waypoints: {before} on the graph routes, {after} flown after shortcutting "
          f"({after / max(before, 1):.3f} x)")
    print(f"   max items {max(s['items'] for s in so)} (<= 649: {'yes' if max(s['items'] for s in so) <= 649 else 'NO'}); "
          f"max battery share {max(s['battery_share'] for s in so) * 100:.1f} %")


def calibration() -> None:
    from exporters import MissionConfig
    from exporters.readers import read_mission_file
    from exporters.timing import sitl_residuals

    d = ROOT / "tests" / "data" / "sitl"
    res = sitl_residuals(read_mission_file(d / "bridge_grid_transits_part1of2.waypoints"),
                         read_mission_file(d / "bridge_grid_transits_part2of2.waypoints"), MissionConfig())
    print("\n== flight-time model against the SITL flights (scaled to the committed grid-transit missions)")
    for k, r in res.items():
        print(f"   {k:<24} estimate {r['estimate_s']:7.1f} s   SITL {r['sitl_scaled_s']:7.1f} s   "
              f"{r['relative_error'] * 100:+5.1f} %")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sites", nargs="+", default=list(SITES), choices=list(SITES))
    ap.add_argument("--reuse", type=Path, help="read DIR/<site>/plan.json instead of planning")
    args = ap.parse_args()
    calibration()
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.sites:
            if args.reuse is not None:
                plan, dt = json.loads((args.reuse / name / "plan.json").read_text()), None
            else:
                plan, dt = plan_site(name, Path(tmp) / name)
            report(name, plan, dt)


if __name__ == "__main__":
    main()
