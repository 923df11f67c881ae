"""Benchmark of the visibility stage against plain embree, and embree against the float64 rule.

Run::

    /work/venv/bin/python benchmarks/bench_geometry.py [--distances 5 10] [--examples] [--big] [--no-exact]

For each structure (the built-in bridge; with ``--examples`` also
``examples/beamslab.toml`` and ``examples/truss.toml``; with ``--big`` the
130 m box-girder bridge of ``/work/shared/models``) and visible distance, in
one process:

* the visibility stage as the pipeline runs it (default backend: embree guards
  + float64 confirmation): wall and CPU seconds per step, candidate pairs, rule-3
  throughput (candidate pairs per second of its rays step, the figure of issue
  12 item 4) and the whole stage's throughput, pairs confirmed in float64;
* plain embree ``intersects_first`` (trimesh's ``RayMeshIntersector`` on all
  triangles) on the same candidate rays, and the ratio (target >= 0.5);
* the exact float64 backend on the same space, its time, and the number of
  pairs on which it and the default backend differ (must be 0).

The machine is shared: CPU/wall shows the share of the 2 cores we got; the
ratio is taken within one process, a few seconds apart. The first run
compiles the numba kernels (cached on disk afterwards); a warm-up on a tiny
structure runs first so that the figures are of the compiled code.
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

from missionplan.planning.pipeline import visibility_config, prepare
from missionplan.site import load_site
from missionplan.visibility.matrix import VisibilityConfig, compute_visibility, embree_available

ROOT = Path(__file__).resolve().parents[1]
BIG = Path("/work/shared/models/girder_bridge_box_5span.obj")


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def warm_up() -> None:
    site = load_site(None, {"visibility.visible_distance_m": 3.0, "grid.interval_m": 2.0})
    prepare(site)
    prepare(dataclasses.replace(site, visibility=dataclasses.replace(site.visibility, backend="exact")))


def plain_intersects_first(structure, points: np.ndarray, indptr: np.ndarray, faces: np.ndarray) -> tuple[float, float]:
    """Seconds (wall, CPU) of trimesh's embree ``intersects_first`` on the candidate rays p -> c_j."""
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    tris = np.asarray(structure.all_triangles_m)
    mesh = trimesh.Trimesh(vertices=tris.reshape(-1, 3), faces=np.arange(len(tris) * 3).reshape(-1, 3), process=False)
    ri = RayMeshIntersector(mesh)
    rows = np.repeat(np.arange(points.shape[0]), np.diff(indptr))
    d = structure.face_centroid_m[faces] - points[rows]
    d /= np.linalg.norm(d, axis=1)[:, None]
    o = points[rows]
    ri.intersects_first(o[:1000], d[:1000])  # builds the scene
    t0, c0 = time.perf_counter(), time.process_time()
    for s in range(0, len(o), 2_000_000):
        ri.intersects_first(o[s:s + 2_000_000], d[s:s + 2_000_000])
    return time.perf_counter() - t0, time.process_time() - c0


def run(label: str, site, exact: bool) -> dict:
    print(f"\n== {label}: visible distance {site.visibility.visible_distance_m:g} m")
    t0 = time.perf_counter()
    prep = prepare(site)
    s, vs = prep.structure, prep.space
    print(f"   prepared in {time.perf_counter() - t0:.1f} s: {s.n_faces:,} target faces, "
          f"{len(s.all_triangles_m):,} triangles, {vs.points_m.shape[0]:,} free points; peak RSS {rss_mb():,.0f} MB")
    cfg = visibility_config(site)
    from missionplan.visibility.camera import half_vertical_fov_deg

    fov = half_vertical_fov_deg(site.camera)
    t0, c0 = time.perf_counter(), time.process_time()
    vis = compute_visibility(s, vs, cfg, fov_half_vertical_deg=fov)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    st = vis.stats
    sec = st["seconds"]
    n = st["candidate_pairs"]
    print(f"stage  {vis.backend:6s} {wall:7.2f} s wall ({cpu:.2f} s CPU): {n:,} candidate pairs, {st['visible_pairs']:,}"
          f" visible, {st['confirmed_in_float64']:,} confirmed in float64 ({st['confirmed_in_float64'] / max(n, 1):.2%}),"
          f" achievable {vis.achievable_coverage:.5f}")
    print("       steps: " + ", ".join(f"{k} {v:.2f}" for k, v in sec.items()))
    if "guard_delta_m" in st:
        print(f"       guards: {st['guard_pieces']:,} pieces, {st['guard_triangles']:,} triangles, delta "
              f"{st['guard_delta_m'] * 1e3:.2f} mm, tau {st['guard_tau_m'] * 1e3:.2f} mm, tail radius "
              f"{st['tail_radius_m'] * 1e3:.1f} mm ({st['faces_with_tail_neighbours']:,} faces with neighbours), "
              f"head radius {st['head_radius_m'] * 1e3:.1f} mm")
    rule3 = st["rays_per_s"]
    stage_rate = n / wall if wall > 0 else float("inf")
    out = {"label": label, "pairs": n, "rule3_rays_per_s": rule3, "stage_rays_per_s": stage_rate}
    if embree_available():
        pw, pc = plain_intersects_first(s, np.asarray(vs.points_m), np.asarray(vis_cand_indptr(s, vs, cfg, fov)[0]),
                                        vis_cand_indptr(s, vs, cfg, fov)[1])
        plain = n / pw
        out.update(plain_rays_per_s=plain, ratio_rule3=rule3 / plain, ratio_stage=stage_rate / plain)
        print(f"plain  embree intersects_first on the same {n:,} rays: {pw:.2f} s wall ({pc:.2f} s CPU) = "
              f"{plain:,.0f} rays/s")
        print(f"ratio  rule 3 of the stage {rule3:,.0f} rays/s / plain {plain:,.0f} = {rule3 / plain:.2f} "
              f"(target >= 0.5: {'met' if rule3 / plain >= 0.5 else 'MISSED'}); whole stage (candidates, guards, "
              f"back faces, reasons) {stage_rate:,.0f} rays/s = {stage_rate / plain:.2f} x plain")
    if exact:
        t0, c0 = time.perf_counter(), time.process_time()
        ex = compute_visibility(s, vs, dataclasses.replace(cfg, backend="exact"), fov_half_vertical_deg=fov)
        ew, ec = time.perf_counter() - t0, time.process_time() - c0
        same = np.array_equal(ex.indptr, vis.indptr) and np.array_equal(ex.faces, vis.faces)
        diff = 0 if same else int((ex.to_csr() != vis.to_csr()).nnz)
        out.update(exact_s=ew, differing_pairs=diff)
        print(f"exact  float64 backend {ew:.2f} s wall ({ec:.2f} s CPU), rule 3 {ex.stats['rays_per_s']:,.0f} rays/s;"
              f" default/exact time {wall / ew:.2f}; differing pairs {diff:,} of {n:,} (must be 0)")
    print(f"       peak RSS {rss_mb():,.0f} MB")
    return out


_CAND: dict = {}


def vis_cand_indptr(s, vs, cfg: VisibilityConfig, fov: float):
    """Candidate pairs (rules 1, 2, pitch) as CSR: the rays both engines cast."""
    key = (id(s), id(vs), cfg.visible_distance_m)
    if key not in _CAND:
        from missionplan.visibility.matrix import RuleParams, _Candidates

        cand = _Candidates(np.ascontiguousarray(s.face_centroid_m), np.ascontiguousarray(s.face_normal),
                           RuleParams.from_config(cfg, fov, bool(s.double_sided)))
        _CAND.clear()
        _CAND[key] = cand.rows(np.ascontiguousarray(vs.points_m))
    return _CAND[key]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--distances", type=float, nargs="+", default=[5.0, 10.0], help="visible distances, metres")
    ap.add_argument("--examples", action="store_true", help="also examples/beamslab.toml and examples/truss.toml")
    ap.add_argument("--big", action="store_true", help="also the 130 m box-girder bridge (remesh 0.65 m)")
    ap.add_argument("--no-exact", action="store_true", help="skip the exact backend")
    args = ap.parse_args()
    t0 = time.perf_counter()
    warm_up()
    print(f"warm-up (JIT / cache load) {time.perf_counter() - t0:.1f} s; embree {embree_available()}")
    sites = [("built-in bridge", None, {})]
    if args.examples:
        sites += [("beamslab", ROOT / "examples" / "beamslab.toml", {}), ("truss", ROOT / "examples" / "truss.toml", {})]
    if args.big:
        sites.append(("box-girder 130 m", None, {"model.source": str(BIG), "model.translate_m": [0.0, 0.0, 8.2],
                                                 "model.remesh_max_edge_m": 0.65, "model.segments": 5}))
    results = []
    for label, path, extra in sites:
        for d in args.distances:
            site = load_site(path, {**extra, "visibility.visible_distance_m": d})
            results.append(run(label, site, not args.no_exact))
    print("\nsummary (rule-3 rays/s of the stage vs plain embree intersects_first, same rays, same process)")
    for r in results:
        ratio = f"{r['ratio_rule3']:.2f} (stage {r['ratio_stage']:.2f})" if "ratio_rule3" in r else "n/a"
        diff = r.get("differing_pairs", "n/a")
        print(f"  {r['label']:<18s} {r['pairs']:>12,} pairs  rule 3 {r['rule3_rays_per_s']:>12,.0f}/s  plain "
              f"{r.get('plain_rays_per_s', float('nan')):>12,.0f}/s  ratio {ratio}  differing pairs {diff}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
