"""Uniform spatial hashes of triangles and points, and the inside-a-mesh test.

A :class:`SpatialHash` is a regular grid of cubic cells over a box. Each item
(a triangle or a point) is listed in every cell that its axis-aligned
bounding box, grown by ``radius_m``, touches; the lists are stored as CSR
(``cell_start`` int64, ``cell_items`` int32). The first and last cell on each
axis stand for everything beyond the box too (items outside are clamped into
them), so every query is exact wherever it lies: the kernels in
:mod:`missionplan._kernels.geometry` grow a box of cells until nothing
outside it can be nearer than what was found.

Choosing ``radius_m`` at least the largest distance a caller asks about
(the safety distance plus half a grid edge, for the viewpoint space) makes
those queries finish after the first box of cells.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import trimesh
from numpy.typing import NDArray

from missionplan.errors import MeshError
from missionplan.arrays import readonly

__all__ = ["SpatialHash", "build_triangle_hash", "build_point_hash", "SolidTester"]

logger = logging.getLogger(__name__)

#: Upper bound on the number of cells of one hash; coarser cells are used beyond it.
MAX_CELLS = 30_000_000
_CHUNK_ENTRIES = 4_000_000


@dataclass(frozen=True, eq=False)
class SpatialHash:
    """CSR cell -> item lists of a uniform grid (read-only arrays).

    Attributes
    ----------
    origin_m : (3,) float64
        Lower corner of cell (0, 0, 0), metres.
    cell_m : float
        Cell edge, metres.
    dims : (3,) int64
        Number of cells per axis (nx, ny, nz); cell (i, j, k) has id ``(i*ny + j)*nz + k``.
    cell_start : (nx*ny*nz + 1,) int64
        Items of cell c are ``cell_items[cell_start[c]:cell_start[c + 1]]``.
    cell_items : (m,) int32
        Item ids, ascending within each cell.
    radius_m : float
        Growth of each item's box before it was listed, metres.
    n_items : int
        Number of items hashed.
    """

    origin_m: NDArray[np.float64]
    cell_m: float
    dims: NDArray[np.int64]
    cell_start: NDArray[np.int64]
    cell_items: NDArray[np.int32]
    radius_m: float
    n_items: int

    def kernel_args(self) -> tuple:
        """Arguments in the order the kernels take them: origin, cell, dims, cell_start, cell_items."""
        return (self.origin_m, float(self.cell_m), self.dims, self.cell_start, self.cell_items)


def _hash_boxes(lo: NDArray[np.float64], hi: NDArray[np.float64], cell_m: float, radius_m: float,
                bounds_m: NDArray[np.float64] | None) -> SpatialHash:
    n = lo.shape[0]
    if not np.isfinite(cell_m) or cell_m <= 0:
        raise ValueError(f"cell_m must be finite and > 0, got {cell_m}")
    if bounds_m is None:
        if n == 0:
            bounds_m = np.zeros((2, 3))
        else:
            bounds_m = np.stack([lo.min(axis=0) - radius_m, hi.max(axis=0) + radius_m])
    bounds_m = np.asarray(bounds_m, np.float64)
    origin = bounds_m[0].copy()
    extent = np.maximum(bounds_m[1] - bounds_m[0], 0.0)
    dims = np.maximum(np.ceil(extent / cell_m).astype(np.int64), 1)
    while int(np.prod(dims)) > MAX_CELLS:
        cell_m *= 1.5
        dims = np.maximum(np.ceil(extent / cell_m).astype(np.int64), 1)
    ncell = int(np.prod(dims))
    if n == 0:
        return SpatialHash(readonly(origin), float(cell_m), readonly(dims), readonly(np.zeros(ncell + 1, np.int64)),
                           readonly(np.zeros(0, np.int32)), float(radius_m), 0)
    c0 = np.clip(np.floor((lo - radius_m - origin) / cell_m), 0, dims - 1).astype(np.int64)
    c1 = np.clip(np.floor((hi + radius_m - origin) / cell_m), 0, dims - 1).astype(np.int64)
    span = c1 - c0 + 1
    count = span[:, 0] * span[:, 1] * span[:, 2]
    # two passes over chunks of items (counting sort), so that the temporaries
    # stay small even when the hash holds ~10^8 entries
    csum = np.cumsum(count)
    chunks = [0]
    while chunks[-1] < n:
        nxt = int(np.searchsorted(csum, (csum[chunks[-1] - 1] if chunks[-1] else 0) + _CHUNK_ENTRIES, side="right"))
        chunks.append(min(max(nxt, chunks[-1] + 1), n))

    def cells_of(s: int, e: int) -> tuple[NDArray[np.int64], NDArray[np.int32]]:
        cnt = count[s:e]
        total = int(cnt.sum())
        item = np.repeat(np.arange(s, e, dtype=np.int32), cnt)
        local = np.arange(total, dtype=np.int64) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        sp = span[s:e]
        syz = np.repeat(sp[:, 1] * sp[:, 2], cnt)
        sz = np.repeat(sp[:, 2], cnt)
        ii = np.repeat(c0[s:e, 0], cnt) + local // syz
        jj = np.repeat(c0[s:e, 1], cnt) + (local // sz) % np.repeat(sp[:, 1], cnt)
        kk = np.repeat(c0[s:e, 2], cnt) + local % sz
        return (ii * dims[1] + jj) * dims[2] + kk, item

    per_cell = np.zeros(ncell, np.int64)
    for s, e in zip(chunks[:-1], chunks[1:]):
        cell, _item = cells_of(s, e)
        per_cell += np.bincount(cell, minlength=ncell)
    start = np.zeros(ncell + 1, np.int64)
    np.cumsum(per_cell, out=start[1:])
    items = np.empty(int(start[-1]), np.int32)
    fill = start[:-1].copy()
    for s, e in zip(chunks[:-1], chunks[1:]):
        cell, item = cells_of(s, e)
        order = np.argsort(cell, kind="stable")  # stable: item ids stay ascending within a cell
        cell, item = cell[order], item[order]
        first = np.flatnonzero(np.r_[True, cell[1:] != cell[:-1]])
        rank = np.arange(cell.size) - np.repeat(first, np.diff(np.r_[first, cell.size]))
        items[fill[cell] + rank] = item
        fill += np.bincount(cell, minlength=ncell)
    return SpatialHash(readonly(origin), float(cell_m), readonly(dims), readonly(start), readonly(items),
                       float(radius_m), n)


def build_triangle_hash(tris_m: NDArray[np.float64], cell_m: float, radius_m: float = 0.0,
                        bounds_m: NDArray[np.float64] | None = None) -> SpatialHash:
    """Hash triangles by their bounding boxes grown by ``radius_m``.

    Parameters
    ----------
    tris_m : (t, 3, 3) float64
        Triangles, metres.
    cell_m : float
        Cell edge, metres (about the grid interval works well).
    radius_m : float
        Growth of each box: distance queries up to this finish in one box of cells.
        Use a tiny positive value for ray walks, so touching lines are never missed.
    bounds_m : (2, 3) float64, optional
        Box the cells cover (items outside are clamped into the border cells).
        Default: the union of the grown boxes.
    """
    tris_m = np.asarray(tris_m, np.float64).reshape(-1, 3, 3)
    return _hash_boxes(tris_m.min(axis=1), tris_m.max(axis=1), cell_m, radius_m, bounds_m)


def build_point_hash(points_m: NDArray[np.float64], cell_m: float,
                     bounds_m: NDArray[np.float64] | None = None) -> SpatialHash:
    """Hash points, each into exactly one cell (radius 0). ``points_m (n, 3) float64``."""
    points_m = np.asarray(points_m, np.float64).reshape(-1, 3)
    return _hash_boxes(points_m, points_m, cell_m, 0.0, bounds_m)


#: Directions of the parity rays (all point upwards, so the ground plane, an
#: open sheet below every viewpoint, is never crossed).
_PARITY_DIRECTIONS = np.array([
    [0.2718281828, 0.1414213562, 1.0],
    [-0.3162277660, 0.2236067977, 1.0],
    [0.1732050807, -0.3605551275, 1.0],
])
_PARITY_DIRECTIONS /= np.linalg.norm(_PARITY_DIRECTIONS, axis=1, keepdims=True)


class SolidTester:
    """Inside test against the closed parts of a set of meshes.

    Each mesh is split into connected parts. A watertight part with positive
    volume is tested by ``trimesh``'s ``contains`` (ray parity, re-cast on
    ambiguous hits; embree when installed). A part that is not watertight is
    an assembly whose inside is not well defined (game and simulator
    assets): it counts as containing a point when the parity of crossings is
    odd for at least two of three fixed upward rays (majority vote). Open
    sheets (the ground plane) cross no upward ray from above them and so
    contain nothing above them. This is a heuristic for non-watertight
    input, documented as such; the clearance test stays exact.

    Parameters
    ----------
    meshes : sequence of trimesh.Trimesh
        Meshes whose parts are tested (target and obstacles).
    """

    def __init__(self, meshes: list[trimesh.Trimesh]) -> None:
        self._parts: list[tuple[trimesh.Trimesh, bool, NDArray[np.float64]]] = []
        for mesh in meshes:
            if mesh is None or len(mesh.faces) == 0:
                continue
            try:
                parts = mesh.split(only_watertight=False, repair=False)
            except Exception as exc:  # trimesh raises assorted errors on broken graphs
                raise MeshError(f"cannot split a mesh into connected parts: {exc}") from exc
            for part in parts:
                if len(part.faces) < 3:
                    continue
                watertight = bool(part.is_watertight)
                if watertight and part.volume < 0:
                    part = part.copy()
                    part.invert()
                self._parts.append((part, watertight, np.asarray(part.bounds, np.float64)))

    @property
    def n_parts(self) -> int:
        """Number of connected parts tested."""
        return len(self._parts)

    def contains(self, points_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(n,) bool: inside some closed part (see the class notes). ``points_m (n, 3) float64``."""
        points_m = np.asarray(points_m, np.float64).reshape(-1, 3)
        inside = np.zeros(points_m.shape[0], bool)
        for part, watertight, bounds in self._parts:
            sel = np.flatnonzero(~inside & np.all(points_m >= bounds[0], axis=1) & np.all(points_m <= bounds[1], axis=1))
            if sel.size == 0:
                continue
            pts = points_m[sel]
            if watertight:
                inside[sel] = part.contains(pts)
                continue
            votes = np.zeros(sel.size, np.int64)
            for d in _PARITY_DIRECTIONS:
                dirs = np.broadcast_to(d, pts.shape).copy()
                _tri, ray = part.ray.intersects_id(pts, dirs, multiple_hits=True, return_locations=False)[:2]
                crossings = np.bincount(np.asarray(ray, np.int64), minlength=sel.size)
                votes += crossings % 2
            inside[sel] = votes >= 2
        return inside
