"""Uniform remeshing of CAD-like triangle meshes (planar facets re-triangulated at one spacing).

CAD exports (the girder bridges of ``/work/shared/models``) describe each flat
face of the solid with a fan of long sliver triangles, up to 113 m long and
a few centimetres wide. Bisecting those slivers until their edges are short
keeps them slivers and multiplies their count. This module instead

1. groups edge-connected, coplanar faces into planar *facets*
   (:func:`planar_facets`, an angle and a distance tolerance);
2. samples every mesh edge on a facet boundary once, at ``ceil(L / spacing)``
   equal steps (:func:`sample_boundary_edges`), so the two facets on either
   side of an edge share exactly the same points and the result stays
   conforming (watertight where the input was);
3. fills each facet with a triangular lattice at the spacing, clipped to the
   facet and kept a fraction of the spacing away from its boundary, and
   triangulates boundary samples + lattice points with a constrained Delaunay
   triangulation (scipy's Delaunay, then missing boundary segments recovered
   by edge flips, then the triangles outside the facet removed by a flood
   fill that does not cross boundary segments);
4. splits facet-interior edges still longer than ``max_edge_m`` at their
   midpoints and re-triangulates (a fixed number of rounds).

Every new triangle lies inside one original facet, so the area is the same
(to rounding) and the winding follows the facet's (outward where the input
was). A facet narrower than the spacing gets no lattice point: its
boundary samples alone are triangulated, and the edges between two such
strips (the 1-3 deg facets of a faceted cylinder) are sampled more coarsely
so that the strip's triangles have about the target area (see
:func:`remesh_uniform` for the edge-length bounds).

No GPL code is used (Shewchuk's Triangle is not), only numpy and scipy.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
from numpy.typing import NDArray
from scipy.spatial import Delaunay, QhullError, cKDTree

from missionplan.errors import MeshError
from missionplan.arrays import readonly

__all__ = [
    "RemeshResult",
    "planar_facets",
    "sample_boundary_edges",
    "remesh_uniform",
    "LATTICE_FRACTION",
]

log = logging.getLogger(__name__)

#: lattice step as a fraction of ``max_edge_m``: a triangular lattice of step s has
#: faces of sqrt(3)/4 s^2; with s = 0.9 max_edge_m few edges near the boundary need a split
LATTICE_FRACTION = 0.9
#: lattice points closer than this fraction of the step to the facet boundary are dropped
_BOUNDARY_CLEARANCE = 0.45
#: a facet narrower than this fraction of the lattice step is a strip (a faceted cylinder's 1-3 deg facets)
_STRIP_WIDTH = 0.25
_DEFAULT_MAX_FACES = 3_000_000


@dataclass(frozen=True, slots=True)
class RemeshResult:
    """A uniformly remeshed surface.

    Attributes
    ----------
    vertices : (n, 3) float64, read-only
        Metres, same frame as the input.
    faces : (f, 3) int64, read-only
        Winding of the input facet each face lies in.
    face_facet : (f,) int64, read-only
        Index of the input planar facet each output face lies in.
    n_facets : int
        Planar facets found in the input.
    n_lattice_facets : int
        Facets that received interior lattice points (the others were
        triangulated from their boundary samples only: narrow facets).
    n_recovered_segments : int
        Boundary segments missing from the plain Delaunay triangulation and
        recovered by edge flips.
    n_split_edges : int
        Interior edges split at their midpoint because they were longer than
        ``max_edge_m``.
    n_fallback_facets : int
        Facets whose triangulation failed a check (area, orientation) and
        that were triangulated triangle by triangle instead (same boundary
        samples, so still conforming, but not uniform inside).
    lattice_step_m : float
        Step of the interior lattice.
    """

    vertices: NDArray[np.float64]
    faces: NDArray[np.int64]
    face_facet: NDArray[np.int64]
    n_facets: int
    n_lattice_facets: int
    n_recovered_segments: int
    n_split_edges: int
    n_fallback_facets: int
    lattice_step_m: float


# ---------------------------------------------------------------------------------------------
# facets


def _unique_edges(faces: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Unique undirected edges and, per face corner edge (k, k+1), its unique-edge index.

    Returns
    -------
    edges : (e, 2) int64, sorted pairs
    face_edge : (f, 3) int64, edge k of face i is (faces[i, k], faces[i, (k + 1) % 3])
    """
    directed = np.stack([faces, np.roll(faces, -1, axis=1)], axis=2).reshape(-1, 2)
    srt = np.sort(directed, axis=1)
    edges, inverse = np.unique(srt, axis=0, return_inverse=True)
    return edges.astype(np.int64), inverse.reshape(-1, 3).astype(np.int64)


def planar_facets(vertices: NDArray[np.float64], faces: NDArray[np.int64], *, angle_tol_deg: float = 0.01,
                  distance_tol_m: float = 1e-6) -> NDArray[np.int64]:
    """Label edge-connected coplanar faces with a common facet index.

    Two faces sharing an edge (as a pair of vertex indices; merge coincident
    vertices first) are in one facet when their normals differ by at most
    ``angle_tol_deg`` and each face's far vertex lies within
    ``distance_tol_m`` of the other's plane. The facet is the connected
    component of that relation; a face is alone when nothing qualifies.

    Parameters
    ----------
    vertices : (n, 3) float64
        Metres.
    faces : (f, 3) int64
    angle_tol_deg : float
        Largest normal difference, degrees (0.01 deg: a 100 m facet bends by
        at most 17 mm; faceted cylinders of CAD exports turn by 1-3 deg).
    distance_tol_m : float
        Largest off-plane distance of the neighbour's far vertex, metres.

    Returns
    -------
    (f,) int64
        Facet index per face, 0 .. k-1, numbered by first face.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    nf = len(f)
    if nf == 0:
        return np.zeros(0, dtype=np.int64)
    tri = v[f]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(cross, axis=1)
    normal = cross / np.where(norm > 0, norm, 1.0)[:, None]
    _, face_edge = _unique_edges(f)
    # faces per edge: pairs of faces sharing an edge (all pairs on non-manifold edges)
    fe = face_edge.reshape(-1)
    owner = np.repeat(np.arange(nf), 3)
    order = np.argsort(fe, kind="stable")
    fe_s, own_s = fe[order], owner[order]
    starts = np.flatnonzero(np.r_[True, fe_s[1:] != fe_s[:-1]])
    counts = np.diff(np.r_[starts, len(fe_s)])
    pa, pb = [], []
    for c in np.unique(counts):
        if c < 2:
            continue
        s = starts[counts == c]
        for i in range(c):
            for j in range(i + 1, c):
                pa.append(own_s[s + i])
                pb.append(own_s[s + j])
    if not pa:
        return np.arange(nf, dtype=np.int64)
    a = np.concatenate(pa)
    b = np.concatenate(pb)
    cos_tol = math.cos(math.radians(angle_tol_deg))
    same = np.einsum("ij,ij->i", normal[a], normal[b]) >= cos_tol
    # far vertices: distance of every vertex of b to a's plane and vice versa
    da = np.abs(np.einsum("ikj,ij->ik", tri[b] - tri[a][:, :1], normal[a])).max(axis=1)
    db = np.abs(np.einsum("ikj,ij->ik", tri[a] - tri[b][:, :1], normal[b])).max(axis=1)
    ok = same & (da <= distance_tol_m) & (db <= distance_tol_m) & (norm[a] > 0) & (norm[b] > 0)
    g = scipy.sparse.coo_matrix((np.ones(int(ok.sum())), (a[ok], b[ok])), shape=(nf, nf))
    _, labels = scipy.sparse.csgraph.connected_components(g, directed=False)
    # renumber by first face
    _, first = np.unique(labels, return_index=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first)] = np.arange(len(first))
    return rank[labels]


# ---------------------------------------------------------------------------------------------
# boundary samples


def sample_boundary_edges(vertices: NDArray[np.float64], edges: NDArray[np.int64],
                          step_m: float | NDArray[np.float64]) -> tuple[NDArray[np.float64], list[NDArray[np.int64]]]:
    """Points at equal steps of at most ``step_m`` along each edge, each edge sampled once.

    Parameters
    ----------
    vertices : (n, 3) float64
    edges : (e, 2) int64
        Vertex pairs (the direction decides the order of the samples).
    step_m : float or (e,) float64
        Largest step, metres, > 0 (one for all edges, or one per edge).

    Returns
    -------
    new_vertices : (m, 3) float64
        The inner samples of all edges, numbered from ``n`` on.
    chains : list of e (k_i + 1,) int64
        Vertex indices from ``edges[i, 0]`` to ``edges[i, 1]`` (k_i = ceil(L_i / step_m) >= 1 steps).
    """
    v = np.asarray(vertices, dtype=np.float64)
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    length = np.linalg.norm(v[e[:, 1]] - v[e[:, 0]], axis=1)
    steps = np.maximum(1, np.ceil(length / np.asarray(step_m, dtype=np.float64) - 1e-9)).astype(np.int64)
    inner = steps - 1
    offs = np.r_[0, np.cumsum(inner)]
    total = int(offs[-1])
    owner = np.repeat(np.arange(len(e)), inner)
    k = np.arange(total) - offs[owner] + 1
    t = (k / steps[owner])[:, None]
    new = (1.0 - t) * v[e[owner, 0]] + t * v[e[owner, 1]]
    n = len(v)
    chains = [np.r_[e[i, 0], n + np.arange(offs[i], offs[i + 1]), e[i, 1]].astype(np.int64) for i in range(len(e))]
    return new, chains


# ---------------------------------------------------------------------------------------------
# 2D constrained Delaunay (scipy Delaunay + Sloan's edge-flip recovery)


def _orient(a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64]) -> NDArray[np.float64]:
    """Twice the signed area of (a, b, c), rows of 2-vectors."""
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])


class _RecoveryFailed(Exception):
    pass


def _recover_segments(p: NDArray[np.float64], tris: NDArray[np.int64], missing: NDArray[np.int64],
                      scale: float) -> NDArray[np.int64]:
    """Insert the missing segments into a triangulation by edge flips (Sloan 1993).

    Parameters
    ----------
    p : (n, 2) float64
    tris : (t, 3) int64, counter-clockwise
    missing : (c, 2) int64
        Segments (vertex pairs) that are not edges of ``tris``.
    scale : float
        Length scale for the collinearity tolerance.

    Returns
    -------
    (t, 3) int64, counter-clockwise, containing every segment.

    Raises
    ------
    _RecoveryFailed
        A point lies on a segment, or the flips do not converge.
    """
    tris = [list(map(int, t)) for t in tris]
    edge_tri: dict[tuple[int, int], list[int]] = {}
    for ti, t in enumerate(tris):
        for k in range(3):
            u, w = t[k], t[(k + 1) % 3]
            edge_tri.setdefault((min(u, w), max(u, w)), []).append(ti)
    eps = 1e-12 * scale * scale

    def crosses(a: int, b: int, u: int, w: int) -> bool:
        if len({a, b, u, w}) < 4:
            return False
        o1 = _orient(p[a], p[b], p[u])
        o2 = _orient(p[a], p[b], p[w])
        o3 = _orient(p[u], p[w], p[a])
        o4 = _orient(p[u], p[w], p[b])
        return bool(o1 * o2 < 0 and o3 * o4 < 0)

    for a, b in missing:
        a, b = int(a), int(b)
        if (min(a, b), max(a, b)) in edge_tri:
            continue
        # a point lying on the segment makes it unrecoverable
        d = p[b] - p[a]
        ln2 = float(d @ d)
        rel = p - p[a]
        tpar = rel @ d / ln2
        off = rel[:, 0] * d[1] - rel[:, 1] * d[0]
        on = (np.abs(off) <= 1e-9 * ln2 + eps) & (tpar > 1e-9) & (tpar < 1 - 1e-9)
        if on.any():
            raise _RecoveryFailed("a point lies on a boundary segment")
        ek = np.array(list(edge_tri), dtype=np.int64)
        pu, pw = p[ek[:, 0]], p[ek[:, 1]]
        o1, o2 = _orient(p[a], p[b], pu), _orient(p[a], p[b], pw)
        o3, o4 = _orient(pu, pw, p[a]), _orient(pu, pw, p[b])
        hit = (o1 * o2 < 0) & (o3 * o4 < 0) & (ek[:, 0] != a) & (ek[:, 1] != a) & (ek[:, 0] != b) & (ek[:, 1] != b)
        queue = deque((int(x), int(y)) for x, y in ek[hit])
        guard = 0
        while queue:
            guard += 1
            if guard > 50 * (len(tris) + 10):
                raise _RecoveryFailed("edge flips did not converge")
            u, w = queue.popleft()
            owners = edge_tri.get((u, w))
            if owners is None or len(owners) != 2:
                raise _RecoveryFailed("crossing edge is not interior")
            t1, t2 = owners
            pv = next(x for x in tris[t1] if x != u and x != w)
            qv = next(x for x in tris[t2] if x != u and x != w)
            # strictly convex quad: the new diagonal pv-qv crosses u-w
            o_u = _orient(p[pv], p[qv], p[u])
            o_w = _orient(p[pv], p[qv], p[w])
            if not (o_u * o_w < 0 and abs(o_u) > eps and abs(o_w) > eps):
                queue.append((u, w))
                continue
            # flip: t1, t2 become (pv, u, qv) and (qv, w, pv), each made counter-clockwise
            for tt in (t1, t2):
                for k in range(3):
                    x, y = tris[tt][k], tris[tt][(k + 1) % 3]
                    lst = edge_tri[(min(x, y), max(x, y))]
                    lst.remove(tt)
                    if not lst:
                        del edge_tri[(min(x, y), max(x, y))]
            n1 = [pv, u, qv] if _orient(p[pv], p[u], p[qv]) > 0 else [pv, qv, u]
            n2 = [qv, w, pv] if _orient(p[qv], p[w], p[pv]) > 0 else [qv, pv, w]
            tris[t1], tris[t2] = n1, n2
            for tt in (t1, t2):
                for k in range(3):
                    x, y = tris[tt][k], tris[tt][(k + 1) % 3]
                    edge_tri.setdefault((min(x, y), max(x, y)), []).append(tt)
            e_new = (min(pv, qv), max(pv, qv))
            if crosses(a, b, e_new[0], e_new[1]):
                queue.append(e_new)
        if (min(a, b), max(a, b)) not in edge_tri:
            raise _RecoveryFailed("segment still missing after flips")
    return np.asarray(tris, dtype=np.int64).reshape(-1, 3)


def _constrained_triangulation(p: NDArray[np.float64], seg: NDArray[np.int64], scale: float
                               ) -> tuple[NDArray[np.int64], int]:
    """Triangles of the region to the left of the directed segments.

    Parameters
    ----------
    p : (n, 2) float64
        Points; every one must be used (distinct points).
    seg : (c, 2) int64
        Directed boundary segments, region on their left (outer loops
        counter-clockwise, holes clockwise).
    scale : float
        Length scale of the region (tolerances).

    Returns
    -------
    tris : (t, 3) int64
        Counter-clockwise triangles inside the region.
    n_recovered : int
        Segments that needed edge flips.

    Raises
    ------
    _RecoveryFailed
    """
    # four far points around the region keep the boundary off the convex hull, where the
    # (rounded, nearly) collinear samples of a straight edge would give flat triangles
    lo, hi = p.min(axis=0), p.max(axis=0)
    c, r = 0.5 * (lo + hi), 4.0 * float((hi - lo).max()) + 1.0
    far = c + r * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    try:
        dt = Delaunay(np.vstack([p, far]))
    except QhullError as exc:
        raise _RecoveryFailed(f"qhull: {exc}") from exc
    if len(dt.coplanar):
        raise _RecoveryFailed("qhull dropped points")
    p = np.vstack([p, far])
    tris = dt.simplices.astype(np.int64)
    cw = _orient(p[tris[:, 0]], p[tris[:, 1]], p[tris[:, 2]]) < 0
    tris[cw] = tris[cw][:, ::-1]
    nv = len(p)
    ekey = np.sort(np.stack([tris, np.roll(tris, -1, axis=1)], axis=2).reshape(-1, 2), axis=1)
    have = np.unique(ekey[:, 0] * nv + ekey[:, 1])
    sk = np.sort(seg, axis=1)
    skey = sk[:, 0] * nv + sk[:, 1]
    pos = np.clip(np.searchsorted(have, skey), 0, len(have) - 1)
    missing = have[pos] != skey
    n_rec = int(missing.sum())
    if n_rec:
        tris = _recover_segments(p, tris, seg[missing], scale)
    # flood fill: dual graph over edges that are not segments; a component is inside when it holds
    # the triangle to the left of a directed segment
    nt = len(tris)
    half = np.stack([tris, np.roll(tris, -1, axis=1)], axis=2).reshape(-1, 2)
    hkey = half[:, 0] * nv + half[:, 1]
    tri_of = np.repeat(np.arange(nt), 3)
    ukey = np.minimum(half[:, 0], half[:, 1]) * nv + np.maximum(half[:, 0], half[:, 1])
    is_seg = np.isin(ukey, skey)
    order = np.argsort(ukey, kind="stable")
    us = ukey[order]
    pair = np.flatnonzero(us[1:] == us[:-1])
    ta, tb = tri_of[order[pair]], tri_of[order[pair + 1]]
    free = ~is_seg[order[pair]]
    g = scipy.sparse.coo_matrix((np.ones(int(free.sum())), (ta[free], tb[free])), shape=(nt, nt))
    _, comp = scipy.sparse.csgraph.connected_components(g, directed=False)
    dkey = seg[:, 0] * nv + seg[:, 1]
    hs = np.argsort(hkey)
    loc = np.clip(np.searchsorted(hkey[hs], dkey), 0, nt * 3 - 1)
    found = hkey[hs][loc] == dkey
    if not found.all():
        raise _RecoveryFailed("a boundary segment has no triangle on its left (wrong orientation)")
    inside_comp = np.zeros(comp.max() + 1, dtype=bool)
    inside_comp[comp[tri_of[hs[loc]]]] = True
    # the right side of each segment must be outside
    rkey = seg[:, 1] * nv + seg[:, 0]
    loc_r = np.clip(np.searchsorted(hkey[hs], rkey), 0, nt * 3 - 1)
    found_r = hkey[hs][loc_r] == rkey
    if np.any(inside_comp[comp[tri_of[hs[loc_r[found_r]]]]]):
        raise _RecoveryFailed("a region is both inside and outside (self-overlapping facet)")
    out = tris[inside_comp[comp]]
    if out.size and out.max() >= len(p) - 4:
        raise _RecoveryFailed("the region is not closed")
    return out, n_rec


# ---------------------------------------------------------------------------------------------
# lattice


def _lattice_in_triangles(tri2: NDArray[np.float64], step: float, origin: NDArray[np.float64]
                          ) -> NDArray[np.float64]:
    """Points of a triangular lattice (rows ``step * sqrt(3)/2`` apart) inside the union of triangles.

    Parameters
    ----------
    tri2 : (t, 3, 2) float64
    step : float
    origin : (2,) float64

    Returns
    -------
    (m, 2) float64, distinct lattice points.
    """
    dy = step * math.sqrt(3.0) / 2.0
    y = tri2[:, :, 1] - origin[1]
    j0 = np.ceil(y.min(axis=1) / dy).astype(np.int64)
    j1 = np.floor(y.max(axis=1) / dy).astype(np.int64)
    nrow = np.maximum(0, j1 - j0 + 1)
    if nrow.sum() == 0:
        return np.zeros((0, 2))
    ti = np.repeat(np.arange(len(tri2)), nrow)
    j = j0[ti] + (np.arange(int(nrow.sum())) - np.repeat(np.cumsum(nrow) - nrow, nrow))
    yr = j * dy
    t = tri2[ti] - origin
    lo = np.full(len(ti), np.inf)
    hi = np.full(len(ti), -np.inf)
    for k in range(3):
        a, b = t[:, k], t[:, (k + 1) % 3]
        ylo, yhi = np.minimum(a[:, 1], b[:, 1]), np.maximum(a[:, 1], b[:, 1])
        hit = (yr >= ylo) & (yr <= yhi)
        den = b[:, 1] - a[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(np.abs(den) > 0, a[:, 0] + (yr - a[:, 1]) * (b[:, 0] - a[:, 0]) / den, a[:, 0])
        flat = hit & (np.abs(den) == 0)
        xa = np.where(flat, np.minimum(a[:, 0], b[:, 0]), x)
        xb = np.where(flat, np.maximum(a[:, 0], b[:, 0]), x)
        lo = np.where(hit, np.minimum(lo, xa), lo)
        hi = np.where(hit, np.maximum(hi, xb), hi)
    shift = (j % 2) * 0.5 * step
    i0 = np.ceil((lo - shift) / step).astype(np.int64)
    i1 = np.floor((hi - shift) / step).astype(np.int64)
    ok = np.isfinite(lo) & (i1 >= i0)
    ncol = np.where(ok, i1 - i0 + 1, 0)
    if ncol.sum() == 0:
        return np.zeros((0, 2))
    r = np.repeat(np.arange(len(ti)), ncol)
    i = i0[r] + (np.arange(int(ncol.sum())) - np.repeat(np.cumsum(ncol) - ncol, ncol))
    ij = np.unique(np.column_stack([i, j[r]]), axis=0)
    x = ij[:, 0] * step + (ij[:, 1] % 2) * 0.5 * step
    return np.column_stack([x, ij[:, 1] * dy]) + origin


# ---------------------------------------------------------------------------------------------
# the remesher


def _frame(normal: NDArray[np.float64]) -> NDArray[np.float64]:
    """(2, 3) float64 orthonormal in-plane axes e1, e2 with e1 x e2 = normal."""
    k = int(np.argmin(np.abs(normal)))
    a = np.zeros(3)
    a[k] = 1.0
    e1 = np.cross(normal, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    return np.stack([e1, e2])


def _tri_area(v: NDArray[np.float64], f: NDArray[np.int64]) -> NDArray[np.float64]:
    t = v[f]
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)


def remesh_uniform(vertices: NDArray[np.float64], faces: NDArray[np.int64], max_edge_m: float, *,
                   angle_tol_deg: float = 0.01, distance_tol_m: float | None = None,
                   max_strip_edge_m: float | None = None, max_faces: int = _DEFAULT_MAX_FACES,
                   split_rounds: int = 2, progress: Callable[[float], None] | None = None) -> RemeshResult:
    """Re-triangulate every planar facet with near-uniform triangles of edges about ``max_edge_m``.

    Boundaries of facets are sampled at the lattice step
    ``LATTICE_FRACTION * max_edge_m`` and interiors get a triangular lattice
    of that step: interior faces are near-equilateral, of
    ``sqrt(3)/4 * (0.9 max_edge_m)**2`` (0.126 m2 at 0.6 m). See the module
    docstring for the method.

    Edge-length guarantee (measured on the girder bridges at 0.6 m: after two
    split rounds, about 0.3% of the edges of wide facets exceed
    ``max_edge_m``, by at most 4%):

    - facets at least a lattice step wide: inner edges longer than
      ``max_edge_m`` are split at their midpoint and the facet is
      re-triangulated, ``split_rounds`` times; a split point can make a new
      slightly long edge, so a few edges stay up to ~5% over;
    - narrow facets (width ``2 area / perimeter`` below the step) keep their
      boundary samples only; an edge all of whose facets are strips (width
      below a quarter of the step, e.g. the 1-3 deg facets of a faceted
      cylinder) is sampled so that the strip's
      triangles have about the lattice face area, but at least at the step
      and at most at ``max_strip_edge_m``: strips of triangles up to
      ``max_strip_edge_m`` long instead of a blow-up of slivers. Pass
      ``max_strip_edge_m = max_edge_m`` for the plain edge bound (about 3x
      more faces on the bridges' piers).

    Parameters
    ----------
    vertices : (n, 3) float64
        Metres. Coincident vertices must already be merged (faces connect by
        vertex index).
    faces : (f, 3) int64
        Zero-area faces are dropped.
    max_edge_m : float
        Target longest edge, metres, > 0.
    angle_tol_deg, distance_tol_m : float
        Coplanarity tolerances of :func:`planar_facets`; the distance
        default is ``1e-9`` times the largest extent (at least 1e-9 m).
    max_strip_edge_m : float or None
        Longest edge along narrow strips, metres; None: ``4 * max_edge_m``.
    max_faces : int
        Refuse (MeshError) when the output would exceed this.
    split_rounds : int
        Rounds of midpoint splits of long inner edges, >= 0.
    progress : callable(fraction), optional
        Called before each facet is re-triangulated (the share of the area
        done) and once at the end (1). It decides nothing.

    Returns
    -------
    RemeshResult
        Same area as the input (to rounding), every face inside one input
        facet with its winding; conforming where the input was (shared edges
        are sampled once), so watertight in gives watertight out.

    Raises
    ------
    MeshError
        The output would exceed ``max_faces``.
    ValueError
        ``max_edge_m`` is not a finite number > 0, or ``split_rounds`` < 0.
    """
    if not (isinstance(max_edge_m, (int, float, np.number)) and max_edge_m > 0 and math.isfinite(max_edge_m)):
        raise ValueError(f"max_edge_m must be a finite number > 0, got {max_edge_m!r}")
    if split_rounds < 0:
        raise ValueError(f"split_rounds must be >= 0, got {split_rounds!r}")
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    step = LATTICE_FRACTION * float(max_edge_m)
    if len(f) == 0:
        return RemeshResult(readonly(v.copy()), readonly(f.copy()), readonly(np.zeros(0, np.int64)), 0, 0, 0, 0, 0,
                            step)
    ext = float(np.ptp(v, axis=0).max()) if len(v) else 1.0
    dtol = distance_tol_m if distance_tol_m is not None else max(1e-9, 1e-9 * ext)
    labels = planar_facets(v, f, angle_tol_deg=angle_tol_deg, distance_tol_m=dtol)
    nfac = int(labels.max()) + 1
    area_f = _tri_area(v, f)
    fac_area = np.bincount(labels, weights=area_f, minlength=nfac)
    est = int(np.ceil(fac_area.sum() / (math.sqrt(3) / 4 * step * step)))
    if est > max_faces:
        raise MeshError(
            f"remeshing to remesh_max_edge_m = {max_edge_m:g} m would give about {est} faces (> {max_faces}); "
            "use a larger remesh_max_edge_m"
        )
    edges, face_edge = _unique_edges(f)
    # boundary edges: used by faces of more than one facet, or by one face only
    fe = face_edge.reshape(-1)
    lab3 = np.repeat(labels, 3)
    uses = np.bincount(fe, minlength=len(edges))
    first_lab = np.full(len(edges), -1, dtype=np.int64)
    first_lab[fe[::-1]] = lab3[::-1]
    mixed = np.zeros(len(edges), dtype=bool)
    np.logical_or.at(mixed, fe, lab3 != first_lab[fe])
    # an edge used once, more than twice, or by faces of two facets is on a facet boundary
    boundary = (uses != 2) | mixed
    bidx = np.flatnonzero(boundary)
    # facet width ~ 2 area / perimeter; an edge whose facets are all strips (narrower than a quarter
    # of the lattice step: the 1-3 deg facets of a faceted cylinder) is sampled for faces of the lattice's area, up to
    # max_strip_edge_m, instead of at the step: strips of triangles, not a blow-up of slivers
    elen = np.linalg.norm(v[edges[:, 1]] - v[edges[:, 0]], axis=1)
    perim = np.bincount(lab3[boundary[fe]], weights=elen[fe[boundary[fe]]], minlength=nfac)
    width = 2.0 * fac_area / np.maximum(perim, 1e-300)
    w_edge = np.zeros(len(edges))
    np.maximum.at(w_edge, fe, width[lab3])
    face_area_target = math.sqrt(3.0) / 4.0 * step * step
    strip_cap = 4.0 * float(max_edge_m) if max_strip_edge_m is None else float(max_strip_edge_m)
    edge_step = np.where(w_edge < _STRIP_WIDTH * step, np.clip(2.0 * face_area_target / np.maximum(w_edge, 1e-300), step,
                                                max(step, strip_cap)), step)
    samples, chains_b = sample_boundary_edges(v, edges[bidx], edge_step[bidx])
    chain_of = dict(zip(bidx.tolist(), chains_b))
    vbase = np.concatenate([v, samples])  # every boundary point; interior points follow per facet
    interior: list[NDArray[np.float64]] = []
    n_v = len(vbase)

    # normals per facet (area weighted)
    tri = v[f]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fac_n = np.zeros((nfac, 3))
    np.add.at(fac_n, labels, cross)
    fac_n /= np.maximum(np.linalg.norm(fac_n, axis=1), 1e-300)[:, None]

    order = np.argsort(labels, kind="stable")
    starts = np.r_[0, np.flatnonzero(np.diff(labels[order])) + 1, len(order)]
    out_faces: list[NDArray[np.int64]] = []
    out_fac: list[NDArray[np.int64]] = []
    n_lat = n_rec = n_split = n_fb = 0
    n_out = 0
    area_done, area_all = 0.0, float(fac_area.sum())

    def face_chain(fi: int, kk: int) -> NDArray[np.int64]:
        e = int(face_edge[fi, kk])
        a = int(f[fi, kk])
        if not boundary[e]:
            return np.array([a, int(f[fi, (kk + 1) % 3])], dtype=np.int64)
        ch = chain_of[e]
        return ch if ch[0] == a else ch[::-1]

    for k in range(nfac):
        if progress is not None:   # the share of the area done before this facet
            progress(min(area_done / area_all, 1.0) if area_all > 0 else k / nfac)
            area_done += float(fac_area[k])
        fk = order[starts[k]:starts[k + 1]]
        bmask = boundary[face_edge[fk]]
        # directed boundary segments, in the winding of the facet's faces (region on the left)
        segs = [face_chain(int(fk[i]), int(kk)) for i, kk in zip(*np.nonzero(bmask))]
        if len(fk) == 1 and all(len(c) == 2 for c in segs):  # a lone face with short edges: keep it
            out_faces.append(f[fk])
            out_fac.append(np.array([k], dtype=np.int64))
            n_out += 1
            continue
        seg = np.concatenate([np.column_stack([c[:-1], c[1:]]) for c in segs])
        gids = np.unique(seg)
        vb = vbase[gids]
        ax = _frame(fac_n[k])
        o3 = vb[0]
        pb = (vb - o3) @ ax.T
        loc = np.searchsorted(gids, seg)

        def seg_key_sorted(n: int, loc: NDArray[np.int64] = loc) -> NDArray[np.int64]:
            lo_, hi_ = np.minimum(loc[:, 0], loc[:, 1]), np.maximum(loc[:, 0], loc[:, 1])
            return lo_ * n + hi_
        scale = float(np.ptp(pb, axis=0).max()) or 1.0
        tri2 = (v[f[fk]] - o3) @ ax.T  # (t, 3, 2)
        lat = _lattice_in_triangles(tri2, step, pb.min(axis=0))
        if len(lat):
            # clearance from the boundary, measured to a densified copy of the segments
            a, b = pb[loc[:, 0]], pb[loc[:, 1]]
            ln = np.linalg.norm(b - a, axis=1)
            nsub = np.maximum(1, np.ceil(ln / (0.1 * step))).astype(np.int64)
            rr = np.repeat(np.arange(len(a)), nsub)
            tt = (np.arange(int(nsub.sum())) - np.repeat(np.cumsum(nsub) - nsub, nsub)) / nsub[rr]
            dense = a[rr] + tt[:, None] * (b[rr] - a[rr])
            dist, _ = cKDTree(dense).query(lat, k=1)
            lat = lat[dist >= _BOUNDARY_CLEARANCE * step]
        n_lat += bool(len(lat))
        extra = lat if len(lat) else np.zeros((0, 2))
        ok = False
        for _round in range(split_rounds + 1):
            p = np.vstack([pb, extra])
            try:
                tris_l, rec = _constrained_triangulation(p, loc, scale)
            except _RecoveryFailed as exc:
                log.debug("facet %d: %s; triangulating its faces one by one", k, exc)
                break
            e2 = np.unique(np.sort(np.stack([tris_l, np.roll(tris_l, -1, axis=1)], axis=2).reshape(-1, 2), axis=1),
                           axis=0)
            long = np.linalg.norm(p[e2[:, 1]] - p[e2[:, 0]], axis=1) > max_edge_m
            if width[k] < step:  # a narrow facet keeps its boundary samples only
                long[:] = False
            elif long.any():  # only inner edges are split (boundary points are shared with the neighbours)
                both = (e2[:, 0] < len(pb)) & (e2[:, 1] < len(pb))
                long &= ~(both & np.isin(e2[:, 0] * len(p) + e2[:, 1], seg_key_sorted(len(p))))
            if not long.any() or _round == split_rounds:
                ok = True
                n_rec += rec
                break
            mids = 0.5 * (p[e2[long, 0]] + p[e2[long, 1]])
            n_split += len(mids)
            extra = np.vstack([extra, mids])
        else:
            log.debug("facet %d: edges still longer than %g m after %d rounds of splits", k, max_edge_m, split_rounds)
        if ok:
            p3 = o3 + extra @ ax
            p3 += (float(fac_n[k] @ o3) - p3 @ fac_n[k])[:, None] * fac_n[k]  # exactly onto the facet plane
            gmap = np.r_[gids, n_v + np.arange(len(extra))]
            newf = gmap[tris_l]
            a_new = _tri_area(np.concatenate([vb, p3]), tris_l).sum()
            if abs(a_new - fac_area[k]) > 1e-9 * fac_area[k] + 1e-15 * ext * ext:
                log.debug("facet %d: area %.12g -> %.12g; triangulating its faces one by one", k, fac_area[k], a_new)
                ok = False
        if ok:
            interior.append(p3)
            n_v += len(p3)
            out_faces.append(newf)
            out_fac.append(np.full(len(newf), k, dtype=np.int64))
            n_out += len(newf)
        else:
            n_fb += 1
            for fi in fk:  # each original face with the samples of its own edges (conforming, not uniform)
                cyc = np.concatenate([face_chain(int(fi), kk)[:-1] for kk in range(3)])
                sg = np.column_stack([cyc, np.roll(cyc, -1)])
                gi = np.unique(cyc)
                q = (vbase[gi] - vbase[gi[0]]) @ _frame(cross[fi] / np.linalg.norm(cross[fi])).T
                try:
                    tl, _ = _constrained_triangulation(q, np.searchsorted(gi, sg), float(np.ptp(q, axis=0).max()))
                    nf_ = gi[tl]
                except _RecoveryFailed:
                    # fan from the first corner, dropping the flat triangles along its two edges: leaves
                    # T-junctions on those edges (logged)
                    nf_ = np.column_stack([np.full(len(cyc) - 2, cyc[0]), cyc[1:-1], cyc[2:]])
                    nf_ = nf_[_tri_area(vbase, nf_) > 0]
                    log.warning("facet %d face %d: constrained triangulation failed; fan used", k, fi)
                out_faces.append(nf_)
                out_fac.append(np.full(len(nf_), k, dtype=np.int64))
                n_out += len(nf_)
        if n_out > max_faces:
            raise MeshError(
                f"remeshing to remesh_max_edge_m = {max_edge_m:g} m exceeded {max_faces} faces; "
                "use a larger remesh_max_edge_m"
            )
    if progress is not None:
        progress(1.0)
    V = np.concatenate([vbase] + interior)
    F = np.concatenate(out_faces).astype(np.int64)
    FF = np.concatenate(out_fac).astype(np.int64)
    used = np.zeros(len(V), dtype=bool)
    used[F] = True
    remap = np.cumsum(used) - 1
    V = V[used]
    F = remap[F]
    log.info("uniform remesh at %.3g m: %d faces in %d facets -> %d faces (%d facets with lattice, %d recovered "
             "segments, %d split edges, %d fallback facets)", max_edge_m, len(f), nfac, len(F), n_lat, n_rec,
             n_split, n_fb)
    return RemeshResult(readonly(V), readonly(F), readonly(FF), nfac, n_lat, n_rec, n_split, n_fb, step)
