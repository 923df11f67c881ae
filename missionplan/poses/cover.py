"""The camera-pose cover: few poses, at any reachable node, that see the target share.

The flight-time objective of the cover-and-tour solver (issue 15). A mission's
time is mostly its stops: every pose is a waypoint the vehicle stops at, and
a stop costs several seconds of deceleration, settle, photo and acceleration,
while a metre of leg costs about a second. The paper's pipeline chooses
viewpoints that see the target as *points* (any direction, Eq. 2) and then
gives a pose to everything the path sees; through a 90 deg camera that takes
many more poses than viewpoints (186 poses on the built-in bridge, and the
last 63 of them add 2 % of the area).

:func:`pose_cover` chooses the poses first: candidates are the directions
from every given node to the centroid of each face it sees (clamped into the
gimbal's pitch range and mapped to the angles that will fly, as in
:func:`missionplan.poses.greedy.greedy_poses`), and the lazy greedy takes the
candidate that sees the most still-unseen area until the poses cover the
target share, after which every pose whose removal keeps the target is
dropped. :func:`restrict_to_poses` then gives the solver a problem in which a
node sees only what its chosen poses see, so that the solver's tour and local
search (which judge coverage by points) keep a path on which poses reach the
target. The poses of the final path are chosen again by
:func:`~missionplan.poses.greedy.greedy_poses` with the same target (its
candidates include these).

Decisions
---------
* Priced poses (``price_s``): a pose at a node without one costs its leg,
  stop and hold, one at a node that has one only its hold (no leg), and the
  greedy takes the most area per second. The prices come from the calibrated
  time model (:func:`missionplan.planning.run.pose_prices_s`); the tour that
  follows prices the legs by length, and heading changes are left to
  :func:`missionplan.poses.order.order_poses_by_turn` and the builder. On the
  built-in bridge the prices give 128 poses and 12.7 min with a pan-tilt
  gimbal against 119 poses and 13.3 min by area per pose; tilt-only gimbals
  are not priced (a second pose at a node is a turn in place: 14.1 to 14.3
  min either way, and larger heading errors in SITL).
* Weights: a face of weight ``w`` needs poses at ``w`` distinct nodes, as in
  the greedy of the path.
"""

from __future__ import annotations

import heapq
import logging
import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from missionplan.arrays import readonly
from missionplan.poses.coverage import _covered_share
from missionplan.poses.greedy import (
    DirectionMap,
    _build_candidates,
    _demand,
    _GainState,
    _greedy_lazy,
    _prune_to_target,
    _scan,
    target_area_m2,
    view_tests,
)
from missionplan.visibility.camera import CameraConfig
from missionplan.visibility.problem import CoverageProblem

__all__ = ["PoseCover", "pose_cover", "pose_cover_view_tests", "restrict_to_poses"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False, kw_only=True)
class PoseCover:
    """Poses chosen to cover a target share (see :func:`pose_cover`).

    Attributes
    ----------
    node : (p,) int32
        Node of each pose, in pick order.
    faces_indptr : (p + 1,) int64
    faces : (q,) int32
        Faces in each pose's view (those visible from its node), CSR.
    coverage : float
        Share of the total target area the poses cover (Eq. 2 on the poses).
    target : float
        The share asked for; ``coverage`` falls short of it only when no
        candidate set reaches it (gimbal limits) or the run was stopped.
    n_candidates : int
        Candidate poses looked at.
    interrupted : bool
        ``should_stop`` ended the greedy early (``coverage`` is then short).
    """

    node: NDArray[np.int32]
    faces_indptr: NDArray[np.int64]
    faces: NDArray[np.int32]
    coverage: float
    target: float
    n_candidates: int
    interrupted: bool = False

    def __post_init__(self) -> None:
        for name in ("node", "faces_indptr", "faces"):
            object.__setattr__(self, name, readonly(np.asarray(getattr(self, name))))

    @property
    def n_poses(self) -> int:
        """Number of poses."""
        return int(self.node.shape[0])

    @property
    def reached(self) -> bool:
        """Whether the poses cover the target (to the plan's 1e-12 tolerance)."""
        return self.coverage >= self.target - 1e-12


def pose_cover_view_tests(problem: CoverageProblem, nodes: NDArray[np.integer]) -> int:
    """(candidate, face) view tests of the pose cover's scan over ``nodes``: the sum of their faces squared."""
    nodes = np.unique(np.asarray(nodes, np.int64))
    ip = np.asarray(problem.vis_indptr)
    m = (ip[nodes + 1] - ip[nodes]).astype(np.int64)
    return view_tests(m, m)


def pose_cover(
    problem: CoverageProblem,
    camera: CameraConfig,
    nodes: NDArray[np.integer],
    *,
    target_share: float | None = None,
    direction_map: DirectionMap | None = None,
    honour_weights: bool = True,
    progress: Callable[[float], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    price_s: tuple[float, float] | None = None,
) -> PoseCover:
    """Few camera poses at ``nodes`` that see ``target_share`` of the target area (module notes).

    Parameters
    ----------
    problem : CoverageProblem
    camera : CameraConfig
        Field of view and gimbal pitch limits.
    nodes : (n,) int
        Node ids where poses may be (the nodes reachable from the takeoff node).
    target_share : float, optional
        Share of the total area to cover; default ``problem.coverage_target``.
    direction_map : callable, optional
        As in :func:`~missionplan.poses.greedy.greedy_poses`: the direction the
        firmware will fly for a requested one.
    honour_weights : bool, default True
        A face of weight ``w`` needs poses at ``w`` distinct nodes.
    progress : callable(fraction), optional
        Called as the scan and the greedy advance; decides nothing.
    should_stop : callable() -> bool, optional
        Polled every 256 candidates looked at by the greedy; True ends it with
        the poses so far (``interrupted``).
    price_s : (first_s, more_s), optional
        Seconds a pose costs at a node without a pose yet (its leg, stop and
        hold) and at a node that has one (its hold alone): the greedy then
        takes the most area per second (:func:`_greedy_priced`). None: the most
        area per pose.

    Returns
    -------
    PoseCover
    """
    t0 = time.perf_counter()
    target = float(problem.coverage_target if target_share is None else target_share)
    node_ids = np.unique(np.asarray(nodes, np.int64)).astype(np.int32)
    cand = _build_candidates(problem, node_ids, camera, direction_map)
    scan = _scan(cand, problem.face_area_m2,
                 progress=None if progress is None else (lambda f: progress(0.25 * f)))
    state = _GainState(problem, cand, _demand(problem, cand, honour_weights, scan[0]))
    stop_m2 = target_area_m2(problem, target)
    stopped = False

    def report(f: float) -> None:
        nonlocal stopped
        if progress is not None:
            progress(0.25 + 0.75 * min(1.0, state.covered_m2 / max(stop_m2, 1e-300)))
        if should_stop is not None and should_stop():
            stopped = True
            raise _Stop

    try:
        if price_s is None:
            picks = _greedy_lazy(state, scan, progress=report, stop_area_m2=stop_m2)
        else:
            picks = _greedy_priced(state, scan, price_s[0], price_s[1], stop_m2, report)
    except _Stop:
        picks = []
    if state.covered_m2 >= stop_m2:
        picks = _prune_to_target(problem, cand, picks, stop_m2)
    lists = [cand.slot_face[cand.slots_of(int(c))] for c in picks]
    indptr = np.zeros(len(picks) + 1, np.int64)
    np.cumsum([len(x) for x in lists], out=indptr[1:])
    faces = np.concatenate(lists).astype(np.int32) if lists else np.zeros(0, np.int32)
    node = cand.nodes[cand.cand_node[np.asarray(picks, np.int64)]] if picks else np.zeros(0, np.int32)
    coverage = _share_of(problem, node, indptr, faces)
    out = PoseCover(node=node.astype(np.int32), faces_indptr=indptr, faces=faces, coverage=coverage, target=target,
                    n_candidates=cand.n, interrupted=stopped)
    if progress is not None:
        progress(1.0)
    logger.info("pose cover: %d nodes, %d candidates, %d poses at %d nodes cover %.4f (target %.4f), %.1f s",
                node_ids.shape[0], cand.n, out.n_poses, np.unique(out.node).shape[0], coverage, target,
                time.perf_counter() - t0)
    return out


def _greedy_priced(state: _GainState, upper_bounds: tuple, first_s: float, more_s: float, stop_area_m2: float,
                   report: Callable[[float], None] | None = None) -> list[int]:
    """Lazy greedy by area per second: a pose at a node without one costs ``first_s``, at one with, ``more_s``.

    Keys ``(-area / cost, -count, candidate)``. Gains only fall, but a cost
    falls once its node gets a pose: then every candidate of that node is
    pushed again with its exact new key, so every stored key stays an upper
    bound and the picks equal those of :func:`_greedy_priced_eager_ref`.
    """
    cand = state.cand
    _, area_ub, count_ub = upper_bounds
    area_ub = area_ub * (1.0 + 1e-9) + 1e-300
    has_pose = np.zeros(cand.nodes.shape[0], dtype=bool)
    heap = [(-a / first_s, -n, c) for c, (a, n) in enumerate(zip(area_ub.tolist(), count_ub.tolist())) if n > 0]
    heapq.heapify(heap)
    chosen: list[int] = []
    pops = 0
    while heap and state.given < state.wanted and state.covered_m2 < stop_area_m2:
        _, _, c = heapq.heappop(heap)
        pops += 1
        if report is not None and pops % 256 == 0:
            report(state.given / max(state.wanted, 1))
        g_area, g_count = state.gain(c)
        if g_count == 0:
            continue
        t = int(cand.cand_node[c])
        key = (-g_area / (more_s if has_pose[t] else first_s), -g_count, c)
        if heap and heap[0] < key:
            heapq.heappush(heap, key)
            continue
        state.take(c)
        chosen.append(c)
        if not has_pose[t]:
            has_pose[t] = True
            for c2 in range(int(cand.cand_start[t]), int(cand.cand_start[t + 1])):
                a2, n2 = state.gain(c2)
                if n2:
                    heapq.heappush(heap, (-a2 / more_s, -n2, c2))
    return chosen


def _greedy_priced_eager_ref(state: _GainState, first_s: float, more_s: float, stop_area_m2: float) -> list[int]:
    """Plain (every gain recomputed every round) reference of :func:`_greedy_priced`."""
    cand = state.cand
    has_pose = np.zeros(cand.nodes.shape[0], dtype=bool)
    chosen: list[int] = []
    while state.given < state.wanted and state.covered_m2 < stop_area_m2:
        best = None
        for c in range(cand.n):
            g_area, g_count = state.gain(c)
            if g_count == 0:
                continue
            t = int(cand.cand_node[c])
            key = (-g_area / (more_s if has_pose[t] else first_s), -g_count, c)
            if best is None or key < best:
                best = key
        if best is None:
            break
        state.take(best[2])
        chosen.append(best[2])
        has_pose[int(cand.cand_node[best[2]])] = True
    return chosen


class _Stop(Exception):
    """Raised inside the greedy's progress report when ``should_stop`` says so."""


def _share_of(problem: CoverageProblem, node: NDArray[np.integer], indptr: NDArray[np.int64],
              faces: NDArray[np.int32]) -> float:
    """Eq. 2 on poses: a face counts when poses at ``face_weight`` distinct nodes see it."""
    if faces.size == 0:
        return _covered_share(problem, [0] * problem.n_faces)
    pose_of = np.repeat(np.arange(node.shape[0]), np.diff(indptr))
    pairs = np.unique(np.asarray(node, np.int64)[pose_of] * problem.n_faces + faces)
    counts = np.bincount(pairs % problem.n_faces, minlength=problem.n_faces)
    return _covered_share(problem, counts.tolist())


def restrict_to_poses(problem: CoverageProblem, cover: PoseCover) -> CoverageProblem:
    """``problem`` in which each node sees only the faces its chosen poses see (other nodes see none).

    A path's coverage by points on the result is the coverage of the cover's
    poses at its nodes, so any path the solver finds there meeting the target
    carries poses that meet it on the real problem.
    """
    n, f = problem.n_nodes, problem.n_faces
    pose_of = np.repeat(np.arange(cover.n_poses), np.diff(cover.faces_indptr))
    keys = np.unique(np.asarray(cover.node, np.int64)[pose_of] * f + np.asarray(cover.faces, np.int64))
    node_of, face_of = keys // f, keys % f            # sorted by node, then face
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(node_of, minlength=n), out=indptr[1:])
    return replace(problem, vis_indptr=indptr, vis_faces=face_of.astype(np.int32))
