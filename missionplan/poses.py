"""Greedy camera poses along a path (Algorithm 2 of the paper).

Candidate poses are (path point ``i``, direction from ``p_i`` to the centroid
``c_j``) for every face ``j`` visible from ``i`` whose direction keeps within the
gimbal pitch limits. A pose sees face ``k`` when ``k`` is visible from ``i`` and
``c_k - p_i`` is inside the camera's field of view (:func:`missionplan.camera.in_view`:
the paper's cone, or a rectangle). The greedy repeatedly takes the candidate
that sees the most still-unseen AREA (then the most still-unseen faces, so that
zero-area faces are not forgotten; then the lowest path index, then the lowest
target face id) until no candidate adds anything. Poses are returned ordered
along the path.

Decisions (DESIGN.md leaves them open)
---------------------------------------
* Distinct path nodes only: a node visited twice gives its candidates once,
  at its FIRST path index.
* Weights (``honour_weights=True``, the default): a face of weight ``w`` must
  be seen by poses at ``min(w, s)`` DISTINCT path nodes, where ``s`` is the
  number of distinct path nodes at which some candidate sees it. A pose then
  "sees still-unseen" face ``k`` when ``k`` still lacks views and no pose
  chosen at the same node sees ``k`` yet. With every weight 1 this is exactly
  the paper's rule ("until every face seen by the path is seen by a pose");
  with ``honour_weights=False`` it is that rule for every weight. Without
  pitch limits ``s`` is the number of distinct path nodes that see the face
  (each such node has the candidate aimed at it), so coverage by poses equals
  coverage by points (Eq. 2).
* Faces visible from the path but in no candidate's view (their directions
  and their neighbours' are all outside the pitch limits) are reported in
  :attr:`Poses.not_seeable_faces`. Only directions towards face centroids are
  candidates (as in the paper); a direction clamped to a pitch limit is not tried.
* The greedy is lazy (a heap of upper bounds, exact because gains only fall);
  it picks the same poses as the plain greedy :func:`_greedy_eager_ref`, which
  tests compare it with. Gains are summed with :func:`math.fsum` (correctly
  rounded, independent of order), so ties are decided by the rule above and
  never by rounding.
"""

from __future__ import annotations

import heapq
import logging
import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from missionplan.camera import CameraConfig, _view_matrix, direction_pitch_yaw
from missionplan.errors import PlannerError
from missionplan.problem import CoverageProblem, readonly

__all__ = ["Poses", "greedy_poses", "validate_path", "DirectionMap"]

#: ``(c, 3) unit directions -> (c, 3) directions`` actually flown (see :func:`greedy_poses`).
DirectionMap = Callable[[NDArray[np.float64]], NDArray[np.float64]]

logger = logging.getLogger(__name__)

# Margins that make the vectorised initial gains of the lazy greedy safe upper bounds
# (float rounding of a sum of n terms is below n * 1.1e-16 of the sum).
_UB_REL_MARGIN = 1e-9
_UB_ABS_MARGIN_M2 = 1e-300


@dataclass(frozen=True, eq=False, kw_only=True)
class Poses:
    """Camera poses along a path, ordered along the path (local frame).

    Attributes
    ----------
    path_index : (p,) int32
        Index in the path of the FIRST occurrence of the pose's node.
    node : (p,) int32
        Viewpoint-space node id of each pose.
    target_face : (p,) int32
        Face whose centroid the pose is aimed at.
    position_m : (p, 3) float64
        Camera position (= ``problem.points_m[node]``), metres.
    direction : (p, 3) float64
        Unit viewing direction, local frame.
    pitch_deg : (p,) float64
        Gimbal pitch, + up, within the camera's pitch limits.
    yaw_local_deg : (p,) float64
        ``atan2(dy, dx)``, counter-clockwise from local +x, (-180, 180].
    faces_indptr : (p + 1,) int64
        CSR row pointers into :attr:`faces`.
    faces : (q,) int32
        Faces each pose sees (visible from its node and inside its field of
        view), ascending per pose.
    not_seeable_faces : (u,) int32
        Faces visible from some path node that no candidate pose sees (only
        possible with pitch limits), ascending.
    camera : CameraConfig
        Camera used.
    honour_weights : bool
        Whether faces of weight ``w`` were given poses at ``w`` distinct nodes.
    """

    path_index: NDArray[np.int32]
    node: NDArray[np.int32]
    target_face: NDArray[np.int32]
    position_m: NDArray[np.float64]
    direction: NDArray[np.float64]
    pitch_deg: NDArray[np.float64]
    yaw_local_deg: NDArray[np.float64]
    faces_indptr: NDArray[np.int64]
    faces: NDArray[np.int32]
    not_seeable_faces: NDArray[np.int32]
    camera: CameraConfig
    honour_weights: bool = True

    def __post_init__(self) -> None:
        for name, dtype in (
            ("path_index", np.int32),
            ("node", np.int32),
            ("target_face", np.int32),
            ("position_m", np.float64),
            ("direction", np.float64),
            ("pitch_deg", np.float64),
            ("yaw_local_deg", np.float64),
            ("faces_indptr", np.int64),
            ("faces", np.int32),
            ("not_seeable_faces", np.int32),
        ):
            object.__setattr__(self, name, readonly(np.asarray(getattr(self, name), dtype)))
        p = self.node.shape[0]
        if self.position_m.shape != (p, 3) or self.direction.shape != (p, 3):
            raise ValueError("position_m and direction must be (p, 3)")
        if self.faces_indptr.shape != (p + 1,):
            raise ValueError("faces_indptr must have p + 1 entries")

    @property
    def n_poses(self) -> int:
        """Number of poses."""
        return int(self.node.shape[0])

    def faces_of(self, k: int) -> NDArray[np.int32]:
        """Faces seen by pose ``k`` (read-only view, ascending)."""
        return self.faces[self.faces_indptr[k] : self.faces_indptr[k + 1]]


def validate_path(problem: CoverageProblem, path: object) -> NDArray[np.int32]:
    """Check a path's type, shape and node ids (not its continuity).

    Parameters
    ----------
    problem : CoverageProblem
    path : (k,) integer array
        Node ids.

    Returns
    -------
    (k,) int32

    Raises
    ------
    PlannerError
        Not 1-D, not integers, or a node id outside ``[0, problem.n_nodes)``.
    """
    arr = np.asarray(path)
    if arr.ndim != 1:
        raise PlannerError(f"a path must be a 1-D array of node ids, got shape {arr.shape}")
    if arr.size == 0:
        return np.zeros(0, dtype=np.int32)
    if not np.issubdtype(arr.dtype, np.integer):
        raise PlannerError(f"a path must hold integer node ids, got dtype {arr.dtype}")
    bad = (arr < 0) | (arr >= problem.n_nodes)
    if np.any(bad):
        t = int(np.flatnonzero(bad)[0])
        raise PlannerError(
            f"path[{t}] = {int(arr[t])} is not a node id: node ids are in [0, {problem.n_nodes})"
        )
    return arr.astype(np.int32)


@dataclass(frozen=True, eq=False)
class _Candidates:
    """Candidate poses of the distinct path nodes, as flat arrays (internal).

    A *slot* is one (distinct path node, visible face) pair. Candidate ``c``
    (ranked in tie-break order: path index, then target face) sees the slots
    ``slots[indptr[c]:indptr[c + 1]]``.
    """

    node_order: NDArray[np.int64]  # (t,) path index of each distinct node
    nodes: NDArray[np.int32]  # (t,) distinct node ids in path order
    slot_face: NDArray[np.int32]  # (S,)
    cand_node: NDArray[np.int64]  # (C,) index into nodes
    cand_face: NDArray[np.int32]  # (C,) target face
    cand_dir: NDArray[np.float64]  # (C, 3) unit direction
    indptr: NDArray[np.int64]  # (C + 1,)
    slots: NDArray[np.int64]  # (nnz,)
    visible_from_path: NDArray[np.bool_]  # (f,)


def _build_candidates(problem: CoverageProblem, path: NDArray[np.int32], camera: CameraConfig,
                      direction_map: DirectionMap | None = None) -> _Candidates:
    _, first = np.unique(path, return_index=True)
    node_order = np.sort(first).astype(np.int64)
    nodes = path[node_order]
    slot_face_parts: list[NDArray[np.int32]] = []
    cand_node_parts: list[NDArray[np.int64]] = []
    cand_face_parts: list[NDArray[np.int32]] = []
    cand_dir_parts: list[NDArray[np.float64]] = []
    counts_parts: list[NDArray[np.int64]] = []
    slots_parts: list[NDArray[np.int64]] = []
    visible_from_path = np.zeros(problem.n_faces, dtype=bool)
    offset = 0
    for t, i in enumerate(nodes):
        faces = problem.visible_faces(int(i))
        m = faces.shape[0]
        if m == 0:
            continue
        visible_from_path[faces] = True
        vec = problem.face_centroid_m[faces] - problem.points_m[i]
        pitch_deg, _ = direction_pitch_yaw(vec)
        allowed = (pitch_deg >= camera.pitch_min_deg) & (pitch_deg <= camera.pitch_max_deg)
        dirs = vec[allowed]
        dirs = dirs / np.linalg.norm(dirs, axis=1)[:, None]
        if direction_map is not None and dirs.shape[0]:
            dirs = np.asarray(direction_map(dirs), np.float64).reshape(-1, 3)
            dirs = dirs / np.linalg.norm(dirs, axis=1)[:, None]
        seen = _view_matrix(camera, dirs, vec)  # (c, m)
        rows, cols = np.nonzero(seen)  # row-major: ascending face order within each row
        slot_face_parts.append(faces.astype(np.int32))
        cand_node_parts.append(np.full(dirs.shape[0], t, dtype=np.int64))
        cand_face_parts.append(faces[allowed].astype(np.int32))
        cand_dir_parts.append(dirs)
        counts_parts.append(seen.sum(axis=1).astype(np.int64))
        slots_parts.append(cols.astype(np.int64) + offset)
        offset += m

    def cat(parts: list, dtype: type, shape: tuple[int, ...] = (0,)) -> np.ndarray:
        return np.concatenate(parts).astype(dtype) if parts else np.zeros(shape, dtype)

    counts = cat(counts_parts, np.int64)
    indptr = np.zeros(counts.shape[0] + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    return _Candidates(
        node_order=node_order,
        nodes=nodes,
        slot_face=cat(slot_face_parts, np.int32),
        cand_node=cat(cand_node_parts, np.int64),
        cand_face=cat(cand_face_parts, np.int32),
        cand_dir=cat(cand_dir_parts, np.float64, (0, 3)),
        indptr=indptr,
        slots=cat(slots_parts, np.int64),
        visible_from_path=visible_from_path,
    )


def _demand(problem: CoverageProblem, cand: _Candidates, honour_weights: bool) -> NDArray[np.int64]:
    """Distinct nodes that must see each face: min(weight (or 1), seeable nodes)."""
    seen_slots = np.unique(cand.slots)
    seeable_nodes = np.bincount(cand.slot_face[seen_slots], minlength=problem.n_faces)
    want = np.maximum(problem.face_weight.astype(np.int64), 1) if honour_weights else 1
    return np.minimum(want, seeable_nodes).astype(np.int64)


class _GainState:
    """Still-unseen bookkeeping shared by the lazy greedy and its eager reference."""

    def __init__(self, problem: CoverageProblem, cand: _Candidates, demand: NDArray[np.int64]) -> None:
        self.cand = cand
        self.area = problem.face_area_m2
        self.remaining = demand.copy()
        self.slot_open = np.ones(cand.slot_face.shape[0], dtype=bool)
        self.slot_faces = cand.slot_face[cand.slots]  # (nnz,) face of each candidate entry

    def new_slots(self, c: int) -> tuple[NDArray[np.int64], NDArray[np.int32]]:
        """Slots of candidate ``c`` that still add a view, and their faces."""
        a, b = self.cand.indptr[c], self.cand.indptr[c + 1]
        s = self.cand.slots[a:b]
        f = self.slot_faces[a:b]
        keep = self.slot_open[s] & (self.remaining[f] > 0)
        return s[keep], f[keep]

    def gain(self, c: int) -> tuple[float, int]:
        """(still-unseen area in m2, exactly rounded; still-unseen face count) of candidate ``c``."""
        _, f = self.new_slots(c)
        return math.fsum(self.area[f].tolist()), int(f.shape[0])

    def take(self, c: int) -> None:
        """Record that candidate ``c`` is chosen (a candidate sees each face once)."""
        s, f = self.new_slots(c)
        self.slot_open[s] = False
        self.remaining[f] -= 1


def _greedy_lazy(state: _GainState) -> list[int]:
    """Lazy greedy: candidate ids in the order they are chosen (mutates ``state``).

    Heap keys are ``(-area, -count, candidate)``; a popped key is recomputed and
    taken only when it still beats the best stored (upper-bound) key, so the
    picks equal those of :func:`_greedy_eager_ref`.
    """
    cand = state.cand
    n_cand = cand.cand_face.shape[0]
    heap: list[tuple[float, int, int]] = []
    if n_cand and cand.slots.size:
        # Initial upper bounds, vectorised: the plain float sum inflated far beyond its
        # rounding error, so that every stored key is <= (in heap order) the exact one.
        faces = cand.slot_face[cand.slots]
        wanted = state.remaining[faces] > 0
        starts = cand.indptr[:-1]
        nonempty = cand.indptr[1:] > starts
        area_ub = np.zeros(n_cand)
        count_ub = np.zeros(n_cand, dtype=np.int64)
        area_ub[nonempty] = np.add.reduceat(np.where(wanted, state.area[faces], 0.0), starts[nonempty])
        count_ub[nonempty] = np.add.reduceat(wanted.astype(np.int64), starts[nonempty])
        area_ub = area_ub * (1.0 + _UB_REL_MARGIN) + _UB_ABS_MARGIN_M2
        heap = [(-a, -n, c) for c, (a, n) in enumerate(zip(area_ub.tolist(), count_ub.tolist())) if n > 0]
        heapq.heapify(heap)
    chosen: list[int] = []
    while heap:
        _, _, c = heapq.heappop(heap)
        g_area, g_count = state.gain(c)
        if g_count == 0:
            continue  # gains only fall: this candidate never adds anything again
        key = (-g_area, -g_count, c)
        if heap and heap[0] < key:
            heapq.heappush(heap, key)  # a stale upper bound beats it: look again later
            continue
        state.take(c)
        chosen.append(c)
    return chosen


def _greedy_eager_ref(state: _GainState) -> list[int]:
    """Plain greedy (every gain recomputed every round): the reference of ``_greedy_lazy``."""
    n_cand = state.cand.cand_face.shape[0]
    chosen: list[int] = []
    while True:
        best: tuple[float, int, int] | None = None
        for c in range(n_cand):
            g_area, g_count = state.gain(c)
            if g_count == 0:
                continue
            key = (-g_area, -g_count, c)
            if best is None or key < best:
                best = key
        if best is None:
            return chosen
        state.take(best[2])
        chosen.append(best[2])


def greedy_poses(
    problem: CoverageProblem,
    path: object,
    camera: CameraConfig,
    *,
    honour_weights: bool = True,
    direction_map: DirectionMap | None = None,
) -> Poses:
    """Camera poses along a path by the greedy of Algorithm 2 (see module notes).

    Parameters
    ----------
    problem : CoverageProblem
        Viewpoints, visibility and face areas/weights/centroids.
    path : (k,) int32
        Node ids of the path (continuity is not checked here).
    camera : CameraConfig
        Field of view and gimbal pitch limits.
    honour_weights : bool, default True
        Give a face of weight ``w`` poses at ``w`` distinct nodes where it can
        (False: every face once, the paper's literal rule).
    direction_map : callable, optional
        ``direction_map(dirs (c, 3)) -> (c, 3)``: the direction the camera will
        really point when asked for ``dirs`` (e.g. the firmware stores gimbal
        angles as whole degrees). Every candidate is judged, and every pose is
        returned, with its mapped direction, so coverage by poses holds with the
        angles that will fly. The map must keep pitches within the camera's limits.

    Returns
    -------
    Poses
        Ordered along the path (by path index, then target face id). Every face
        that some candidate sees is seen by at least one pose.

    Raises
    ------
    PlannerError
        The path is not a 1-D array of valid node ids.
    """
    t0 = time.perf_counter()
    path_arr = validate_path(problem, path)
    cand = _build_candidates(problem, path_arr, camera, direction_map)
    demand = _demand(problem, cand, honour_weights)
    state = _GainState(problem, cand, demand)
    chosen = np.array(sorted(_greedy_lazy(state)), dtype=np.int64)

    direction = cand.cand_dir[chosen] if chosen.size else np.zeros((0, 3))
    if chosen.size:
        pitch_deg, yaw_local_deg = direction_pitch_yaw(direction)
    else:
        pitch_deg = yaw_local_deg = np.zeros(0)
    counts = cand.indptr[chosen + 1] - cand.indptr[chosen]
    faces_indptr = np.zeros(chosen.size + 1, dtype=np.int64)
    np.cumsum(counts, out=faces_indptr[1:])
    faces = (
        np.concatenate([cand.slot_face[cand.slots[cand.indptr[c] : cand.indptr[c + 1]]] for c in chosen])
        if chosen.size
        else np.zeros(0, np.int32)
    )
    seeable = np.zeros(problem.n_faces, dtype=bool)
    seeable[cand.slot_face[cand.slots]] = True
    not_seeable = np.flatnonzero(cand.visible_from_path & ~seeable).astype(np.int32)
    node_t = cand.cand_node[chosen]
    node = cand.nodes[node_t]
    poses = Poses(
        path_index=cand.node_order[node_t],
        node=node,
        target_face=cand.cand_face[chosen],
        position_m=problem.points_m[node] if chosen.size else np.zeros((0, 3)),
        direction=direction,
        pitch_deg=pitch_deg,
        yaw_local_deg=yaw_local_deg,
        faces_indptr=faces_indptr,
        faces=faces,
        not_seeable_faces=not_seeable,
        camera=camera,
        honour_weights=honour_weights,
    )
    logger.info(
        "greedy poses: %d distinct path nodes, %d candidates, %d poses, %d faces not seeable "
        "under the pitch limits, %.3f s",
        cand.nodes.shape[0],
        cand.cand_face.shape[0],
        poses.n_poses,
        not_seeable.shape[0],
        time.perf_counter() - t0,
    )
    return poses
