"""Synthetic CoverageProblems for the solver tests and benchmark (no trimesh).

A regular 3-D grid of points with 26-connectivity and Euclidean edges around
axis-aligned boxes (the "structure"); the boxes' sides are split into square
patches (the faces). Visibility: centroid within ``visible_distance_m``,
incidence at most ``max_incidence_deg``, and the sight line crosses no box.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import cKDTree

from missionplan.visibility.problem import CoverageProblem


def _box_faces(lo: np.ndarray, hi: np.ndarray, patch_m: float, skip_bottom: bool):
    cents, norms, areas = [], [], []
    for axis in range(3):
        for side, val in ((-1.0, lo[axis]), (1.0, hi[axis])):
            if skip_bottom and axis == 2 and side < 0:
                continue
            u, v = [a for a in range(3) if a != axis]
            nu = max(1, int(round((hi[u] - lo[u]) / patch_m)))
            nv = max(1, int(round((hi[v] - lo[v]) / patch_m)))
            du, dv = (hi[u] - lo[u]) / nu, (hi[v] - lo[v]) / nv
            iu, iv = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
            c = np.zeros((nu * nv, 3))
            c[:, axis] = val
            c[:, u] = lo[u] + (iu.ravel() + 0.5) * du
            c[:, v] = lo[v] + (iv.ravel() + 0.5) * dv
            n = np.zeros((nu * nv, 3))
            n[:, axis] = side
            cents.append(c)
            norms.append(n)
            areas.append(np.full(nu * nv, du * dv))
    return np.concatenate(cents), np.concatenate(norms), np.concatenate(areas)


def _dist_to_boxes(p: np.ndarray, boxes) -> np.ndarray:
    d = np.full(p.shape[0], np.inf)
    for lo, hi in boxes:
        gap = np.maximum(np.maximum(lo - p, 0.0), p - hi)
        d = np.minimum(d, np.linalg.norm(gap, axis=1))
    return d


def _segment_hits_box(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(m,) bool: segment a->b passes through the closed box (slab test)."""
    d = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - a) / d
        t2 = (hi - a) / d
    tmin = np.where(d == 0, np.where((a >= lo) & (a <= hi), -np.inf, np.inf), np.minimum(t1, t2))
    tmax = np.where(d == 0, np.where((a >= lo) & (a <= hi), np.inf, -np.inf), np.maximum(t1, t2))
    enter = np.max(tmin, axis=1)
    leave = np.min(tmax, axis=1)
    return (enter <= leave) & (leave >= 0.0) & (enter <= 1.0)


def make_box_problem(
    shape: tuple[int, int, int],
    spacing_m: float,
    boxes: list[tuple[tuple[float, float, float], tuple[float, float, float]]],
    *,
    origin_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
    patch_m: float = 1.0,
    safety_m: float = 0.4,
    visible_distance_m: float = 2.5,
    max_incidence_deg: float = 45.0,
    removed_fraction: float = 0.0,
    weight2_fraction: float = 0.0,
    coverage_target: float = 0.9,
    skip_bottom: bool = True,
    takeoff_xyz_m: tuple[float, float, float] | None = None,
    seed: int = 0,
) -> CoverageProblem:
    """Build a CoverageProblem around axis-aligned boxes on a regular grid."""
    rng = np.random.default_rng(seed)
    bx = [(np.asarray(lo, float), np.asarray(hi, float)) for lo, hi in boxes]
    nx, ny, nz = shape
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    pts = np.asarray(origin_m) + g * spacing_m
    free = _dist_to_boxes(pts, bx) >= safety_m
    if removed_fraction > 0:
        free &= rng.random(free.size) >= removed_fraction
    ids = np.full(pts.shape[0], -1, dtype=np.int64)
    ids[free] = np.arange(int(free.sum()))
    points = pts[free]
    gfree = g[free]
    # 26-neighbour edges with a sampled clearance check
    lin = lambda q: (q[:, 0] * ny + q[:, 1]) * nz + q[:, 2]  # noqa: E731
    src, dst = [], []
    for off in itertools.product((-1, 0, 1), repeat=3):
        if off == (0, 0, 0):
            continue
        q = gfree + np.asarray(off)
        ok = np.all((q >= 0) & (q < np.asarray(shape)), axis=1)
        j = np.full(gfree.shape[0], -1)
        j[ok] = ids[lin(q[ok])]
        ok = j >= 0
        i = np.flatnonzero(ok)
        j = j[ok]
        a, b = points[i], points[j]
        clear = np.ones(i.size, dtype=bool)
        for t in (0.25, 0.5, 0.75):
            clear &= _dist_to_boxes(a + t * (b - a), bx) >= safety_m
        src.append(i[clear])
        dst.append(j[clear])
    src = np.concatenate(src)
    dst = np.concatenate(dst)
    order = np.lexsort((dst, src))
    src, dst = src[order], dst[order]
    n = points.shape[0]
    nbr_indptr = np.concatenate(([0], np.cumsum(np.bincount(src, minlength=n)))).astype(np.int64)
    # faces
    cs, ns, ars = [], [], []
    for lo, hi in bx:
        c, nn, a = _box_faces(lo, hi, patch_m, skip_bottom)
        cs.append(c)
        ns.append(nn)
        ars.append(a)
    cent, norm, area = np.concatenate(cs), np.concatenate(ns), np.concatenate(ars)
    # visibility
    tree = cKDTree(cent)
    cos_max = np.cos(np.radians(max_incidence_deg))
    rows = []
    for i, near in enumerate(tree.query_ball_point(points, visible_distance_m)):
        near = np.asarray(sorted(near), dtype=np.int64)
        if near.size == 0:
            rows.append(near)
            continue
        v = points[i] - cent[near]
        dist = np.linalg.norm(v, axis=1)
        cosang = np.einsum("ij,ij->i", v, norm[near]) / np.maximum(dist, 1e-12)
        near = near[cosang >= cos_max - 1e-12]
        if near.size:
            a = cent[near] + 1e-6 * norm[near]
            b = np.broadcast_to(points[i], a.shape)
            blocked = np.zeros(near.size, dtype=bool)
            for lo, hi in bx:
                blocked |= _segment_hits_box(a, b, lo, hi)
            near = near[~blocked]
        rows.append(near)
    vis_indptr = np.concatenate(([0], np.cumsum([r.size for r in rows]))).astype(np.int64)
    vis_faces = np.concatenate(rows).astype(np.int32) if rows else np.zeros(0, np.int32)
    weight = np.ones(area.size, dtype=np.int32)
    if weight2_fraction > 0:
        weight[rng.random(area.size) < weight2_fraction] = 2
    if takeoff_xyz_m is None:
        takeoff = int(np.argmin(points[:, 2] * 1e6 + np.linalg.norm(points[:, :2] - points[:, :2].min(0), axis=1)))
    else:
        takeoff = int(np.argmin(np.linalg.norm(points - np.asarray(takeoff_xyz_m), axis=1)))
    xs = [lo[0] for lo, _ in bx] + [hi[0] for _, hi in bx]
    return CoverageProblem(
        points_m=points,
        nbr_indptr=nbr_indptr,
        nbr_indices=dst.astype(np.int32),
        vis_indptr=vis_indptr,
        vis_faces=vis_faces,
        face_area_m2=area,
        face_weight=weight,
        face_centroid_m=cent,
        face_normal=norm,
        takeoff_node=takeoff,
        coverage_target=coverage_target,
        segment_edges_m=np.linspace(min(xs), max(xs), 4),
        top_z_m=float(max(hi[2] for _, hi in bx)),
    )


def bridge_problem(seed: int = 0, spacing_m: float = 0.6, coverage_target: float = 0.9) -> CoverageProblem:
    """A bridge-sized problem: deck 25 x 9 x 1 m on two pier walls and two abutments."""
    boxes = [
        ((0.0, 0.0, 4.0), (25.0, 9.0, 5.0)),  # deck
        ((8.0, 1.0, 0.0), (8.8, 8.0, 4.0)),  # pier 1
        ((16.2, 1.0, 0.0), (17.0, 8.0, 4.0)),  # pier 2
        ((-1.0, 0.0, 0.0), (0.0, 9.0, 5.0)),  # abutment 1
        ((25.0, 0.0, 0.0), (26.0, 9.0, 5.0)),  # abutment 2
    ]
    lo = np.array([-3.5, -3.0, 0.5])
    hi = np.array([29.5, 12.0, 8.0])
    shape = tuple(int(v) for v in np.floor((hi - lo) / spacing_m) + 1)
    return make_box_problem(
        shape,
        spacing_m,
        boxes,
        origin_m=tuple(lo),
        patch_m=0.33,
        safety_m=0.5,
        visible_distance_m=3.0,
        removed_fraction=0.0,
        weight2_fraction=0.05,
        coverage_target=coverage_target,
        takeoff_xyz_m=(-3.0, -3.0, 0.5),
        seed=seed,
    )
