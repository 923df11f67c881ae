"""Side-by-side comparison of every path method on one prepared visibility per site (issue 6).

Methods, all on the SAME prepared problem (grid, graph, visibility) of each site:

* ``ga``: the paper's GA (N seeds; the CLI's seeding: SeedSequence(seed).spawn(2)[0]);
* ``cover_tour``: the cover-and-tour solver (site's [optimizer.cover_tour], seed = site seed);
* ``plain_greedy``: greedy cover + nearest-neighbour / 2-opt tour (no ILP, no local search);
* ``orbit`` / ``orbit+top``: a QGroundControl-Structure-Scan-like layered orbit
  (:func:`missionplan.optimise.baselines.layered_orbit`) at a fixed standoff (visible
  distance - 1 m) and gimbal pitch 0, loops 1 m apart, a photo every metre; ``+top``
  adds a nadir lawn-mower layer over the footprint.

Grid methods get greedy poses under the site's camera. Lengths: "inspection" is the
path itself; "total" adds the takeoff climb and graph shortest paths from the takeoff
node to the path's first point and from its last point back, and the descent (for
the orbit: to / from the free graph node nearest its first / last waypoint, plus the
straight leg to that waypoint, which is NOT safety-checked).

    python benchmarks/compare_methods.py                       # bridge, beamslab, truss; 10 GA seeds
    python benchmarks/compare_methods.py --quick               # 3 seeds, 100 generations
    python benchmarks/compare_methods.py --site examples/truss.toml --seeds 3
    python benchmarks/compare_methods.py --site bridge --set optimizer.ga.generations=200

A site whose coverage target is above its achievable share is run with
``coverage.mode = "relative"`` (the target as a share of what can be seen), and
the output says so. Writes the raw numbers to ``out/compare/<site>.json``.
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from missionplan.optimise.baselines import layered_orbit  # noqa: E402
from missionplan.visibility.camera import half_vertical_fov_deg  # noqa: E402
from missionplan.poses.coverage import coverage_by_points, coverage_by_poses  # noqa: E402
from missionplan.optimise.ga.engine import GeneticPlanner  # noqa: E402
from missionplan.optimise.graph import path_length_m, shortest_path_nodes  # noqa: E402
from missionplan.planning.pipeline import visibility_config, prepare  # noqa: E402
from missionplan.poses.greedy import greedy_poses  # noqa: E402
from missionplan.space.safety import SafetyChecker  # noqa: E402
from missionplan.site import load_site  # noqa: E402
from missionplan.optimise.solver.engine import plain_greedy_tour, solve_cover_tour  # noqa: E402

DEFAULT_SITES = ["bridge", "examples/beamslab.toml", "examples/truss.toml"]
REPO = Path(__file__).resolve().parents[1]


def _polyline_m(p: np.ndarray) -> float:
    p = np.asarray(p, float).reshape(-1, 3)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def transit_m(prep, first: int, last: int) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """(out, back) metres: climb + graph path takeoff node -> first; graph path last -> takeoff node + descent."""
    pr = prep.problem
    climb = _polyline_m(prep.space.climb_m)
    t = int(pr.takeoff_node)
    out = path_length_m(pr, shortest_path_nodes(pr, t, int(first)))
    back = path_length_m(pr, shortest_path_nodes(pr, int(last), t))
    return climb + out, back + climb


def eval_grid_path(prep, path: np.ndarray, seconds: float, method: str, extra: dict[str, Any]) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    pr = prep.problem
    path = np.asarray(path, np.int32)
    t0 = time.perf_counter()
    poses = greedy_poses(pr, path, prep.site.camera)
    t_poses = time.perf_counter() - t0
    cov_pts, _ = coverage_by_points(pr, path)
    cov_poses, _ = coverage_by_poses(pr, poses)
    insp = path_length_m(pr, path)
    out, back = transit_m(prep, int(path[0]), int(path[-1]))
    return {"method": method, "inspection_length_m": insp, "total_length_m": insp + out + back,
            "transit_out_m": out, "transit_return_m": back, "coverage_by_points": cov_pts,
            "coverage_by_poses": cov_poses, "poses": int(poses.n_poses),
            "viewpoints": int(np.unique(path).size), "path_points": int(path.size),
            "seconds": seconds, "poses_seconds": t_poses,
            "met_target": bool(cov_pts >= pr.coverage_target - 1e-12), **extra}


def run_ga(prep, seeds: int, quick: bool, log) -> list[dict[str, Any]]:  # type: ignore[no-untyped-def]
    cfg = prep.site.optimizer.ga
    if quick:
        cfg = dataclasses.replace(cfg, generations=min(cfg.generations, 100))
    # warm the JIT (cached on disk after the first run)
    GeneticPlanner(dataclasses.replace(cfg, population=4, generations=1, tournament=2)).run(
        prep.problem, np.random.default_rng(0))
    rows = []
    for seed in range(seeds):
        rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[0])
        t, c = time.perf_counter(), time.process_time()
        res = GeneticPlanner(cfg).run(prep.problem, rng)
        dt, dc = time.perf_counter() - t, time.process_time() - c
        row = eval_grid_path(prep, res.best_path, dt, "ga", {"cpu_seconds": dc,
            "seed": seed, "ga_best_length_m": float(res.best_length_m), "generations_run": int(res.generations_run),
            "population": int(cfg.population), "generations": int(cfg.generations)})
        rows.append(row)
        log(f"  GA seed {seed}: {row['inspection_length_m']:.1f} m, coverage {row['coverage_by_points'] * 100:.2f} %, "
            f"{dt:.1f} s")
    return rows


def run_orbit(prep, checker, top: bool) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    site = prep.site
    standoff = max(site.visibility.visible_distance_m - 1.0, site.grid.safety_distance_m + 0.5)
    t, c = time.perf_counter(), time.process_time()
    o = layered_orbit(prep.structure, checker, site.camera, standoff, 1.0, 0.0, site.grid.safety_distance_m,
                      site.no_fly_zones, photo_spacing_m=1.0, min_height_m=site.grid.min_height_m, top_layer=top,
                      visibility=visibility_config(site), fov_half_vertical_deg=half_vertical_fov_deg(site.camera))
    dt, dc = time.perf_counter() - t, time.process_time() - c
    pr = prep.problem
    wp = np.asarray(o.waypoints_m)
    tree = cKDTree(pr.points_m)
    (d0, n0), (d1, n1) = tree.query(wp[0]), tree.query(wp[-1])
    out, back = transit_m(prep, int(n0), int(n1))
    out, back = out + float(d0), back + float(d1)
    cov = o.coverage
    return {"method": "orbit+top" if top else "orbit", "inspection_length_m": o.path_length_m,
            "total_length_m": o.path_length_m + out + back, "transit_out_m": out, "transit_return_m": back,
            "coverage_by_points": cov.coverage_by_points, "coverage_by_poses": cov.coverage_by_poses,
            "poses": o.n_photos, "viewpoints": o.n_photos, "seconds": dt, "cpu_seconds": dc,
            "met_target": bool(cov.coverage_by_points >= pr.coverage_target - 1e-12),
            "standoff_m": standoff, "gimbal_pitch_deg": 0.0, "layer_spacing_m": 1.0, "photo_spacing_m": 1.0,
            "layers": int(len(o.layer_z_m)), "planned_photos": o.n_planned, "dropped_photos": o.n_dropped,
            "dropped_by_reason": o.dropped_by_reason, "unsafe_legs": o.unsafe_legs,
            "min_leg_clearance_m": o.min_leg_clearance_m}


def fmt_row(name: str, r: dict[str, Any], ga_mean: float, sd: str = "") -> str:
    insp = f"{r['inspection_length_m']:.1f}{sd}"
    ratio = r["inspection_length_m"] / ga_mean if ga_mean > 0 else math.nan
    return (f"| {name} | {insp} | {r['total_length_m']:.1f} | {r['coverage_by_points'] * 100:.2f} % | "
            f"{r['coverage_by_poses'] * 100:.2f} % | {r['poses']:.0f} | {r['seconds']:.1f} ({r['cpu_seconds']:.1f}) | {ratio:.3f} | "
            f"{'yes' if r['met_target'] else 'no'} |")


def compare_site(spec: str, overrides: list[str], seeds: int, quick: bool, out_dir: Path, log) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    path = None if spec == "bridge" else spec
    site = load_site(path, list(overrides))
    notes: list[str] = []
    t0 = time.perf_counter()
    prep = prepare(site)
    t_prep = time.perf_counter() - t0
    pr = prep.problem
    achievable = pr.achievable_coverage()
    if site.coverage.mode == "absolute" and site.coverage.target > achievable + 1e-12:
        notes.append(f"coverage.target {site.coverage.target} is above the achievable {achievable:.4f}: "
                     f"run with --set coverage.mode=relative (target {site.coverage.target} x achievable)")
        overrides = list(overrides) + ["coverage.mode=relative"]
        site = load_site(path, overrides)
        t0 = time.perf_counter()
        prep = prepare(site)
        t_prep = time.perf_counter() - t0
        pr = prep.problem
    size = {"faces": int(pr.n_faces), "free_viewpoints": int(pr.n_nodes), "visible_pairs": int(len(pr.vis_faces)),
            "achievable": achievable, "target_absolute": float(pr.coverage_target), "prepare_s": t_prep,
            "prepare_stage_s": dict(prep.clock.seconds)}
    log(f"\n## {site.name}\n")
    log(f"size: {size['faces']} faces, {size['free_viewpoints']} free viewpoints, {size['visible_pairs']} visible "
        f"pairs; achievable {achievable * 100:.2f} %, target {pr.coverage_target * 100:.2f} %; prepare {t_prep:.1f} s")
    if overrides:
        log(f"overrides: {' '.join('--set ' + o for o in overrides)}")
    for n in notes:
        log(f"note: {n}")

    rows: dict[str, Any] = {}
    checker = SafetyChecker.from_structure(prep.structure, site.no_fly_zones, site.grid.safety_distance_m)
    for top in (False, True):
        r = run_orbit(prep, checker, top)
        rows[r["method"]] = r
        log(f"  {r['method']}: {r['inspection_length_m']:.1f} m, coverage {r['coverage_by_points'] * 100:.2f} %, "
            f"{r['dropped_photos']} dropped, {r['unsafe_legs']} unsafe legs")

    t, c = time.perf_counter(), time.process_time()
    pg = plain_greedy_tour(pr, np.random.default_rng(np.random.SeedSequence(site.seed).spawn(2)[0]),
                           closed_tour=site.optimizer.cover_tour.closed_tour)
    dt, dc = time.perf_counter() - t, time.process_time() - c
    rows["plain_greedy"] = eval_grid_path(prep, pg.path, dt, "plain_greedy", {"cpu_seconds": dc,
        "solver_inspection_length_m": float(pg.inspection_length_m), "solver_transit_out_m": float(pg.transit_out_m),
        "solver_transit_return_m": float(pg.transit_return_m), "n_viewpoints_chosen": int(pg.n_viewpoints)})
    log(f"  plain greedy: {pg.inspection_length_m:.1f} m, {dt:.1f} s")

    t, c = time.perf_counter(), time.process_time()
    ct = solve_cover_tour(pr, site.optimizer.cover_tour, np.random.default_rng(np.random.SeedSequence(site.seed).spawn(2)[0]))
    dt, dc = time.perf_counter() - t, time.process_time() - c
    lb = ct.lower_bound
    rows["cover_tour"] = eval_grid_path(prep, ct.path, dt, "cover_tour", {"cpu_seconds": dc,
        "solver_inspection_length_m": float(ct.inspection_length_m), "solver_transit_out_m": float(ct.transit_out_m),
        "solver_transit_return_m": float(ct.transit_return_m), "n_viewpoints_chosen": int(ct.n_viewpoints),
        "lower_bound_k": int(lb.k), "lower_bound_kind": str(lb.kind), "lower_bound_value": float(lb.value),
        "length_lower_bound_m": float(ct.length_lower_bound_m), "timings_s": {k: float(v) for k, v in ct.timings_s.items()},
        "interrupted": bool(ct.interrupted), "deterministic": bool(ct.deterministic),
        "limits_hit": list(ct.limits_hit), "move_evaluations": int(ct.move_evaluations)})
    log(f"  cover-and-tour: {ct.inspection_length_m:.1f} m, {ct.n_viewpoints} viewpoints (k* >= {lb.k}, {lb.kind}), "
        f"{dt:.1f} s ({dc:.1f} s CPU), deterministic {ct.deterministic}, limits hit {list(ct.limits_hit) or 'none'}")

    ga_rows = run_ga(prep, seeds, quick, log) if seeds > 0 else []
    rows["ga"] = ga_rows

    # ---- table
    if ga_rows:
        L = [r["inspection_length_m"] for r in ga_rows]
        ga_mean = statistics.mean(L)
        ga_sd = statistics.stdev(L) if len(L) > 1 else 0.0
        agg = {k: statistics.mean(float(r[k]) for r in ga_rows)
               for k in ("inspection_length_m", "total_length_m", "coverage_by_points", "coverage_by_poses", "poses",
                         "seconds", "cpu_seconds")}
        agg["met_target"] = all(r["met_target"] for r in ga_rows)
        ga_met = sum(r["met_target"] for r in ga_rows)
    else:
        ga_mean, ga_sd, agg, ga_met = math.nan, math.nan, None, 0
    cfg = prep.site.optimizer.ga
    gens = min(cfg.generations, 100) if quick else cfg.generations
    log("")
    log("| method | inspection length m | total length m | coverage by points | coverage by poses | poses | time s (CPU s) "
        "| inspection / GA mean | met target |")
    log("|---|---|---|---|---|---|---|---|---|")
    if agg is not None:
        name = f"GA ({len(ga_rows)} seeds, {cfg.population} x {gens}; {ga_met}/{len(ga_rows)} met)"
        log(fmt_row(name, agg, ga_mean, f" +- {ga_sd:.1f}"))
    log(fmt_row("cover-and-tour", rows["cover_tour"], ga_mean))
    log(fmt_row("plain greedy + NN/2-opt", rows["plain_greedy"], ga_mean))
    log(fmt_row("layered orbit (QGC-like)", rows["orbit"], ga_mean))
    log(fmt_row("layered orbit + top layer", rows["orbit+top"], ga_mean))
    ctr, pgr = rows["cover_tour"], rows["plain_greedy"]
    log("")
    log(f"cover-and-tour: {ctr['n_viewpoints_chosen']} viewpoints chosen vs set-cover lower bound k* >= "
        f"{ctr['lower_bound_k']} ({ctr['lower_bound_kind']}, value {ctr['lower_bound_value']:.2f}); "
        f"length lower bound {ctr['length_lower_bound_m']:.1f} m; plain greedy chose {pgr['n_viewpoints_chosen']}")
    orb = rows["orbit"]
    log(f"orbit: standoff {orb['standoff_m']:.2f} m, pitch 0 deg, {orb['layers']} loops; "
        f"{orb['dropped_photos']} of {orb['planned_photos']} photo points dropped by the safety check "
        f"{orb['dropped_by_reason']}, {orb['unsafe_legs']} unsafe legs, min leg clearance "
        f"{orb['min_leg_clearance_m']:.2f} m")
    acc: dict[str, Any] = {}
    if agg is not None:
        r_ga = ctr["inspection_length_m"] / ga_mean
        r_pg = ctr["inspection_length_m"] / pgr["inspection_length_m"]
        ga_t = agg["seconds"]
        acc = {"ratio_to_ga_mean": r_ga, "ratio_to_plain_greedy": r_pg, "solver_seconds": ctr["seconds"],
               "ga_mean_seconds": ga_t, "solver_coverage": ctr["coverage_by_points"],
               "pass_ga": r_ga <= 0.45, "pass_greedy": r_pg <= 0.9, "pass_time": ctr["seconds"] < ga_t,
               "pass_coverage": bool(ctr["met_target"] and ctr["coverage_by_points"] >= 0.95 - 1e-12)}
        acc["ga_runs_meeting_target"] = int(ga_met)
        acc["same_coverage"] = bool(ga_met == len(ga_rows))
        if ga_met < len(ga_rows):
            log(f"note: only {ga_met}/{len(ga_rows)} GA runs reached the coverage target (mean "
                f"{agg['coverage_by_points'] * 100:.2f} %): the ratios to the GA compare plans at DIFFERENT coverage")
        log(f"acceptance (issue 6): solver / GA mean = {r_ga:.3f} (<= 0.45: {'pass' if acc['pass_ga'] else 'FAIL'}); "
            f"solver / plain greedy = {r_pg:.3f} (<= 0.9: {'pass' if acc['pass_greedy'] else 'FAIL'}); "
            f"solver {ctr['seconds']:.1f} s vs one GA run {ga_t:.1f} s "
            f"({'pass' if acc['pass_time'] else 'FAIL'}); solver coverage {ctr['coverage_by_points'] * 100:.2f} % "
            f"({'pass' if acc['pass_coverage'] else 'FAIL'}: target met and >= 95 %)")
    result = {"site": site.name, "spec": spec, "overrides": list(overrides), "notes": notes, "size": size,
              "seeds": seeds, "quick": quick, "ga_generations": gens, "ga_population": cfg.population,
              "ga_mean_inspection_m": ga_mean, "ga_sd_inspection_m": ga_sd, "ga_summary": agg, "rows": rows,
              "acceptance": acc, "argv": sys.argv}
    out_dir.mkdir(parents=True, exist_ok=True)
    fn = out_dir / f"{'bridge' if spec == 'bridge' else Path(spec).stem}.json"
    tmp = fn.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=1, default=float))
    os.replace(tmp, fn)
    log(f"\nwrote {fn}")
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--site", action="append", default=None,
                    help="site file, or 'bridge' for the built-in bridge (repeatable; default: all three)")
    ap.add_argument("--seeds", type=int, default=None, help="GA seeds (default 10; 3 with --quick)")
    ap.add_argument("--quick", action="store_true", help="3 GA seeds, at most 100 generations")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="site-file override applied to every site (repeatable)")
    ap.add_argument("--out", default="out/compare")
    args = ap.parse_args()
    seeds = args.seeds if args.seeds is not None else (3 if args.quick else 10)
    sites = args.site or [s if s == "bridge" else str(REPO / s) for s in DEFAULT_SITES]

    def log(msg: str) -> None:
        print(msg, flush=True)

    log(f"threading layer: {os.environ.get('NUMBA_THREADING_LAYER')}; command: {' '.join(sys.argv)}; "
        f"load average at start {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    for spec in sites:
        compare_site(spec, args.overrides, seeds, args.quick, Path(args.out), log)
    log(f"\nload average at end {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores "
        f"(1/5/15 min: {' / '.join(f'{x:.1f}' for x in os.getloadavg())})")


if __name__ == "__main__":
    main()
