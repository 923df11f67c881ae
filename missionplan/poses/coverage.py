"""Independent reference evaluation of a plan: coverage, path length, continuity.

Deliberately simple and separate from the optimisers' fast code (plain Python
sets and loops, :mod:`math` for angles): tests and the plan.json checks use it
to confirm what the fast stages claim.

Coverage rules
--------------
* By points (Eq. 2 of the paper): face ``j`` is covered when at least
  ``face_weight[j]`` DISTINCT path nodes see it; a node visited twice counts once.
* By poses: ``pose_count[j]`` is the number of DISTINCT path nodes having at
  least one pose that sees face ``j`` (two poses at one node seeing the same
  face count once: they photograph it from the same viewpoint). Face ``j`` is
  covered when ``pose_count[j] >= face_weight[j]``, the same rule as by points.
* Coverage = covered area / total target area (0.0 when the total area is 0).

Exact recount
-------------
:func:`exact_coverage` recounts a plan from its geometry alone: for each
distinct path point it decides the DESIGN.md visibility rules again in
float64 (rules 1, 2 and the pitch filter in NumPy with the kernels' own
operation order; rule 3 by the float64 segment-triangle test of
:mod:`missionplan._kernels.geometry`), never reading the visibility matrix
and never using embree. It is what plan.json, the summary and the report
should state, and what the coverage target must be met by.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from missionplan._kernels import geometry as _geo
from missionplan.errors import PlannerError
from missionplan.visibility.problem import CoverageProblem

if TYPE_CHECKING:
    from missionplan.visibility.camera import CameraConfig
    from missionplan.poses.greedy import Poses
    from missionplan.structure.structure import Structure
    from missionplan.visibility.matrix import VisibilityConfig

__all__ = [
    "ExactCoverage",
    "check_continuity",
    "coverage_by_points",
    "coverage_by_poses",
    "exact_coverage",
    "exact_visible_faces",
    "path_length_m",
    "pose_view_faces",
]

logger = logging.getLogger(__name__)

# Same inclusive tolerance as the camera model's, written out again on purpose.
_TOL_DEG = 1e-9


def _path_list(problem: CoverageProblem, path: object) -> list[int]:
    arr = np.asarray(path)
    if arr.ndim != 1:
        raise PlannerError(f"a path must be a 1-D array of node ids, got shape {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise PlannerError(f"a path must hold integer node ids, got dtype {arr.dtype}")
    nodes = [int(x) for x in arr.tolist()]
    for t, i in enumerate(nodes):
        if not 0 <= i < problem.n_nodes:
            raise PlannerError(f"path[{t}] = {i} is not a node id: node ids are in [0, {problem.n_nodes})")
    return nodes


def _covered_share(problem: CoverageProblem, counts: list[int]) -> float:
    total = math.fsum(problem.face_area_m2.tolist())
    if total <= 0.0:
        return 0.0
    weights = problem.face_weight.tolist()
    areas = problem.face_area_m2.tolist()
    covered = math.fsum(a for a, c, w in zip(areas, counts, weights) if c >= w)
    return covered / total


def coverage_by_points(problem: CoverageProblem, path: object) -> tuple[float, NDArray[np.int32]]:
    """Coverage of a path by its distinct points (Eq. 2).

    Parameters
    ----------
    problem : CoverageProblem
    path : (k,) int
        Node ids (repeats allowed; each node counts once).

    Returns
    -------
    coverage : float
        Covered area / total target area, in [0, 1].
    view_count : (f,) int32
        Number of distinct path nodes that see each face.
    """
    counts = [0] * problem.n_faces
    for i in set(_path_list(problem, path)):
        for j in problem.visible_faces(i).tolist():
            counts[j] += 1
    return _covered_share(problem, counts), np.array(counts, dtype=np.int32)


def _unit(v: tuple[float, float, float]) -> tuple[float, float, float]:
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] / n, v[1] / n, v[2] / n)


def _dot(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def pose_view_faces(
    problem: CoverageProblem, node: int, direction: object, camera: CameraConfig
) -> list[int]:
    """Faces a camera at ``node`` looking along ``direction`` sees (reference, plain Python).

    A face is seen when it is visible from the node and its centroid is in the
    field of view: cone, angle to the axis <= ``fov_deg / 2``; rect (no roll,
    right axis ``(sin yaw, -cos yaw, 0)``, yaw 0 for a vertical axis),
    in front and ``atan(right / forward) <= fov_h / 2`` and
    ``atan(up / forward) <= fov_v / 2``.

    Parameters
    ----------
    problem : CoverageProblem
    node : int
    direction : (3,) float
        Camera axis, any non-zero length.
    camera : CameraConfig

    Returns
    -------
    list of int
        Ascending face ids.
    """
    return _in_view(problem.points_m[node].tolist(), problem.face_centroid_m, problem.visible_faces(node).tolist(),
                    direction, camera)


def _in_view(p: list[float], centroids: NDArray[np.float64], visible: list[int], direction: object,
             camera: CameraConfig) -> list[int]:
    """The ids of ``visible`` whose centroid is in the field of view of a camera at ``p`` along ``direction``."""
    f = _unit(tuple(float(x) for x in np.asarray(direction, dtype=float).reshape(3)))
    horiz = math.hypot(f[0], f[1])
    yaw = math.atan2(f[1], f[0]) if horiz > 1e-12 else 0.0
    right = (math.sin(yaw), -math.cos(yaw), 0.0)
    up = (
        right[1] * f[2] - right[2] * f[1],
        right[2] * f[0] - right[0] * f[2],
        right[0] * f[1] - right[1] * f[0],
    )
    seen = []
    for j in visible:
        c = centroids[j].tolist()
        v = (c[0] - p[0], c[1] - p[1], c[2] - p[2])
        fwd, rc, uc = _dot(v, f), _dot(v, right), _dot(v, up)
        if camera.model == "cone":
            if v == (0.0, 0.0, 0.0):
                continue
            ok = math.degrees(math.atan2(math.hypot(rc, uc), fwd)) <= camera.fov_deg / 2 + _TOL_DEG
        else:
            ok = (
                fwd > 0.0
                and math.degrees(math.atan2(abs(rc), fwd)) <= camera.fov_h_deg / 2 + _TOL_DEG
                and math.degrees(math.atan2(abs(uc), fwd)) <= camera.fov_v_deg / 2 + _TOL_DEG
            )
        if ok:
            seen.append(j)
    return seen


def coverage_by_poses(
    problem: CoverageProblem, poses: Poses, camera: CameraConfig | None = None
) -> tuple[float, NDArray[np.int32]]:
    """Coverage of a plan by its camera poses (see the module's coverage rules).

    Parameters
    ----------
    problem : CoverageProblem
    poses : Poses
        Uses ``node``, ``direction`` and the recorded ``faces`` per pose.
    camera : CameraConfig, optional
        When given, what each pose sees is recomputed from its node and
        direction by :func:`pose_view_faces` and the recorded lists are ignored;
        otherwise the recorded lists are used (each recorded face must be
        visible from the pose's node).

    Returns
    -------
    coverage : float
        Covered area / total target area.
    pose_count : (f,) int32
        Distinct path nodes with at least one pose seeing each face.

    Raises
    ------
    PlannerError
        A pose's node id is invalid, or a recorded face is not visible from its node.
    """
    seen_at: list[set[int]] = [set() for _ in range(problem.n_faces)]
    nodes = [int(x) for x in np.asarray(poses.node).tolist()]
    indptr = np.asarray(poses.faces_indptr).tolist()
    faces = np.asarray(poses.faces).tolist()
    for k, i in enumerate(nodes):
        if not 0 <= i < problem.n_nodes:
            raise PlannerError(f"pose {k} has node {i}, not a node id in [0, {problem.n_nodes})")
        if camera is not None:
            pose_faces = pose_view_faces(problem, i, poses.direction[k], camera)
        else:
            pose_faces = faces[indptr[k] : indptr[k + 1]]
            visible = set(problem.visible_faces(i).tolist())
            for j in pose_faces:
                if j not in visible:
                    raise PlannerError(f"pose {k} claims face {j}, which is not visible from its node {i}")
        for j in pose_faces:
            seen_at[j].add(i)
    counts = [len(s) for s in seen_at]
    return _covered_share(problem, counts), np.array(counts, dtype=np.int32)


def path_length_m(points_m: object, path: object) -> float:
    """Sum of the Euclidean steps between consecutive path points.

    Parameters
    ----------
    points_m : (n, 3) float64
        Node positions, metres.
    path : (k,) int
        Node ids.

    Returns
    -------
    float
        Metres; 0.0 for fewer than two points.
    """
    pts = np.asarray(points_m, dtype=np.float64)
    ids = [int(x) for x in np.asarray(path).reshape(-1).tolist()]
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise PlannerError(f"points_m must be (n, 3), got shape {pts.shape}")
    for t, i in enumerate(ids):
        if not 0 <= i < pts.shape[0]:
            raise PlannerError(f"path[{t}] = {i} is not a node id: node ids are in [0, {pts.shape[0]})")
    steps = [math.dist(pts[a].tolist(), pts[b].tolist()) for a, b in zip(ids[:-1], ids[1:])]
    return math.fsum(steps)


def check_continuity(problem: CoverageProblem, path: object) -> list[int]:
    """Junctions of a path whose two points are neither equal nor graph neighbours.

    Parameters
    ----------
    problem : CoverageProblem
    path : (k,) int
        Node ids.

    Returns
    -------
    list of int
        Indices ``t`` such that ``path[t] -> path[t + 1]`` is not a graph edge
        (and not a repeat), ascending; empty for a continuous path.
    """
    nodes = _path_list(problem, path)
    bad = []
    for t, (a, b) in enumerate(zip(nodes[:-1], nodes[1:])):
        if a != b and b not in set(problem.neighbours(a).tolist()):
            bad.append(t)
    return bad


# ---------------------------------------------------------------------------------------------
# exact recount from the geometry


def exact_visible_faces(
    structure: Structure,
    points_m: object,
    cfg: VisibilityConfig,
    *,
    fov_half_vertical_deg: float = 0.0,
) -> tuple[NDArray[np.int64], NDArray[np.int32]]:
    """Faces visible from each point by the DESIGN.md rules, decided in float64 without embree.

    Rules 1, 2 and the pitch filter are evaluated in NumPy with the same
    operations, in the same order, as the candidate kernel (so a face exactly
    at the distance or angle limit is decided alike); rule 3 is the float64
    segment-triangle test (:func:`missionplan._kernels.geometry.segments_blocked`),
    against every target and obstacle triangle but the face itself.

    Parameters
    ----------
    structure : Structure
        Target and obstacles, local frame (metres).
    points_m : (k, 3) float64
        Viewpoints, metres.
    cfg : VisibilityConfig
        The visibility settings the plan was made with (the camera's pitch
        limits folded in, as the pipeline does).
    fov_half_vertical_deg : float
        Half the camera's vertical field of view, degrees [0, 90].

    Returns
    -------
    indptr : (k + 1,) int64
    faces : (nnz,) int32
        Visible face ids of point ``i``: ``faces[indptr[i]:indptr[i + 1]]``, ascending.
    """
    from missionplan.space.spatial import build_triangle_hash
    from missionplan.visibility.matrix import RuleParams

    rules = RuleParams.from_config(cfg, fov_half_vertical_deg, bool(structure.double_sided))
    pts = np.asarray(points_m, dtype=np.float64)
    if pts.size == 0:
        return np.zeros(1 if pts.ndim < 2 else pts.shape[0] + 1, np.int64), np.zeros(0, np.int32)
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
        raise PlannerError(f"points_m must be a finite (k, 3) array of metres, got shape {pts.shape}")
    cen = np.ascontiguousarray(structure.face_centroid_m, np.float64)
    nrm = np.ascontiguousarray(structure.face_normal, np.float64)
    tris = np.ascontiguousarray(structure.all_triangles_m, np.float64)
    cx, cy, cz = cen[:, 0], cen[:, 1], cen[:, 2]
    nx, ny, nz = nrm[:, 0], nrm[:, 1], nrm[:, 2]
    d2max = rules.distance_m * rules.distance_m
    rows: list[NDArray[np.int64]] = []
    for p in pts.tolist():
        vx, vy, vz = p[0] - cx, p[1] - cy, p[2] - cz
        d2 = vx * vx + vy * vy + vz * vz
        ok = ~(d2 > d2max) & (d2 > 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            L = np.sqrt(d2)
            cs = (nx * vx + ny * vy + nz * vz) / L
            if rules.double_sided:
                cs = np.abs(cs)
            s = -vz / L
        ok &= ~(cs < rules.cos_min) & ~(s < rules.sin_lo) & ~(s > rules.sin_hi)
        rows.append(np.flatnonzero(ok))
    lens = np.array([r.size for r in rows], np.int64)
    cand = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    owner = np.repeat(np.arange(pts.shape[0]), lens)
    blocked = np.zeros(cand.size, bool)
    if cand.size and tris.size:
        allp = np.concatenate([pts, cen[cand]])
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        pad = 0.01 * max(float(np.max(hi - lo)), 1.0)
        hsh = build_triangle_hash(tris, cell_m=max(rules.distance_m / 8.0, 0.25),
                                  radius_m=1e-7 * max(float(np.max(hi - lo)), 1.0),
                                  bounds_m=np.stack([lo - pad, hi + pad]))
        blocked = _geo.segments_blocked(np.ascontiguousarray(pts[owner]), np.ascontiguousarray(cen[cand]),
                                        cand.astype(np.int64), tris, *hsh.kernel_args(), _geo.INTERSECT_EPS)
    keep = ~blocked
    indptr = np.zeros(pts.shape[0] + 1, np.int64)
    np.cumsum(np.bincount(owner[keep], minlength=pts.shape[0]), out=indptr[1:])
    return indptr, cand[keep].astype(np.int32)


@dataclass(frozen=True)
class ExactCoverage:
    """A plan's coverage recounted from the geometry (:func:`exact_coverage`).

    Attributes
    ----------
    coverage_by_points : float
        Covered area / total target area, by the distinct path points (Eq. 2).
    view_count : (f,) int32
        Distinct path points that see each face.
    coverage_by_poses : float or None
        The same by the poses (module notes); None without poses.
    pose_count : (f,) int32 or None
        Distinct pose positions with a pose that sees each face.
    n_points : int
        Distinct path points.
    n_poses : int
        Poses recounted.
    """

    coverage_by_points: float
    view_count: NDArray[np.int32]
    coverage_by_poses: float | None
    pose_count: NDArray[np.int32] | None
    n_points: int
    n_poses: int


def _share(structure: Structure, counts: NDArray[np.int32]) -> float:
    area = np.asarray(structure.face_area_m2, np.float64)
    total = math.fsum(area.tolist())
    if total <= 0.0:
        return 0.0
    ok = counts >= np.asarray(structure.face_weight)
    return math.fsum(area[ok].tolist()) / total


def exact_coverage(
    structure: Structure,
    cfg: VisibilityConfig,
    path_points_m: object,
    *,
    fov_half_vertical_deg: float = 0.0,
    pose_points_m: object | None = None,
    pose_directions: object | None = None,
    camera: CameraConfig | None = None,
) -> ExactCoverage:
    """Recount a plan's coverage from its positions and the geometry, in float64, without embree.

    Parameters
    ----------
    structure : Structure
        As planned (after any re-orientation of faces).
    cfg : VisibilityConfig
        The visibility settings of the plan (pipeline: the camera's pitch limits folded in).
    path_points_m : (k, 3) float64
        The path's points, metres (repeats allowed: each distinct point counts once).
    fov_half_vertical_deg : float
        Half the camera's vertical field of view, degrees (widens the pitch filter, as in planning).
    pose_points_m : (m, 3) float64, optional
        Camera positions of the poses, metres.
    pose_directions : (m, 3) float64, optional
        Camera axes of the poses (any non-zero length).
    camera : CameraConfig, optional
        Field of view of the poses; required with poses.

    Returns
    -------
    ExactCoverage

    Raises
    ------
    PlannerError
        Malformed arrays, or poses without a camera.
    """
    pts = np.asarray(path_points_m, dtype=np.float64).reshape(-1, 3)
    have_poses = pose_points_m is not None
    pp = np.asarray(pose_points_m if have_poses else np.zeros((0, 3)), dtype=np.float64).reshape(-1, 3)
    pd = np.asarray(pose_directions if pose_directions is not None else np.zeros((0, 3)), dtype=np.float64)
    pd = pd.reshape(-1, 3)
    if have_poses and (camera is None or pd.shape[0] != pp.shape[0]):
        raise PlannerError("exact_coverage: poses need camera= and one direction per pose position "
                           f"(got {pp.shape[0]} positions, {pd.shape[0]} directions, camera {camera!r})")
    uniq, inverse = np.unique(np.concatenate([pts, pp]), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    indptr, faces = exact_visible_faces(structure, uniq, cfg, fov_half_vertical_deg=fov_half_vertical_deg)
    f = structure.n_faces
    path_ids = np.unique(inverse[: pts.shape[0]])
    view_count = np.zeros(f, np.int32)
    for i in path_ids.tolist():
        view_count[faces[indptr[i]:indptr[i + 1]]] += 1
    by_poses = None
    pose_count = None
    if have_poses:
        seen_at: list[set[int]] = [set() for _ in range(f)]
        cen = np.asarray(structure.face_centroid_m, np.float64)
        for k in range(pp.shape[0]):
            i = int(inverse[pts.shape[0] + k])
            for j in _in_view(uniq[i].tolist(), cen, faces[indptr[i]:indptr[i + 1]].tolist(), pd[k],
                              camera):  # type: ignore[arg-type]
                seen_at[j].add(i)
        pose_count = np.array([len(x) for x in seen_at], np.int32)
        by_poses = _share(structure, pose_count)
    return ExactCoverage(coverage_by_points=_share(structure, view_count), view_count=view_count,
                         coverage_by_poses=by_poses, pose_count=pose_count, n_points=int(path_ids.size),
                         n_poses=int(pp.shape[0]))
