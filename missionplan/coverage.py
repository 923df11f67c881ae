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
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from missionplan.errors import PlannerError
from missionplan.problem import CoverageProblem

if TYPE_CHECKING:
    from missionplan.camera import CameraConfig
    from missionplan.poses import Poses

__all__ = [
    "check_continuity",
    "coverage_by_points",
    "coverage_by_poses",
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
    f = _unit(tuple(float(x) for x in np.asarray(direction, dtype=float).reshape(3)))
    horiz = math.hypot(f[0], f[1])
    yaw = math.atan2(f[1], f[0]) if horiz > 1e-12 else 0.0
    right = (math.sin(yaw), -math.cos(yaw), 0.0)
    up = (
        right[1] * f[2] - right[2] * f[1],
        right[2] * f[0] - right[0] * f[2],
        right[0] * f[1] - right[1] * f[0],
    )
    p = problem.points_m[node].tolist()
    seen = []
    for j in problem.visible_faces(node).tolist():
        c = problem.face_centroid_m[j].tolist()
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
