"""The paper's GA on the built-in bridge with the baseline settings, over N seeds.

Prints, per seed and overall: coverage reached, inspection path length, run
time of the optimiser (process CPU seconds and wall seconds), and the
generation after which the best length stopped improving by more than 1%;
writes the per-generation curves of every run as a plot (mean and spread) and
a JSON of the raw figures.

    python benchmarks/bench_ga.py            # 10 seeds, 250 x 500 (the paper's baseline)
    python benchmarks/bench_ga.py --seeds 3 --generations 200
    python benchmarks/bench_ga.py --seeds 10 --baseline 4eb1040 --threads 1 all

``--baseline REF`` compares this tree with the GA of git revision ``REF`` in
the same benchmark run: the coverage problem is built once (by this tree) and
saved; every (seed, code) pair then runs in a fresh process, the codes
alternating within each seed so that both see the same load. It prints CPU
seconds per run of each and their ratio, whether each seed gives the same
result bit for bit (best path and the whole history), and, per code, the
distribution of lengths over the seeds (mean, sd, min, max, success rate)
with a two-sample test. ``--threads`` lists the numba thread counts of this
tree's runs (``all``: numba's default, every core); the baseline runs as it
always did (numba's default).

The paper reports 162.2 +- 5.8 m over 10 runs on its own bridge (a
different bridge: a sanity check, not a target). Target here (issue 12): one
baseline run at most 15 CPU seconds on this 2-core machine with the JIT
cache warm. The machine is shared: process CPU time is the figure, wall time
includes waiting for other jobs.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _baseline import export_revision  # sibling module (the benchmarks run as scripts)

ROOT = Path(__file__).resolve().parents[1]


def plateau_generation(best_length_m: list[float], tol: float = 0.01) -> int:
    """First generation after which the best length never improves by more than ``tol`` (relative)."""
    arr = np.asarray(best_length_m, float)
    final = arr[-1]
    ok = np.flatnonzero(arr > final * (1 + tol))
    return int(ok[-1] + 1) if ok.size else 0


def seed_rng(seed: int) -> np.random.Generator:
    """The optimiser's generator for ``seed``, as ``missionplan plan`` spawns it."""
    return np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[0])


def result_digest(best_path: np.ndarray, history: dict) -> str:
    """SHA-256 of the best path and the whole history (to compare runs bit for bit)."""
    h = hashlib.sha256(np.ascontiguousarray(best_path, np.int64).tobytes())
    for k in sorted(history):
        h.update(k.encode())
        h.update(np.ascontiguousarray(history[k], np.float64).tobytes())
    return h.hexdigest()


# --------------------------------------------------------------------------- worker (one run, fresh process)


def worker(args: argparse.Namespace) -> None:
    """Run one seed with the GA of ``args.tree`` (None: the installed package) and print a JSON line."""
    if args.tree:
        sys.path.insert(0, args.tree)
    import missionplan
    from missionplan.optimise.ga import GAConfig, GeneticPlanner
    from missionplan.visibility.problem import CoverageProblem

    if args.tree and not Path(missionplan.__file__).resolve().is_relative_to(Path(args.tree).resolve()):
        raise SystemExit(f"imported {missionplan.__file__}, not the tree {args.tree}")
    d = dict(np.load(args.npz))
    for k, cast in (("takeoff_node", int), ("coverage_target", float), ("top_z_m", float)):
        d[k] = cast(d[k])
    problem = CoverageProblem(**d)
    cfg = GAConfig(**json.loads(args.cfg))
    kw = {} if args.threads == "default" else {"threads": None if args.threads == "all" else int(args.threads)}
    # warm the JIT (cached on disk after the first run of a tree)
    small = dataclasses.replace(cfg, population=4, generations=1, tournament=2)
    GeneticPlanner(small, **kw).run(problem, np.random.default_rng(0))
    t, c = time.perf_counter(), time.process_time()
    res = GeneticPlanner(cfg, **kw).run(problem, seed_rng(args.seed))
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    hist = {k: np.asarray(v, float) for k, v in res.history.items()}
    print(json.dumps({
        "seed": args.seed, "length_m": float(res.best_length_m), "coverage": float(res.best_coverage),
        "cpu_seconds": cpu, "seconds": wall, "plateau_generation": plateau_generation(list(hist["best_length_m"])),
        "path_points": int(len(res.best_path)), "digest": result_digest(np.asarray(res.best_path), hist),
        "load": os.getloadavg()[0],
    }))


# --------------------------------------------------------------------------- comparison with a baseline revision


def run_worker(tree: Path | None, npz: Path, seed: int, cfg: dict, threads: str) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--npz", str(npz), "--seed", str(seed),
           "--cfg", json.dumps(cfg), "--threads-one", threads]
    if tree is not None:
        cmd += ["--tree", str(tree)]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=tempfile.gettempdir(), env=env)
    return json.loads(done.stdout.strip().splitlines()[-1])


def summary(rows: list[dict], target: float) -> dict:
    lengths = [r["length_m"] for r in rows]
    cpus = [r["cpu_seconds"] for r in rows]
    walls = [r["seconds"] for r in rows]
    sd = statistics.stdev if len(rows) > 1 else (lambda _: 0.0)
    return {"n": len(rows), "length_mean": statistics.mean(lengths), "length_sd": sd(lengths),
            "length_min": min(lengths), "length_max": max(lengths),
            "success": sum(r["coverage"] >= target - 1e-12 for r in rows),
            "cpu_mean": statistics.mean(cpus), "cpu_sd": sd(cpus), "cpu_max": max(cpus),
            "wall_mean": statistics.mean(walls)}


def compare(args: argparse.Namespace, problem, cfg, out: Path, site_name: str) -> None:
    from scipy import stats

    sha, tree = export_revision(args.baseline, out)
    npz = out / "problem.npz"
    fields = {f.name: getattr(problem, f.name) for f in dataclasses.fields(problem) if f.init}
    np.savez(npz, **fields)
    cfg_d = {f: getattr(cfg, f) for f in cfg.__dataclass_fields__}
    codes = [(f"baseline {sha}", tree, "default")] + [(f"this tree, threads {t}", None, t) for t in args.threads]
    print(f"comparing {len(codes)} codes on {args.seeds} seeds, each run in a fresh process (JIT warmed first): "
          + "; ".join(c[0] for c in codes))
    rows: dict[str, list[dict]] = {c[0]: [] for c in codes}
    for seed in range(args.seeds):
        order = codes if seed % 2 == 0 else codes[::-1]
        for name, t, threads in order:
            r = run_worker(t, npz, seed, cfg_d, threads)
            rows[name].append(r)
            print(f"seed {seed:2d}  {name:28s} coverage {r['coverage'] * 100:6.2f} %  length {r['length_m']:7.1f} m  "
                  f"CPU {r['cpu_seconds']:6.1f} s  wall {r['seconds']:6.1f} s  load {r['load']:4.1f}", flush=True)
    base = codes[0][0]
    target = problem.coverage_target
    print()
    print(f"{site_name}: population {cfg.population} x {cfg.generations} generations, {args.seeds} seeds")
    print("| code | CPU s per run (mean +- sd, max) | ratio to baseline | wall s | same result as baseline | "
          "length mean +- sd (m) | min | max | target met |")
    print("|---|---|---|---|---|---|---|---|---|")
    s_base = summary(rows[base], target)
    for name, _, _ in codes:
        s = summary(rows[name], target)
        same = sum(a["digest"] == b["digest"] for a, b in zip(rows[name], rows[base]))
        print(f"| {name} | {s['cpu_mean']:.1f} +- {s['cpu_sd']:.1f}, {s['cpu_max']:.1f} | "
              f"{s['cpu_mean'] / s_base['cpu_mean']:.2f} | {s['wall_mean']:.1f} | {same}/{s['n']} bit for bit | "
              f"{s['length_mean']:.1f} +- {s['length_sd']:.1f} | {s['length_min']:.1f} | {s['length_max']:.1f} | "
              f"{s['success']}/{s['n']} |")
    print()
    for name, _, _ in codes[1:]:
        a = [r["length_m"] for r in rows[base]]
        b = [r["length_m"] for r in rows[name]]
        if a == b:
            print(f"{name}: the same {len(a)} lengths as the baseline (identical distributions; tests trivial)")
        elif len(a) > 1:
            t = stats.ttest_ind(a, b, equal_var=False)
            u = stats.mannwhitneyu(a, b)
            print(f"{name}: lengths vs baseline: Welch t p = {t.pvalue:.3f}, Mann-Whitney U p = {u.pvalue:.3f}")
        s = summary(rows[name], target)
        print(f"{name}: CPU {s['cpu_mean']:.1f} s per run, {s_base['cpu_mean'] / s['cpu_mean']:.2f} x faster than "
              f"the baseline's {s_base['cpu_mean']:.1f} s; target 15 s: {'met' if s['cpu_max'] <= 15.0 else 'NOT met'} "
              f"(worst run {s['cpu_max']:.1f} s)")
    (out / "bench_ga_compare.json").write_text(json.dumps(rows, indent=1))
    print(f"wrote {out / 'bench_ga_compare.json'}")


# --------------------------------------------------------------------------- main


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--site", default=None, help="site file (default: built-in bridge)")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--population", type=int, default=None)
    ap.add_argument("--generations", type=int, default=None)
    ap.add_argument("--out", default="out/bench_ga")
    ap.add_argument("--baseline", default=None, metavar="REF", help="git revision to compare with (fresh processes)")
    ap.add_argument("--threads", nargs="+", default=["1"], metavar="N",
                    help="numba threads of this tree's GA runs: integers or 'all' (default 1, the GA's default)")
    # worker mode (internal)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--tree", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--npz", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--cfg", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--threads-one", dest="threads_one", default="default", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        args.threads = args.threads_one
        worker(args)
        return
    for t in args.threads:
        if t != "all" and not (t.isdigit() and int(t) >= 1):
            ap.error(f"--threads takes integers >= 1 or 'all', got {t!r}")

    from missionplan.poses.coverage import coverage_by_points
    from missionplan.optimise.ga.engine import GeneticPlanner
    from missionplan.planning.pipeline import prepare
    from missionplan.report import plot_runs
    from missionplan.site import load_site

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
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.baseline:
        compare(args, p, cfg, out, site.name)
        return
    if len(args.threads) != 1:
        ap.error("several --threads values need --baseline (each runs in its own process)")
    threads = None if args.threads[0] == "all" else int(args.threads[0])
    # warm the JIT (cached on disk after the first run of the package)
    GeneticPlanner(dataclasses.replace(cfg, population=4, generations=1, tournament=2),
                   threads=threads).run(p, np.random.default_rng(0))
    rows, histories = [], []
    for seed in range(args.seeds):
        t, c = time.perf_counter(), time.process_time()
        res = GeneticPlanner(cfg, threads=threads).run(p, seed_rng(seed))
        dt, dc = time.perf_counter() - t, time.process_time() - c
        cov, _ = coverage_by_points(p, np.asarray(res.best_path))
        hist = {k: list(map(float, v)) for k, v in res.history.items()}
        histories.append(hist)
        rows.append({"seed": seed, "coverage": cov, "length_m": float(res.best_length_m), "seconds": dt,
                     "cpu_seconds": dc, "plateau_generation": plateau_generation(hist["best_length_m"]),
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
    print(f"CPU {statistics.mean(cpus):.1f} s per run (max {max(cpus):.1f} s; ratio to the 15 s target "
          f"{statistics.mean(cpus) / 15.0:.2f}), wall {statistics.mean(times):.1f} s, numba threads "
          f"{args.threads[0]} (the machine is shared: wall time includes waiting for other jobs)")
    (out / "bench_ga.json").write_text(json.dumps({"rows": rows, "histories": histories}, indent=1))
    plot_runs(histories, out / "ga_runs.png", site.name)
    print(f"wrote {out / 'bench_ga.json'} and {out / 'ga_runs.png'}")


if __name__ == "__main__":
    main()
