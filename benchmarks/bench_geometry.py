"""Benchmark of the geometry engine: viewpoint space + visibility on two bridges.

Run::

    /work/venv/bin/python benchmarks/bench_geometry.py [--skip-big] [--no-exact]

Prints per stage: seconds, free points, edges, candidate pairs, rays/s, peak
RSS, and the embree / exact timing ratio. Targets: the 25 m reference bridge
(grid + visibility) under 10 s on 2 cores; the 130 m box-girder bridge under
2 minutes and 4 GB. The first run compiles the numba kernels (cached on
disk afterwards); a warm-up on a tiny structure runs first so that the
figures are of the compiled code.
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


def box_girder_structure(max_edge_m: float = 0.6) -> Structure:
    mesh = trimesh.load(MODEL, force="mesh")
    mesh.merge_vertices(merge_tex=True, merge_norm=True)  # the OBJ's per-corner normals split its vertices
    mesh.apply_translation([0.0, 0.0, 8.20])
    parts = [p for p in mesh.split(only_watertight=False, repair=False) if p.volume > 0]
    mesh = trimesh.util.concatenate(parts)
    try:  # longest-edge bisection (the model loader's): subdivide_to_size turns slivers into ~2M faces
        from missionplan.model import refine_to_edge_length

        v, f = refine_to_edge_length(mesh.vertices, mesh.faces, max_edge_m)
    except ImportError:
        v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=max_edge_m, max_iter=20)
    target = trimesh.Trimesh(vertices=v, faces=f, process=False)
    ground = ground_plane(np.asarray(target.bounds), 0.0, 20.0)
    return Structure(target=target, obstacles=ground, face_weight=np.ones(len(target.faces), np.int32),
                     name="girder_bridge_box_5span")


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


def run(s: Structure, takeoff: np.ndarray, exact: bool) -> None:
    print(f"\n== {s.name}: {len(s.target.faces):,} target faces, "
          f"{len(s.all_triangles_m):,} triangles, extents {np.round(s.target.extents, 2).tolist()} m")
    t0 = time.perf_counter()
    vs = build_viewpoint_space(s, GridConfig(), [], takeoff, 3.0)
    tg = time.perf_counter() - t0
    st = vs.stats
    print(f"grid       {tg:7.2f} s  grid points {st.n_grid:,}  free {st.n_free:,} "
          f"(before reachability {st.n_free_before_reachability:,})  edges {st.n_edges:,}  "
          f"exact edge tests {st.n_exact_edge_tests:,}  peak RSS {rss_mb():,.0f} MB")
    print("           steps: " + ", ".join(f"{k} {v:.2f}" for k, v in st.seconds.items()))
    times = {}
    backends = (["embree"] if embree_available() else []) + (["exact"] if exact or not embree_available() else [])
    results = {}
    for b in backends:
        t0 = time.perf_counter()
        vis = compute_visibility(s, vs, VisibilityConfig(backend=b))
        times[b] = time.perf_counter() - t0
        results[b] = vis
        sx = vis.stats
        print(f"vis {b:6s} {times[b]:7.2f} s  candidate pairs {sx['candidate_pairs']:,}  visible "
              f"{sx['visible_pairs']:,}  rays/s {sx['rays_per_s']:,.0f}  confirmed in float64 "
              f"{sx['confirmed_in_float64']:,}  achievable {vis.achievable_coverage:.4f}  peak RSS {rss_mb():,.0f} MB")
        print("           steps: " + ", ".join(f"{k} {v:.2f}" for k, v in sx["seconds"].items()))
        print(f"           grid + visibility: {tg + times[b]:.2f} s")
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
    ap.add_argument("--max-edge", type=float, default=0.6, help="refinement of the 130 m bridge, metres")
    args = ap.parse_args()
    t0 = time.perf_counter()
    warm_up()
    print(f"warm-up (JIT / cache load) {time.perf_counter() - t0:.1f} s; embree {embree_available()}")
    ref = reference_bridge_structure()
    if ref is not None:
        b = ref.target.bounds
        run(ref, np.array([b[0, 0] - 2.0, 0.5 * (b[0, 1] + b[1, 1]), 0.0]), not args.no_exact)
    else:
        print("missionplan.bridge.build_reference_bridge not importable: skipped the 25 m bridge")
    if not args.skip_big:
        t0 = time.perf_counter()
        big = box_girder_structure(args.max_edge)
        print(f"\nloaded + subdivided the 130 m bridge in {time.perf_counter() - t0:.1f} s")
        b = big.target.bounds
        run(big, np.array([b[0, 0] - 2.0, 0.5 * (b[0, 1] + b[1, 1]), 0.0]), not args.no_exact)
    print(f"\npeak RSS {rss_mb():,.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
