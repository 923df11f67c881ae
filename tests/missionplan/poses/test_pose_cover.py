"""Tests of the flight-time objective's pieces: poses that stop at a target, the pose cover, its problem."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from missionplan.poses.cover import pose_cover, pose_cover_view_tests, restrict_to_poses
from missionplan.poses.coverage import coverage_by_points, coverage_by_poses
from missionplan.poses.greedy import Poses, greedy_poses
from missionplan.visibility.camera import CameraConfig
from test_poses import _box_problem, _random_problem

CAM = CameraConfig()


@pytest.fixture(scope="module")
def box():  # type: ignore[no-untyped-def]
    return _box_problem(weight2_share=0.25)


def _all_nodes(problem) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.flatnonzero(np.diff(problem.vis_indptr) > 0).astype(np.int32)


def _without(poses: Poses, k: int) -> Poses:
    """``poses`` less pose ``k`` (the recorded face lists of the others kept)."""
    keep = [i for i in range(poses.n_poses) if i != k]
    lists = [poses.faces_of(i) for i in keep]
    indptr = np.zeros(len(keep) + 1, np.int64)
    np.cumsum([len(x) for x in lists], out=indptr[1:])
    idx = np.asarray(keep, np.int64)
    return Poses(path_index=poses.path_index[idx], node=poses.node[idx], target_face=poses.target_face[idx],
                 position_m=poses.position_m[idx], direction=poses.direction[idx], pitch_deg=poses.pitch_deg[idx],
                 yaw_local_deg=poses.yaw_local_deg[idx], faces_indptr=indptr,
                 faces=np.concatenate(lists).astype(np.int32) if lists else np.zeros(0, np.int32),
                 not_seeable_faces=poses.not_seeable_faces, camera=poses.camera)


@pytest.mark.parametrize("target", [0.5, 0.8, 0.9])
def test_greedy_poses__target_share_met_with_no_pose_to_spare(box, target: float) -> None:  # type: ignore[no-untyped-def]
    path = _all_nodes(box)
    full = greedy_poses(box, path, CAM)
    part = greedy_poses(box, path, CAM, target_share=target)
    # the independent recount (every pose's view recomputed from its node and direction) meets the target
    cov, _ = coverage_by_poses(box, part, CAM)
    assert cov >= target - 1e-12
    assert part.n_poses < full.n_poses
    # pruned: dropping any single pose falls below the target
    for k in range(part.n_poses):
        assert coverage_by_poses(box, _without(part, k))[0] < target - 1e-12


def test_greedy_poses__target_above_what_the_path_sees_gives_every_pose(box) -> None:  # type: ignore[no-untyped-def]
    path = _all_nodes(box)[::7]
    full = greedy_poses(box, path, CAM)
    capped = greedy_poses(box, path, CAM, target_share=1.0)
    assert coverage_by_poses(box, full)[0] < 1.0
    assert np.array_equal(full.node, capped.node) and np.array_equal(full.target_face, capped.target_face)


@pytest.mark.parametrize("cam", [CameraConfig(), CameraConfig(fov_deg=40.0), CameraConfig(model="rect")])
def test_pose_cover__meets_the_target_by_an_independent_recount(box, cam: CameraConfig) -> None:  # type: ignore[no-untyped-def]
    nodes = _all_nodes(box)
    cover = pose_cover(box, cam, nodes, target_share=0.9)
    assert cover.reached and cover.coverage >= 0.9 - 1e-12
    # recount: greedy poses on a path through exactly the cover's nodes can reach the target
    path = np.unique(cover.node).astype(np.int32)
    poses = greedy_poses(box, path, cam, target_share=0.9)
    assert coverage_by_poses(box, poses, cam)[0] >= 0.9 - 1e-12
    # fewer poses than the paper's rule gives on the same nodes, and no more than the cover found
    assert poses.n_poses <= greedy_poses(box, path, cam).n_poses


def test_restrict_to_poses__points_coverage_equals_the_cover(box) -> None:  # type: ignore[no-untyped-def]
    cover = pose_cover(box, CAM, _all_nodes(box), target_share=0.85)
    small = restrict_to_poses(box, cover)
    nodes = np.unique(cover.node)
    assert coverage_by_points(small, nodes)[0] == pytest.approx(cover.coverage, abs=1e-12)
    # a node without a pose sees nothing; a pose node sees a subset of what it really sees
    for i in range(box.n_nodes):
        seen = set(small.visible_faces(i).tolist())
        if i not in set(nodes.tolist()):
            assert not seen
        assert seen <= set(box.visible_faces(i).tolist())
    assert np.all(np.diff(small.vis_faces[small.vis_indptr[nodes[0]]:small.vis_indptr[nodes[0] + 1]]) > 0)


def test_pose_cover__weights_need_distinct_nodes(box) -> None:  # type: ignore[no-untyped-def]
    assert (box.face_weight == 2).any()
    cover = pose_cover(box, CAM, _all_nodes(box), target_share=0.8)
    # Eq. 2 on the poses: recount by hand with distinct nodes per face
    seen: dict[int, set[int]] = {}
    for k in range(cover.n_poses):
        for j in cover.faces[cover.faces_indptr[k]:cover.faces_indptr[k + 1]].tolist():
            seen.setdefault(j, set()).add(int(cover.node[k]))
    covered = sum(box.face_area_m2[j] for j, s in seen.items() if len(s) >= box.face_weight[j])
    assert covered / box.face_area_m2.sum() == pytest.approx(cover.coverage, abs=1e-12)
    assert cover.coverage >= 0.8 - 1e-12


def test_pose_cover__narrow_gimbal_falls_short_and_says_so(box) -> None:  # type: ignore[no-untyped-def]
    level = CameraConfig(pitch_min_deg=-5.0, pitch_max_deg=5.0, fov_deg=30.0)
    cover = pose_cover(box, level, _all_nodes(box), target_share=0.99)
    assert not cover.reached and cover.coverage < 0.99 and not cover.interrupted


def test_pose_cover__stop_request_ends_it_interrupted(box) -> None:  # type: ignore[no-untyped-def]
    calls = itertools.count()
    cover = pose_cover(box, CameraConfig(fov_deg=20.0), _all_nodes(box), target_share=0.99,
                       should_stop=lambda: next(calls) >= 0)
    assert cover.interrupted and not cover.reached


def test_pose_cover__deterministic_and_counts_its_work(box) -> None:  # type: ignore[no-untyped-def]
    nodes = _all_nodes(box)
    a = pose_cover(box, CAM, nodes, target_share=0.9)
    b = pose_cover(box, CAM, nodes[::-1].copy(), target_share=0.9)
    assert np.array_equal(a.node, b.node) and np.array_equal(a.faces, b.faces)
    m = np.diff(box.vis_indptr)[nodes]
    assert pose_cover_view_tests(box, nodes) == int((m.astype(np.int64) ** 2).sum())


@pytest.mark.parametrize("seed", range(40))
def test_greedy_poses__pruned_on_random_problems(seed: int) -> None:
    """Random visibility and areas: a target met, and no single pose can go (the greedy alone leaves some)."""
    rng = np.random.default_rng(seed)
    problem = _random_problem(rng, n_nodes=8, n_faces=30, p_vis=0.5)
    path = np.arange(problem.n_nodes, dtype=np.int32)
    target = 0.9 * coverage_by_poses(problem, greedy_poses(problem, path, CameraConfig(fov_deg=60.0)))[0]
    poses = greedy_poses(problem, path, CameraConfig(fov_deg=60.0), target_share=target)
    assert coverage_by_poses(problem, poses, CameraConfig(fov_deg=60.0))[0] >= target - 1e-12
    for k in range(poses.n_poses):
        assert coverage_by_poses(problem, _without(poses, k))[0] < target - 1e-12


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("price", [(6.0, 2.0), (6.0, 1.0), (1.0, 1.0), (2.0, 5.0)])
def test_greedy_priced__same_picks_as_eager_reference(seed: int, price: tuple[float, float]) -> None:
    from missionplan.poses.cover import _greedy_priced, _greedy_priced_eager_ref
    from missionplan.poses.greedy import _build_candidates, _demand, _GainState, _scan, target_area_m2

    problem = _random_problem(np.random.default_rng(seed), n_nodes=7, n_faces=40, p_vis=0.5)
    cand = _build_candidates(problem, np.arange(problem.n_nodes, dtype=np.int32), CameraConfig(fov_deg=50.0))
    scan = _scan(cand, problem.face_area_m2)
    stop = target_area_m2(problem, 0.7)

    def state():  # type: ignore[no-untyped-def]
        return _GainState(problem, cand, _demand(problem, cand, True, scan[0]))

    lazy = _greedy_priced(state(), scan, *price, stop)
    assert lazy == _greedy_priced_eager_ref(state(), *price, stop)


def test_pose_cover__priced_poses_share_nodes_more(box) -> None:  # type: ignore[no-untyped-def]
    nodes = _all_nodes(box)
    plain = pose_cover(box, CAM, nodes, target_share=0.9)
    priced = pose_cover(box, CAM, nodes, target_share=0.9, price_s=(6.0, 1.0))
    assert priced.reached and plain.reached
    per_node = lambda c: c.n_poses / np.unique(c.node).shape[0]  # noqa: E731
    assert per_node(priced) > per_node(plain)
    assert coverage_by_points(restrict_to_poses(box, priced), np.unique(priced.node))[0] == pytest.approx(
        priced.coverage, abs=1e-12)
