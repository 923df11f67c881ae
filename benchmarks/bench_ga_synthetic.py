"""Benchmark of the paper's GA on a synthetic bridge-sized coverage problem.

The problem is a box-shaped 'bridge deck' (no mesh needed): faces are square
patches of the box surface, the viewpoint grid fills the bounding box grown
by a margin, a point is free when it keeps the safety distance from the box,
an edge is safe when its segment does too (exact slab test on the grown box),
and a face is visible from a point within ``visible_m`` whose direction makes
at most 45 deg with the face normal (a convex box never occludes itself).

Usage::

    /work/venv/bin/python benchmarks/bench_ga_synthetic.py [--population 250] [--generations 500]
    /work/venv/bin/python benchmarks/bench_ga_synthetic.py --npz /work/problems/builtin_bridge.npz --seeds 10

``--npz`` runs on a saved :class:`CoverageProblem` (the arrays of its fields,
e.g. the real built-in bridge) instead of the box, and ``--seeds N`` runs seeds
0..N-1 and prints one row per seed (coverage, length, wall and CPU time, the
generation reaching the target and the one after which the best length never
improves by more than 1 %), then mean and std.

Prints the problem size, the JIT warm-up time, time per generation, total
time (wall and CPU) and evaluations per second, and the ratio to the 15 s
(CPU) target. ``--threads`` sets the GA kernels' numba threads (default 1, the
GA's default; ``all`` for numba's setting).

On a busy machine numba's default OpenMP layer spin-waits and loses badly to
other processes; ``NUMBA_THREADING_LAYER=workqueue`` (or
``OMP_WAIT_POLICY=passive``) keeps a multi-thread run near half the CPU time.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from scipy.spatial import cKDTree

from missionplan.visibility.problem import CoverageProblem


def _segment_hits_box(p0: np.ndarray, p1: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(e,) bool: segment p0 -> p1 meets the closed axis-aligned box [lo, hi] (slab test)."""
    d = p1 - p0
    t0 = np.zeros(len(p0))
    t1 = np.ones(len(p0))
    ok = np.ones(len(p0), bool)
    for ax in range(3):
        da = d[:, ax]
        par = np.abs(da) < 1e-15
        ok &= ~(par & ((p0[:, ax] < lo[ax]) | (p0[:, ax] > hi[ax])))
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (lo[ax] - p0[:, ax]) / da
            tb = (hi[ax] - p0[:, ax]) / da
        tmin = np.where(par, -np.inf, np.minimum(ta, tb))
        tmax = np.where(par, np.inf, np.maximum(ta, tb))
        t0 = np.maximum(t0, tmin)
        t1 = np.minimum(t1, tmax)
    return ok & (t0 <= t1)


def box_faces(size_m: tuple[float, float, float], z0_m: float, patch_m: float):
    """Square patches of the surface of the box [0, sx] x [0, sy] x [z0, z0 + sz].

    Returns centroids (f, 3), unit outward normals (f, 3), areas (f,).
    """
    sx, sy, sz = size_m
    lo = np.array([0.0, 0.0, z0_m])
    hi = lo + np.array(size_m)
    cents, norms, areas = [], [], []
    for ax in range(3):
        u, v = [a for a in range(3) if a != ax]
        nu = max(1, int(round((hi[u] - lo[u]) / patch_m)))
        nv = max(1, int(round((hi[v] - lo[v]) / patch_m)))
        du = (hi[u] - lo[u]) / nu
        dv = (hi[v] - lo[v]) / nv
        gu, gv = np.meshgrid(lo[u] + du * (np.arange(nu) + 0.5), lo[v] + dv * (np.arange(nv) + 0.5), indexing="ij")
        for side, val in ((-1.0, lo[ax]), (1.0, hi[ax])):
            c = np.zeros((gu.size, 3))
            c[:, ax] = val
            c[:, u] = gu.ravel()
            c[:, v] = gv.ravel()
            nrm = np.zeros((gu.size, 3))
            nrm[:, ax] = side
            cents.append(c)
            norms.append(nrm)
            areas.append(np.full(gu.size, du * dv))
    return np.concatenate(cents), np.concatenate(norms), np.concatenate(areas)


def box_bridge_problem(
    size_m: tuple[float, float, float] = (30.0, 9.0, 1.2),
    deck_z_m: float = 4.0,
    interval_m: float = 0.8,
    margin_m: float = 6.0,
    min_z_m: float = 1.0,
    safety_m: float = 0.5,
    visible_m: float = 8.0,
    max_incidence_deg: float = 45.0,
    patch_m: float = 0.33,
    spans: int = 3,
    coverage_target: float = 0.95,
    focus_weight2_share: float = 0.0,
    seed: int = 0,
) -> CoverageProblem:
    """A box 'bridge deck' as a :class:`CoverageProblem` (see the module docstring)."""
    sx, sy, sz = size_m
    lo = np.array([0.0, 0.0, deck_z_m])
    hi = lo + np.array(size_m)
    cents, norms, areas = box_faces(size_m, deck_z_m, patch_m)
    # grid
    ax = [np.arange(lo[0] - margin_m, hi[0] + margin_m + 1e-9, interval_m),
          np.arange(lo[1] - margin_m, hi[1] + margin_m + 1e-9, interval_m),
          np.arange(min_z_m, hi[2] + margin_m + 1e-9, interval_m)]
    shape = tuple(len(a) for a in ax)
    gi = np.stack(np.meshgrid(*[np.arange(s) for s in shape], indexing="ij"), -1).reshape(-1, 3)
    pts = np.stack([ax[k][gi[:, k]] for k in range(3)], -1)
    glo, ghi = lo - safety_m, hi + safety_m
    free = ~np.all((pts >= glo) & (pts <= ghi), axis=1)
    # exact distance to the box >= safety (the grown box corners are rounded)
    dvec = np.maximum(np.maximum(lo - pts, 0), pts - hi)
    free &= np.sqrt((dvec**2).sum(1)) >= safety_m
    ids = -np.ones(len(pts), np.int64)
    ids[free] = np.arange(free.sum())
    P = pts[free]
    G = gi[free]
    idgrid = ids.reshape(shape)
    rows, cols = [], []
    for off in np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), -1).reshape(-1, 3):
        if not off.any():
            continue
        q = G + off
        inside = np.all((q >= 0) & (q < np.array(shape)), axis=1)
        j = -np.ones(len(G), np.int64)
        j[inside] = idgrid[q[inside, 0], q[inside, 1], q[inside, 2]]
        ok = j >= 0
        a = np.flatnonzero(ok)
        b = j[ok]
        safe = ~_segment_hits_box(P[a], P[b], glo, ghi)
        rows.append(a[safe])
        cols.append(b[safe])
    rows = np.concatenate(rows)
    cols = np.concatenate(cols)
    order = np.lexsort((cols, rows))
    rows, cols = rows[order], cols[order]
    n = len(P)
    nbr_indptr = np.zeros(n + 1, np.int64)
    np.add.at(nbr_indptr, rows + 1, 1)
    nbr_indptr = np.cumsum(nbr_indptr)
    # visibility
    tree = cKDTree(cents)
    cos_max = np.cos(np.radians(max_incidence_deg))
    vis_rows = []
    for i, lst in enumerate(tree.query_ball_point(P, visible_m)):
        f = np.asarray(lst, np.int64)
        if f.size:
            d = P[i] - cents[f]
            dist = np.linalg.norm(d, axis=1)
            ok = (d * norms[f]).sum(1) >= cos_max * dist
            f = np.sort(f[ok])
        vis_rows.append(f.astype(np.int32))
    vis_indptr = np.zeros(n + 1, np.int64)
    vis_indptr[1:] = np.cumsum([len(r) for r in vis_rows])
    vis_faces = np.concatenate(vis_rows) if vis_rows else np.zeros(0, np.int32)
    rng = np.random.default_rng(seed)
    weight = np.where(rng.random(len(areas)) < focus_weight2_share, 2, 1).astype(np.int32)
    ground = np.array([sx / 2, -margin_m, 0.0])
    takeoff = int(np.argmin(np.linalg.norm(P - ground, axis=1)))
    return CoverageProblem(
        points_m=P, nbr_indptr=nbr_indptr, nbr_indices=cols.astype(np.int32),
        vis_indptr=vis_indptr, vis_faces=vis_faces, face_area_m2=areas, face_weight=weight,
        face_centroid_m=cents, face_normal=norms, takeoff_node=takeoff,
        coverage_target=coverage_target, segment_edges_m=np.linspace(0.0, sx, spans + 1),
        top_z_m=float(hi[2]),
    )


def load_problem_npz(path: str) -> CoverageProblem:
    """A :class:`CoverageProblem` from an ``.npz`` of its fields (scalars stored as 0-d arrays)."""
    d = dict(np.load(path))
    d["takeoff_node"] = int(d["takeoff_node"])
    d["coverage_target"] = float(d["coverage_target"])
    d["top_z_m"] = float(d["top_z_m"])
    return CoverageProblem(**d)


def plateau_generation(best_length_m: np.ndarray, start: int, tol: float = 0.01) -> int:
    """First generation >= ``start`` after which the best length never improves by more than ``tol``."""
    arr = np.asarray(best_length_m, float)[start:]
    later = arr > arr[-1] * (1 + tol)
    return start + (int(np.flatnonzero(later)[-1]) + 1 if later.any() else 0)


def run_seeds(problem: CoverageProblem, population: int, generations: int, seeds: int, threads: int | None) -> None:
    """Baseline runs for seeds 0..seeds-1: one table row each, then mean and std."""
    import numba

    from missionplan.optimise.ga import GAConfig, GeneticPlanner

    cfg = GAConfig(population=population, generations=generations)
    print(f"threading layer {numba.threading_layer()}, GA kernels on {threads or numba.get_num_threads()} thread(s)")
    print(f"{'seed':>4} {'coverage':>8} {'length_m':>8} {'nodes':>5} {'wall_s':>6} {'cpu_s':>6} "
          f"{'gen_target':>10} {'gen_plateau':>11} {'load':>4}")
    rows = []
    for seed in range(seeds):
        t0, c0 = time.perf_counter(), time.process_time()
        res = GeneticPlanner(cfg, threads=threads).run(problem, np.random.default_rng(seed))
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        ok = np.flatnonzero(res.history["best_coverage"] >= problem.coverage_target)
        g_t = int(ok[0]) if ok.size else -1
        g_p = plateau_generation(res.history["best_length_m"], g_t) if ok.size else -1
        rows.append((res.best_coverage, res.best_length_m, wall, cpu, g_t, g_p))
        print(f"{seed:4d} {res.best_coverage:8.4f} {res.best_length_m:8.1f} {res.best_path.size:5d} {wall:6.1f} "
              f"{cpu:6.1f} {g_t:10d} {g_p:11d} {os.getloadavg()[0]:4.1f}", flush=True)
    a = np.asarray(rows, float)
    met = int((a[:, 0] >= problem.coverage_target).sum())
    print(f"target met in {met}/{seeds}; length {a[:, 1].mean():.1f} +- {a[:, 1].std(ddof=1) if seeds > 1 else 0.0:.1f} m; "
          f"coverage min {a[:, 0].min():.4f}; wall {a[:, 2].mean():.1f} s, CPU {a[:, 3].mean():.1f} s per run; "
          f"target reached at gen {a[:, 4].mean():.0f} (max {a[:, 4].max():.0f}), "
          f"plateau at gen {a[:, 5].mean():.0f} (max {a[:, 5].max():.0f})")


def main() -> None:
    from missionplan.optimise.ga import GAConfig, GeneticPlanner

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--population", type=int, default=250)
    ap.add_argument("--generations", type=int, default=500)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--target", type=float, default=0.95)
    ap.add_argument("--npz", default=None, help="saved CoverageProblem (.npz of its fields) instead of the box")
    ap.add_argument("--seeds", type=int, default=0, help="run seeds 0..N-1 and print a table")
    ap.add_argument("--threads", default="1", help="numba threads of the GA kernels: an integer or 'all' (default 1)")
    args = ap.parse_args()
    threads = None if args.threads == "all" else int(args.threads)

    t = time.perf_counter()
    problem = load_problem_npz(args.npz) if args.npz else box_bridge_problem(coverage_target=args.target)
    t_build = time.perf_counter() - t
    deg = np.diff(problem.nbr_indptr)
    nvis = np.diff(problem.vis_indptr)
    print(f"problem: {problem.n_nodes} nodes, {problem.nbr_indices.size // 2} edges (mean degree {deg.mean():.1f}), "
          f"{problem.n_faces} faces, {nvis.mean():.1f} visible faces per node, "
          f"achievable coverage {problem.achievable_coverage():.4f}  (built in {t_build:.1f} s)")

    t = time.perf_counter()
    GeneticPlanner(GAConfig(population=20, generations=2, tournament=5), threads=threads).run(
        problem, np.random.default_rng(0))
    print(f"JIT warm-up (cache load or compile): {time.perf_counter() - t:.2f} s")
    if args.seeds:
        run_seeds(problem, args.population, args.generations, args.seeds, threads)
        return

    cfg = GAConfig(population=args.population, generations=args.generations)
    planner = GeneticPlanner(cfg, threads=threads)
    gen_times: list[float] = []
    last = [0.0]

    def cb(gen: int, length_m: float, cov: float) -> None:
        now = time.perf_counter()
        gen_times.append(now - last[0])
        last[0] = now

    t0 = time.perf_counter()
    c0 = time.process_time()
    state = planner.setup(problem, np.random.default_rng(args.seed))
    t_init = time.perf_counter() - t0
    evals = 0
    last[0] = time.perf_counter()
    while state.generation < cfg.generations:
        off = planner.ask(state)
        evals += int(off.evolved.sum()) if off.evolved is not None else int((~off.known).sum())
        planner.tell(state, off)
        cb(state.generation, state.best_length_m, state.best_coverage)
    total = time.perf_counter() - t0
    cpu = time.process_time() - c0
    lens = state.lens
    g = np.asarray(gen_times)
    print(f"init: {t_init:.2f} s ({cfg.population} individuals)")
    print(f"generations: {len(g)}, per generation mean {1e3 * g.mean():.1f} ms, median {1e3 * np.median(g):.1f} ms, "
          f"max {1e3 * g.max():.1f} ms")
    import numba

    print(f"total: {total:.2f} s wall, {cpu:.2f} s CPU with the GA kernels on {threads or numba.get_num_threads()} "
          f"thread(s), threading layer {numba.threading_layer()}  "
          f"(target 15 s CPU: ratio {cpu / 15.0:.2f}); load average now {os.getloadavg()[0]:.1f}")
    print(f"evaluations: {evals} ({evals / max(total - t_init, 1e-9):.0f} /s in the loop)")
    print(f"best: length {state.best_length_m:.1f} m, coverage {state.best_coverage:.4f}, "
          f"fitness {state.best_fitness:.1f}; final population length mean {lens.mean():.0f} nodes "
          f"(min {lens.min()}, max {lens.max()})")
    h = state.history["best_length_m"]
    for gen in (0, 50, 100, 200, 300, 400, 500):
        if gen < len(h):
            print(f"  gen {gen:4d}: best length {h[gen]:.1f} m, coverage {state.history['best_coverage'][gen]:.4f}")


if __name__ == "__main__":
    main()
