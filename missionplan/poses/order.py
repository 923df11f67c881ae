"""Order the poses taken at one viewpoint so that the vehicle turns least (issue 15: flight time).

The greedy (:mod:`missionplan.poses.greedy`) picks poses by coverage gain, so the
poses at one path node come out in the order they were chosen. With a tilt-only
gimbal every pose's yaw is a vehicle turn, waited out at the stop, so the order
matters for the flight time but not for what is photographed: reordering the poses
of a node leaves every photo (position, direction, faces) as it was.

Rule: the poses of every node are ordered so that the sum of the shortest turns
``|dyaw|`` between consecutive poses along the whole path is least, by a dynamic
programme over the nodes (its state: the pose a node ends with). A node of up to
:data:`MAX_EXHAUSTIVE` poses tries every order; a larger one its given order and
the nearest-yaw-next order from each of its poses. The given order is kept unless
another is strictly better. Deterministic; no clock.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
from numpy.typing import NDArray

from missionplan.poses.greedy import Poses

__all__ = ["order_poses_by_turn", "turn_sum_deg", "MAX_EXHAUSTIVE"]

#: nodes with at most this many poses try every order (6! = 720 sums of 6 terms)
MAX_EXHAUSTIVE = 6


def _turn(a_deg: float, b_deg: float) -> float:
    return abs((b_deg - a_deg + 180.0) % 360.0 - 180.0)


def turn_sum_deg(yaw_deg: NDArray[np.float64], start_deg: float | None = None) -> float:
    """Sum of the shortest turns along ``yaw_deg`` (n,), from ``start_deg`` (None: from the first yaw)."""
    y = [float(v) for v in np.asarray(yaw_deg, float).ravel()]
    seq = y if start_deg is None else [float(start_deg)] + y
    return float(sum(_turn(a, b) for a, b in zip(seq[:-1], seq[1:])))


def _candidate_orders(yaws: list[float]) -> list[tuple[int, ...]]:
    """Orders tried at one node: all of them up to :data:`MAX_EXHAUSTIVE` poses, else the given one and the
    nearest-yaw-next one from each pose."""
    n = len(yaws)
    if n <= MAX_EXHAUSTIVE:
        return list(itertools.permutations(range(n)))
    out = [tuple(range(n))]
    for first in range(n):
        left, order = [i for i in range(n) if i != first], [first]
        while left:
            k = min(left, key=lambda i: (_turn(yaws[order[-1]], yaws[i]), i))
            order.append(k)
            left.remove(k)
        out.append(tuple(order))
    return out


def order_poses_by_turn(poses: Poses) -> Poses:
    """The same poses, those sharing a path index reordered to turn least (see the module notes).

    Parameters
    ----------
    poses : Poses
        Ordered along the path (``path_index`` non-decreasing).

    Returns
    -------
    Poses
        A permutation of the rows of ``poses`` (``faces`` CSR permuted with them);
        ``path_index`` is unchanged, so the path order is kept.
    """
    p = poses.n_poses
    if p < 2:
        return poses
    pi = np.asarray(poses.path_index)
    yaw = np.asarray(poses.yaw_local_deg, float)
    groups: list[list[int]] = []
    for k in range(p):
        if groups and pi[k] == pi[groups[-1][0]]:
            groups[-1].append(k)
        else:
            groups.append([k])
    # dynamic programme over the nodes, the state being the pose a node ends with: the best total turn to
    # end there, and the order (of the node's rows) that got there; ties keep the earlier candidate
    states: dict[int | None, tuple[float, list[list[int]]]] = {None: (0.0, [])}
    for g in groups:
        internal = {}
        for order in _candidate_orders([float(yaw[i]) for i in g]):
            rows = [g[i] for i in order]
            internal[tuple(rows)] = sum(_turn(yaw[a], yaw[b]) for a, b in zip(rows[:-1], rows[1:]))
        nxt: dict[int | None, tuple[float, list[list[int]]]] = {}
        for last, (cost, hist) in states.items():
            for rows, inner in internal.items():
                c = cost + inner + (0.0 if last is None else _turn(yaw[last], yaw[rows[0]]))
                end = rows[-1]
                if end not in nxt or c < nxt[end][0] - 1e-9:
                    nxt[end] = (c, hist + [list(rows)])
        states = nxt
    original = float(sum(_turn(yaw[a], yaw[b]) for a, b in zip(range(p - 1), range(1, p))))
    best_cost, best_hist = min(states.values(), key=lambda v: v[0])
    if best_cost >= original - 1e-9:
        return poses
    perm = [k for rows in best_hist for k in rows]
    if perm == list(range(p)):
        return poses
    order = np.asarray(perm, np.int64)
    ptr = np.asarray(poses.faces_indptr, np.int64)
    faces = [np.asarray(poses.faces[ptr[i]:ptr[i + 1]]) for i in order]
    sizes = np.array([len(f) for f in faces], np.int64)
    return dataclasses.replace(
        poses, path_index=poses.path_index[order], node=poses.node[order], target_face=poses.target_face[order],
        position_m=poses.position_m[order], direction=poses.direction[order], pitch_deg=poses.pitch_deg[order],
        yaw_local_deg=poses.yaw_local_deg[order],
        faces_indptr=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
        faces=(np.concatenate(faces) if faces else np.zeros(0, np.int32)).astype(np.int32))
