"""Baseline plans to compare the optimisers with: a QGroundControl-Structure-Scan-like layered orbit.

QGroundControl's *Structure Scan* flies closed loops around a structure's
footprint polygon, offset outward by a scan distance, one loop per layer from
the bottom to the top, triggering the camera every ``trigger distance`` with the
camera pointed horizontally at the structure under a fixed gimbal pitch.
:func:`layered_orbit` builds such a plan for a :class:`~missionplan.structure.Structure`
and evaluates it with the project's own visibility rules (no viewpoint grid).

Decisions
---------
* Footprint: the 2-D convex hull of ALL target vertices (``footprint="hull"``),
  their axis-aligned xy rectangle (``"rect"``), or a user polygon ((m, 2) array,
  like the polygon a QGC user draws; its convex hull is used). The loop is the
  footprint offset outward by ``standoff_m`` with ROUND corners (the Minkowski
  sum with a disc), so every loop point is exactly ``standoff_m`` (horizontally)
  from the footprint. Photos are spaced evenly along each loop at most
  ``photo_spacing_m`` apart (by arc length on the offset curve); the flown legs
  are the straight chords between consecutive photos.
* Overhangs: with the hull of the whole target (the default) every loop point is
  at least ``standoff_m`` from every target point, so a loop cannot cut through a
  deck that overhangs the piers. A user footprint smaller than the structure
  (what a real Structure Scan around the piers would do) can put points inside
  or too near the structure: every photo point is checked with the exact
  :class:`~missionplan.space.safety.SafetyChecker` (clearance to target AND obstacle
  triangles, inside a closed part, below the minimum height, inside a no-fly
  zone) and DROPPED when it fails; :attr:`OrbitPlan.dropped_by_reason` counts
  them. The remaining points are still joined in order; legs that then violate
  the safety distance or a zone are counted in :attr:`OrbitPlan.unsafe_legs`
  and NOT repaired (such a plan must not be flown: ``is_safe`` is False).
* Layers: heights ``z_0 + k * layer_spacing_m``, ``z_0`` = max(lowest target
  point, ground + ``min_height_m``), up to the first layer at or above the
  target's top. After each loop the vehicle closes the loop (back to its first
  kept photo) and climbs to the next layer's first photo.
* Camera: horizontal inward normal of the loop (towards the nearest footprint
  point), tilted by ``gimbal_pitch_deg`` (+ up). The optional top layer
  (``top_layer=True``) is a lawn-mower pattern over the footprint at
  ``top_z + standoff_m``, lines along x, ``top_line_spacing_m`` apart, photos
  pointing straight down (pitch -90).
* Evaluation (:func:`orbit_coverage`): the photo positions are handed to
  :func:`missionplan.visibility.compute_visibility` as a point set in place of a
  viewpoint space, so the SAME rules and ray engine as the grid methods decide
  which faces each position sees (distance <= visible distance, incidence <=
  max incidence, gimbal pitch range widened by the half vertical FOV, first ray
  hit, float64 confirmation near edges). A photo sees the visible faces whose
  centroid is inside its field of view (:func:`missionplan.visibility.camera.in_view`).
  Coverage by points counts, per face, the DISTINCT positions that see it;
  coverage by poses the distinct positions whose photo sees it; a face is
  covered when the count reaches its weight; both are covered area over the
  TOTAL target area.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError

from missionplan.visibility.camera import CameraConfig, _view_matrix, direction_pitch_yaw
from missionplan.errors import PlannerError
from missionplan.arrays import readonly
from missionplan.space.safety import SafetyChecker
from missionplan.structure.structure import Structure
from missionplan.visibility.matrix import VisibilityConfig, compute_visibility
from missionplan.space.zones import Zone, points_in_zones, segments_hit_zones

__all__ = ["OrbitCoverage", "OrbitPlan", "footprint_polygon", "layered_orbit", "offset_loop", "orbit_coverage"]

logger = logging.getLogger(__name__)

#: Drop reasons of photo points (keys of :attr:`OrbitPlan.dropped_by_reason`).
DROP_REASONS = ("too_close", "inside", "no_fly_zone", "below_min_height")


def _check_pos(name: str, v: float, allow_zero: bool = False) -> float:
    ok = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(float(v))
    if ok:
        ok = float(v) >= 0.0 if allow_zero else float(v) > 0.0
    if not ok:
        raise PlannerError(f"{name} = {v!r} must be a finite number {'>= 0' if allow_zero else '> 0'} (metres)")
    return float(v)


# --------------------------------------------------------------------------- geometry


def footprint_polygon(points_xy_m: ArrayLike) -> NDArray[np.float64]:
    """Convex hull of 2-D points, counter-clockwise, without repeating the first vertex.

    Parameters
    ----------
    points_xy_m : (n, 2) float64
        Points in the local xy plane, metres (n >= 1).

    Returns
    -------
    (m, 2) float64
        Hull vertices, counter-clockwise. Degenerate inputs give a 2-gon (the
        two extreme points of collinear input) or a single point.
    """
    p = np.asarray(points_xy_m, np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] == 0 or not np.all(np.isfinite(p)):
        raise PlannerError(f"footprint points must be a non-empty finite (n, 2) array, got shape {p.shape}")
    u = np.unique(p, axis=0)
    if u.shape[0] >= 3:
        try:
            hull = ConvexHull(u)
            return np.ascontiguousarray(u[hull.vertices])  # ccw for 2-D input
        except QhullError:
            pass  # collinear
    if u.shape[0] == 1:
        return u.copy()
    c = u.mean(axis=0)
    _, _, vt = np.linalg.svd(u - c)
    t = (u - c) @ vt[0]
    return np.stack([u[np.argmin(t)], u[np.argmax(t)]])


def offset_loop(polygon_xy_m: ArrayLike, standoff_m: float,
                spacing_m: float) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Evenly spaced points on the round-cornered outward offset of a convex polygon.

    Parameters
    ----------
    polygon_xy_m : (m, 2) float64
        Convex polygon, counter-clockwise (a 2-gon or a single point allowed).
    standoff_m : float
        Offset distance, metres (> 0).
    spacing_m : float
        Largest arc-length spacing between consecutive points, metres (> 0).

    Returns
    -------
    points_xy_m : (k, 2) float64
        Points on the offset curve (each exactly ``standoff_m`` from the polygon),
        counter-clockwise, k >= 3.
    inward_xy : (k, 2) float64
        Unit horizontal direction from each point to its nearest polygon point.
    curve_length_m : float
        Length of the offset curve (perimeter + 2 pi standoff).
    """
    V = np.asarray(polygon_xy_m, np.float64)
    d = _check_pos("standoff_m", standoff_m)
    h = _check_pos("spacing_m", spacing_m)
    m = V.shape[0]
    # pieces: arc around vertex i (from normal n_{i-1} to n_i), then edge i shifted by d * n_i
    if m == 1:
        arcs = [(V[0], 0.0, 2.0 * math.pi)]
        edges: list[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]] = []
    else:
        nxt = np.roll(V, -1, axis=0)
        e = nxt - V
        L = np.linalg.norm(e, axis=1)
        if np.any(L <= 0):
            raise PlannerError("footprint polygon has repeated vertices")
        n = np.stack([e[:, 1], -e[:, 0]], axis=1) / L[:, None]  # outward for ccw
        ang = np.arctan2(n[:, 1], n[:, 0])
        arcs = []
        edges = []
        for i in range(m):
            a0 = ang[i - 1]
            turn = (ang[i] - a0) % (2.0 * math.pi)
            if m == 2:
                turn = math.pi
            arcs.append((V[i], float(a0), float(turn)))
            edges.append((V[i] + d * n[i], nxt[i] + d * n[i], n[i]))
    lengths: list[float] = []
    pieces: list[tuple[str, int]] = []
    for i in range(len(arcs)):
        lengths.append(d * arcs[i][2])
        pieces.append(("arc", i))
        if i < len(edges):
            lengths.append(float(np.linalg.norm(edges[i][1] - edges[i][0])))
            pieces.append(("edge", i))
    total = math.fsum(lengths)
    k = max(3, int(math.ceil(total / h - 1e-9)))
    s = np.arange(k) * (total / k)
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    which = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(pieces) - 1)
    pts = np.zeros((k, 2))
    inward = np.zeros((k, 2))
    for t in range(k):
        kind, i = pieces[which[t]]
        u = s[t] - cum[which[t]]
        if kind == "arc":
            c, a0, turn = arcs[i]
            a = a0 + (u / d if d > 0 else 0.0)
            out = np.array([math.cos(a), math.sin(a)])
            pts[t] = c + d * out
            inward[t] = -out
        else:
            a, b, nn = edges[i]
            Le = float(np.linalg.norm(b - a))
            pts[t] = a + (b - a) * (u / Le if Le > 0 else 0.0)
            inward[t] = -nn
    return pts, inward, total


# --------------------------------------------------------------------------- evaluation


@dataclass(frozen=True, eq=False)
class _PointSet:
    """The two attributes of a ViewpointSpace that :func:`compute_visibility` reads."""

    points_m: NDArray[np.float64]
    nofly_points_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))


@dataclass(frozen=True, eq=False, kw_only=True)
class OrbitCoverage:
    """What a set of photos (position + direction) sees, by the project's rules.

    Attributes
    ----------
    coverage_by_points : float
        Area share (over the total target area) of faces seen, without FOV, from
        at least ``face_weight`` distinct photo positions.
    coverage_by_poses : float
        The same with each photo's field of view applied.
    view_count : (f,) int32
        Distinct photo positions that see each face (no FOV).
    pose_count : (f,) int32
        Distinct photo positions whose photo sees each face.
    vis_indptr : (k + 1,) int64
    vis_faces : (q,) int32
        CSR: faces visible from each photo position (no FOV), ascending.
    pose_indptr : (k + 1,) int64
    pose_faces : (r,) int32
        CSR: faces each photo sees (visible and in the FOV), ascending.
    """

    coverage_by_points: float
    coverage_by_poses: float
    view_count: NDArray[np.int32]
    pose_count: NDArray[np.int32]
    vis_indptr: NDArray[np.int64]
    vis_faces: NDArray[np.int32]
    pose_indptr: NDArray[np.int64]
    pose_faces: NDArray[np.int32]


def orbit_coverage(structure: Structure, positions_m: ArrayLike, directions: ArrayLike, camera: CameraConfig,
                   visibility: VisibilityConfig, *, fov_half_vertical_deg: float = 0.0) -> OrbitCoverage:
    """Coverage of photos taken at ``positions_m`` along ``directions``.

    Parameters
    ----------
    structure : Structure
    positions_m : (k, 3) float64
        Photo positions, local frame, metres (not necessarily grid points).
    directions : (k, 3) float64
        Camera axes (any non-zero length).
    camera : CameraConfig
        Field of view.
    visibility : VisibilityConfig
        Visible distance, max incidence, pitch range and ray backend (as for the grid).
    fov_half_vertical_deg : float
        Widening of the pitch filter, as in :func:`compute_visibility`.

    Returns
    -------
    OrbitCoverage
        Photos at the same position (exactly equal coordinates) count as one position.
    """
    p = np.asarray(positions_m, np.float64).reshape(-1, 3)
    dirs = np.asarray(directions, np.float64).reshape(-1, 3)
    if p.shape != dirs.shape:
        raise PlannerError(f"positions_m {p.shape} and directions {dirs.shape} must have the same shape")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(dirs))):
        raise PlannerError("positions_m and directions must be finite")
    if p.shape[0] and np.any(np.linalg.norm(dirs, axis=1) == 0):
        raise PlannerError("directions contains a zero vector")
    f = structure.n_faces
    k = p.shape[0]
    if k:
        vis = compute_visibility(structure, _PointSet(np.ascontiguousarray(p)), visibility,  # type: ignore[arg-type]
                                 fov_half_vertical_deg=fov_half_vertical_deg)
        vptr, vfaces = np.asarray(vis.indptr, np.int64), np.asarray(vis.faces, np.int32)
    else:
        vptr, vfaces = np.zeros(1, np.int64), np.zeros(0, np.int32)
    cent = structure.face_centroid_m
    keep_parts: list[NDArray[np.int32]] = []
    counts = np.zeros(k, np.int64)
    for i in range(k):
        fa = vfaces[vptr[i]:vptr[i + 1]]
        if fa.size:
            seen = _view_matrix(camera, dirs[i:i + 1], cent[fa] - p[i])[0]
            keep_parts.append(fa[seen])
            counts[i] = int(seen.sum())
    pptr = np.zeros(k + 1, np.int64)
    np.cumsum(counts, out=pptr[1:])
    pfaces = np.concatenate(keep_parts).astype(np.int32) if keep_parts else np.zeros(0, np.int32)
    # distinct positions
    _, pos_id = np.unique(p, axis=0, return_inverse=True) if k else (None, np.zeros(0, np.int64))
    pos_id = np.asarray(pos_id).reshape(-1)

    def distinct_count(ptr: NDArray[np.int64], faces: NDArray[np.int32]) -> NDArray[np.int32]:
        if faces.size == 0:
            return np.zeros(f, np.int32)
        rows = np.repeat(pos_id, np.diff(ptr))
        pairs = np.unique(np.stack([rows, faces.astype(np.int64)], axis=1), axis=0)
        return np.bincount(pairs[:, 1], minlength=f).astype(np.int32)

    view_count = distinct_count(vptr, vfaces)
    pose_count = distinct_count(pptr, pfaces)
    area = np.asarray(structure.face_area_m2, np.float64)
    w = np.asarray(structure.face_weight, np.int64)
    total = math.fsum(area.tolist())

    def share(c: NDArray[np.int32]) -> float:
        return math.fsum(area[c >= w].tolist()) / total if total > 0 else 0.0

    return OrbitCoverage(
        coverage_by_points=share(view_count), coverage_by_poses=share(pose_count),
        view_count=readonly(view_count), pose_count=readonly(pose_count),
        vis_indptr=readonly(vptr), vis_faces=readonly(vfaces),
        pose_indptr=readonly(pptr), pose_faces=readonly(pfaces),
    )


# --------------------------------------------------------------------------- the orbit


@dataclass(frozen=True, eq=False, kw_only=True)
class OrbitPlan:
    """A layered-orbit (Structure-Scan-like) plan in the local frame.

    Attributes
    ----------
    positions_m : (k, 3) float64
        Kept photo positions in flight order, metres.
    directions : (k, 3) float64
        Unit camera axes.
    pitch_deg, yaw_local_deg : (k,) float64
        Gimbal pitch (+ up) and local yaw (CCW from +x) of each photo.
    layer : (k,) int32
        Layer of each photo (0 = lowest loop; ``n_loops`` = the top lawn-mower layer).
    waypoints_m : (w, 3) float64
        The flown polyline: photos, loop closures and climbs (no takeoff/landing legs).
    path_length_m : float
        Length of ``waypoints_m``, metres.
    layer_z_m : (L,) float64
        Loop heights.
    footprint_xy_m : (m, 2) float64
        The footprint polygon the loops are offset from (ccw).
    standoff_m, gimbal_pitch_deg, photo_spacing_m, layer_spacing_m : float
        Settings used.
    n_planned : int
        Photo points before safety filtering.
    dropped_positions_m : (d, 3) float64
        Photo points removed by the safety check.
    dropped_by_reason : dict[str, int]
        Counts per reason ('too_close', 'inside', 'no_fly_zone', 'below_min_height'; first failing reason).
    unsafe_legs : int
        Legs of ``waypoints_m`` closer than the safety distance to a mesh or touching a no-fly zone.
    min_leg_clearance_m : float
        Smallest leg clearance (capped at 10 x the safety distance), metres.
    coverage : OrbitCoverage or None
        Evaluation (None when ``evaluate=False``).
    """

    positions_m: NDArray[np.float64]
    directions: NDArray[np.float64]
    pitch_deg: NDArray[np.float64]
    yaw_local_deg: NDArray[np.float64]
    layer: NDArray[np.int32]
    waypoints_m: NDArray[np.float64]
    path_length_m: float
    layer_z_m: NDArray[np.float64]
    footprint_xy_m: NDArray[np.float64]
    standoff_m: float
    gimbal_pitch_deg: float
    photo_spacing_m: float
    layer_spacing_m: float
    n_planned: int
    dropped_positions_m: NDArray[np.float64]
    dropped_by_reason: dict[str, int]
    unsafe_legs: int
    min_leg_clearance_m: float
    coverage: OrbitCoverage | None = None

    @property
    def n_photos(self) -> int:
        """Number of kept photos."""
        return int(self.positions_m.shape[0])

    @property
    def n_dropped(self) -> int:
        """Number of photo points removed by the safety check."""
        return int(self.dropped_positions_m.shape[0])

    @property
    def is_safe(self) -> bool:
        """True when no flown leg violates the safety distance or a zone."""
        return self.unsafe_legs == 0


def _lawnmower(poly: NDArray[np.float64], z_m: float, line_spacing_m: float,
               spacing_m: float) -> NDArray[np.float64]:
    """Boustrophedon photo points over a convex polygon (lines along x), (k, 3)."""
    if poly.shape[0] < 3:
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        poly = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    ylo, yhi = float(poly[:, 1].min()), float(poly[:, 1].max())
    nl = max(1, int(math.ceil((yhi - ylo) / line_spacing_m - 1e-9)))
    ys = ylo + (np.arange(nl) + 0.5) * ((yhi - ylo) / nl)
    out = []
    nxt = np.roll(poly, -1, axis=0)
    for li, y in enumerate(ys):
        xs = []
        for a, b in zip(poly, nxt):
            if (a[1] - y) * (b[1] - y) <= 0 and a[1] != b[1]:
                xs.append(a[0] + (y - a[1]) * (b[0] - a[0]) / (b[1] - a[1]))
        if not xs:
            continue
        x0, x1 = min(xs), max(xs)
        n = max(1, int(math.ceil((x1 - x0) / spacing_m - 1e-9)))
        xx = np.linspace(x0, x1, n + 1)
        if li % 2:
            xx = xx[::-1]
        out.append(np.stack([xx, np.full_like(xx, y), np.full_like(xx, z_m)], axis=1))
    return np.concatenate(out) if out else np.zeros((0, 3))


def layered_orbit(
    structure: Structure,
    checker: SafetyChecker,
    camera: CameraConfig,
    standoff_m: float,
    layer_spacing_m: float,
    gimbal_pitch_deg: float,
    safety_distance_m: float,
    zones: Sequence[Zone] = (),
    *,
    photo_spacing_m: float = 1.0,
    min_height_m: float = 1.0,
    footprint: Literal["hull", "rect"] | ArrayLike = "hull",
    top_layer: bool = False,
    top_line_spacing_m: float | None = None,
    visibility: VisibilityConfig | None = None,
    fov_half_vertical_deg: float = 0.0,
    evaluate: bool = True,
) -> OrbitPlan:
    """A QGroundControl-Structure-Scan-like layered orbit around ``structure`` (module notes).

    Parameters
    ----------
    structure : Structure
    checker : SafetyChecker
        Exact clearance / inside / zone tests; its safety distance must be at
        least ``safety_distance_m`` (its search radius).
    camera : CameraConfig
        Field of view and gimbal limits; ``gimbal_pitch_deg`` must lie within them.
    standoff_m : float
        Horizontal distance of the loops from the footprint, metres (> 0).
    layer_spacing_m : float
        Vertical distance between loops, metres (> 0).
    gimbal_pitch_deg : float
        Fixed gimbal pitch of the loop photos, degrees (+ up, 0 = horizontal).
    safety_distance_m : float
        Photo points and legs must keep this distance from every mesh, metres (>= 0).
    zones : sequence of Zone
        No-fly zones (in addition to the checker's own).
    photo_spacing_m : float
        Largest distance between photos along a loop, metres (> 0).
    min_height_m : float
        Lowest loop height above ``structure.ground_z_m``, metres (>= 0).
    footprint : 'hull', 'rect' or (m, 2) float64
        The polygon the loops are offset from (module notes).
    top_layer : bool
        Add a lawn-mower layer at ``top_z + standoff_m`` with nadir photos.
    top_line_spacing_m : float, optional
        Line spacing of the top layer, metres; default ``layer_spacing_m``.
    visibility : VisibilityConfig, optional
        Rules for the evaluation (default ``VisibilityConfig()``).
    fov_half_vertical_deg : float
        Pitch-filter widening passed to the visibility (as the pipeline does).
    evaluate : bool
        Compute :attr:`OrbitPlan.coverage`.

    Returns
    -------
    OrbitPlan

    Raises
    ------
    PlannerError
        Non-positive distances, a pitch outside the camera's gimbal limits, or a
        checker whose safety distance is below ``safety_distance_m``.
    """
    d = _check_pos("standoff_m", standoff_m)
    dz = _check_pos("layer_spacing_m", layer_spacing_m)
    h = _check_pos("photo_spacing_m", photo_spacing_m)
    s = _check_pos("safety_distance_m", safety_distance_m, allow_zero=True)
    _check_pos("min_height_m", min_height_m, allow_zero=True)
    top_sp = dz if top_line_spacing_m is None else _check_pos("top_line_spacing_m", top_line_spacing_m)
    pitch = float(gimbal_pitch_deg)
    if not (math.isfinite(pitch) and camera.pitch_min_deg <= pitch <= camera.pitch_max_deg):
        raise PlannerError(f"gimbal_pitch_deg = {gimbal_pitch_deg!r} is outside the camera's gimbal limits "
                           f"[{camera.pitch_min_deg}, {camera.pitch_max_deg}] deg")
    if top_layer and camera.pitch_min_deg > -90.0:
        raise PlannerError(f"top_layer needs nadir photos (pitch -90) but camera.pitch_min_deg = {camera.pitch_min_deg}")
    if s > checker.safety_distance_m + 1e-12:
        raise PlannerError(f"safety_distance_m = {s} exceeds the checker's safety distance "
                           f"{checker.safety_distance_m} (its search radius); build the checker with at least {s}")
    all_zones = tuple(checker.zones) + tuple(z for z in zones if not any(z is c for c in checker.zones))

    verts = np.asarray(structure.target.vertices, np.float64)
    if isinstance(footprint, str):
        if footprint == "hull":
            poly = footprint_polygon(verts[:, :2])
        elif footprint == "rect":
            lo, hi = verts[:, :2].min(axis=0), verts[:, :2].max(axis=0)
            poly = footprint_polygon(np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]]))
        else:
            raise PlannerError(f"footprint = {footprint!r} is unknown; use 'hull', 'rect' or an (m, 2) polygon")
    else:
        poly = footprint_polygon(footprint)

    zmin, zmax = float(verts[:, 2].min()), float(verts[:, 2].max())
    z_min_flight = float(structure.ground_z_m) + float(min_height_m)
    z0 = max(zmin, z_min_flight)
    n_loops = int(math.ceil(max(zmax - z0, 0.0) / dz - 1e-9)) + 1
    layer_z = z0 + dz * np.arange(n_loops)

    loop_xy, inward_xy, _ = offset_loop(poly, d, h)
    cp, sp = math.cos(math.radians(pitch)), math.sin(math.radians(pitch))
    pos_parts, dir_parts, lay_parts = [], [], []
    for li, z in enumerate(layer_z):
        pos_parts.append(np.column_stack([loop_xy, np.full(loop_xy.shape[0], z)]))
        dir_parts.append(np.column_stack([cp * inward_xy, np.full(loop_xy.shape[0], sp)]))
        lay_parts.append(np.full(loop_xy.shape[0], li, np.int32))
    if top_layer:
        top = _lawnmower(poly, zmax + d, top_sp, h)
        pos_parts.append(top)
        dir_parts.append(np.tile([0.0, 0.0, -1.0], (top.shape[0], 1)))
        lay_parts.append(np.full(top.shape[0], n_loops, np.int32))
    pos = np.concatenate(pos_parts)
    dirs = np.concatenate(dir_parts)
    lay = np.concatenate(lay_parts)
    n_planned = int(pos.shape[0])

    # ---- safety of the photo points: first failing reason, then drop
    reason = np.full(n_planned, -1, np.int8)
    clr = checker.point_clearance_m(pos, cap_m=max(s, 1e-9)) if n_planned else np.zeros(0)
    tests = [clr < s, checker.points_inside_structure(pos), points_in_zones(all_zones, pos),
             pos[:, 2] < z_min_flight - 1e-9]
    for code, bad in enumerate(tests):
        reason[(reason < 0) & bad] = code
    keep = reason < 0
    dropped_by_reason = {name: int((reason == code).sum()) for code, name in enumerate(DROP_REASONS)}
    if n_planned - int(keep.sum()):
        logger.warning("layered orbit: %d of %d photo points dropped by the safety check (%s)",
                       n_planned - int(keep.sum()), n_planned, dropped_by_reason)
    dropped = pos[~keep]
    pos, dirs, lay = pos[keep], dirs[keep], lay[keep]

    # ---- the flown polyline: each loop closed, then a climb to the next layer's first photo
    wps: list[NDArray[np.float64]] = []
    for li in range(n_loops + (1 if top_layer else 0)):
        q = pos[lay == li]
        if q.shape[0] == 0:
            continue
        wps.append(q)
        if li < n_loops and q.shape[0] > 2:
            wps.append(q[:1])
    waypoints = np.concatenate(wps) if wps else np.zeros((0, 3))
    if waypoints.shape[0] >= 2:
        a, b = waypoints[:-1], waypoints[1:]
        step = np.linalg.norm(b - a, axis=1)
        length = math.fsum(step.tolist())
        cap = max(10.0 * s, 1e-9)
        leg_clr = checker.segment_clearance_m(a, b, cap_m=cap)
        bad_leg = (leg_clr < s) | segments_hit_zones(all_zones, a, b)
        unsafe = int(bad_leg.sum())
        min_clr = float(leg_clr.min())
    else:
        length, unsafe, min_clr = 0.0, 0, math.inf
    if unsafe:
        logger.warning("layered orbit: %d flown legs violate the safety distance %.2f m or a no-fly zone", unsafe, s)

    pitch_deg, yaw_deg = direction_pitch_yaw(dirs) if dirs.shape[0] else (np.zeros(0), np.zeros(0))
    cov = None
    if evaluate:
        cov = orbit_coverage(structure, pos, dirs, camera, visibility or VisibilityConfig(),
                             fov_half_vertical_deg=fov_half_vertical_deg)
    logger.info("layered orbit: %d loops at %.2f m standoff, %d photos (%d dropped), %.1f m%s", n_loops, d,
                pos.shape[0], dropped.shape[0], length,
                "" if cov is None else f", coverage {cov.coverage_by_points:.4f} by points / "
                                       f"{cov.coverage_by_poses:.4f} by poses")
    return OrbitPlan(
        positions_m=readonly(np.ascontiguousarray(pos)), directions=readonly(np.ascontiguousarray(dirs)),
        pitch_deg=readonly(pitch_deg), yaw_local_deg=readonly(yaw_deg), layer=readonly(lay),
        waypoints_m=readonly(waypoints), path_length_m=float(length), layer_z_m=readonly(layer_z),
        footprint_xy_m=readonly(poly), standoff_m=d, gimbal_pitch_deg=pitch, photo_spacing_m=h,
        layer_spacing_m=dz, n_planned=n_planned, dropped_positions_m=readonly(dropped),
        dropped_by_reason=dropped_by_reason, unsafe_legs=unsafe, min_leg_clearance_m=min_clr, coverage=cov,
    )
