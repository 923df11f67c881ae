"""Benchmark of the geometry engine: viewpoint space + visibility on two bridges.

Run::

    /work/venv/bin/python benchmarks/bench_geometry.py [--skip-big] [--no-exact] [--max-edge 0.65]
        [--remesh uniform|split]

The 130 m box-girder bridge is loaded through ``missionplan.model.load_structure``
as a site file would (z + 8.20 m, hidden box cells dropped, pier feet on the
ground dropped, ground obstacle), remeshed with ``model.remesh`` (default
``"uniform"``: near-equilateral faces of ~0.148 m2 at 0.65 m). Prints per
stage: wall and CPU seconds (the machine is shared: CPU/wall shows the share
of the 2 cores we got), faces, free points, edges, candidate pairs, rays/s,
peak RSS, and the embree / exact timing ratio. Targets: the 25 m reference
bridge (grid + visibility) under 10 s on 2 cores; the 130 m box-girder bridge
(grid + visibility) under 2 minutes and 4 GB. The first run compiles the
numba kernels (cached on disk afterwards); a warm-up on a tiny structure runs
first so that the figures are of the compiled code.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

from missionplan.grid import GridConfig, build_viewpoint_space
from missionplan.structure import Structure
from missionplan.visibility import VisibilityConfig, compute_visibility, embree_available

MODEL = Path("/work/shared/models/girder_bridge_box_5span.obj")


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def ground_plane(bounds: np.ndarray, z: float, margin: float) -> trimesh.Trimesh:
    lo = bounds[0] - margin
    hi = bounds[1] + margin
    v = np.array([[lo[0], lo[1], z], [hi[0], lo[1], z], [hi[0], hi[1], z], [lo[0], hi[1], z]])
    return trimesh.Trimesh(vertices=v, faces=[[0, 1, 2], [0, 2, 3]], process=False)


def box_girder_structure(max_edge_m: float = 0.65, remesh: str = "uniform") -> Structure:
    from missionplan.model import ModelConfig, load_structure

    cfg = ModelConfig(source=str(MODEL), translate_m=(0.0, 0.0, 8.20), remesh_max_edge_m=max_edge_m, remesh=remesh,
                      segments=5)
    s, rep = load_structure(cfg)
    a = np.asarray(s.face_area_m2)
    print(f"  loaded: {rep.faces_in:,} -> {rep.faces_out:,} faces, {rep.area_m2:,.0f} m2, shells "
          f"{[d.action for d in rep.shells]}, face area m2 min/median/mean/max {a.min():.4f}/{np.median(a):.4f}/"
          f"{a.mean():.4f}/{a.max():.3f}, longest edge {s.target.edges_unique_length.max():.2f} m")
    return s


def reference_bridge_structure() -> Structure | None:
    try:
        from missionplan.bridge import build_reference_bridge
    except ImportError:
        return None
    m = build_reference_bridge()
    return Structure(target=m.target, obstacles=m.ground, face_weight=np.ones(len(m.target.faces), np.int32),
                     segment_edges_m=np.asarray(m.span_edges_x_m), name="reference bridge")


def warm_up() -> None:
    t = trimesh.creation.box((2.0, 2.0, 2.0))
    t.apply_translation([0.0, 0.0, 3.0])
    s = Structure(target=t, obstacles=ground_plane(np.asarray(t.bounds), 0.0, 5.0),
                  face_weight=np.ones(len(t.faces), np.int32))
    vs = build_viewpoint_space(s, GridConfig(), [], np.array([-3.0, 0.0, 0.0]), 3.0)
    compute_visibility(s, vs, VisibilityConfig(backend="exact"))
    if embree_available():
        compute_visibility(s, vs, VisibilityConfig(backend="embree"))


def run(s: Structure, takeoff: np.ndarray, exact: bool, target_s: float) -> None:
    print(f"\n== {s.name}: {len(s.target.faces):,} target faces, "
          f"{len(s.all_triangles_m):,} triangles, extents {np.round(s.target.extents, 2).tolist()} m")
    t0, c0 = time.perf_counter(), time.process_time()
    vs = build_viewpoint_space(s, GridConfig(), [], takeoff, 3.0)
    tg, cg = time.perf_counter() - t0, time.process_time() - c0
    st = vs.stats
    print(f"grid       {tg:7.2f} s (CPU {cg:.2f} s)  grid points {st.n_grid:,}  free {st.n_free:,} "
          f"(before reachability {st.n_free_before_reachability:,})  edges {st.n_edges:,}  "
          f"exact edge tests {st.n_exact_edge_tests:,}  peak RSS {rss_mb():,.0f} MB")
    print("           steps: " + ", ".join(f"{k} {v:.2f}" for k, v in st.seconds.items()))
    times = {}
    backends = (["embree"] if embree_available() else []) + (["exact"] if exact or not embree_available() else [])
    results = {}
    for b in backends:
        t0, c0 = time.perf_counter(), time.process_time()
        vis = compute_visibility(s, vs, VisibilityConfig(backend=b))
        times[b] = time.perf_counter() - t0
        cpu = time.process_time() - c0
        results[b] = vis
        sx = vis.stats
        print(f"vis {b:6s} {times[b]:7.2f} s (CPU {cpu:.2f} s)  candidate pairs {sx['candidate_pairs']:,}  visible "
              f"{sx['visible_pairs']:,}  rays/s {sx['rays_per_s']:,.0f}  confirmed in float64 "
              f"{sx['confirmed_in_float64']:,}  achievable {vis.achievable_coverage:.4f}  peak RSS {rss_mb():,.0f} MB")
        print("           steps: " + ", ".join(f"{k} {v:.2f}" for k, v in sx["seconds"].items()))
        total = tg + times[b]
        print(f"           grid + visibility: {total:.2f} s wall, {cg + cpu:.2f} s CPU; target < {target_s:g} s: "
              f"{'met' if total < target_s else 'MISSED'} (x{total / target_s:.2f})")
    if len(times) == 2:
        a, e = results["embree"].to_csr(), results["exact"].to_csr()
        diff = (a != e).nnz
        print(f"embree/exact time ratio {times['embree'] / times['exact']:.3f}; differing pairs {diff:,} of "
              f"{results['exact'].faces.size:,} ({diff / max(results['exact'].faces.size, 1):.2e}); achievable "
              f"{results['embree'].achievable_coverage:.5f} vs {results['exact'].achievable_coverage:.5f}")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--skip-big", action="store_true")
    ap.add_argument("--no-exact", action="store_true", help="skip the exact backend where embree exists")
    ap.add_argument("--max-edge", type=float, default=0.65,
                    help="model.remesh_max_edge_m of the 130 m bridge, metres (0.65: faces of ~0.148 m2 uniform)")
    ap.add_argument("--remesh", choices=("uniform", "split"), default="uniform", help="model.remesh of the 130 m bridge")
    args = ap.parse_args()
    t0 = time.perf_counter()
    warm_up()
    print(f"warm-up (JIT / cache load) {time.perf_counter() - t0:.1f} s; embree {embree_available()}")
    ref = reference_bridge_structure()
    if ref is not None:
        b = ref.target.bounds
        run(ref, np.array([b[0, 0] - 2.0, 0.5 * (b[0, 1] + b[1, 1]), 0.0]), not args.no_exact, 10.0)
    else:
        print("missionplan.bridge.build_reference_bridge not importable: skipped the 25 m bridge")
    if not args.skip_big:
        t0, c0 = time.perf_counter(), time.process_time()
        print(f"\nloading the 130 m bridge: remesh = {args.remesh!r}, remesh_max_edge_m = {args.max_edge:g}")
        big = box_girder_structure(args.max_edge, args.remesh)
        print(f"loaded + remeshed the 130 m bridge in {time.perf_counter() - t0:.1f} s wall, "
              f"{time.process_time() - c0:.1f} s CPU; peak RSS {rss_mb():,.0f} MB")
        b = big.target.bounds
        run(big, np.array([b[0, 0] - 2.0, 0.5 * (b[0, 1] + b[1, 1]), 0.0]), not args.no_exact, 120.0)
    peak = rss_mb()
    print(f"\npeak RSS {peak:,.0f} MB (target < 4,096 MB: {'met' if peak < 4096 else 'MISSED'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
