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

The exact rule
--------------
Rule 3 is decided in float64 by :func:`missionplan._kernels.geometry.segment_triangle_intersect`
(Moller-Trumbore with barycentric and segment-parameter tolerance
``INTERSECT_EPS``; a touch is a hit): ``p -> c_j`` is blocked when that test
accepts some triangle ``k != j``. Both backends return exactly this matrix,
pair for pair (the tests compare them on scenes built to graze):

* ``exact``: a float64 voxel walk (:func:`~missionplan._kernels.geometry.pairs_blocked`)
  applies the rule to every candidate pair.
* ``embree``: a float32 embree pass sorts the pairs into *blocked*, *clear*
  and *to confirm*; only the last go to the float64 walk.
* ``auto``: embree when ``embreex`` imports, else exact.

Why the embree pass is exact
----------------------------
The embree scene holds no mesh triangle but a *guard* per piece of every
triangle (triangles longer than ``_PIECE_M`` are bisected into pieces first):
a closed convex prism, the piece grown by ``delta`` in its plane (corners
sharper than ``_BEVEL_BELOW_DEG`` cut at ``delta`` from the vertex,
:func:`guard_mesh`) and by ``delta`` on both sides of it (a degenerate piece is first replaced by a
containing triangle, :func:`fat_triangles`). Every point within ``delta`` of
the piece lies inside its guard. Each ray runs from ``p`` to ``tfar = |c_j - p| - delta / cos(inc) - 2 tau``:
it stops before entering the slab of half-thickness ``delta`` about face
``j``'s own plane (``inc`` the incidence angle), so it does not reach
``j``'s own guard. The first guard triangle embree reports is decided so:

* **blocked** only when the float64 rule itself accepts the triangle ``k != j``
  that the guard belongs to, on the whole segment ``p -> c_j``: the rule says
  blocked, whatever embree's accuracy (it only proposed ``k``);
* **clear** only when embree reports no guard at all and the float64 rule
  accepts none of the pair's listed *tail* and *head* triangles (below);
* everything else (the guard of ``j``, a guard whose triangle the segment does
  not touch, steep sight lines) is **confirmed**: blocked when the first
  triangle that embree finds on the unguarded mesh is one the float64 rule
  accepts (most of these rays grazed one guard and are blocked further on),
  otherwise decided by the float64 walk.

So the only decision that rests on embree is "no guard reported => no triangle
touched away from the ends". It holds when no guard is missed by a ray that passes through the
``delta``-ball around a touched point, which is what ``delta`` and ``tau``
are sized for. What bounds embree's error (Embree 4, robust scene, the
Pluecker triangle test of ``kernels/geometry/triangle_intersector_pluecker.h``):

* inputs are rounded to float32 after centring the scene on the region of the
  sight lines: vertices and origins move by at most ``sqrt(3) u M``
  (``u = 2**-24``, ``M`` the largest centred coordinate) and a unit direction
  tilts by at most ``sqrt(3) u``, ``sqrt(3) u R`` at ray length ``R``; ``delta``
  is grown by these;
* the edge functions ``U = D . ((v_a + v_b) x (v_b - v_a))`` are evaluated from
  float32 vertex differences to the ray origin; their absolute error is below
  ``c u R |e|`` (``c = 10``, ``R`` the ray length plus the guard size, ``|e|``
  the edge length), i.e. an edge's sign is right whenever the ray passes
  farther than ``c u R |e| / |e_perp|`` from the edge's line, ``e_perp`` the
  edge's extent across the ray. Shared edges of a guard are evaluated
  identically with opposite signs (watertight; the robust flag keeps embree
  from the optimisations that break this and makes BVH traversal conservative);
* a ray that touches the piece passes through the guard's ``delta``-ball, so
  it enters the guard through a face whose plane is at least ``delta`` from the
  ball's centre: it meets that face at an angle whose sine is at least
  ``delta / diam`` (``diam`` the guard's diameter), and every edge of that face
  makes at least that angle with the ray. The edges of the guard's outline lie
  at least ``delta`` from the ray in projection, so their signs are right when
  ``delta * delta / diam > c u R``; ``delta = sqrt(3 c u R diam)`` leaves a
  factor 3;
* the depth test computes ``t = (v0 . Ng) / (Ng . D)``; on the entry face its
  error is below ``2 c u R / sin(angle) <= 2 c u R diam / delta``: ``tau`` is
  twice that. The entry is at least ``tau`` after the origin when no triangle
  lies within ``tau + excess`` of ``p`` (``excess`` the largest distance of a
  guard vertex from its piece), and at most ``tfar - tau`` when the touched
  point is. So a touch is reported unless it lies within
  ``r_tail = delta / cos_cap + 3 tau`` of ``c_j`` (the *tail*) or its triangle
  lies within ``r_head = tau + excess`` of ``p`` (the *head*). The triangles
  within ``r_tail`` of each centroid and within ``r_head`` of each point are
  listed (exact point-triangle distances) and a pair that embree reports clear
  is blocked if the float64 rule accepts one of its listed triangles. Sight
  lines at a cosine of incidence below ``cos_cap = max(cos(max_incidence), _COS_CAP)``
  are confirmed in float64 outright.

The residual assumption is the one embree documents for robust scenes: no ray
slips between triangles sharing an edge or a vertex (the guards are closed
meshes with shared vertices). Everything else above is a bound on float32
arithmetic. The tests build scenes whose sight lines
touch edges and vertices and run in the planes of coplanar faces, and compare
the two backends pair for pair.

Memory
------
Only compact per-pair data is kept: the result is CSR (``int64`` row
pointers, ``int32`` face ids). Candidates are generated, cast and decided in
blocks of rows of about ``chunk_pairs`` pairs; float temporaries exist for
one block only. Before any block runs, the size of the result is estimated
from a fixed, evenly spaced sample of rows (deterministic) and refused with
that estimate when it (with the planner's copies, ``_DOWNSTREAM_BYTES_PER_PAIR``)
would exceed ``memory_budget_mb``; the running total is checked after every block.

Faces seen from their back
--------------------------
For single-sided structures, faces that no free point sees from the front are
tested from their back (normal reversed, same rules). Faces seen only from the
back are reported (``back_side_faces``, a warning naming
``model.orient_normals``), or re-oriented toward the viewpoints when
``reorient_back_faces`` is set (``reoriented_faces``: their rows of the
matrix are their back views; the caller flips their winding).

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
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import scipy.sparse as sp
import trimesh
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from missionplan._kernels import geometry as _geo
from missionplan.errors import ConfigError
from missionplan.space.grid import ViewpointSpace
from missionplan.arrays import readonly
from missionplan.space.spatial import SpatialHash, build_point_hash, build_triangle_hash
from missionplan.structure.structure import Structure
from missionplan.space.zones import Zone
from missionplan.workload import WorkEstimate, announce_long_stage

__all__ = [
    "VisibilityConfig",
    "Visibility",
    "RuleParams",
    "compute_visibility",
    "memory_budget_bytes",
    "REASON_VISIBLE",
    "REASON_TOO_FAR",
    "REASON_TOO_OBLIQUE",
    "REASON_OCCLUDED",
    "REASON_NO_FLY_ZONE",
    "REASON_NAMES",
    "embree_available",
    "visibility_work",
    "CANDIDATE_PAIRS_PER_S",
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

#: unit roundoff of float32 (round to nearest)
_U = 2.0 ** -24
#: triangles whose longest edge exceeds this are cut into pieces before guarding, metres
_PIECE_M = 1.0
#: degenerate pieces (an angle below this, degrees) are guarded through a containing triangle
_FAT_MIN_ANGLE_DEG = 0.1
#: constant of the float32 error bounds (module notes)
_C_ERR = 10.0
#: corners of a piece sharper than this (degrees) are cut in its guard (the offset vertex would spike)
_BEVEL_BELOW_DEG = 45.0
#: sight lines at a cosine of incidence below this are confirmed in float64 (their tail would be long)
_COS_CAP = 0.25
#: bytes per visible pair the planner holds beyond the int32 face id (the cover-and-tour
#: solver's sparse copies: float64 data + int32 indices, twice), counted in the memory estimate
_DOWNSTREAM_BYTES_PER_PAIR = 40
#: bytes per pair of a block in flight (float32 rays, hits, flags, candidate ids)
_WORK_BYTES_PER_PAIR = 64
#: rows sampled (evenly spaced) for the memory estimate, and the most sight lines cast for it
_SAMPLE_ROWS = 2048
_SAMPLE_PAIRS = 400_000
_MIN_CHUNK_PAIRS = 1 << 16
_MAX_CHUNK_PAIRS = 1 << 22

def embree_available() -> bool:
    """True when trimesh can use embree (the ``embreex`` package imports)."""
    try:
        return bool(trimesh.ray.has_embree)
    except AttributeError:  # pragma: no cover - very old trimesh
        return False


def _physical_memory_bytes() -> int:
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        return 0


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
        Ray engine of rule 3 (case-insensitive); both give the same matrix
        (the float64 rule), embree faster. 'embree' needs the ``embreex`` package.
    pitch_min_deg, pitch_max_deg : float
        Gimbal pitch range, degrees in [-90, 90] (+ up), min <= max.
    memory_budget_mb : float
        Most memory the visibility matrix (with the planner's copies of it)
        and the stage's working arrays may take, MiB; 0 (default) means half of
        this machine's physical memory. A site that would need more is
        refused before the matrix is built, with the estimate. [0, 1e8].
    """

    visible_distance_m: float = 5.0
    max_incidence_deg: float = 45.0
    backend: Backend = "auto"
    pitch_min_deg: float = -90.0
    pitch_max_deg: float = 90.0
    memory_budget_mb: float = 0.0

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
        num("memory_budget_mb", self.memory_budget_mb, 0.0, 1e8)
        if not isinstance(self.backend, str) or self.backend.lower() not in ("auto", "embree", "exact"):
            raise ConfigError(f"visibility.backend = {self.backend!r} is unknown; allowed 'auto', 'embree', 'exact'")
        object.__setattr__(self, "backend", self.backend.lower())
        if self.backend == "embree" and not embree_available():
            raise ConfigError("visibility.backend = 'embree' needs the embreex package "
                              "(pip install embreex); use 'auto' or 'exact' without it")


def memory_budget_bytes(cfg: VisibilityConfig) -> int:
    """The stage's memory budget in bytes: ``memory_budget_mb`` MiB, or half the physical memory when 0."""
    if cfg.memory_budget_mb > 0:
        return int(cfg.memory_budget_mb * 2 ** 20)
    phys = _physical_memory_bytes()
    return int(0.5 * phys) if phys else 8 * 2 ** 30


@dataclass(frozen=True, slots=True)
class RuleParams:
    """Rules 1, 2 and the pitch filter as the kernels take them.

    Attributes
    ----------
    distance_m : float
        Rule 1 distance, metres.
    cos_min : float
        Smallest cosine of incidence allowed (0 at 90 deg).
    sin_lo, sin_hi : float
        Range of the sine of the pitch of ``c_j - p`` (-2 / 2 when unbounded).
    double_sided : bool
        Absolute cosine of incidence.
    """

    distance_m: float
    cos_min: float
    sin_lo: float
    sin_hi: float
    double_sided: bool

    @classmethod
    def from_config(cls, cfg: VisibilityConfig, fov_half_vertical_deg: float = 0.0,
                    double_sided: bool = False) -> "RuleParams":
        """Rules of ``cfg``, the pitch range widened by ``fov_half_vertical_deg`` (degrees [0, 90])."""
        if not (isinstance(fov_half_vertical_deg, (int, float)) and math.isfinite(fov_half_vertical_deg)
                and 0.0 <= fov_half_vertical_deg <= 90.0):
            raise ConfigError(f"fov_half_vertical_deg = {fov_half_vertical_deg!r} is out of range; allowed [0, 90]")
        cos_min = 0.0 if cfg.max_incidence_deg >= 90.0 else math.cos(math.radians(cfg.max_incidence_deg))
        lo_deg = max(-90.0, cfg.pitch_min_deg - fov_half_vertical_deg)
        hi_deg = min(90.0, cfg.pitch_max_deg + fov_half_vertical_deg)
        sin_lo = -2.0 if lo_deg <= -90.0 else math.sin(math.radians(lo_deg))
        sin_hi = 2.0 if hi_deg >= 90.0 else math.sin(math.radians(hi_deg))
        return cls(float(cfg.visible_distance_m), cos_min, sin_lo, sin_hi, bool(double_sided))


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
        Ray engine used ('embree' or 'exact'); the matrix does not depend on it.
    stats : dict
        candidate_pairs, visible_pairs, rays_cast, rays_per_s, confirmed_in_float64,
        nofly_points, guard figures, memory figures, seconds (per step).
    back_side_faces : (b,) int32
        Faces no free point sees from the front but some see from the back,
        left as they are (their normals probably point the wrong way).
    reoriented_faces : (r,) int32
        Faces re-oriented toward the viewpoints (seen only from their back);
        their rows in the matrix are their back views. Empty unless asked for.
    back_side_area_m2 : float
        Area of ``back_side_faces``.
    reoriented_area_m2 : float
        Area of ``reoriented_faces``.
    achievable_if_reoriented : float
        Achievable coverage if ``back_side_faces`` were re-oriented too.
    """

    indptr: NDArray[np.int64]
    faces: NDArray[np.int32]
    view_count: NDArray[np.int32]
    reason: NDArray[np.int8]
    unreachable_area_m2_by_reason: dict[str, float]
    achievable_coverage: float
    backend: str
    stats: dict[str, object] = field(default_factory=dict)
    back_side_faces: NDArray[np.int32] = field(default_factory=lambda: readonly(np.zeros(0, np.int32)))
    reoriented_faces: NDArray[np.int32] = field(default_factory=lambda: readonly(np.zeros(0, np.int32)))
    back_side_area_m2: float = 0.0
    reoriented_area_m2: float = 0.0
    achievable_if_reoriented: float = 0.0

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
        """(n, f) bool scipy CSR matrix (a copy: for tests and small structures)."""
        data = np.ones(self.faces.shape[0], bool)
        return sp.csr_matrix((data, self.faces.copy(), self.indptr.copy()), shape=(self.n_points, self.n_faces))


# ---------------------------------------------------------------------------------------------
# guard geometry (plain NumPy; module notes)


def split_long_triangles(tris_m: NDArray[np.float64], piece_m: float, lo_m: NDArray[np.float64],
                         hi_m: NDArray[np.float64], pad_m: float) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
    """Bisect triangles across their longest edge until no edge exceeds ``piece_m``; drop pieces off a box.

    Parameters
    ----------
    tris_m : (t, 3, 3) float64
        Triangles, metres.
    piece_m : float
        Longest edge allowed, metres, > 0.
    lo_m, hi_m : (3,) float64
        Box the pieces are kept in (a piece whose bounding box, grown by
        ``pad_m``, misses it is dropped: no sight line can reach it).
    pad_m : float
        Metres.

    Returns
    -------
    pieces : (p, 3, 3) float64
        The pieces (their union is the kept part of the input), same winding.
    source : (p,) int32
        Triangle each piece was cut from.
    """
    out_t: list[NDArray[np.float64]] = []
    out_s: list[NDArray[np.int32]] = []
    todo = np.asarray(tris_m, np.float64).reshape(-1, 3, 3)
    src = np.arange(todo.shape[0], dtype=np.int32)
    for _ in range(200):
        if todo.shape[0] == 0:
            break
        keep = np.all(todo.max(axis=1) + pad_m >= lo_m, axis=1) & np.all(todo.min(axis=1) - pad_m <= hi_m, axis=1)
        todo, src = todo[keep], src[keep]
        edge = np.linalg.norm(todo[:, [1, 2, 0]] - todo, axis=2)  # edge i = (i, i + 1)
        k = np.argmax(edge, axis=1)
        long = edge[np.arange(todo.shape[0]), k] > piece_m
        out_t.append(todo[~long])
        out_s.append(src[~long])
        todo, src, k = todo[long], src[long], k[long]
        if todo.shape[0] == 0:
            break
        r = (np.arange(3)[None, :] + k[:, None]) % 3
        idx = np.arange(todo.shape[0])
        a, b, c = todo[idx, r[:, 0]], todo[idx, r[:, 1]], todo[idx, r[:, 2]]
        m = 0.5 * (a + b)
        todo = np.concatenate([np.stack([a, m, c], axis=1), np.stack([m, b, c], axis=1)])
        src = np.concatenate([src, src])
    if todo.shape[0]:  # pragma: no cover - 200 halvings of a finite triangle
        raise RuntimeError("triangle splitting did not converge")
    if not out_t:
        return np.zeros((0, 3, 3)), np.zeros(0, np.int32)
    return np.concatenate(out_t), np.concatenate(out_s).astype(np.int32)


def fat_triangles(pieces_m: NDArray[np.float64], min_angle_deg: float = _FAT_MIN_ANGLE_DEG
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A triangle containing each piece with every angle at least ``min_angle_deg``, and its unit normal.

    A piece whose smallest angle is already at least ``min_angle_deg`` is
    returned as it is. Otherwise, with ``ab`` its longest edge and ``c`` the
    third vertex at height ``h`` over the foot ``f`` on ``ab``, the apex is
    raised to ``f + max(h, tan(min_angle) * max(|af|, |fb|)) w`` (``w`` the
    in-plane unit normal of ``ab`` toward ``c``): the triangle ``a, b, c'``
    contains the piece, keeps ``ab`` and its plane, and has base angles of at
    least ``min_angle`` (its apex angle is then at least 80 deg for 10 deg).
    Degenerate pieces (collinear, or a point) get an arbitrary plane through them.

    Parameters
    ----------
    pieces_m : (p, 3, 3) float64
    min_angle_deg : float

    Returns
    -------
    fat : (p, 3, 3) float64
        Counter-clockwise about ``normal``.
    normal : (p, 3) float64
    """
    t = np.asarray(pieces_m, np.float64).reshape(-1, 3, 3)
    p = t.shape[0]
    if p == 0:
        return np.zeros((0, 3, 3)), np.zeros((0, 3))
    edge = np.linalg.norm(t[:, [1, 2, 0]] - t, axis=2)
    k = np.argmax(edge, axis=1)
    r = (np.arange(3)[None, :] + k[:, None]) % 3
    idx = np.arange(p)
    a, b, c = t[idx, r[:, 0]], t[idx, r[:, 1]], t[idx, r[:, 2]]
    ab = b - a
    lab = np.linalg.norm(ab, axis=1)
    point = lab <= 1e-12
    u = np.where(point[:, None], np.array([[1.0, 0.0, 0.0]]), ab / np.where(point, 1.0, lab)[:, None])
    n = np.cross(ab, c - a)
    nn = np.linalg.norm(n, axis=1)
    flat = nn <= 1e-12 * np.maximum(lab, 1e-300) ** 2
    ref = np.where(np.abs(u[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    alt = np.cross(u, ref)
    alt /= np.linalg.norm(alt, axis=1)[:, None]
    n = np.where(flat[:, None], alt, n / np.where(flat, 1.0, nn)[:, None])
    w = np.cross(n, u)
    ac = c - a
    foot = np.einsum("ij,ij->i", ac, u)
    h = np.einsum("ij,ij->i", ac, w)
    w = np.where((h < 0)[:, None], -w, w)  # only for flat pieces: the apex side is free
    n = np.where((h < 0)[:, None], -n, n)
    h = np.abs(h)
    with np.errstate(divide="ignore", invalid="ignore"):
        cosang = []
        for i in range(3):
            e1 = t[:, (i + 1) % 3] - t[:, i]
            e2 = t[:, (i + 2) % 3] - t[:, i]
            cosang.append(np.einsum("ij,ij->i", e1, e2) / (np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)))
        min_ang = np.degrees(np.arccos(np.clip(np.nan_to_num(np.max(cosang, axis=0), nan=1.0), -1.0, 1.0)))
    thin = (min_ang < min_angle_deg) | flat
    tan = math.tan(math.radians(min_angle_deg))
    span = np.maximum(np.maximum(foot, lab - foot), 0.0)
    h_new = np.maximum(h, tan * span)
    apex = a + foot[:, None] * u + h_new[:, None] * w
    # a point: a small triangle about it in an arbitrary plane
    size = 1e-6
    a2 = np.where(point[:, None], a - size * u, a)
    b2 = np.where(point[:, None], a + size * u, b)
    apex = np.where(point[:, None], a + size * math.sqrt(3.0) * w, apex)
    fat = np.where(thin[:, None, None], np.stack([a2, b2, apex], axis=1), np.stack([a, b, c], axis=1))
    return fat, n


def guard_tolerances(coord_max_m: float, ray_m: float, diam_m: float) -> tuple[float, float]:
    """``(delta, tau)`` of the guards (module notes), metres.

    Parameters
    ----------
    coord_max_m : float
        Largest absolute coordinate of the centred scene (origins and guard vertices).
    ray_m : float
        Longest ray plus the largest guard, metres.
    diam_m : float
        Largest guard diameter, metres.
    """
    rounding = math.sqrt(3.0) * _U * (2.0 * coord_max_m + ray_m)
    delta = math.sqrt(3.0 * _C_ERR * _U * ray_m * diam_m) + rounding
    tau = 2.0 * (2.0 * _C_ERR * _U * ray_m * diam_m / delta) + 2.0 * _U * ray_m + rounding
    return delta, tau


@dataclass(eq=False)
class _GuardScene:
    scene: Any
    prim_src: NDArray[np.int32]
    shift: NDArray[np.float64]
    delta_m: float
    tau_m: float
    excess_m: float
    diam_m: float
    n_prims: int
    n_pieces: int
    nbytes: int


def _guard_bytes(n_pieces: int) -> int:
    """Rough upper bound of the embree memory of ``n_pieces`` guards (vertices, indices, BVH, source ids)."""
    return int(n_pieces * (12 * 16 + 20 * (12 + 96 + 4)))


def guard_mesh(fat_m: NDArray[np.float64], normal: NDArray[np.float64], delta_m: float
               ) -> tuple[NDArray[np.float64], NDArray[np.int32], NDArray[np.int32]]:
    """The guards of all pieces as one closed-part mesh: prisms whose sharp corners are cut.

    A guard's cross-section is the triangle's ``delta_m`` offset in its plane:
    each edge's line moved ``delta_m`` outward; a corner of at least
    ``_BEVEL_BELOW_DEG`` is the offset vertex ``v + delta_m (m_a + m_b) / (1 + m_a . m_b)``
    (``m_a``, ``m_b`` the outward unit normals of its edges; at most
    ``delta_m / sin(22.5 deg)`` from ``v``), a sharper corner is cut by the line
    at ``delta_m`` from ``v`` across its outward bisector ``b`` (tangent to the
    ``delta_m``-disc about ``v``; cut points ``v + delta_m (b + m) / (1 + b . m)``).
    The prism spans ``+-delta_m`` about the triangle's plane: a near-equilateral
    piece gets a triangular prism of 8 triangles, a sliver (at most two sharp
    corners) up to 16.
    Every guard is convex, closed and wound outward, its vertices shared by
    its triangles, and contains every point within ``delta_m`` of its triangle.

    Parameters
    ----------
    fat_m : (p, 3, 3) float64
        Non-degenerate triangles counter-clockwise about ``normal``.
    normal : (p, 3) float64
    delta_m : float

    Returns
    -------
    vertices : (v, 3) float64
    faces : (t, 3) int32
    piece : (t,) int32
        Piece of each guard triangle.
    """
    v = np.asarray(fat_m, np.float64)
    n = np.asarray(normal, np.float64)
    p = v.shape[0]
    m = []
    for i in range(3):
        e = v[:, (i + 1) % 3] - v[:, i]
        mi = np.cross(e, n)
        m.append(mi / np.maximum(np.linalg.norm(mi, axis=1), 1e-300)[:, None])
    points = []  # per vertex i: (single offset point, cut point a, cut point b)
    sharp = np.zeros((p, 3), bool)
    for i in range(3):
        ma, mb = m[(i - 1) % 3], m[i]
        e1 = v[:, (i + 1) % 3] - v[:, i]
        e2 = v[:, (i - 1) % 3] - v[:, i]
        cos = np.einsum("ij,ij->i", e1, e2) / np.maximum(np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1), 1e-300)
        sharp[:, i] = cos > math.cos(math.radians(_BEVEL_BELOW_DEG))
        single = v[:, i] + delta_m * (ma + mb) / (1.0 + np.einsum("ij,ij->i", ma, mb))[:, None]
        b = ma + mb
        b /= np.maximum(np.linalg.norm(b, axis=1), 1e-300)[:, None]
        cut = [v[:, i] + delta_m * (b + mm) / (1.0 + np.einsum("ij,ij->i", b, mm))[:, None] for mm in (ma, mb)]
        points.append((single, cut[0], cut[1]))
    pattern = sharp[:, 0] * 1 + sharp[:, 1] * 2 + sharp[:, 2] * 4
    verts_out: list[NDArray[np.float64]] = []
    faces_out: list[NDArray[np.int32]] = []
    piece_out: list[NDArray[np.int32]] = []
    base = 0
    for pat in range(8):
        ids = np.flatnonzero(pattern == pat)
        if ids.size == 0:
            continue
        ring = []
        for i in range(3):
            single, ca, cb = (x[ids] for x in points[i])
            ring += [ca, cb] if pat >> i & 1 else [single]
        r = len(ring)
        rv = np.stack(ring, axis=1)  # (k, r, 3)
        nn = n[ids][:, None, :]
        gv = np.concatenate([rv - delta_m * nn, rv + delta_m * nn], axis=1)  # (k, 2r, 3)
        # outward winding: bottom cap against the normal, top cap along it, sides e x n
        tmpl = ([[0, i + 1, i] for i in range(1, r - 1)] + [[r, r + i, r + i + 1] for i in range(1, r - 1)]
                + [[j, (j + 1) % r, r + (j + 1) % r] for j in range(r)] + [[j, r + (j + 1) % r, r + j] for j in range(r)])
        t = np.asarray(tmpl, np.int64)
        f = (t[None, :, :] + base + 2 * r * np.arange(ids.size)[:, None, None]).reshape(-1, 3)
        verts_out.append(gv.reshape(-1, 3))
        faces_out.append(f.astype(np.int32))
        piece_out.append(np.repeat(ids.astype(np.int32), t.shape[0]))
        base += ids.size * 2 * r
    if not verts_out:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int32), np.zeros(0, np.int32)
    return np.concatenate(verts_out), np.concatenate(faces_out), np.concatenate(piece_out)


def _build_guards(tris: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64],
                  max_ray_m: float) -> tuple[NDArray[np.float64], NDArray[np.int32], NDArray[np.float64],
                                             NDArray[np.float64], float, float, float, float]:
    """Pieces, fat triangles and tolerances; returns what :func:`_make_guard_scene` needs."""
    shift = 0.5 * (lo + hi)
    # delta depends on the guard size and the guard size on delta: bound the size first
    d0 = math.sqrt(3.0 * _C_ERR * _U * (max_ray_m + 2 * _PIECE_M) * 2 * _PIECE_M)
    pad = 4.0 * d0 + 1e-3
    pieces, src = split_long_triangles(tris, _PIECE_M, lo, hi, pad)
    fat, normal = fat_triangles(pieces)
    diam_bound = 1.01 * _PIECE_M + 2.0 * 3.0 * d0
    coord_max = float(np.max(np.abs(np.stack([lo, hi]) - shift))) + diam_bound + pad
    delta, tau = guard_tolerances(coord_max, max_ray_m + diam_bound, diam_bound)
    return pieces, src, fat, normal, delta, tau, diam_bound, coord_max


def _make_guard_scene(pieces: NDArray[np.float64], src: NDArray[np.int32], fat: NDArray[np.float64],
                      normal: NDArray[np.float64], delta: float, tau: float, shift: NDArray[np.float64],
                      diam_bound: float) -> _GuardScene:
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    gv, gf, gpiece = guard_mesh(fat, normal, delta)
    p = pieces.shape[0]
    if p:
        # largest distance of a guard vertex from its piece, and the guards' largest extent (the
        # largest distance between two vertices of one guard: both ends of a guard triangle's edge
        # or of a segment from a vertex to its piece's own farthest vertex are bounded by it)
        vpiece = np.empty(gv.shape[0], np.int32)
        vpiece[gf.reshape(-1)] = np.repeat(gpiece, 3)
        d = _geo.point_triangle_distance(gv, pieces[vpiece])
        excess = float(d.max())
        # a guard's diameter is at most its piece's diameter + 2 * the largest vertex excess
        pd = np.max(np.linalg.norm(pieces[:, [1, 2, 0]] - pieces, axis=2), axis=1)
        diam = float(np.max(pd)) + 2.0 * excess
    else:
        excess = diam = 0.0
    if diam > diam_bound * (1 + 1e-9):  # pragma: no cover - guaranteed by the construction
        raise RuntimeError(f"guard diameter {diam} exceeds its bound {diam_bound}")
    scene = rtcore_scene.EmbreeScene(robust=True)
    if p:
        TriangleMesh(scene, np.ascontiguousarray(gv - shift, np.float32), np.ascontiguousarray(gf, np.int32))
    prim_src = src.astype(np.int32)[gpiece]  # source triangle of each guard triangle
    nbytes = int(gv.shape[0] * 16 + gf.shape[0] * (12 + 96 + 4))
    return _GuardScene(scene=scene, prim_src=readonly(prim_src), shift=shift, delta_m=delta,
                       tau_m=tau, excess_m=excess, diam_m=diam, n_prims=int(gf.shape[0]), n_pieces=p,
                       nbytes=nbytes)


# ---------------------------------------------------------------------------------------------
# rule 3 casters


class _ExactCaster:
    """Rule 3 in float64 by the voxel walk (the definition every backend agrees with)."""

    name = "exact"

    def __init__(self, tris: NDArray[np.float64], bounds_m: NDArray[np.float64], cell_m: float) -> None:
        self.tris = tris
        extent = float(np.max(bounds_m[1] - bounds_m[0]))
        self.hash: SpatialHash = build_triangle_hash(tris, cell_m=cell_m, radius_m=1e-7 * max(extent, 1.0),
                                                     bounds_m=bounds_m)
        self.rays = 0
        self.confirmed = 0
        self.stats: dict[str, object] = {}

    @property
    def nbytes(self) -> int:
        return int(self.hash.cell_items.nbytes + self.hash.cell_start.nbytes)

    def segments(self, a: NDArray[np.float64], b: NDArray[np.float64], skip: NDArray[np.int64]) -> NDArray[np.bool_]:
        return _geo.segments_blocked(a, b, skip, self.tris, *self.hash.kernel_args(), _geo.INTERSECT_EPS)

    def blocked(self, points: NDArray[np.float64], targets: NDArray[np.float64], normals: NDArray[np.float64],
                indptr: NDArray[np.int64], faces: NDArray[np.int32]
                ) -> NDArray[np.bool_]:
        """(nnz,) bool for a local CSR of pairs (rows = ``points``)."""
        self.rays += int(faces.shape[0])
        if faces.shape[0] == 0:
            return np.zeros(0, bool)
        return _geo.pairs_blocked(points, targets, indptr, faces, self.tris, *self.hash.kernel_args(),
                                  _geo.INTERSECT_EPS)


class _GuardedEmbreeCaster:
    """Rule 3 by embree against guards, blocked decisions certified and the rest confirmed in float64."""

    name = "embree"

    def __init__(self, exact: _ExactCaster, guards: _GuardScene, tail: tuple[NDArray[np.int64], NDArray[np.int32]],
                 double_sided: bool, cos_cap: float, head_radius_m: float, bounds_m: NDArray[np.float64]) -> None:
        self.exact = exact
        self.guards = guards
        self.tail_ptr, self.tail_ids = tail
        self.double_sided = double_sided
        self.cos_cap = cos_cap
        self.head_radius_m = head_radius_m
        self.head_hash = build_triangle_hash(exact.tris, cell_m=max(4.0 * head_radius_m, 0.25),
                                             radius_m=head_radius_m, bounds_m=bounds_m)
        self._no_face_flag = np.zeros(self.tail_ptr.shape[0] - 1, bool)
        # the mesh itself, unguarded: only to propose a blocker for pairs left to confirm
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        self.plain = rtcore_scene.EmbreeScene(robust=True)
        t = exact.tris.shape[0]
        if t:
            TriangleMesh(self.plain, np.ascontiguousarray(exact.tris.reshape(-1, 3) - guards.shift, np.float32),
                         np.arange(3 * t, dtype=np.int32).reshape(-1, 3))
        self.rays = 0
        self.confirmed = 0
        self.proposed_blocked = 0
        self.head_pairs = 0

    @property
    def tris(self) -> NDArray[np.float64]:
        return self.exact.tris

    @property
    def nbytes(self) -> int:
        return int(self.exact.nbytes + self.guards.nbytes + self.tail_ids.nbytes + self.tail_ptr.nbytes
                   + self.head_hash.cell_items.nbytes + self.head_hash.cell_start.nbytes
                   + self.exact.tris.shape[0] * (36 + 12 + 96))

    def head_lists(self, points: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.int32]]:
        """Triangles within the head radius of each point (CSR)."""
        return _geo.triangles_within_csr(points, np.full(points.shape[0], -1, np.int64), self.exact.tris,
                                         *self.head_hash.kernel_args(), self.head_radius_m)

    def blocked(self, points: NDArray[np.float64], targets: NDArray[np.float64], normals: NDArray[np.float64],
                indptr: NDArray[np.int64], faces: NDArray[np.int32]
                ) -> NDArray[np.bool_]:
        """(nnz,) bool for a local CSR of pairs (rows = ``points``), equal to the exact rule."""
        m = int(faces.shape[0])
        if m == 0:
            return np.zeros(0, bool)
        g = self.guards
        org, dirs, tfar, confirm = _geo.guard_rays(points, targets, normals, indptr, faces, self.double_sided,
                                                   g.shift, g.delta_m, g.tau_m, self.cos_cap,
                                                   np.zeros(points.shape[0], bool), self._no_face_flag)
        if g.n_prims:
            prim = g.scene.run(org, dirs, dists=tfar, query="INTERSECT")
            prim = np.where(confirm, -1, prim).astype(np.int32)
        else:
            prim = np.full(m, -1, np.int32)
        del tfar
        self.rays += m
        head_ptr, head_ids = self.head_lists(points)
        self.head_pairs += int(head_ids.shape[0])
        blocked, confirm = _geo.guard_decide(points, targets, indptr, faces, self.tris, prim, g.prim_src,
                                             1, confirm, _geo.INTERSECT_EPS, self.tail_ptr,
                                             self.tail_ids, head_ptr, head_ids)
        idx = np.flatnonzero(confirm)
        if idx.size:
            rows = np.repeat(np.arange(points.shape[0]), np.diff(indptr))[idx]
            j = faces[idx]
            a, b = points[rows], targets[j]
            # most pairs left are a ray that grazed one guard and is blocked further on: ask the
            # unguarded mesh for its first triangle and accept it only if the float64 rule does
            length = np.linalg.norm(b - a, axis=1)
            k = self.plain.run(org[idx], dirs[idx], dists=(length * (1.0 - 1e-6)).astype(np.float32),
                               query="INTERSECT").astype(np.int64)
            sel = np.flatnonzero((k >= 0) & (k != j))
            if sel.size:
                hit = _geo.segment_triangle_intersect(a[sel], b[sel], self.tris[k[sel]], _geo.INTERSECT_EPS)[0]
                blocked[idx[sel[hit]]] = True
                self.proposed_blocked += int(hit.sum())
                keep = np.ones(idx.size, bool)
                keep[sel[hit]] = False
                idx, a, b, j = idx[keep], a[keep], b[keep], j[keep]
            if idx.size:
                self.confirmed += int(idx.size)
                blocked[idx] = self.exact.segments(a, b, j.astype(np.int64))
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


# ---------------------------------------------------------------------------------------------
# candidates and the blocked pass


class _Candidates:
    """Rules 1, 2 and the pitch filter over a subset of faces (ids returned are global)."""

    def __init__(self, centroids: NDArray[np.float64], normals: NDArray[np.float64], rules: RuleParams,
                 subset: NDArray[np.int64] | None = None) -> None:
        self.rules = rules
        self.subset = subset
        c = centroids if subset is None else centroids[subset]
        nrm = normals if subset is None else normals[subset]
        self.c = np.ascontiguousarray(c, np.float64)
        self.n = np.ascontiguousarray(nrm, np.float64)
        self.hash = build_point_hash(self.c, cell_m=max(rules.distance_m / 4.0, 1e-3))

    def _args(self) -> tuple:
        r = self.rules
        return (self.c, self.n, *self.hash.kernel_args(), r.distance_m, r.cos_min, r.double_sided, r.sin_lo, r.sin_hi)

    def counts(self, points: NDArray[np.float64]) -> NDArray[np.int64]:
        if self.c.shape[0] == 0:
            return np.zeros(points.shape[0], np.int64)
        return _geo.visibility_candidate_counts(points, *self._args())

    def rows(self, points: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.int32]]:
        if self.c.shape[0] == 0:
            return np.zeros(points.shape[0] + 1, np.int64), np.zeros(0, np.int32)
        indptr, faces = _geo.visibility_candidates(points, *self._args())
        if self.subset is not None:
            faces = self.subset[faces].astype(np.int32)  # subset ascending: rows stay sorted
        return indptr, faces


@dataclass
class _Budget:
    """Running memory account of the stage (bytes)."""

    budget: int
    fixed: int
    auto: bool
    per_pair: int = 4 + _DOWNSTREAM_BYTES_PER_PAIR

    def need(self, pairs: float, work: int) -> float:
        return self.fixed + work + pairs * self.per_pair

    def refuse(self, pairs: float, work: int, what: str) -> None:
        need = self.need(pairs, work)
        if need <= self.budget:
            return
        mib = 2 ** 20
        default = " (the default: half of this machine's physical memory)" if self.auto else ""
        matrix = (f"{what} {pairs:,.0f} visible sight lines x {self.per_pair} B (the int32 matrix and the planner's "
                  f"copies of it) + " if pairs > 0 else "")
        raise ConfigError(
            f"the visibility stage would need about {need / mib:,.0f} MiB ({matrix}{(self.fixed + work) / mib:,.0f} "
            f"MiB of ray-casting structures and working arrays); visibility.memory_budget_mb allows "
            f"{self.budget / mib:,.0f} MiB{default}. Raise visibility.memory_budget_mb, lower "
            f"visibility.visible_distance_m, or raise grid.interval_m")


def _block_ends(n: int, sample_rows: NDArray[np.int64], sample_counts: NDArray[np.int64],
                chunk_pairs: int) -> NDArray[np.int64]:
    """Row block ends with about ``chunk_pairs`` candidates each, predicted from a sample of row counts.

    A row's count is predicted by the nearest sampled row's (rows are in grid
    order, so neighbours have similar counts); deterministic.
    """
    if n == 0:
        return np.zeros(0, np.int64)
    if sample_rows.size == 0:
        return np.array([n], np.int64)
    idx = np.searchsorted(sample_rows, np.arange(n), side="left").clip(0, sample_rows.size - 1)
    prev = (idx - 1).clip(0)
    nearer = np.abs(sample_rows[prev] - np.arange(n)) < np.abs(sample_rows[idx] - np.arange(n))
    pred = np.where(nearer, sample_counts[prev], sample_counts[idx]).astype(np.float64) + 1.0
    cum = np.cumsum(pred)
    ends = np.searchsorted(cum, np.arange(1, int(cum[-1] // chunk_pairs) + 1) * float(chunk_pairs), side="left")
    ends = np.unique(np.concatenate([ends.clip(1, n), [n]]))
    return ends.astype(np.int64)


def _pairs_pass(points: NDArray[np.float64], cand: _Candidates, caster: Any, targets: NDArray[np.float64],
                normals_used: NDArray[np.float64], chunk_pairs: int,
                budget: _Budget | None, progress: Progress | None, stage: str, seconds: dict[str, float],
                cand_count: NDArray[np.int64] | None = None,
                sample: tuple[NDArray[np.int64], NDArray[np.int64]] | None = None,
                ) -> tuple[NDArray[np.int64], NDArray[np.int32], int]:
    """The visible pairs of ``points``, in blocks of rows of about ``chunk_pairs`` candidates.

    Block ends are predicted from ``sample`` (sampled row ids and their
    candidate counts), or from the counts of an evenly spaced sample taken
    here; a block that turns out more than 4 x denser is split in two before
    it is cast. Returns ``indptr (n + 1,) int64``, ``faces (nnz,) int32``
    (global ids, sorted per row) and the number of candidate pairs;
    ``cand_count`` (f,) is incremented with the candidate count of each face.
    """
    n = points.shape[0]
    row_vis = np.zeros(n, np.int64)
    parts: list[NDArray[np.int32]] = []
    total_cand = 0
    total_vis = 0
    if sample is None:
        srows = _sample_rows(n, _SAMPLE_ROWS)
        sample = (srows, cand.counts(points[srows]) if srows.size else np.zeros(0, np.int64))
    ends = list(_block_ends(n, sample[0], sample[1], chunk_pairs)[::-1])
    r0 = 0
    while ends:
        r1 = int(ends.pop())
        t0 = time.perf_counter()
        lp, lf = cand.rows(points[r0:r1])
        seconds["candidates"] = seconds.get("candidates", 0.0) + time.perf_counter() - t0
        m = int(lf.shape[0])
        if m > 4 * chunk_pairs and r1 - r0 > 1:
            # far denser than predicted: split the block (decided by the data alone)
            ends += [r1, (r0 + r1) // 2]
            continue
        t0 = time.perf_counter()
        blocked = caster.blocked(points[r0:r1], targets, normals_used, lp, lf)
        seconds["rays"] = seconds.get("rays", 0.0) + time.perf_counter() - t0
        vis = ~blocked
        keep = lf[vis]
        parts.append(keep)
        rows = np.repeat(np.arange(r1 - r0), np.diff(lp))
        row_vis[r0:r1] = np.bincount(rows[vis], minlength=r1 - r0)
        if cand_count is not None and m:
            cand_count += np.bincount(lf, minlength=cand_count.shape[0])
        total_cand += m
        total_vis += int(keep.shape[0])
        if budget is not None:
            budget.refuse(total_vis, 4 * chunk_pairs * _WORK_BYTES_PER_PAIR, "already")
        r0 = r1
        if progress is not None:
            progress(stage, r0 / n)
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(row_vis, out=indptr[1:])
    faces = np.concatenate(parts) if parts else np.zeros(0, np.int32)
    return indptr, faces.astype(np.int32, copy=False), total_cand


#: Candidate pairs (a viewpoint and a face within rules 1 and 2) that the whole stage decides per second, by
#: backend, for the up-front estimate of :func:`visibility_work`. Measured as CPU seconds (time.process_time)
#: of compute_visibility on the 2-core reference machine, rounded down: embree 7.8e5 per s on beamslab (78k
#: faces, 5.0M pairs), 1.2e6 on the built-in bridge remeshed to 113k faces (6.4M pairs), 5.7e5 (wall) at 735k
#: faces (42M pairs); exact 5.6e5 on beamslab, 2.2e5 at 113k faces.
CANDIDATE_PAIRS_PER_S: dict[str, float] = {"embree": 5.0e5, "exact": 2.0e5}

#: What shortens the visibility stage (the warning of an over-large estimate names it).
_VIS_SETTINGS = ("lower visibility.visible_distance_m (the pairs grow with its cube), raise grid.interval_m "
                 "(fewer viewpoints), or give the model fewer, larger faces (model.remesh_max_edge_m with "
                 "model.remesh = \"uniform\")")


def visibility_work(candidate_pairs: float, backend: str) -> WorkEstimate:
    """The visibility stage's work, known before any ray is cast: its candidate pairs (estimated from a sample)."""
    return WorkEstimate(candidate_pairs, "candidate sight lines", CANDIDATE_PAIRS_PER_S[backend])


def _sample_rows(n: int, k: int) -> NDArray[np.int64]:
    """``k`` evenly spaced row ids of ``n`` (deterministic), ascending and distinct."""
    if n == 0:
        return np.zeros(0, np.int64)
    return np.unique(np.linspace(0, n - 1, min(n, k)).round().astype(np.int64))


def compute_visibility(
    structure: Structure,
    space: ViewpointSpace,
    cfg: VisibilityConfig,
    zones: Sequence[Zone] = (),
    progress: Progress | None = None,
    fov_half_vertical_deg: float = 0.0,
    *,
    reorient_back_faces: bool = False,
) -> Visibility:
    """Visibility of every target face from every free viewpoint (module notes give the rules).

    Parameters
    ----------
    structure : Structure
        Target (faces to see) and obstacles (occluders only).
    space : ViewpointSpace
        Free viewpoints (``points_m``); its ``nofly_points_m`` feed the no-fly reason.
    cfg : VisibilityConfig
        Distance, incidence, pitch range, backend and memory budget.
    zones : sequence of zones
        Accepted for symmetry with the other stages; the no-fly reason uses the
        grid points the viewpoint space already rejected for lying in zones.
    progress : callable(stage: str, fraction: float), optional
        Stages ``"visibility.setup"`` (the estimate and the ray casters, between
        their parts), ``"visibility.rays"`` (after every block of rows),
        ``"visibility.back_faces"``, ``"visibility.reasons"``.
    fov_half_vertical_deg : float
        Half the camera's vertical field of view, degrees [0, 90]: widens the pitch range.
    reorient_back_faces : bool
        Re-orient the faces that the free points see only from their back
        (``model.orient_normals = "viewpoints"``): their back views become their
        rows, and they are listed in ``reoriented_faces`` (the caller flips them
        in the structure). Otherwise they are listed in ``back_side_faces`` and a
        warning names the setting.

    Returns
    -------
    Visibility

    Raises
    ------
    ConfigError
        The matrix would not fit in ``visibility.memory_budget_mb`` (the message
        gives the estimate), or a setting is out of range.
    """
    rules = RuleParams.from_config(cfg, fov_half_vertical_deg, bool(structure.double_sided))
    backend = _resolve_backend(cfg.backend)
    t_all = time.perf_counter()
    seconds: dict[str, float] = {}
    D = rules.distance_m

    centroids = np.ascontiguousarray(structure.face_centroid_m, np.float64)
    normals = np.ascontiguousarray(structure.face_normal, np.float64)
    area = np.asarray(structure.face_area_m2, np.float64)
    weight = np.asarray(structure.face_weight, np.int64)
    f = centroids.shape[0]
    points = np.ascontiguousarray(space.points_m, np.float64).reshape(-1, 3)
    nofly = np.ascontiguousarray(getattr(space, "nofly_points_m", np.zeros((0, 3))), np.float64).reshape(-1, 3)
    n = points.shape[0]

    def setup(fraction: float) -> None:
        if progress is not None:
            progress("visibility.setup", fraction)

    # ---- the work, from an evenly spaced sample of rows, before anything big is built -----
    setup(0.0)
    t0 = time.perf_counter()
    cand = _Candidates(centroids, normals, rules)
    srows = _sample_rows(n, _SAMPLE_ROWS)
    scount = cand.counts(points[srows]) if srows.size else np.zeros(0, np.int64)
    est_cand = float(scount.mean()) * n if srows.size else 0.0
    announce_long_stage(logger, "the visibility stage", visibility_work(est_cand, backend), _VIS_SETTINGS)
    seconds["estimate"] = time.perf_counter() - t0
    setup(0.1)

    # ---- ray casters (shares of the set-up: its parts' times at 735k faces) ------
    t0 = time.perf_counter()
    tris = np.ascontiguousarray(structure.all_triangles_m, np.float64)
    allp = np.concatenate([points, nofly, centroids], axis=0)
    lo = allp.min(axis=0) if allp.size else np.zeros(3)
    hi = allp.max(axis=0) if allp.size else np.zeros(3)
    pad = 0.01 * max(float(np.max(hi - lo)), 1.0)
    bounds = np.stack([lo - pad, hi + pad])
    # ray-walk cells holding ~8 target triangles each on average (sqrt(8 * mean face area)),
    # within [D/8, D]: big cells make every ray test hundreds of triangles
    mean_area = float(area.mean()) if f else D * D
    cell = min(max(math.sqrt(8.0 * mean_area), D / 8.0), D)
    exact = _ExactCaster(tris, bounds, cell)
    setup(0.15)
    budget = _Budget(budget=memory_budget_bytes(cfg), fixed=int(exact.nbytes + 200 * (n + f + nofly.shape[0])),
                     auto=cfg.memory_budget_mb == 0)
    budget.refuse(0, 0, "")
    caster: _ExactCaster | _GuardedEmbreeCaster = exact
    guard_stats: dict[str, object] = {}
    if backend == "embree" and n and f:
        pieces, src, fat, fnormal, delta, tau, diam_bound, _coord = _build_guards(tris, lo, hi, D)
        setup(0.25)
        budget.fixed += _guard_bytes(pieces.shape[0])
        budget.refuse(0, 0, "")
        guards = _make_guard_scene(pieces, src, fat, fnormal, delta, tau, 0.5 * (lo + hi), diam_bound)
        setup(0.55)
        del pieces, src, fat, fnormal
        cos_cap = max(rules.cos_min, _COS_CAP)
        r_tail = delta / cos_cap + 3.0 * tau + 1e-9
        r_head = tau + guards.excess_m + 1e-9
        th = build_triangle_hash(tris, cell_m=max(4.0 * r_tail, 0.25), radius_m=r_tail, bounds_m=bounds)
        tail = _geo.triangles_within_csr(centroids, np.arange(f, dtype=np.int64), tris, *th.kernel_args(), r_tail)
        del th
        setup(0.85)
        caster = _GuardedEmbreeCaster(exact, guards, tail, rules.double_sided, cos_cap, r_head, bounds)
        guard_stats = {"guard_pieces": int(guards.n_pieces), "guard_triangles": int(guards.n_prims),
                       "guard_delta_m": float(delta), "guard_tau_m": float(tau),
                       "guard_excess_m": float(guards.excess_m), "guard_diameter_m": float(guards.diam_m),
                       "tail_radius_m": float(r_tail), "head_radius_m": float(r_head),
                       "faces_with_tail_neighbours": int(np.count_nonzero(np.diff(tail[0]))),
                       "tail_neighbours": int(tail[1].shape[0])}
    seconds["ray_setup"] = time.perf_counter() - t0

    # ---- memory estimate from the same sample of rows ------------------------
    t0 = time.perf_counter()
    est_vis = est_cand
    if scount.sum() > 0:
        step = int(math.ceil(scount.sum() / _SAMPLE_PAIRS))
        rr = srows[::step]
        lp, lf = cand.rows(points[rr])
        if lf.size:
            bl = caster.blocked(points[rr], centroids, normals, lp, lf)
            est_vis = est_cand * float(1.0 - bl.mean())
        for counter in ("rays", "confirmed", "proposed_blocked", "head_pairs"):
            if hasattr(caster, counter):
                setattr(caster, counter, 0)
    budget.refuse(est_vis, 4 * _MIN_CHUNK_PAIRS * _WORK_BYTES_PER_PAIR, "an estimated")
    free = budget.budget - budget.need(est_vis, 0)
    chunk_pairs = int(np.clip(0.025 * free / _WORK_BYTES_PER_PAIR, _MIN_CHUNK_PAIRS, _MAX_CHUNK_PAIRS))
    seconds["estimate"] += time.perf_counter() - t0
    setup(1.0)

    # ---- rule 3 on every candidate pair ----------------------------------------
    cand_count = np.zeros(f, np.int64)
    indptr, faces, n_cand = _pairs_pass(points, cand, caster, centroids, normals, chunk_pairs, budget,
                                        progress, "visibility.rays", seconds, cand_count, sample=(srows, scount))
    view_count = np.bincount(faces, minlength=f).astype(np.int32)

    # ---- faces seen only from their back ----------------------------------------
    t0 = time.perf_counter()
    back_count = np.zeros(f, np.int32)
    back_side = np.zeros(0, np.int64)
    reoriented = np.zeros(0, np.int64)
    n_cand_back = 0
    if f and n and not rules.double_sided:
        sel = np.flatnonzero(view_count == 0)
        if sel.size:
            flipped = normals.copy()
            flipped[sel] *= -1.0
            cand_b = _Candidates(centroids, flipped, rules, subset=sel)
            budget_b = _Budget(budget.budget, budget.fixed + int(faces.shape[0]) * budget.per_pair, budget.auto)
            ip_b, f_b, n_cand_back = _pairs_pass(points, cand_b, caster, centroids, flipped, chunk_pairs,
                                                 budget_b, progress, "visibility.back_faces", seconds)
            back_count = np.bincount(f_b, minlength=f).astype(np.int32)
            seen_back = sel[back_count[sel] > 0]
            if reorient_back_faces and seen_back.size:
                indptr, faces = _geo.merge_csr_rows(indptr, faces, ip_b, f_b)
                view_count = view_count + back_count
                reoriented = seen_back
            else:
                back_side = seen_back
            del ip_b, f_b
    seconds["back_faces"] = time.perf_counter() - t0

    # ---- reasons for never-visible faces -----------------------------------------
    t0 = time.perf_counter()
    nofly_count = np.zeros(f, np.int64)
    nofly_pairs = 0
    never = np.flatnonzero(view_count == 0)
    if nofly.shape[0] and never.size:
        cand_n = _Candidates(centroids, normals, rules, subset=never)
        _, f_n, nofly_pairs = _pairs_pass(nofly, cand_n, caster, centroids, normals, chunk_pairs,
                                          None, None, "visibility.reasons", {})
        nofly_count = np.bincount(f_n, minlength=f)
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
    if back_side.size and total > 0:
        c2 = view_count.astype(np.int64)
        c2[back_side] += back_count[back_side]
        achievable_re = float(area[c2 >= weight].sum() / total)
    else:
        achievable_re = achievable
    if progress is not None:
        progress("visibility.reasons", 1.0)
    seconds["reasons"] = time.perf_counter() - t0
    seconds["total"] = time.perf_counter() - t_all

    back_area = float(area[back_side].sum())
    re_area = float(area[reoriented].sum())
    if back_side.size:
        logger.warning(
            "%d target faces (%.2f m2, %.1f%% of the target area) are seen by the free viewpoints only from their "
            "back side: their normals probably point into the structure. Set model.orient_normals = \"viewpoints\" "
            "to re-orient them toward the viewpoints (achievable coverage %.2f%% -> %.2f%%), or model.double_sided "
            "= true", back_side.size, back_area, 100.0 * back_area / total if total > 0 else 0.0,
            100.0 * achievable, 100.0 * achievable_re)
    if reoriented.size:
        logger.info("re-oriented %d target faces (%.2f m2) seen only from their back side toward the viewpoints",
                    reoriented.size, re_area)

    t_rays = seconds.get("rays", 0.0)
    stats: dict[str, object] = {
        "candidate_pairs": int(n_cand),
        "visible_pairs": int(faces.size),
        "rays_cast": int(caster.rays),
        "rays_per_s": float(n_cand / t_rays) if t_rays > 0 else float("inf"),
        "confirmed_in_float64": int(caster.confirmed),
        "blocked_by_plain_proposal": int(getattr(caster, "proposed_blocked", 0)),
        "head_neighbour_pairs": int(getattr(caster, "head_pairs", 0)),
        "back_face_candidate_pairs": int(n_cand_back),
        "nofly_points": int(nofly.shape[0]),
        "nofly_pairs": int(nofly_pairs),
        "ray_cell_m": float(cell),
        "memory_budget_mb": float(budget.budget / 2 ** 20),
        "memory_estimate_mb": float(budget.need(est_vis, 4 * chunk_pairs * _WORK_BYTES_PER_PAIR) / 2 ** 20),
        "estimated_visible_pairs": float(est_vis),
        "chunk_pairs": int(chunk_pairs),
        **guard_stats,
        "seconds": seconds,
    }
    logger.info("visibility (%s): %d points x %d faces, %d candidate pairs, %d visible, achievable %.4f, %.2f s",
                backend, n, f, n_cand, faces.size, achievable, seconds["total"])
    return Visibility(
        indptr=readonly(indptr),
        faces=readonly(faces.astype(np.int32, copy=False)),
        view_count=readonly(view_count.astype(np.int32)),
        reason=readonly(reason),
        unreachable_area_m2_by_reason=by_reason,
        achievable_coverage=achievable,
        backend=backend,
        stats=stats,
        back_side_faces=readonly(back_side.astype(np.int32)),
        reoriented_faces=readonly(reoriented.astype(np.int32)),
        back_side_area_m2=back_area,
        reoriented_area_m2=re_area,
        achievable_if_reoriented=achievable_re,
    )
