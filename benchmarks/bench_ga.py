"""The paper's GA on the built-in bridge with the baseline settings, over N seeds.

Prints, per seed and overall: coverage reached, inspection path length, run
time of the optimiser, and the generation after which the best length stopped
improving by more than 1%; writes the per-generation curves of every run as a
plot (mean and spread) and a JSON of the raw figures.

    python benchmarks/bench_ga.py            # 10 seeds, 250 x 500 (the paper's baseline)
    python benchmarks/bench_ga.py --seeds 3 --generations 200

The paper reports 162.2 +- 5.8 m over 10 runs on its own bridge (a
different bridge: a sanity check, not a target). Target here: one baseline
run under 15 s on 2 cores with the JIT cache warm.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from missionplan.coverage import coverage_by_points
from missionplan.ga.engine import GeneticPlanner
from missionplan.pipeline import prepare
from missionplan.report import plot_runs
from missionplan.site import load_site


def plateau_generation(best_length_m: list[float], tol: float = 0.01) -> int:
    """First generation after which the best length never improves by more than ``tol`` (relative)."""
    arr = np.asarray(best_length_m, float)
    final = arr[-1]
    ok = np.flatnonzero(arr > final * (1 + tol))
    return int(ok[-1] + 1) if ok.size else 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--site", default=None, help="site file (default: built-in bridge)")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--population", type=int, default=None)
    ap.add_argument("--generations", type=int, default=None)
    ap.add_argument("--out", default="out/bench_ga")
    args = ap.parse_args()
    overrides = {}
    if args.population:
        overrides["optimizer.ga.population"] = args.population
    if args.generations:
        overrides["optimizer.ga.generations"] = args.generations
    site = load_site(args.site, overrides)
    t0 = time.perf_counter()
    prep = prepare(site, refuse_unreachable=True)
    t_prep = time.perf_counter() - t0
    p = prep.problem
    print(f"site: {site.name}; {p.n_faces} faces, {p.n_nodes} free viewpoints, {len(p.vis_faces)} visible pairs, "
          f"achievable {p.achievable_coverage() * 100:.2f} %, target {p.coverage_target * 100:.2f} %; "
          f"geometry {t_prep:.1f} s")
    cfg = site.optimizer.ga
    print(f"GA: population {cfg.population}, generations {cfg.generations}, IER {cfg.ier}, GER {cfg.ger}, "
          f"tournament {cfg.tournament}, rule-based share {cfg.rule_based_share}")
    # warm the JIT (cached on disk after the first run of the package)
    GeneticPlanner(type(cfg)(**{**{f: getattr(cfg, f) for f in cfg.__dataclass_fields__}, "population": 4,
                                "generations": 1, "tournament": 2})).run(p, np.random.default_rng(0))
    rows, histories = [], []
    for seed in range(args.seeds):
        rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[0])
        t, c = time.perf_counter(), time.process_time()
        res = GeneticPlanner(cfg).run(p, rng)
        dt, dc = time.perf_counter() - t, time.process_time() - c
        cov, _ = coverage_by_points(p, np.asarray(res.best_path))
        hist = {k: list(map(float, v)) for k, v in res.history.items()}
        histories.append(hist)
        rows.append({"seed": seed, "coverage": cov, "length_m": float(res.best_length_m), "seconds": dt, "cpu_seconds": dc,
                     "plateau_generation": plateau_generation(hist["best_length_m"]),
                     "path_points": int(len(res.best_path))})
        r = rows[-1]
        print(f"seed {seed:2d}: coverage {cov * 100:6.2f} %  length {r['length_m']:7.1f} m  "
              f"time {dt:6.1f} s (CPU {dc:6.1f} s)  plateau at generation {r['plateau_generation']}")
    lengths = [r["length_m"] for r in rows]
    times = [r["seconds"] for r in rows]
    met = sum(r["coverage"] >= p.coverage_target - 1e-12 for r in rows)
    sd = statistics.stdev(lengths) if len(lengths) > 1 else 0.0
    sdt = statistics.stdev(times) if len(times) > 1 else 0.0
    print()
    print("| runs meeting target | length mean +- sd (m) | time mean +- sd (s) | plateau generation (median) | paper |")
    print("|---|---|---|---|---|")
    print(f"| {met}/{len(rows)} | {statistics.mean(lengths):.1f} +- {sd:.1f} | {statistics.mean(times):.1f} +- {sdt:.1f} "
          f"| {statistics.median(r['plateau_generation'] for r in rows):.0f} | 162.2 +- 5.8 m (its own bridge) |")
    cpus = [r["cpu_seconds"] for r in rows]
    print(f"time ratio to the 15 s target: {statistics.mean(times) / 15.0:.2f} (wall); CPU {statistics.mean(cpus):.1f} s "
          f"per run on 2 cores (the machine is shared: wall time includes waiting for other jobs)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_ga.json").write_text(json.dumps({"rows": rows, "histories": histories}, indent=1))
    plot_runs(histories, out / "ga_runs.png", site.name)
    print(f"wrote {out / 'bench_ga.json'} and {out / 'ga_runs.png'}")


if __name__ == "__main__":
    main()
