"""order_poses_by_turn: the same photos, the poses of a node in the order that turns least."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from missionplan.poses.greedy import Poses
from missionplan.poses.order import order_poses_by_turn, turn_sum_deg
from missionplan.visibility.camera import CameraConfig


def _poses(path_index: list[int], yaw_deg: list[float]) -> Poses:
    p = len(yaw_deg)
    yaw = np.asarray(yaw_deg, float)
    d = np.stack([np.cos(np.radians(yaw)), np.sin(np.radians(yaw)), np.zeros(p)], axis=1)
    faces = [np.arange(k, k + 1 + k % 3, dtype=np.int32) for k in range(p)]        # distinct rows, uneven sizes
    return Poses(path_index=np.asarray(path_index), node=np.asarray(path_index) + 100,
                 target_face=np.arange(p), position_m=np.repeat(np.asarray(path_index, float)[:, None], 3, 1),
                 direction=d, pitch_deg=np.zeros(p) - 10.0 * np.arange(p), yaw_local_deg=yaw,
                 faces_indptr=np.concatenate([[0], np.cumsum([len(f) for f in faces])]),
                 faces=np.concatenate(faces), not_seeable_faces=np.zeros(0, np.int32), camera=CameraConfig())


def _rows(poses: Poses) -> set:
    return {(int(poses.path_index[k]), int(poses.target_face[k]), float(poses.pitch_deg[k]),
             tuple(poses.direction[k].round(12)), tuple(poses.faces_of(k).tolist())) for k in range(poses.n_poses)}


def test_order__hand_worked_node() -> None:
    # one pose at node 0 (yaw 0), then three at node 1 as the greedy chose them: 170, 10, -170.
    # From heading 0: 170 -> 10 -> -170 turns 170 + 160 + 180 = 510 deg; best 10 -> 170 -> -170: 10 + 160 + 20 = 190
    poses = _poses([0, 1, 1, 1], [0.0, 170.0, 10.0, -170.0])
    out = order_poses_by_turn(poses)
    assert out.yaw_local_deg.tolist() == [0.0, 10.0, 170.0, -170.0]
    assert turn_sum_deg(poses.yaw_local_deg) == 510.0 and turn_sum_deg(out.yaw_local_deg) == 190.0
    assert out.path_index.tolist() == [0, 1, 1, 1]
    assert _rows(out) == _rows(poses)


def test_order__already_best_is_returned_unchanged() -> None:
    poses = _poses([0, 0, 2], [0.0, 30.0, 60.0])
    assert order_poses_by_turn(poses) is poses


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.floats(-180.0, 180.0)), min_size=1, max_size=12))
def test_order__never_turns_more_and_keeps_every_photo(data: list[tuple[int, float]]) -> None:
    data = sorted(data, key=lambda t: t[0])                   # path order (stable within a node)
    poses = _poses([d[0] for d in data], [d[1] for d in data])
    out = order_poses_by_turn(poses)
    assert out.path_index.tolist() == poses.path_index.tolist()
    assert _rows(out) == _rows(poses)
    assert turn_sum_deg(out.yaw_local_deg) <= turn_sum_deg(poses.yaw_local_deg) + 1e-9
    # the least total turn, by brute force over every combination of per-node orders (small cases)
    pi0, yaw0 = np.asarray(poses.path_index), np.asarray(poses.yaw_local_deg)
    nodes = [np.flatnonzero(pi0 == n).tolist() for n in sorted(set(pi0.tolist()))]
    if all(len(g) <= 6 for g in nodes) and np.prod([len(list(itertools.permutations(g))) for g in nodes]) <= 5000:
        best = min(turn_sum_deg(yaw0[[k for perm in combo for k in perm]])
                   for combo in itertools.product(*[itertools.permutations(g) for g in nodes]))
        assert turn_sum_deg(out.yaw_local_deg) <= best + 1e-9
