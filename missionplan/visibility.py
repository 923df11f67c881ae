"""Visibility: which target faces each free viewpoint sees (DESIGN.md rules 1-3).

Face ``j`` (centroid ``c_j``, unit normal ``n_j``) is visible from point ``p`` when

1. ``|c_j - p| <= visible_distance_m``;
2. the angle between ``n_j`` and ``p - c_j`` is at most ``max_incidence_deg``
   (the absolute cosine when the structure is double-sided);
3. the segment ``p -> c_j`` meets no other triangle. Touching an edge or a
   vertex counts as blocked (the conservative reading). Occluders are the
   other target faces AND the obstacle triangles (ground, other meshes):
   they block sight physically, so they are included.

A gimbal filter comes on top: the pitch of ``c_j - p`` must lie in
``[pitch_min_deg - h, pitch_max_deg + h]``, ``h`` the camera's half vertical
field of view (``fov_half_vertical_deg``; 0 by default; the -90..90 default
range disables the filter).

Candidates (rules 1, 2 and the pitch filter) come first, from a spatial hash
of the centroids; rays are cast only for them. Backends for rule 3:

* ``exact``: the float64 numba voxel-walk caster of :mod:`missionplan._kernels.geometry`.
* ``embree``: trimesh's embree intersector finds the first hit in float32;
  every ray whose decision is near an edge is re-decided in float64 by the
  exact caster: no hit at all, a first hit within ``edge_tol`` of an edge of
  the hit triangle, or a hit on another face at or beyond ``c_j``. A clean
  interior hit on face ``j`` is visible, a clean interior hit on another face
  before ``c_j`` is blocked. Residual difference to ``exact``: a line that
  grazes another face's edge which embree does not report at all.
* ``auto``: embree when ``embreex`` imports, else exact.

Reasons for never-visible faces (``reason``): 0 visible, 1 too far (no free
point within the visible distance), 2 too oblique (points within the
distance, none also within the incidence angle and pitch range), 3 occluded
(candidates exist, every sight line is blocked), 4 no-fly zone (some grid
point rejected only for lying in a no-fly zone would see it by all three
rules). 4 takes precedence over 1-3.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.sparse as sp
import trimesh
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ._kernels import geometry as _geo
from .errors import ConfigError
from .grid import ViewpointSpace
from .problem import readonly
from .spatial import SpatialHash, build_point_hash, build_triangle_hash
from .structure import Structure
from .zones import Zone

__all__ = [
    "VisibilityConfig",
    "Visibility",
    "compute_visibility",
    "REASON_VISIBLE",
    "REASON_TOO_FAR",
    "REASON_TOO_OBLIQUE",
    "REASON_OCCLUDED",
    "REASON_NO_FLY_ZONE",
    "REASON_NAMES",
    "embree_available",
]

logger = logging.getLogger(__name__)

REASON_VISIBLE = 0
REASON_TOO_FAR = 1
REASON_TOO_OBLIQUE = 2
REASON_OCCLUDED = 3
REASON_NO_FLY_ZONE = 4
#: reason code -> key of ``unreachable_area_m2_by_reason`` (docs/outputs.md)
REASON_NAMES = {1: "too_far", 2: "too_oblique", 3: "occluded", 4: "no_fly_zone"}

Backend = Literal["auto", "embree", "exact"]
Progress = Callable[[str, float], None]

_RAY_CHUNK = 1_000_000


def embree_available() -> bool:
    """True when trimesh can use embree (the ``embreex`` package imports)."""
    try:
        return bool(trimesh.ray.has_embree)
    except AttributeError:  # pragma: no cover - very old trimesh
        return False


@dataclass(frozen=True, kw_only=True, slots=True)
class VisibilityConfig:
    """Settings of the visibility stage (site-file table ``[visibility]``).

    Attributes
    ----------
    visible_distance_m : float
        Rule 1 distance, metres (0, 1000].
    max_incidence_deg : float
        Rule 2 angle, degrees [0, 90].
    backend : {'auto', 'embree', 'exact'}
        Ray engine of rule 3 (case-insensitive). 'embree' needs the ``embreex`` package.
    pitch_min_deg, pitch_max_deg : float
        Gimbal pitch range, degrees in [-90, 90] (+ up), min <= max.
    """

    visible_distance_m: float = 5.0
    max_incidence_deg: float = 45.0
    backend: Backend = "auto"
    pitch_min_deg: float = -90.0
    pitch_max_deg: float = 90.0

    def __post_init__(self) -> None:
        def num(name: str, v: object, lo: float, hi: float, lo_open: bool = False) -> float:
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))
            if ok:
                fv = float(v)  # type: ignore[arg-type]
                ok = (fv > lo if lo_open else fv >= lo) and fv <= hi
            if not ok:
                raise ConfigError(f"visibility.{name} = {v!r} is out of range; allowed "
                                  f"{'(' if lo_open else '['}{lo}, {hi}]")
            return float(v)  # type: ignore[arg-type]

        num("visible_distance_m", self.visible_distance_m, 0.0, 1000.0, lo_open=True)
        num("max_incidence_deg", self.max_incidence_deg, 0.0, 90.0)
        lo = num("pitch_min_deg", self.pitch_min_deg, -90.0, 90.0)
        hi = num("pitch_max_deg", self.pitch_max_deg, -90.0, 90.0)
        if lo > hi:
            raise ConfigError(f"visibility.pitch_min_deg = {lo} is above visibility.pitch_max_deg = {hi}")
        if not isinstance(self.backend, str) or self.backend.lower() not in ("auto", "embree", "exact"):
            raise ConfigError(f"visibility.backend = {self.backend!r} is unknown; allowed 'auto', 'embree', 'exact'")
        object.__setattr__(self, "backend", self.backend.lower())
        if self.backend == "embree" and not embree_available():
            raise ConfigError("visibility.backend = 'embree' needs the embreex package "
                              "(pip install embreex); use 'auto' or 'exact' without it")


@dataclass(frozen=True, eq=False)
class Visibility:
    """Sparse viewpoint x face visibility and its diagnostics (read-only arrays).

    Attributes
    ----------
    indptr : (n + 1,) int64
        CSR row pointers (row = viewpoint of the ViewpointSpace).
    faces : (nnz,) int32
        Visible face ids, sorted per row.
    view_count : (f,) int32
        Free viewpoints that see each face.
    reason : (f,) int8
        0 visible, 1 too far, 2 too oblique (incl. the pitch filter), 3 occluded, 4 no-fly zone.
    unreachable_area_m2_by_reason : dict[str, float]
        Area of never-visible faces per reason ('too_far', 'too_oblique', 'occluded', 'no_fly_zone').
    achievable_coverage : float
        Area share of faces with ``view_count >= face_weight`` (every free point on the path).
    backend : str
        Ray engine used ('embree' or 'exact').
    stats : dict
        candidate_pairs, rays_cast, rays_per_s, confirmed_in_float64, nofly_points,
        seconds (per step).
    """

    indptr: NDArray[np.int64]
    faces: NDArray[np.int32]
    view_count: NDArray[np.int32]
    reason: NDArray[np.int8]
    unreachable_area_m2_by_reason: dict[str, float]
    achievable_coverage: float
    backend: str
    stats: dict[str, object] = field(default_factory=dict)

    @property
    def n_points(self) -> int:
        """Number of viewpoints (rows)."""
        return int(self.indptr.shape[0] - 1)

    @property
    def n_faces(self) -> int:
        """Number of target faces (columns)."""
        return int(self.view_count.shape[0])

    def visible_faces(self, i: int) -> NDArray[np.int32]:
        """Face ids visible from viewpoint ``i`` (read-only view)."""
        return self.faces[self.indptr[i]:self.indptr[i + 1]]

    def to_csr(self) -> sp.csr_matrix:
        """(n, f) bool scipy CSR matrix."""
        data = np.ones(self.faces.shape[0], bool)
        return sp.csr_matrix((data, self.faces.copy(), self.indptr.copy()), shape=(self.n_points, self.n_faces))


def _edge_tol_m(extent_m: float) -> float:
    return 1e-5 * max(extent_m, 1.0)


class _Caster:
    """Rule 3 for CSR pairs with one backend; counts rays and float64 re-decisions."""

    def __init__(self, tris: NDArray[np.float64], centroids: NDArray[np.float64], backend: str,
                 bounds_m: NDArray[np.float64], cell_m: float) -> None:
        self.tris = tris
        self.centroids = centroids
        self.backend = backend
        extent = float(np.max(bounds_m[1] - bounds_m[0]))
        self.hash: SpatialHash = build_triangle_hash(tris, cell_m=cell_m, radius_m=1e-7 * max(extent, 1.0),
                                                     bounds_m=bounds_m)
        self.edge_tol_m = _edge_tol_m(extent)
        self.rays = 0
        self.confirmed = 0
        self._embree = None
        if backend == "embree":
            from trimesh.ray.ray_pyembree import RayMeshIntersector

            mesh = trimesh.Trimesh(vertices=tris.reshape(-1, 3), faces=np.arange(tris.shape[0] * 3).reshape(-1, 3),
                                   process=False, validate=False)
            self._embree = RayMeshIntersector(mesh)
            v0 = tris[:, 0]
            e = [tris[:, 2] - tris[:, 1], tris[:, 0] - tris[:, 2], tris[:, 1] - tris[:, 0]]
            area2 = np.linalg.norm(np.cross(tris[:, 1] - v0, tris[:, 2] - v0), axis=1)
            with np.errstate(divide="ignore", invalid="ignore"):
                # altitude from vertex i onto its opposite edge
                self._alt = np.stack([area2 / np.linalg.norm(x, axis=1) for x in e], axis=1)

    def blocked(self, points: NDArray[np.float64], indptr: NDArray[np.int64], faces: NDArray[np.int32],
                progress: Progress | None, stage: str) -> NDArray[np.bool_]:
        n = points.shape[0]
        out = np.zeros(faces.shape[0], bool)
        if faces.shape[0] == 0:
            return out
        self.rays += int(faces.shape[0])
        # row chunks of about _RAY_CHUNK pairs
        cuts = [0]
        target = _RAY_CHUNK
        while cuts[-1] < n:
            nxt = int(np.searchsorted(indptr, indptr[cuts[-1]] + target, side="left"))
            cuts.append(max(min(nxt, n), cuts[-1] + 1))
        for ci in range(len(cuts) - 1):
            r0, r1 = cuts[ci], cuts[ci + 1]
            q0, q1 = int(indptr[r0]), int(indptr[r1])
            sub_ptr = indptr[r0:r1 + 1] - q0
            sub_faces = faces[q0:q1]
            if self.backend == "exact":
                out[q0:q1] = _geo.pairs_blocked(points[r0:r1], self.centroids, sub_ptr, sub_faces, self.tris,
                                                *self.hash.kernel_args(), _geo.INTERSECT_EPS)
            else:
                rows = np.repeat(np.arange(r0, r1), np.diff(sub_ptr))
                out[q0:q1] = self._embree_blocked(points[rows], sub_faces)
            if progress is not None:
                progress(stage, (ci + 1) / (len(cuts) - 1))
        return out

    def _embree_blocked(self, p: NDArray[np.float64], j: NDArray[np.int32]) -> NDArray[np.bool_]:
        c = self.centroids[j]
        d = c - p
        L = np.linalg.norm(d, axis=1)
        dirs = d / L[:, None]
        tri_id, ray_id, loc = self._embree.intersects_id(p, dirs, multiple_hits=False, return_locations=True)
        hit = np.full(p.shape[0], -1, np.int64)
        hit[ray_id] = tri_id
        where = np.zeros((p.shape[0], 3))
        where[ray_id] = loc
        confirm = hit < 0
        blocked = np.zeros(p.shape[0], bool)
        h = np.flatnonzero(hit >= 0)
        if h.size:
            k = hit[h]
            bary = trimesh.triangles.points_to_barycentric(self.tris[k], where[h])
            edge_dist = np.min(np.abs(bary) * self._alt[k], axis=1)
            near = ~(edge_dist > self.edge_tol_m)  # NaN (degenerate) -> near
            t_rel = np.linalg.norm(where[h] - p[h], axis=1)
            is_j = k == j[h]
            beyond = t_rel >= L[h] - self.edge_tol_m
            confirm[h] = near | (~is_j & beyond)
            blocked[h] = ~is_j
        idx = np.flatnonzero(confirm)
        if idx.size:
            self.confirmed += int(idx.size)
            blocked[idx] = _geo.segments_blocked(p[idx], c[idx], j[idx].astype(np.int64), self.tris,
                                                 *self.hash.kernel_args(), _geo.INTERSECT_EPS)
        return blocked


def _resolve_backend(name: str) -> str:
    name = name.lower()
    if name == "auto":
        return "embree" if embree_available() else "exact"
    if name == "embree" and not embree_available():
        raise ConfigError("visibility.backend = 'embree' needs the embreex package (pip install embreex); "
                          "use 'auto' or 'exact' without it")
    if name not in ("embree", "exact"):
        raise ConfigError(f"visibility.backend = {name!r} is unknown; allowed 'auto', 'embree', 'exact'")
    return name


def compute_visibility(
    structure: Structure,
    space: ViewpointSpace,
    cfg: VisibilityConfig,
    zones: Sequence[Zone] = (),
    progress: Progress | None = None,
    fov_half_vertical_deg: float = 0.0,
) -> Visibility:
    """Visibility of every target face from every free viewpoint (module notes give the rules).

    Parameters
    ----------
    structure : Structure
        Target (faces to see) and obstacles (occluders only).
    space : ViewpointSpace
        Free viewpoints; its ``nofly_points_m`` feed the no-fly reason.
    cfg : VisibilityConfig
        Distance, incidence, pitch range and backend.
    zones : sequence of zones
        Accepted for symmetry with the other stages; the no-fly reason uses the
        grid points the viewpoint space already rejected for lying in zones.
    progress : callable(stage: str, fraction: float), optional
        Stages ``"visibility.candidates"``, ``"visibility.rays"``, ``"visibility.reasons"``.
    fov_half_vertical_deg : float
        Half the camera's vertical field of view, degrees [0, 90]: widens the pitch range.

    Returns
    -------
    Visibility
    """
    if not (math.isfinite(fov_half_vertical_deg) and 0.0 <= fov_half_vertical_deg <= 90.0):
        raise ConfigError(f"fov_half_vertical_deg = {fov_half_vertical_deg!r} is out of range; allowed [0, 90]")
    backend = _resolve_backend(cfg.backend)
    t_all = time.perf_counter()
    seconds: dict[str, float] = {}
    D = float(cfg.visible_distance_m)
    cos_min = math.cos(math.radians(cfg.max_incidence_deg))
    if cfg.max_incidence_deg >= 90.0:
        cos_min = 0.0
    lo_deg = max(-90.0, cfg.pitch_min_deg - fov_half_vertical_deg)
    hi_deg = min(90.0, cfg.pitch_max_deg + fov_half_vertical_deg)
    sin_lo = -2.0 if lo_deg <= -90.0 else math.sin(math.radians(lo_deg))
    sin_hi = 2.0 if hi_deg >= 90.0 else math.sin(math.radians(hi_deg))

    centroids = np.ascontiguousarray(structure.face_centroid_m, np.float64)
    normals = np.ascontiguousarray(structure.face_normal, np.float64)
    area = np.asarray(structure.face_area_m2, np.float64)
    weight = np.asarray(structure.face_weight, np.int64)
    f = centroids.shape[0]
    points = np.ascontiguousarray(space.points_m, np.float64)
    nofly = np.ascontiguousarray(space.nofly_points_m, np.float64).reshape(-1, 3)
    n = points.shape[0]

    t0 = time.perf_counter()
    chash = build_point_hash(centroids, cell_m=max(D / 2.0, 1e-3))
    cand_ptr, cand_faces = _geo.visibility_candidates(points, centroids, normals, *chash.kernel_args(), D, cos_min,
                                                      bool(structure.double_sided), sin_lo, sin_hi)
    if progress is not None:
        progress("visibility.candidates", 1.0)
    seconds["candidates"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    tris = np.ascontiguousarray(structure.all_triangles_m, np.float64)
    allp = np.concatenate([points, nofly, centroids], axis=0) if f else np.concatenate([points, nofly])
    bounds = np.stack([allp.min(axis=0), allp.max(axis=0)]) if allp.size else np.zeros((2, 3))
    pad = 0.01 * max(float(np.max(bounds[1] - bounds[0])), 1.0)
    bounds = bounds + np.array([[-pad], [pad]])
    # ray-walk cells holding ~8 target triangles each on average (sqrt(8 * mean face area)),
    # within [D/8, D]: big cells make every ray test hundreds of triangles
    mean_area = float(area.mean()) if f else D * D
    cell = min(max(math.sqrt(8.0 * mean_area), D / 8.0), D)
    caster = _Caster(tris, centroids, backend, bounds, cell)
    seconds["ray_setup"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    blocked = caster.blocked(points, cand_ptr, cand_faces, progress, "visibility.rays")
    t_rays = time.perf_counter() - t0
    seconds["rays"] = t_rays
    vis = ~blocked
    rows = np.repeat(np.arange(n), np.diff(cand_ptr))
    faces = cand_faces[vis]
    indptr = np.zeros(n + 1, np.int64)
    indptr[1:] = np.cumsum(np.bincount(rows[vis], minlength=n))
    view_count = np.bincount(faces, minlength=f).astype(np.int32)

    # ---- reasons for never-visible faces -------------------------------------
    t0 = time.perf_counter()
    cand_count = np.bincount(cand_faces, minlength=f)
    nofly_count = np.zeros(f, np.int64)
    nofly_pairs = 0
    if nofly.shape[0] and f:
        nptr, nfaces = _geo.visibility_candidates(nofly, centroids, normals, *chash.kernel_args(), D, cos_min,
                                                  bool(structure.double_sided), sin_lo, sin_hi)
        # only faces the free points never see need the no-fly check
        need = (view_count == 0)[nfaces]
        nrows = np.repeat(np.arange(nofly.shape[0]), np.diff(nptr))[need]
        nfaces = nfaces[need]
        nptr2 = np.zeros(nofly.shape[0] + 1, np.int64)
        nptr2[1:] = np.cumsum(np.bincount(nrows, minlength=nofly.shape[0]))
        nofly_pairs = int(nfaces.size)
        nb = caster.blocked(nofly, nptr2, nfaces, None, "visibility.reasons")
        nofly_count = np.bincount(nfaces[~nb], minlength=f)
    if n and f:
        dist, _ = cKDTree(points).query(centroids, k=1, distance_upper_bound=D * (1 + 1e-12))
        near_any = np.isfinite(dist)
    else:
        near_any = np.zeros(f, bool)
    reason = np.full(f, REASON_OCCLUDED, np.int8)
    reason[cand_count == 0] = REASON_TOO_OBLIQUE
    reason[~near_any] = REASON_TOO_FAR
    reason[nofly_count > 0] = REASON_NO_FLY_ZONE
    reason[view_count > 0] = REASON_VISIBLE
    by_reason = {name: float(area[reason == code].sum()) for code, name in REASON_NAMES.items()}
    total = float(area.sum())
    achievable = float(area[view_count >= weight].sum() / total) if total > 0 else 0.0
    if progress is not None:
        progress("visibility.reasons", 1.0)
    seconds["reasons"] = time.perf_counter() - t0
    seconds["total"] = time.perf_counter() - t_all

    stats: dict[str, object] = {
        "candidate_pairs": int(cand_faces.size),
        "visible_pairs": int(faces.size),
        "rays_cast": int(caster.rays),
        "rays_per_s": float(cand_faces.size / t_rays) if t_rays > 0 else float("inf"),
        "confirmed_in_float64": int(caster.confirmed),
        "nofly_points": int(nofly.shape[0]),
        "nofly_pairs": nofly_pairs,
        "ray_cell_m": float(cell),
        "seconds": seconds,
    }
    logger.info("visibility (%s): %d points x %d faces, %d candidate pairs, %d visible, achievable %.4f, %.2f s",
                backend, n, f, cand_faces.size, faces.size, achievable, seconds["total"])
    return Visibility(
        indptr=readonly(indptr),
        faces=readonly(faces.astype(np.int32)),
        view_count=readonly(view_count),
        reason=readonly(reason),
        unreachable_area_m2_by_reason=by_reason,
        achievable_coverage=achievable,
        backend=backend,
        stats=stats,
    )
