"""Benchmark: cover-and-tour solver vs the plain greedy baseline on a bridge-sized synthetic problem.

Run:  /work/venv/bin/python benchmarks/bench_solver_synthetic.py [--open] [--no-ilp] [--time-limit S] [--check-clock]

The problem (tests/missionplan/solver/_solver_synth.py: ``bridge_problem``) is a
25 x 9 x 1 m deck on two pier walls and two abutments, a 0.6 m grid (~15.7k
free nodes, 26-neighbours), ~5.8k faces of ~0.1 m2, 5 % of them weight 2,
visible distance 3 m, 45 deg incidence, target 0.90 of the total area.
Prints wall and CPU times (the machine may be shared), viewpoints, k* and
lengths, the work limits that ended a step, and the load average; no
assertions. The solver runs on its work limits alone unless ``--time-limit``
opts into a wall-clock budget; ``--check-clock`` solves again with a clock
that runs 50 times fast and says whether the plan is the same.
"""

from __future__ import annotations

import argparse
import os
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

from missionplan.optimise.solver import CoverTourConfig, plain_greedy_tour, solve_cover_tour


def _load_synth():
    path = Path(__file__).resolve().parents[1] / "tests" / "missionplan" / "solver" / "_solver_synth.py"
    spec = importlib.util.spec_from_file_location("_solver_synth", path)
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time-limit", type=float, default=None,
                    help="opt-in wall-clock budget of the solve, seconds (default: none, work limits decide)")
    ap.add_argument("--check-clock", action="store_true",
                    help="solve again with a 50x-fast clock and compare the plans")
    ap.add_argument("--open", action="store_true", help="open path instead of a closed tour")
    ap.add_argument("--no-ilp", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    synth = _load_synth()
    t = time.perf_counter()
    p = synth.bridge_problem(seed=0)
    print(f"problem: {p.n_nodes} nodes, {p.nbr_indices.size // 2} edges, {p.n_faces} faces, "
          f"{p.vis_faces.size} visibility pairs, target {p.coverage_target}, "
          f"achievable {p.achievable_coverage():.4f}  (built in {time.perf_counter() - t:.1f} s)")
    closed = not args.open
    t, c = time.perf_counter(), time.process_time()
    base = plain_greedy_tour(p, np.random.default_rng(args.seed), closed_tour=closed)
    tb, cb = time.perf_counter() - t, time.process_time() - c
    cfg = CoverTourConfig(time_limit_s=args.time_limit, closed_tour=closed, ilp=not args.no_ilp)
    t, c = time.perf_counter(), time.process_time()
    r = solve_cover_tour(p, cfg, np.random.default_rng(args.seed))
    tr, cr = time.perf_counter() - t, time.process_time() - c
    rows = [("plain greedy+NN+2-opt", base, tb, cb), ("cover-and-tour", r, tr, cr)]
    if args.check_clock:
        real = time.monotonic
        start = real()
        t, c = time.perf_counter(), time.process_time()
        fast = solve_cover_tour(p, cfg, np.random.default_rng(args.seed), clock=lambda: start + 50.0 * (real() - start))
        rows.append(("cover-and-tour, 50x clock", fast, time.perf_counter() - t, time.process_time() - c))
    for name, res, dt, dc in rows:
        print(f"{name:>22}: {dt:6.1f} s ({dc:5.1f} s CPU)  viewpoints {res.n_viewpoints:4d}  distinct path nodes "
              f"{np.unique(res.path).size:4d}  inspection {res.inspection_length_m:7.2f} m  "
              f"tour {res.tour_length_m:7.2f} m  coverage {res.coverage:.4f}")
    print(f"k* = {r.lower_bound.k} ({r.lower_bound.kind}, value {r.lower_bound.value:.2f}); "
          f"length lower bound {r.length_lower_bound_m:.1f} m; deterministic {r.deterministic}; "
          f"limits hit {list(r.limits_hit) or 'none'}; move evaluations {r.move_evaluations}")
    if args.check_clock:
        same = np.array_equal(r.path, fast.path) and r.history == fast.history and r.lower_bound == fast.lower_bound
        print(f"same plan with a 50x-fast clock: {'yes' if same else 'NO'}")
    print("timings:", {k: round(v, 2) for k, v in r.timings_s.items()})
    print(f"tour ratio cover-and-tour / baseline: {r.tour_length_m / base.tour_length_m:.3f}; "
          f"inspection ratio {r.inspection_length_m / base.inspection_length_m:.3f}")
    print("history:", [(s, round(v, 1)) for s, v in r.history])
    print(f"load average (1/5/15 min): {' / '.join(f'{x:.1f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
