"""Exact float64 geometry kernels (numba) and their NumPy reference twins.

Everything here works on plain arrays: triangles ``tris (t, 3, 3) float64``
(metres), and a uniform spatial hash given as the arrays of
:class:`missionplan.space.spatial.SpatialHash` (``origin (3,) float64``,
``cell_m float``, ``dims (3,) int64``, ``cell_start (nx*ny*nz + 1,) int64``,
``cell_items (m,) int32``, ``radius_m float``).

Hash semantics (see :mod:`missionplan.space.spatial`): cell ``(i, j, k)`` with
``0 <= i < nx`` covers ``origin + [i, i+1) * cell_m`` on x, except that the
first and last cells on each axis extend to -inf / +inf. An item is listed
in every cell its axis-aligned box, grown by ``radius_m``, touches. So any
query can be answered exactly by examining a growing box of cells until
the closest thing found is nearer than anything that can hide outside it
("shell search"); a query whose cap is below ``radius_m`` finishes after the
first box.

Conventions: no randomness, no allocation inside the inner loops, radians
never appear. Every public kernel ``foo`` has a NumPy twin ``_foo_ref``
(brute force over all triangles, written with a different formulation
where possible) that the tests compare against.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit, prange

from .compile import kernel

__all__ = [
    "point_triangle_distance",
    "segment_segment_distance",
    "segment_triangle_distance",
    "segment_triangle_intersect",
    "points_mesh_distance",
    "segments_mesh_distance",
    "triangle_spheres",
    "segments_keep_clearance",
    "segments_first_hit",
    "segments_blocked",
    "visibility_candidates",
    "visibility_candidate_counts",
    "guard_rays",
    "guard_decide",
    "triangles_within",
    "triangles_within_csr",
    "merge_csr_rows",
    "INTERSECT_EPS",
]

#: Relative tolerance of the segment-triangle intersection test: barycentric
#: coordinates and the segment parameter within this of the boundary count as
#: touching (a touch blocks: the conservative reading of DESIGN.md rule 3).
INTERSECT_EPS = 1e-9

_TINY = 1e-300

#: A row-wise kernel switches to its parallel version once one serial call took this long (seconds);
#: below it, two threads save less than the parallel version costs to compile (:mod:`.compile`).
_PAR_S = 0.2


# --------------------------------------------------------------------------
# primitives (scalar, inlined)
# --------------------------------------------------------------------------


@njit(cache=True)
def _clamp01(x: float) -> float:
    if x < 0.0:
        return 0.0
    if x > 1.0:
        return 1.0
    return x


@njit(cache=True)
def _pt_tri_d2(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):  # noqa: ANN001, ANN202
    """Squared distance point-triangle (Ericson, Real-Time Collision Detection 5.1.5)."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    if (abx == 0.0 and aby == 0.0 and abz == 0.0) or (acx == 0.0 and acy == 0.0 and acz == 0.0) or \
            (bx == cx and by == cy and bz == cz):
        # coincident vertices: the triangle is a segment or a point
        e1 = _pt_seg_d2(px, py, pz, ax, ay, az, bx, by, bz)
        e2 = _pt_seg_d2(px, py, pz, bx, by, bz, cx, cy, cz)
        e3 = _pt_seg_d2(px, py, pz, cx, cy, cz, ax, ay, az)
        return min(e1, min(e2, e3))
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return apx * apx + apy * apy + apz * apz
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bpx * bpx + bpy * bpy + bpz * bpz
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3) if d1 != d3 else 0.0  # d1 - d3 = |ab|^2
        qx, qy, qz = apx - v * abx, apy - v * aby, apz - v * abz
        return qx * qx + qy * qy + qz * qz
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cpx * cpx + cpy * cpy + cpz * cpz
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6) if d2 != d6 else 0.0  # d2 - d6 = |ac|^2
        qx, qy, qz = apx - w * acx, apy - w * acy, apz - w * acz
        return qx * qx + qy * qy + qz * qz
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        den = (d4 - d3) + (d5 - d6)  # = |bc|^2
        w = (d4 - d3) / den if den > 0.0 else 0.0
        qx = bpx - w * (cx - bx)
        qy = bpy - w * (cy - by)
        qz = bpz - w * (cz - bz)
        return qx * qx + qy * qy + qz * qz
    s = va + vb + vc  # = |ab x ac|^2
    ab2 = abx * abx + aby * aby + abz * abz
    ac2 = acx * acx + acy * acy + acz * acz
    if not s > 1e-10 * ab2 * ac2:
        # sliver (nearly zero-area) triangle: the barycentric division is ill
        # conditioned; the nearest edge is within width^2 / height of the answer
        e1 = _pt_seg_d2(px, py, pz, ax, ay, az, bx, by, bz)
        e2 = _pt_seg_d2(px, py, pz, bx, by, bz, cx, cy, cz)
        e3 = _pt_seg_d2(px, py, pz, cx, cy, cz, ax, ay, az)
        return min(e1, min(e2, e3))
    denom = 1.0 / s
    v = vb * denom
    w = vc * denom
    qx = apx - abx * v - acx * w
    qy = apy - aby * v - acy * w
    qz = apz - abz * v - acz * w
    return qx * qx + qy * qy + qz * qz


@njit(cache=True)
def _pt_seg_d2(px, py, pz, ax, ay, az, bx, by, bz):  # noqa: ANN001, ANN202
    dx, dy, dz = bx - ax, by - ay, bz - az
    L2 = dx * dx + dy * dy + dz * dz
    t = 0.0
    if L2 > _TINY:
        t = _clamp01(((px - ax) * dx + (py - ay) * dy + (pz - az) * dz) / L2)
    qx, qy, qz = ax + t * dx - px, ay + t * dy - py, az + t * dz - pz
    return qx * qx + qy * qy + qz * qz


@njit(cache=True)
def _seg_seg_d2(p1x, p1y, p1z, q1x, q1y, q1z, p2x, p2y, p2z, q2x, q2y, q2z):  # noqa: ANN001, ANN202
    """Squared distance between segments p1q1 and p2q2 (Ericson 5.1.9), degenerate-safe."""
    d1x, d1y, d1z = q1x - p1x, q1y - p1y, q1z - p1z
    d2x, d2y, d2z = q2x - p2x, q2y - p2y, q2z - p2z
    rx, ry, rz = p1x - p2x, p1y - p2y, p1z - p2z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    s = 0.0
    t = 0.0
    if a <= _TINY and e <= _TINY:
        return rx * rx + ry * ry + rz * rz
    if a <= _TINY:
        t = _clamp01(f / e)
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e <= _TINY:
            s = _clamp01(-c / a)
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            denom = a * e - b * b
            if denom > 0.0:
                s = _clamp01((b * f - c * e) / denom)
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = _clamp01(-c / a)
            elif t > 1.0:
                t = 1.0
                s = _clamp01((b - c) / a)
    wx = rx + d1x * s - d2x * t
    wy = ry + d1y * s - d2y * t
    wz = rz + d1z * s - d2z * t
    return wx * wx + wy * wy + wz * wz


@njit(cache=True)
def _seg_tri_intersect(px, py, pz, qx, qy, qz, ax, ay, az, bx, by, bz, cx, cy, cz, eps):  # noqa: ANN001, ANN202
    """(hit, t, near_edge) of segment p->q against triangle abc.

    Moller-Trumbore with barycentric coordinates and ``t`` accepted down to
    ``-eps``: a segment touching an edge, a vertex, or ending on the
    triangle counts as a hit, flagged ``near_edge``. A segment parallel to
    the triangle's plane (within a relative ``eps``) hits when it lies in
    the plane and comes within ``eps * size`` of the triangle.
    """
    e1x, e1y, e1z = bx - ax, by - ay, bz - az
    e2x, e2y, e2z = cx - ax, cy - ay, cz - az
    dx, dy, dz = qx - px, qy - py, qz - pz
    hx = dy * e2z - dz * e2y
    hy = dz * e2x - dx * e2z
    hz = dx * e2y - dy * e2x
    det = e1x * hx + e1y * hy + e1z * hz
    nx = e1y * e2z - e1z * e2y
    ny = e1z * e2x - e1x * e2z
    nz = e1x * e2y - e1y * e2x
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    dd = math.sqrt(dx * dx + dy * dy + dz * dz)
    if abs(det) <= eps * nn * dd or nn <= _TINY or dd <= _TINY:
        # parallel, degenerate triangle or zero-length segment: decide by distance
        size = math.sqrt(max(e1x * e1x + e1y * e1y + e1z * e1z, e2x * e2x + e2y * e2y + e2z * e2z))
        tol = eps * max(size, dd)
        d2 = _seg_tri_d2_noint(px, py, pz, qx, qy, qz, ax, ay, az, bx, by, bz, cx, cy, cz)
        if d2 <= tol * tol:
            # parameter of the point of p->q nearest the triangle's plane is
            # undefined here; report the start of the segment (conservative)
            return True, 0.0, True
        return False, math.inf, False
    inv = 1.0 / det
    sx, sy, sz = px - ax, py - ay, pz - az
    u = inv * (sx * hx + sy * hy + sz * hz)
    if u < -eps or u > 1.0 + eps:
        return False, math.inf, False
    qvx = sy * e1z - sz * e1y
    qvy = sz * e1x - sx * e1z
    qvz = sx * e1y - sy * e1x
    v = inv * (dx * qvx + dy * qvy + dz * qvz)
    if v < -eps or u + v > 1.0 + eps:
        return False, math.inf, False
    t = inv * (e2x * qvx + e2y * qvy + e2z * qvz)
    if t < -eps or t > 1.0 + eps:
        return False, math.inf, False
    w = 1.0 - u - v
    near = min(u, min(v, w)) <= eps or t <= eps or t >= 1.0 - eps
    return True, t, near


@njit(cache=True)
def _seg_tri_d2_noint(px, py, pz, qx, qy, qz, ax, ay, az, bx, by, bz, cx, cy, cz):  # noqa: ANN001, ANN202
    """Squared segment-triangle distance assuming no crossing (min of edges and endpoints)."""
    d = _seg_seg_d2(px, py, pz, qx, qy, qz, ax, ay, az, bx, by, bz)
    d = min(d, _seg_seg_d2(px, py, pz, qx, qy, qz, bx, by, bz, cx, cy, cz))
    d = min(d, _seg_seg_d2(px, py, pz, qx, qy, qz, cx, cy, cz, ax, ay, az))
    d = min(d, _pt_tri_d2(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz))
    d = min(d, _pt_tri_d2(qx, qy, qz, ax, ay, az, bx, by, bz, cx, cy, cz))
    return d


@njit(cache=True)
def _seg_tri_d2(px, py, pz, qx, qy, qz, ax, ay, az, bx, by, bz, cx, cy, cz):  # noqa: ANN001, ANN202
    """Squared exact segment-triangle distance (0 when they intersect)."""
    d = _seg_tri_d2_noint(px, py, pz, qx, qy, qz, ax, ay, az, bx, by, bz, cx, cy, cz)
    if d == 0.0:
        return 0.0
    hit, _t, _near = _seg_tri_intersect(px, py, pz, qx, qy, qz, ax, ay, az, bx, by, bz, cx, cy, cz, 0.0)
    if hit:
        return 0.0
    return d


# --------------------------------------------------------------------------
# primitive batch kernels (row-wise, for tests and small callers)
# --------------------------------------------------------------------------


@kernel(sig="f8[:,:] f8[:,:,:]", stages=("visibility",), parallel=_PAR_S, compile_s=0.6)
def point_triangle_distance(points, tris):  # noqa: ANN001, ANN201
    """Row-wise exact distance from ``points (n, 3)`` to ``tris (n, 3, 3)`` -> (n,) float64."""
    n = points.shape[0]
    out = np.empty(n, np.float64)
    for i in prange(n):
        t = tris[i]
        out[i] = math.sqrt(_pt_tri_d2(points[i, 0], points[i, 1], points[i, 2],
                                      t[0, 0], t[0, 1], t[0, 2], t[1, 0], t[1, 1], t[1, 2],
                                      t[2, 0], t[2, 1], t[2, 2]))
    return out


@kernel(sig="f8[:,:] f8[:,:] f8[:,:] f8[:,:]", parallel=_PAR_S)
def segment_segment_distance(p0, p1, q0, q1):  # noqa: ANN001, ANN201
    """Row-wise exact distance between segments p0p1 and q0q1, all (n, 3) -> (n,) float64."""
    n = p0.shape[0]
    out = np.empty(n, np.float64)
    for i in prange(n):
        out[i] = math.sqrt(_seg_seg_d2(p0[i, 0], p0[i, 1], p0[i, 2], p1[i, 0], p1[i, 1], p1[i, 2],
                                       q0[i, 0], q0[i, 1], q0[i, 2], q1[i, 0], q1[i, 1], q1[i, 2]))
    return out


@kernel(sig="f8[:,:] f8[:,:] f8[:,:,:]", parallel=_PAR_S)
def segment_triangle_distance(a, b, tris):  # noqa: ANN001, ANN201
    """Row-wise exact distance from segments a->b (n, 3) to ``tris (n, 3, 3)`` -> (n,) float64."""
    n = a.shape[0]
    out = np.empty(n, np.float64)
    for i in prange(n):
        t = tris[i]
        out[i] = math.sqrt(_seg_tri_d2(a[i, 0], a[i, 1], a[i, 2], b[i, 0], b[i, 1], b[i, 2],
                                       t[0, 0], t[0, 1], t[0, 2], t[1, 0], t[1, 1], t[1, 2],
                                       t[2, 0], t[2, 1], t[2, 2]))
    return out


@kernel(sig="f8[:,:] f8[:,:] f8[:,:,:] f8", stages=("visibility",), parallel=_PAR_S, compile_s=0.8)
def segment_triangle_intersect(a, b, tris, eps):  # noqa: ANN001, ANN201
    """Row-wise segment a->b vs triangle: (hit (n,) bool, t (n,) float64 [inf on miss], near_edge (n,) bool)."""
    n = a.shape[0]
    hit = np.zeros(n, np.bool_)
    tt = np.full(n, np.inf)
    near = np.zeros(n, np.bool_)
    for i in prange(n):
        tr = tris[i]
        h, t, ne = _seg_tri_intersect(a[i, 0], a[i, 1], a[i, 2], b[i, 0], b[i, 1], b[i, 2],
                                      tr[0, 0], tr[0, 1], tr[0, 2], tr[1, 0], tr[1, 1], tr[1, 2],
                                      tr[2, 0], tr[2, 1], tr[2, 2], eps)
        hit[i] = h
        tt[i] = t
        near[i] = ne
    return hit, tt, near


# --------------------------------------------------------------------------
# spatial-hash helpers
# --------------------------------------------------------------------------


@njit(cache=True)
def _cell_of(x, o, cell, n):  # noqa: ANN001, ANN202
    i = int(math.floor((x - o) / cell))
    if i < 0:
        return 0
    if i > n - 1:
        return n - 1
    return i


@njit(cache=True)
def _gap_axis(lo_val, hi_val, lo_c, hi_c, o, cell, n):  # noqa: ANN001, ANN202
    """Distance from the query interval [lo_val, hi_val] to the outside of cells [lo_c, hi_c]."""
    g = math.inf
    if lo_c > 0:
        g = min(g, lo_val - (o + lo_c * cell))
    if hi_c < n - 1:
        g = min(g, (o + (hi_c + 1) * cell) - hi_val)
    return max(g, 0.0)


@njit(cache=True)
def _box_query_d2(qlo0, qlo1, qlo2, qhi0, qhi1, qhi2, shrink, px, py, pz, sx, sy, sz, is_seg,
                  tris, spheres, origin, cell, dims, cell_start, cell_items, radius, cap, stop_below):  # noqa: ANN001, ANN202
    """Shell search: min squared distance of a point (or segment p->s) to the triangles.

    The cells searched start with those of the query box ``qlo..qhi`` (the
    point, the segment's bounding box, or the segment's midpoint with
    ``shrink`` = half its length) and grow ring by ring. A triangle not yet
    examined is at least ``gap + radius - shrink`` from the query, ``gap``
    being the distance from the query box to the outside of the searched
    cells. ``spheres[t] = (centre, radius)`` bounds triangle ``t`` and skips
    it cheaply when it cannot beat the best distance so far.

    Stops as soon as the answer is exact, or is known to be >= ``cap``
    (returns cap**2 then), or a distance below ``stop_below`` was found.

    Callers pass ``is_seg`` as ``bool(True)`` / ``bool(False)``: a bare constant is typed as a
    literal and numba would compile this function once per value (the same holds for the flag
    arguments of ``_cand_row`` and the GA's ``_mutate_one``).
    """
    nx, ny, nz = dims[0], dims[1], dims[2]
    i0 = _cell_of(qlo0, origin[0], cell, nx)
    j0 = _cell_of(qlo1, origin[1], cell, ny)
    k0 = _cell_of(qlo2, origin[2], cell, nz)
    i1 = _cell_of(qhi0, origin[0], cell, nx)
    j1 = _cell_of(qhi1, origin[1], cell, ny)
    k1 = _cell_of(qhi2, origin[2], cell, nz)
    best = cap * cap
    stop2 = stop_below * stop_below if stop_below > 0.0 else -1.0
    dx, dy, dz = sx - px, sy - py, sz - pz
    L2 = dx * dx + dy * dy + dz * dz
    ring = 0
    pi0, pi1, pj0, pj1, pk0, pk1 = 1, 0, 1, 0, 1, 0  # previous (empty) box
    while True:
        a0 = max(i0 - ring, 0)
        a1 = min(i1 + ring, nx - 1)
        b0 = max(j0 - ring, 0)
        b1 = min(j1 + ring, ny - 1)
        c0 = max(k0 - ring, 0)
        c1 = min(k1 + ring, nz - 1)
        for i in range(a0, a1 + 1):
            for j in range(b0, b1 + 1):
                for k in range(c0, c1 + 1):
                    if pi0 <= i <= pi1 and pj0 <= j <= pj1 and pk0 <= k <= pk1:
                        continue
                    c = (i * ny + j) * nz + k
                    for q in range(cell_start[c], cell_start[c + 1]):
                        t = cell_items[q]
                        # bounding-sphere rejection
                        ex = spheres[t, 0] - px
                        ey = spheres[t, 1] - py
                        ez = spheres[t, 2] - pz
                        if is_seg:
                            u = 0.0
                            if L2 > _TINY:
                                u = _clamp01((ex * dx + ey * dy + ez * dz) / L2)
                            ex -= u * dx
                            ey -= u * dy
                            ez -= u * dz
                        lim = math.sqrt(best) + spheres[t, 3]
                        if ex * ex + ey * ey + ez * ez > lim * lim:
                            continue
                        tr = tris[t]
                        if is_seg:
                            d2 = _seg_tri_d2(px, py, pz, sx, sy, sz,
                                             tr[0, 0], tr[0, 1], tr[0, 2], tr[1, 0], tr[1, 1], tr[1, 2],
                                             tr[2, 0], tr[2, 1], tr[2, 2])
                        else:
                            d2 = _pt_tri_d2(px, py, pz,
                                            tr[0, 0], tr[0, 1], tr[0, 2], tr[1, 0], tr[1, 1], tr[1, 2],
                                            tr[2, 0], tr[2, 1], tr[2, 2])
                        if d2 < best:
                            best = d2
                            if best < stop2:
                                return best
        gap = min(_gap_axis(qlo0, qhi0, a0, a1, origin[0], cell, nx),
                  min(_gap_axis(qlo1, qhi1, b0, b1, origin[1], cell, ny),
                      _gap_axis(qlo2, qhi2, c0, c1, origin[2], cell, nz)))
        bound = gap + radius - shrink
        if best <= 0.0 or (bound > 0.0 and bound * bound >= best):
            return best
        if a0 == 0 and b0 == 0 and c0 == 0 and a1 == nx - 1 and b1 == ny - 1 and c1 == nz - 1:
            return best
        pi0, pi1, pj0, pj1, pk0, pk1 = a0, a1, b0, b1, c0, c1
        ring += 1


@njit(cache=True)
def _seg_query_d2(px, py, pz, sx, sy, sz, tris, spheres, origin, cell, dims, cell_start, cell_items,
                  radius, cap, stop_below):  # noqa: ANN001, ANN202
    half = 0.5 * math.sqrt((sx - px) ** 2 + (sy - py) ** 2 + (sz - pz) ** 2)
    if half < radius:
        # everything within `radius - half` of the segment is within `radius` of its midpoint
        mx, my, mz = 0.5 * (px + sx), 0.5 * (py + sy), 0.5 * (pz + sz)
        return _box_query_d2(mx, my, mz, mx, my, mz, half, px, py, pz, sx, sy, sz, bool(True),
                             tris, spheres, origin, cell, dims, cell_start, cell_items, radius, cap, stop_below)
    return _box_query_d2(min(px, sx), min(py, sy), min(pz, sz), max(px, sx), max(py, sy), max(pz, sz), 0.0,
                         px, py, pz, sx, sy, sz, bool(True),
                         tris, spheres, origin, cell, dims, cell_start, cell_items, radius, cap, stop_below)


# --------------------------------------------------------------------------
# hashed batch queries
# --------------------------------------------------------------------------


def triangle_spheres(tris: np.ndarray) -> np.ndarray:
    """(t, 4) float64 bounding spheres (centroid x, y, z, radius) of ``tris (t, 3, 3)``."""
    tris = np.asarray(tris, np.float64).reshape(-1, 3, 3)
    c = tris.mean(axis=1)
    r = np.sqrt(((tris - c[:, None, :]) ** 2).sum(axis=2)).max(axis=1) if len(tris) else np.zeros(0)
    # a hair larger, so that rounding never rejects a triangle that counts
    return np.ascontiguousarray(np.concatenate([c, (r * (1 + 1e-12) + 1e-12)[:, None]], axis=1))


@kernel(sig="f8[:,:] f8[:,:,:] f8[:,:] f8[:] f8 i8[:] i8[:] i4[:] f8 f8", stages=("grid", "safety"), parallel=_PAR_S, compile_s=2.0)
def points_mesh_distance(points, tris, spheres, origin, cell, dims, cell_start, cell_items, radius, cap):  # noqa: ANN001, ANN201
    """Exact min distance (n,) float64 from each point to the hashed triangles, capped at ``cap``.

    ``cap`` may be ``inf`` (uncapped exact distance; inf when there is no triangle).
    ``spheres`` is :func:`triangle_spheres` of ``tris``.
    """
    n = points.shape[0]
    out = np.empty(n, np.float64)
    for r in prange(n):
        px, py, pz = points[r, 0], points[r, 1], points[r, 2]
        d2 = _box_query_d2(px, py, pz, px, py, pz, 0.0, px, py, pz, px, py, pz, bool(False),
                           tris, spheres, origin, cell, dims, cell_start, cell_items, radius, cap, -1.0)
        out[r] = min(math.sqrt(d2), cap)
    return out


@kernel(sig="f8[:,:] f8[:,:] f8[:,:,:] f8[:,:] f8[:] f8 i8[:] i8[:] i4[:] f8 f8", stages=("safety",), parallel=_PAR_S, compile_s=1.2)
def segments_mesh_distance(a, b, tris, spheres, origin, cell, dims, cell_start, cell_items, radius, cap):  # noqa: ANN001, ANN201
    """Exact min distance (n,) float64 from each segment a->b to the hashed triangles, capped at ``cap``."""
    n = a.shape[0]
    out = np.empty(n, np.float64)
    for r in prange(n):
        d2 = _seg_query_d2(a[r, 0], a[r, 1], a[r, 2], b[r, 0], b[r, 1], b[r, 2],
                           tris, spheres, origin, cell, dims, cell_start, cell_items, radius, cap, -1.0)
        out[r] = min(math.sqrt(d2), cap)
    return out


@kernel(sig="f8[:,:] f8[:,:] f8[:,:,:] f8[:,:] f8[:] f8 i8[:] i8[:] i4[:] f8 f8", stages=("grid",), parallel=_PAR_S, compile_s=2.0)
def segments_keep_clearance(a, b, tris, spheres, origin, cell, dims, cell_start, cell_items, radius, clearance):  # noqa: ANN001, ANN201
    """(n,) bool: True where segment a->b stays at least ``clearance`` from every triangle."""
    n = a.shape[0]
    out = np.empty(n, np.bool_)
    for r in prange(n):
        d2 = _seg_query_d2(a[r, 0], a[r, 1], a[r, 2], b[r, 0], b[r, 1], b[r, 2],
                           tris, spheres, origin, cell, dims, cell_start, cell_items, radius, clearance, clearance)
        out[r] = d2 >= clearance * clearance
    return out


@njit(cache=True)
def _walk_segment(px, py, pz, qx, qy, qz, skip, first, tris, origin, cell, dims, cell_start, cell_items, eps):  # noqa: ANN001, ANN202
    """Voxel walk along p->q. Returns (tri, t, near): the first hit (``first``) or any hit."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    # a segment leaving the hashed box would walk the unbounded border cells
    # wrongly: fall back to the box of cells its bounding box touches
    lox, hix = origin[0] + cell, origin[0] + (nx - 1) * cell
    loy, hiy = origin[1] + cell, origin[1] + (ny - 1) * cell
    loz, hiz = origin[2] + cell, origin[2] + (nz - 1) * cell
    inside = (lox <= min(px, qx) and max(px, qx) <= hix and loy <= min(py, qy) and max(py, qy) <= hiy
              and loz <= min(pz, qz) and max(pz, qz) <= hiz)
    best_t = math.inf
    best_tri = -1
    best_near = False
    if not inside or nx < 3 or ny < 3 or nz < 3:
        i0 = _cell_of(min(px, qx), origin[0], cell, nx)
        i1 = _cell_of(max(px, qx), origin[0], cell, nx)
        j0 = _cell_of(min(py, qy), origin[1], cell, ny)
        j1 = _cell_of(max(py, qy), origin[1], cell, ny)
        k0 = _cell_of(min(pz, qz), origin[2], cell, nz)
        k1 = _cell_of(max(pz, qz), origin[2], cell, nz)
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                for k in range(k0, k1 + 1):
                    c = (i * ny + j) * nz + k
                    for q in range(cell_start[c], cell_start[c + 1]):
                        tri = cell_items[q]
                        if tri == skip:
                            continue
                        tr = tris[tri]
                        h, t, ne = _seg_tri_intersect(px, py, pz, qx, qy, qz,
                                                      tr[0, 0], tr[0, 1], tr[0, 2], tr[1, 0], tr[1, 1], tr[1, 2],
                                                      tr[2, 0], tr[2, 1], tr[2, 2], eps)
                        if h:
                            if not first:
                                return tri, t, ne
                            if t < best_t or (t == best_t and tri < best_tri):
                                best_t, best_tri, best_near = t, tri, ne
        return best_tri, best_t, best_near
    dx, dy, dz = qx - px, qy - py, qz - pz
    ci = _cell_of(px, origin[0], cell, nx)
    cj = _cell_of(py, origin[1], cell, ny)
    ck = _cell_of(pz, origin[2], cell, nz)
    ei = _cell_of(qx, origin[0], cell, nx)
    ej = _cell_of(qy, origin[1], cell, ny)
    ek = _cell_of(qz, origin[2], cell, nz)
    si, tmi, tdi = _dda_axis(px, dx, ci, origin[0], cell)
    sj, tmj, tdj = _dda_axis(py, dy, cj, origin[1], cell)
    sk, tmk, tdk = _dda_axis(pz, dz, ck, origin[2], cell)
    for _step in range(3 * (nx + ny + nz) + 3):
        c = (ci * ny + cj) * nz + ck
        for q in range(cell_start[c], cell_start[c + 1]):
            tri = cell_items[q]
            if tri == skip:
                continue
            tr = tris[tri]
            h, t, ne = _seg_tri_intersect(px, py, pz, qx, qy, qz,
                                          tr[0, 0], tr[0, 1], tr[0, 2], tr[1, 0], tr[1, 1], tr[1, 2],
                                          tr[2, 0], tr[2, 1], tr[2, 2], eps)
            if h:
                if not first:
                    return tri, t, ne
                if t < best_t or (t == best_t and tri < best_tri):
                    best_t, best_tri, best_near = t, tri, ne
        if ci == ei and cj == ej and ck == ek:
            break
        tnext = min(tmi, min(tmj, tmk))
        if tnext > 1.0:
            break
        if first and best_t < tnext:
            break  # nothing in later cells can be nearer
        if tmi <= tmj and tmi <= tmk:
            ci += si
            tmi += tdi
        elif tmj <= tmk:
            cj += sj
            tmj += tdj
        else:
            ck += sk
            tmk += tdk
        if ci < 0 or ci >= nx or cj < 0 or cj >= ny or ck < 0 or ck >= nz:
            break
    return best_tri, best_t, best_near


@njit(cache=True)
def _dda_axis(p, d, c, o, cell):  # noqa: ANN001, ANN202
    if d > 0.0:
        return 1, ((c + 1) * cell + o - p) / d, cell / d
    if d < 0.0:
        return -1, (c * cell + o - p) / d, -cell / d
    return 0, math.inf, math.inf


@kernel(sig="f8[:,:] f8[:,:] i8[:] f8[:,:,:] f8[:] f8 i8[:] i8[:] i4[:] f8", parallel=_PAR_S)
def segments_first_hit(a, b, skip, tris, origin, cell, dims, cell_start, cell_items, eps):  # noqa: ANN001, ANN201
    """First triangle hit along each segment a->b, ignoring triangle ``skip[r]`` (-1: none).

    Returns ``tri (n,) int64`` (-1 on a miss; ties broken by the lower id),
    ``t (n,) float64`` in [0, 1] (inf on a miss) and ``near_edge (n,) bool``.
    """
    n = a.shape[0]
    tri = np.full(n, -1, np.int64)
    tt = np.full(n, np.inf)
    near = np.zeros(n, np.bool_)
    for r in prange(n):
        k, t, ne = _walk_segment(a[r, 0], a[r, 1], a[r, 2], b[r, 0], b[r, 1], b[r, 2], skip[r], True,
                                 tris, origin, cell, dims, cell_start, cell_items, eps)
        tri[r] = k
        tt[r] = t
        near[r] = ne
    return tri, tt, near


@kernel(sig="f8[:,:] f8[:,:] i8[:] f8[:,:,:] f8[:] f8 i8[:] i8[:] i4[:] f8", stages=("visibility", "safety"), parallel=_PAR_S, compile_s=1.8)
def segments_blocked(a, b, skip, tris, origin, cell, dims, cell_start, cell_items, eps):  # noqa: ANN001, ANN201
    """(n,) bool: True where segment a->b hits or touches any triangle other than ``skip[r]``."""
    n = a.shape[0]
    out = np.zeros(n, np.bool_)
    for r in prange(n):
        k, _t, _ne = _walk_segment(a[r, 0], a[r, 1], a[r, 2], b[r, 0], b[r, 1], b[r, 2], skip[r], False,
                                   tris, origin, cell, dims, cell_start, cell_items, eps)
        out[r] = k >= 0
    return out


@kernel(sig="f8[:,:] f8[:,:] i8[:] i4[:] f8[:,:,:] f8[:] f8 i8[:] i8[:] i4[:] f8", stages=("visibility-exact",), parallel=_PAR_S, compile_s=1.8)
def pairs_blocked(points, targets, indptr, faces, tris, origin, cell, dims, cell_start, cell_items, eps):  # noqa: ANN001, ANN201
    """(nnz,) bool for a CSR of pairs: does points[i] -> targets[faces[q]] hit any triangle but faces[q]?

    Rows (points) run in parallel; target ids are also the triangle ids to skip.
    """
    n = points.shape[0]
    out = np.zeros(faces.shape[0], np.bool_)
    for i in prange(n):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        for q in range(indptr[i], indptr[i + 1]):
            j = faces[q]
            k, _t, _ne = _walk_segment(px, py, pz, targets[j, 0], targets[j, 1], targets[j, 2], j, False,
                                       tris, origin, cell, dims, cell_start, cell_items, eps)
            out[q] = k >= 0
    return out


@njit(cache=True)
def _cand_row(px, py, pz, centroids, normals, origin, cell, dims, cell_start, cell_items,
              dist, cos_min, double_sided, sin_lo, sin_hi, out, write):  # noqa: ANN001, ANN202
    nx, ny, nz = dims[0], dims[1], dims[2]
    i0 = _cell_of(px - dist, origin[0], cell, nx)
    i1 = _cell_of(px + dist, origin[0], cell, nx)
    j0 = _cell_of(py - dist, origin[1], cell, ny)
    j1 = _cell_of(py + dist, origin[1], cell, ny)
    k0 = _cell_of(pz - dist, origin[2], cell, nz)
    k1 = _cell_of(pz + dist, origin[2], cell, nz)
    d2max = dist * dist
    m = 0
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            for k in range(k0, k1 + 1):
                c = (i * ny + j) * nz + k
                for q in range(cell_start[c], cell_start[c + 1]):
                    f = cell_items[q]
                    vx = px - centroids[f, 0]
                    vy = py - centroids[f, 1]
                    vz = pz - centroids[f, 2]
                    d2 = vx * vx + vy * vy + vz * vz
                    if d2 > d2max or d2 <= 0.0:
                        continue
                    L = math.sqrt(d2)
                    cs = (normals[f, 0] * vx + normals[f, 1] * vy + normals[f, 2] * vz) / L
                    if double_sided:
                        cs = abs(cs)
                    if cs < cos_min:
                        continue
                    s = -vz / L  # sine of the pitch of (c - p)
                    if s < sin_lo or s > sin_hi:
                        continue
                    if write:
                        out[m] = f
                    m += 1
    return m


@kernel(sig="f8[:,:] f8[:,:] f8[:,:] f8[:] f8 i8[:] i8[:] i4[:] f8 f8 b1 f8 f8", stages=("visibility",), parallel=_PAR_S, compile_s=2.0)
def visibility_candidates(points, centroids, normals, origin, cell, dims, cell_start, cell_items,
                          dist, cos_min, double_sided, sin_lo, sin_hi):  # noqa: ANN001, ANN201
    """Faces passing the distance, incidence and pitch rules from each point, as CSR.

    A face ``f`` is a candidate of point ``p`` when ``0 < |c_f - p| <= dist``,
    ``n_f . (p - c_f) / |p - c_f| >= cos_min`` (absolute value when
    ``double_sided``) and ``sin_lo <= (c_f - p)_z / |c_f - p| <= sin_hi``.
    The hash must list each centroid in exactly one cell (radius 0).

    Returns ``indptr (n + 1,) int64`` and ``faces (nnz,) int32`` sorted per row.
    """
    n = points.shape[0]
    counts = np.zeros(n, np.int64)
    dummy = np.zeros(1, np.int32)
    for r in prange(n):
        counts[r] = _cand_row(points[r, 0], points[r, 1], points[r, 2], centroids, normals, origin, cell,
                              dims, cell_start, cell_items, dist, cos_min, double_sided, sin_lo, sin_hi,
                              dummy, bool(False))
    indptr = np.zeros(n + 1, np.int64)
    for r in range(n):
        indptr[r + 1] = indptr[r] + counts[r]
    faces = np.empty(indptr[n], np.int32)
    for r in prange(n):
        row = faces[indptr[r]:indptr[r + 1]]
        _cand_row(points[r, 0], points[r, 1], points[r, 2], centroids, normals, origin, cell,
                  dims, cell_start, cell_items, dist, cos_min, double_sided, sin_lo, sin_hi, row, bool(True))
        row.sort()
    return indptr, faces


@kernel(sig="f8[:,:] f8[:,:] f8[:,:] f8[:] f8 i8[:] i8[:] i4[:] f8 f8 b1 f8 f8", stages=("visibility",), parallel=_PAR_S, compile_s=1.0)
def visibility_candidate_counts(points, centroids, normals, origin, cell, dims, cell_start, cell_items,
                                dist, cos_min, double_sided, sin_lo, sin_hi):  # noqa: ANN001, ANN201
    """(n,) int64: the number of candidate faces of each point (the row lengths of :func:`visibility_candidates`).

    Same rules and hash as :func:`visibility_candidates`; nothing but the counts
    is allocated (used to estimate the size of the visibility matrix before it is built).
    """
    n = points.shape[0]
    counts = np.zeros(n, np.int64)
    dummy = np.zeros(1, np.int32)
    for r in prange(n):
        counts[r] = _cand_row(points[r, 0], points[r, 1], points[r, 2], centroids, normals, origin, cell,
                              dims, cell_start, cell_items, dist, cos_min, double_sided, sin_lo, sin_hi,
                              dummy, bool(False))
    return counts


@kernel(sig="f8[:,:] f8[:,:] f8[:,:] i8[:] i4[:] b1 f8[:] f8 f8 f8 b1[:] b1[:]", stages=("visibility",), parallel=_PAR_S, compile_s=0.8)
def guard_rays(points, targets, normals, indptr, faces, double_sided, shift, thick_m, tau_m, cos_cap,
               point_flag, face_flag):  # noqa: ANN001, ANN201
    """Rays of the guarded embree pass for a CSR of (point, target face) pairs.

    Pair ``q`` of row ``i`` is the sight line ``points[i] -> targets[faces[q]]``
    (length ``L``, unit direction ``u``, ``cs`` the cosine between the face
    normal and ``points[i] - targets[j]``, absolute when ``double_sided``).
    The ray starts at ``points[i] - shift`` and ends at ``tfar = L - thick_m / cs - 2 tau_m``,
    before it can enter the guard of its own face (a slab of half-thickness
    ``thick_m`` about the face's plane, entered ``thick_m / cs`` before the centroid).

    Parameters
    ----------
    points : (n, 3) float64
        Row points, metres.
    targets : (f, 3) float64
        Face centroids, metres.
    normals : (f, 3) float64
        Unit face normals (as the pair's face is seen).
    indptr : (n + 1,) int64
        CSR row pointers of the pairs (``indptr[0]`` may be non-zero: pair ``q`` is written at ``q - indptr[0]``).
    faces : (nnz,) int32
        Target face of each pair.
    double_sided : bool
    shift : (3,) float64
        Subtracted from the origins (the guard scene is centred on it).
    thick_m, tau_m : float
        Guard half-thickness and bound on embree's distance error, metres.
    cos_cap : float
        Pairs seen at a cosine below this are not cast (confirmed in float64).
    point_flag : (n,) bool
        Rows whose pairs are all confirmed in float64.
    face_flag : (f,) bool
        Faces whose pairs are all confirmed in float64.

    Returns
    -------
    org : (m, 3) float32
    dirs : (m, 3) float32
        Unit directions.
    tfar : (m,) float32
        Metres; 0 for a pair that is not cast.
    confirm : (m,) bool
        Pairs to decide in float64 whatever embree says.
    """
    n = points.shape[0]
    q0 = indptr[0]
    m = indptr[n] - q0
    org = np.empty((m, 3), np.float32)
    dirs = np.empty((m, 3), np.float32)
    tfar = np.zeros(m, np.float32)
    confirm = np.zeros(m, np.bool_)
    for i in prange(n):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        for q in range(indptr[i], indptr[i + 1]):
            k = q - q0
            j = faces[q]
            dx = targets[j, 0] - px
            dy = targets[j, 1] - py
            dz = targets[j, 2] - pz
            L = math.sqrt(dx * dx + dy * dy + dz * dz)
            org[k, 0] = px - shift[0]
            org[k, 1] = py - shift[1]
            org[k, 2] = pz - shift[2]
            if not L > 0.0:
                dirs[k, 0] = 0.0
                dirs[k, 1] = 0.0
                dirs[k, 2] = 1.0
                confirm[k] = True
                continue
            ux, uy, uz = dx / L, dy / L, dz / L
            dirs[k, 0] = ux
            dirs[k, 1] = uy
            dirs[k, 2] = uz
            cs = -(normals[j, 0] * ux + normals[j, 1] * uy + normals[j, 2] * uz)
            if double_sided:
                cs = abs(cs)
            if point_flag[i] or face_flag[j] or not cs >= cos_cap:
                confirm[k] = True
                continue
            t = L - thick_m / cs - 2.0 * tau_m
            if t <= 0.0:
                confirm[k] = True
                continue
            tfar[k] = t
    return org, dirs, tfar, confirm


@njit(cache=True)
def _touches(px, py, pz, qx, qy, qz, tr, eps):  # noqa: ANN001, ANN202
    hit, _t, _ne = _seg_tri_intersect(px, py, pz, qx, qy, qz, tr[0, 0], tr[0, 1], tr[0, 2], tr[1, 0], tr[1, 1],
                                      tr[1, 2], tr[2, 0], tr[2, 1], tr[2, 2], eps)
    return hit


@kernel(sig="f8[:,:] f8[:,:] i8[:] i4[:] f8[:,:,:] i4[:] i4[:] i8 b1[:] f8 i8[:] i4[:] i8[:] i4[:]", stages=("visibility",), parallel=_PAR_S, compile_s=1.8)
def guard_decide(points, targets, indptr, faces, tris, prim, piece_src, prims_per_piece, confirm, eps,
                 tail_ptr, tail_ids, head_ptr, head_ids):  # noqa: ANN001, ANN201
    """Decide the pairs of a guarded embree pass: blocked, clear, or to confirm in float64.

    ``prim[k]`` is the first guard triangle embree reports on pair ``k``'s ray
    (-1: none); guard triangle ``h`` belongs to piece ``h // prims_per_piece``,
    cut from triangle ``piece_src[...]`` of ``tris``. "Touched" below is the
    float64 rule (:func:`segment_triangle_intersect` with ``eps``) on the whole
    segment ``points[i] -> targets[j]``, ``j = faces[k]``. A pair already marked
    in ``confirm`` stays to confirm. Otherwise:

    * a hit on the guard of triangle ``s != j`` that is touched -> blocked;
      any other hit -> confirm;
    * no hit: blocked when a triangle ``!= j`` of the tail list of ``j``
      (``tail_ids[tail_ptr[j]:tail_ptr[j + 1]]``) or of the head list of row
      ``i`` (``head_ids[head_ptr[i]:head_ptr[i + 1]]``) is touched, else clear.

    Returns
    -------
    blocked : (m,) bool
    confirm_out : (m,) bool
    """
    n = points.shape[0]
    q0 = indptr[0]
    m = indptr[n] - q0
    blocked = np.zeros(m, np.bool_)
    out = np.zeros(m, np.bool_)
    for i in prange(n):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        for q in range(indptr[i], indptr[i + 1]):
            k = q - q0
            if confirm[k]:
                out[k] = True
                continue
            h = prim[k]
            j = faces[q]
            qx, qy, qz = targets[j, 0], targets[j, 1], targets[j, 2]
            if h < 0:
                for e in range(tail_ptr[j], tail_ptr[j + 1]):
                    t = tail_ids[e]
                    if t != j and _touches(px, py, pz, qx, qy, qz, tris[t], eps):
                        blocked[k] = True
                        break
                if not blocked[k]:
                    for e in range(head_ptr[i], head_ptr[i + 1]):
                        t = head_ids[e]
                        if t != j and _touches(px, py, pz, qx, qy, qz, tris[t], eps):
                            blocked[k] = True
                            break
                continue
            s = piece_src[h // prims_per_piece]
            if s == j:
                out[k] = True
                continue
            if _touches(px, py, pz, qx, qy, qz, tris[s], eps):
                blocked[k] = True
            else:
                out[k] = True
    return blocked, out


@kernel(sig="f8[:,:] i8[:] f8[:,:,:] f8[:] f8 i8[:] i8[:] i4[:] f8", parallel=_PAR_S)
def triangles_within(points, skip, tris, origin, cell, dims, cell_start, cell_items, radius):  # noqa: ANN001, ANN201
    """(n,) bool: some triangle other than ``skip[r]`` lies within ``radius`` (exact, closed) of ``points[r]``.

    The hash must list each triangle with ``radius_m >= radius``: every
    triangle within ``radius`` of a point is then listed in the point's own cell.
    ``skip[r] = -1`` skips nothing.
    """
    n = points.shape[0]
    out = np.zeros(n, np.bool_)
    r2 = radius * radius
    for r in prange(n):
        px, py, pz = points[r, 0], points[r, 1], points[r, 2]
        c = (_cell_of(px, origin[0], cell, dims[0]) * dims[1] + _cell_of(py, origin[1], cell, dims[1])) * dims[2] \
            + _cell_of(pz, origin[2], cell, dims[2])
        for q in range(cell_start[c], cell_start[c + 1]):
            t = cell_items[q]
            if t == skip[r]:
                continue
            tr = tris[t]
            d2 = _pt_tri_d2(px, py, pz, tr[0, 0], tr[0, 1], tr[0, 2], tr[1, 0], tr[1, 1], tr[1, 2],
                            tr[2, 0], tr[2, 1], tr[2, 2])
            if d2 <= r2:
                out[r] = True
                break
    return out


@kernel(sig="f8[:,:] i8[:] f8[:,:,:] f8[:] f8 i8[:] i8[:] i4[:] f8", stages=("visibility",), parallel=_PAR_S, compile_s=1.4)
def triangles_within_csr(points, skip, tris, origin, cell, dims, cell_start, cell_items, radius):  # noqa: ANN001, ANN201
    """For each point, the triangles other than ``skip[r]`` within ``radius`` (exact, closed), as CSR.

    Same hash requirement as :func:`triangles_within`. Returns
    ``indptr (n + 1,) int64`` and ``ids (m,) int32`` (ascending per row).
    """
    n = points.shape[0]
    counts = np.zeros(n, np.int64)
    r2 = radius * radius
    for r in prange(n):
        px, py, pz = points[r, 0], points[r, 1], points[r, 2]
        c = (_cell_of(px, origin[0], cell, dims[0]) * dims[1] + _cell_of(py, origin[1], cell, dims[1])) * dims[2] \
            + _cell_of(pz, origin[2], cell, dims[2])
        m = 0
        for q in range(cell_start[c], cell_start[c + 1]):
            t = cell_items[q]
            if t == skip[r]:
                continue
            tr = tris[t]
            if _pt_tri_d2(px, py, pz, tr[0, 0], tr[0, 1], tr[0, 2], tr[1, 0], tr[1, 1], tr[1, 2],
                          tr[2, 0], tr[2, 1], tr[2, 2]) <= r2:
                m += 1
        counts[r] = m
    indptr = np.zeros(n + 1, np.int64)
    for r in range(n):
        indptr[r + 1] = indptr[r] + counts[r]
    ids = np.empty(indptr[n], np.int32)
    for r in prange(n):
        px, py, pz = points[r, 0], points[r, 1], points[r, 2]
        c = (_cell_of(px, origin[0], cell, dims[0]) * dims[1] + _cell_of(py, origin[1], cell, dims[1])) * dims[2] \
            + _cell_of(pz, origin[2], cell, dims[2])
        w = indptr[r]
        for q in range(cell_start[c], cell_start[c + 1]):
            t = cell_items[q]
            if t == skip[r]:
                continue
            tr = tris[t]
            if _pt_tri_d2(px, py, pz, tr[0, 0], tr[0, 1], tr[0, 2], tr[1, 0], tr[1, 1], tr[1, 2],
                          tr[2, 0], tr[2, 1], tr[2, 2]) <= r2:
                ids[w] = t
                w += 1
    return indptr, ids


@kernel(sig="i8[:] i4[:] i8[:] i4[:]", compile_s=0.8)
def merge_csr_rows(indptr_a, faces_a, indptr_b, faces_b):  # noqa: ANN001, ANN201
    """Row-wise union of two CSR matrices with sorted rows (same row count).

    Returns ``indptr (n + 1,) int64`` and ``faces (nnz,) int32``, rows sorted, an
    id present in both rows kept once.
    """
    n = indptr_a.shape[0] - 1
    counts = np.zeros(n, np.int64)
    for r in range(n):
        i, ie = indptr_a[r], indptr_a[r + 1]
        j, je = indptr_b[r], indptr_b[r + 1]
        c = 0
        while i < ie or j < je:
            if j >= je or (i < ie and faces_a[i] < faces_b[j]):
                i += 1
            elif i >= ie or faces_b[j] < faces_a[i]:
                j += 1
            else:
                i += 1
                j += 1
            c += 1
        counts[r] = c
    indptr = np.zeros(n + 1, np.int64)
    for r in range(n):
        indptr[r + 1] = indptr[r] + counts[r]
    out = np.empty(indptr[n], np.int32)
    for r in range(n):
        i, ie = indptr_a[r], indptr_a[r + 1]
        j, je = indptr_b[r], indptr_b[r + 1]
        w = indptr[r]
        while i < ie or j < je:
            if j >= je or (i < ie and faces_a[i] < faces_b[j]):
                out[w] = faces_a[i]
                i += 1
            elif i >= ie or faces_b[j] < faces_a[i]:
                out[w] = faces_b[j]
                j += 1
            else:
                out[w] = faces_a[i]
                i += 1
                j += 1
            w += 1
    return indptr, out


# --------------------------------------------------------------------------
# NumPy reference twins (brute force, vectorised, independent formulations)
# --------------------------------------------------------------------------


def _pt_seg_d2_ref(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    L2 = np.einsum("...i,...i->...", d, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(L2 > 0, np.einsum("...i,...i->...", p - a, d) / np.where(L2 > 0, L2, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    q = a + t[..., None] * d - p
    return np.einsum("...i,...i->...", q, q)


def _point_triangle_distance_ref(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Projection formulation: inside the prism -> plane distance, else nearest edge."""
    p = np.asarray(points, np.float64)
    a, b, c = tris[..., 0, :], tris[..., 1, :], tris[..., 2, :]
    n = np.cross(b - a, c - a)
    nn = np.einsum("...i,...i->...", n, n)
    edge = np.minimum(np.minimum(_pt_seg_d2_ref(p, a, b), _pt_seg_d2_ref(p, b, c)), _pt_seg_d2_ref(p, c, a))
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.einsum("...i,...i->...", p - a, n) / np.sqrt(nn)
        proj = p - (h / np.sqrt(nn))[..., None] * n
        s1 = np.einsum("...i,...i->...", np.cross(b - a, proj - a), n)
        s2 = np.einsum("...i,...i->...", np.cross(c - b, proj - b), n)
        s3 = np.einsum("...i,...i->...", np.cross(a - c, proj - c), n)
    inside = (nn > 0) & (s1 >= 0) & (s2 >= 0) & (s3 >= 0)
    d2 = np.where(inside, np.minimum(h * h, edge), edge)
    return np.sqrt(d2)


def _segment_segment_distance_ref(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Boundary formulation: min of the 4 endpoint-segment distances and the interior critical point."""
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    b = np.einsum("...i,...i->...", d1, d2)
    c = np.einsum("...i,...i->...", d1, r)
    f = np.einsum("...i,...i->...", d2, r)
    best = np.minimum(np.minimum(_pt_seg_d2_ref(p0, q0, q1), _pt_seg_d2_ref(p1, q0, q1)),
                      np.minimum(_pt_seg_d2_ref(q0, p0, p1), _pt_seg_d2_ref(q1, p0, p1)))
    den = a * e - b * b
    ok = den > 1e-12 * np.maximum(a * e, 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(ok, (b * f - c * e) / np.where(ok, den, 1.0), -1.0)
        t = np.where(ok, (a * f - b * c) / np.where(ok, den, 1.0), -1.0)
    interior = ok & (s > 0) & (s < 1) & (t > 0) & (t < 1)
    w = r + s[..., None] * d1 - t[..., None] * d2
    dint = np.einsum("...i,...i->...", w, w)
    best = np.where(interior, np.minimum(best, dint), best)
    return np.sqrt(best)


def _segment_triangle_intersect_ref(a: np.ndarray, b: np.ndarray, tris: np.ndarray, eps: float):
    """Signed-volume formulation (plane crossing + three edge orientations), row-wise.

    Returns ``(hit, t, near_edge)`` like :func:`segment_triangle_intersect`; parallel
    cases are decided by the distance (within ``eps`` of the triangle's size).
    """
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    A, B, C = tris[..., 0, :], tris[..., 1, :], tris[..., 2, :]
    n = np.cross(B - A, C - A)
    nn = np.linalg.norm(n, axis=-1)
    d = b - a
    dd = np.linalg.norm(d, axis=-1)
    den = np.einsum("...i,...i->...", d, n)
    par = (np.abs(den) <= eps * nn * dd) | (nn <= 1e-300) | (dd <= 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.einsum("...i,...i->...", A - a, n) / np.where(par, 1.0, den)
        x = a + t[..., None] * d
        # barycentrics of the crossing point
        u = np.einsum("...i,...i->...", np.cross(C - B, x - B), n) / np.where(nn > 0, nn * nn, 1.0)
        v = np.einsum("...i,...i->...", np.cross(A - C, x - C), n) / np.where(nn > 0, nn * nn, 1.0)
    w = 1.0 - u - v
    hit = ~par & (t >= -eps) & (t <= 1 + eps) & (u >= -eps) & (v >= -eps) & (w >= -eps)
    near = hit & ((np.minimum(np.minimum(u, v), w) <= eps) | (t <= eps) | (t >= 1 - eps))
    if par.any():
        size = np.maximum(np.linalg.norm(B - A, axis=-1), np.linalg.norm(C - A, axis=-1))
        tol = eps * np.maximum(size, dd)
        dist = _segment_triangle_distance_ref(a[par], b[par], tris[par])
        ph = dist <= tol[par]
        hit = hit.copy()
        hit[par] = ph
        near = near.copy()
        near[par] = ph
        t = t.copy()
        t[par] = 0.0
    t = np.where(hit, t, np.inf)
    return hit, t, near


def _segment_triangle_distance_ref(a: np.ndarray, b: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Row-wise exact segment-triangle distance: 0 on a crossing, else edges/endpoints minimum."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    A, B, C = tris[..., 0, :], tris[..., 1, :], tris[..., 2, :]
    d = np.minimum(np.minimum(_segment_segment_distance_ref(a, b, A, B), _segment_segment_distance_ref(a, b, B, C)),
                   _segment_segment_distance_ref(a, b, C, A))
    d = np.minimum(d, np.minimum(_point_triangle_distance_ref(a, tris), _point_triangle_distance_ref(b, tris)))
    # crossing: endpoints on opposite sides of the plane, crossing point inside
    n = np.cross(B - A, C - A)
    sa = np.einsum("...i,...i->...", a - A, n)
    sb = np.einsum("...i,...i->...", b - A, n)
    den = sa - sb
    with np.errstate(divide="ignore", invalid="ignore"):
        t = sa / np.where(den != 0, den, 1.0)
    x = a + t[..., None] * (b - a)
    s1 = np.einsum("...i,...i->...", np.cross(B - A, x - A), n)
    s2 = np.einsum("...i,...i->...", np.cross(C - B, x - B), n)
    s3 = np.einsum("...i,...i->...", np.cross(A - C, x - C), n)
    cross = (sa * sb <= 0) & (den != 0) & (s1 >= 0) & (s2 >= 0) & (s3 >= 0)
    return np.where(cross, 0.0, d)


def _all_pairs(n_rows: int, n_tris: int, chunk: int = 1 << 20):
    step = max(1, chunk // max(n_tris, 1))
    for s in range(0, n_rows, step):
        yield s, min(n_rows, s + step)


def _points_mesh_distance_ref(points: np.ndarray, tris: np.ndarray, cap: float) -> np.ndarray:
    """Brute force over every triangle, capped at ``cap``."""
    points = np.asarray(points, np.float64).reshape(-1, 3)
    out = np.full(points.shape[0], cap, np.float64)
    if len(tris) == 0:
        return out
    for s, e in _all_pairs(len(points), len(tris)):
        d = _point_triangle_distance_ref(points[s:e, None, :], tris[None, :, :, :])
        out[s:e] = np.minimum(d.min(axis=1), cap)
    return out


def _segments_mesh_distance_ref(a: np.ndarray, b: np.ndarray, tris: np.ndarray, cap: float) -> np.ndarray:
    """Brute force over every triangle, capped at ``cap``."""
    a = np.asarray(a, np.float64).reshape(-1, 3)
    b = np.asarray(b, np.float64).reshape(-1, 3)
    out = np.full(a.shape[0], cap, np.float64)
    if len(tris) == 0:
        return out
    for s, e in _all_pairs(len(a), len(tris)):
        d = _segment_triangle_distance_ref(a[s:e, None, :], b[s:e, None, :], tris[None, :, :, :])
        out[s:e] = np.minimum(d.min(axis=1), cap)
    return out


def _segments_keep_clearance_ref(a: np.ndarray, b: np.ndarray, tris: np.ndarray, clearance: float) -> np.ndarray:
    return _segments_mesh_distance_ref(a, b, tris, np.inf) >= clearance


def _segments_first_hit_ref(a: np.ndarray, b: np.ndarray, skip: np.ndarray, tris: np.ndarray, eps: float):
    """Brute-force first hit: (tri (n,) int64, t (n,) float64, near_edge (n,) bool)."""
    a = np.asarray(a, np.float64).reshape(-1, 3)
    b = np.asarray(b, np.float64).reshape(-1, 3)
    n = len(a)
    tri = np.full(n, -1, np.int64)
    tt = np.full(n, np.inf)
    near = np.zeros(n, bool)
    if len(tris) == 0 or n == 0:
        return tri, tt, near
    for s, e in _all_pairs(n, len(tris)):
        m = e - s
        h, t, ne = _segment_triangle_intersect_ref(
            np.repeat(a[s:e], len(tris), 0), np.repeat(b[s:e], len(tris), 0), np.tile(tris, (m, 1, 1)), eps)
        h = h.reshape(m, -1)
        t = t.reshape(m, -1)
        ne = ne.reshape(m, -1)
        h[np.arange(m), :] &= np.arange(len(tris))[None, :] != np.asarray(skip[s:e])[:, None]
        t = np.where(h, t, np.inf)
        k = np.argmin(t, axis=1)  # first minimum -> lowest id among ties
        got = np.isfinite(t[np.arange(m), k])
        tri[s:e] = np.where(got, k, -1)
        tt[s:e] = np.where(got, t[np.arange(m), k], np.inf)
        near[s:e] = got & ne[np.arange(m), k]
    return tri, tt, near


def _segments_blocked_ref(a: np.ndarray, b: np.ndarray, skip: np.ndarray, tris: np.ndarray, eps: float) -> np.ndarray:
    return _segments_first_hit_ref(a, b, skip, tris, eps)[0] >= 0


def _visibility_candidates_ref(points: np.ndarray, centroids: np.ndarray, normals: np.ndarray, dist: float,
                               cos_min: float, double_sided: bool, sin_lo: float, sin_hi: float):
    """Brute force: (indptr (n + 1,) int64, faces (nnz,) int32)."""
    rows = []
    for p in np.asarray(points, np.float64).reshape(-1, 3):
        v = p[None, :] - centroids
        L = np.linalg.norm(v, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            cs = np.einsum("ij,ij->i", normals, v) / L
            s = -v[:, 2] / L
        if double_sided:
            cs = np.abs(cs)
        ok = (L > 0) & (L <= dist) & (cs >= cos_min) & (s >= sin_lo) & (s <= sin_hi)
        rows.append(np.flatnonzero(ok).astype(np.int32))
    indptr = np.zeros(len(rows) + 1, np.int64)
    indptr[1:] = np.cumsum([len(r) for r in rows])
    faces = np.concatenate(rows) if rows else np.zeros(0, np.int32)
    return indptr, faces.astype(np.int32)


def _visibility_candidate_counts_ref(points: np.ndarray, centroids: np.ndarray, normals: np.ndarray, dist: float,
                                     cos_min: float, double_sided: bool, sin_lo: float, sin_hi: float) -> np.ndarray:
    """Brute force: (n,) int64 row lengths of :func:`_visibility_candidates_ref`."""
    indptr, _ = _visibility_candidates_ref(points, centroids, normals, dist, cos_min, double_sided, sin_lo, sin_hi)
    return np.diff(indptr).astype(np.int64)


def _guard_rays_ref(points: np.ndarray, targets: np.ndarray, normals: np.ndarray, indptr: np.ndarray,
                    faces: np.ndarray, double_sided: bool, shift: np.ndarray, thick_m: float, tau_m: float,
                    cos_cap: float, point_flag: np.ndarray, face_flag: np.ndarray):
    """Vectorised twin of :func:`guard_rays` (pair arrays, not rows)."""
    n = points.shape[0]
    rows = np.repeat(np.arange(n), np.diff(indptr))
    j = np.asarray(faces[indptr[0]:indptr[n]], np.int64)
    d = targets[j] - points[rows]
    L = np.linalg.norm(d, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = d / L[:, None]
        cs = -np.einsum("ij,ij->i", normals[j], u)
    if double_sided:
        cs = np.abs(cs)
    bad = ~(L > 0)
    u[bad] = [0.0, 0.0, 1.0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = L - thick_m / cs - 2.0 * tau_m
    confirm = bad | point_flag[rows] | face_flag[j] | ~(cs >= cos_cap)
    confirm |= ~confirm & (t <= 0)
    tfar = np.where(confirm, 0.0, t).astype(np.float32)
    return (points[rows] - shift).astype(np.float32), u.astype(np.float32), tfar, confirm


def _guard_decide_ref(points: np.ndarray, targets: np.ndarray, indptr: np.ndarray, faces: np.ndarray,
                      tris: np.ndarray, prim: np.ndarray, piece_src: np.ndarray, prims_per_piece: int,
                      confirm: np.ndarray, eps: float, tail_ptr: np.ndarray, tail_ids: np.ndarray,
                      head_ptr: np.ndarray, head_ids: np.ndarray):
    """Twin of :func:`guard_decide` (signed-volume triangle test of :func:`_segment_triangle_intersect_ref`)."""
    n = points.shape[0]
    rows = np.repeat(np.arange(n), np.diff(indptr))
    j = np.asarray(faces[indptr[0]:indptr[n]], np.int64)
    prim = np.asarray(prim, np.int64)
    hit_any = prim >= 0
    src = np.where(hit_any, np.asarray(piece_src)[np.maximum(prim, 0) // prims_per_piece], -1)
    own = hit_any & (src == j)
    test = hit_any & ~own & ~confirm
    touched = np.zeros(len(j), bool)
    if test.any():
        touched[test] = _segment_triangle_intersect_ref(points[rows[test]], targets[j[test]], tris[src[test]], eps)[0]
    blocked = test & touched
    out = confirm | own | (test & ~touched)
    for k in np.flatnonzero(~hit_any & ~confirm):
        near = np.concatenate([tail_ids[tail_ptr[j[k]]:tail_ptr[j[k] + 1]],
                               head_ids[head_ptr[rows[k]]:head_ptr[rows[k] + 1]]]).astype(np.int64)
        near = near[near != j[k]]
        if near.size:
            hit = _segment_triangle_intersect_ref(np.repeat(points[rows[k]][None], near.size, 0),
                                                  np.repeat(targets[j[k]][None], near.size, 0), tris[near], eps)[0]
            blocked[k] = bool(hit.any())
    return blocked, out


def _triangles_within_ref(points: np.ndarray, skip: np.ndarray, tris: np.ndarray, radius: float) -> np.ndarray:
    """Brute force over every triangle: (n,) bool."""
    points = np.asarray(points, np.float64).reshape(-1, 3)
    out = np.zeros(len(points), bool)
    if len(tris) == 0:
        return out
    for s, e in _all_pairs(len(points), len(tris)):
        d = _point_triangle_distance_ref(points[s:e, None, :], tris[None, :, :, :])
        sk = np.asarray(skip[s:e], np.int64)
        has = sk >= 0
        d[np.flatnonzero(has), sk[has]] = np.inf
        out[s:e] = (d <= radius).any(axis=1)
    return out


def _triangles_within_csr_ref(points: np.ndarray, skip: np.ndarray, tris: np.ndarray, radius: float):
    """Brute force: (indptr (n + 1,) int64, ids (m,) int32)."""
    points = np.asarray(points, np.float64).reshape(-1, 3)
    rows = []
    for r in range(len(points)):
        d = _point_triangle_distance_ref(np.repeat(points[r][None], len(tris), 0), tris)
        ok = d <= radius
        if skip[r] >= 0:
            ok[skip[r]] = False
        rows.append(np.flatnonzero(ok))
    indptr = np.zeros(len(rows) + 1, np.int64)
    indptr[1:] = np.cumsum([len(x) for x in rows])
    ids = np.concatenate(rows).astype(np.int32) if rows else np.zeros(0, np.int32)
    return indptr, ids


def _merge_csr_rows_ref(indptr_a: np.ndarray, faces_a: np.ndarray, indptr_b: np.ndarray, faces_b: np.ndarray):
    rows = [np.union1d(faces_a[indptr_a[r]:indptr_a[r + 1]], faces_b[indptr_b[r]:indptr_b[r + 1]])
            for r in range(len(indptr_a) - 1)]
    indptr = np.zeros(len(rows) + 1, np.int64)
    indptr[1:] = np.cumsum([len(r) for r in rows])
    faces = np.concatenate(rows).astype(np.int32) if rows else np.zeros(0, np.int32)
    return indptr, faces


_ = numba  # numba is imported for its decorators; keep the module reference explicit
