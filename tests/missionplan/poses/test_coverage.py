"""Tests of missionplan.poses.coverage: the independent reference evaluation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from missionplan.visibility.camera import CameraConfig
from missionplan.poses.coverage import (
    check_continuity,
    coverage_by_points,
    coverage_by_poses,
    path_length_m,
    pose_view_faces,
)
from missionplan.errors import PlannerError
from missionplan.poses.greedy import Poses, greedy_poses
from missionplan.visibility.problem import CoverageProblem


def _csr(rows: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    indptr = np.zeros(len(rows) + 1, np.int64)
    np.cumsum([len(r) for r in rows], out=indptr[1:])
    return indptr, np.array([x for r in rows for x in sorted(r)], np.int32)


def _tiny(areas=(1.0, 2.0, 3.0), weights=(1, 2, 1)) -> CoverageProblem:
    """3 nodes on a line (chain graph 0-1-2), 3 faces.

    node 0 sees faces {0, 1}; node 1 sees {1}; node 2 sees {2}.
    Face areas 1, 2, 3 m2; weights 1, 2, 1.
    """
    points = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [3.0, 4.0, 2.0]])
    nbr_indptr, nbr = _csr([[1], [0, 2], [1]])
    vis_indptr, vis = _csr([[0, 1], [1], [2]])
    return CoverageProblem(
        points_m=points,
        nbr_indptr=nbr_indptr,
        nbr_indices=nbr,
        vis_indptr=vis_indptr,
        vis_faces=vis,
        face_area_m2=np.array(areas),
        face_weight=np.array(weights, np.int32),
        face_centroid_m=np.array([[1.0, 0.0, 0.0], [2.0, 2.0, 0.0], [3.0, 4.0, 5.0]]),
        face_normal=np.tile([0.0, 0.0, 1.0], (3, 1)),
        takeoff_node=0,
        coverage_target=0.9,
        segment_edges_m=np.array([0.0, 3.0]),
        top_z_m=1.0,
    )


def _poses(nodes: list[int], face_lists: list[list[int]], problem: CoverageProblem) -> Poses:
    indptr, faces = _csr(face_lists)
    k = len(nodes)
    return Poses(
        path_index=np.arange(k),
        node=np.array(nodes),
        target_face=np.array([f[0] for f in face_lists]),
        position_m=problem.points_m[nodes],
        direction=np.tile([1.0, 0.0, 0.0], (k, 1)),
        pitch_deg=np.zeros(k),
        yaw_local_deg=np.zeros(k),
        faces_indptr=indptr,
        faces=faces,
        not_seeable_faces=np.zeros(0, np.int32),
        camera=CameraConfig(),
    )


# ---------------------------------------------------------------- by points


@pytest.mark.parametrize(
    "path,want_cov,want_counts",
    [
        ([0, 0, 0], 1.0 / 6.0, [1, 1, 0]),  # face 1 (weight 2) seen by one distinct node only
        ([0, 1, 0], 3.0 / 6.0, [1, 2, 0]),  # faces 0 and 1 covered
        ([0, 1, 2, 1, 0], 1.0, [1, 2, 1]),
        ([2, 2], 3.0 / 6.0, [0, 0, 1]),
        ([], 0.0, [0, 0, 0]),
    ],
)
def test_coverage_by_points__by_hand(path: list[int], want_cov: float, want_counts: list[int]) -> None:
    cov, counts = coverage_by_points(_tiny(), np.array(path, np.int32))
    assert cov == pytest.approx(want_cov, abs=1e-15)
    assert counts.dtype == np.int32 and counts.tolist() == want_counts


def test_coverage_by_points__zero_total_area_is_zero() -> None:
    cov, counts = coverage_by_points(_tiny(areas=(0.0, 0.0, 0.0)), np.array([0, 1, 2]))
    assert cov == 0.0 and counts.tolist() == [1, 2, 1]


def test_coverage_by_points__bad_node_refused() -> None:
    with pytest.raises(PlannerError, match=r"path\[1\] = 3 is not a node id"):
        coverage_by_points(_tiny(), np.array([0, 3]))


def test_coverage_by_points__agrees_with_problem_achievable() -> None:
    problem = _tiny()
    cov, _ = coverage_by_points(problem, np.arange(problem.n_nodes))
    assert cov == pytest.approx(problem.achievable_coverage())


# ---------------------------------------------------------------- by poses


def test_coverage_by_poses__two_poses_at_one_node_count_once() -> None:
    problem = _tiny()
    poses = _poses([0, 0], [[1], [0, 1]], problem)
    cov, counts = coverage_by_poses(problem, poses)
    assert counts.tolist() == [1, 1, 0]
    assert cov == pytest.approx(1.0 / 6.0)  # face 1 needs two DISTINCT viewpoints


def test_coverage_by_poses__distinct_nodes_meet_weight_two() -> None:
    problem = _tiny()
    poses = _poses([0, 1, 2], [[0, 1], [1], [2]], problem)
    cov, counts = coverage_by_poses(problem, poses)
    assert counts.tolist() == [1, 2, 1] and cov == pytest.approx(1.0)


def test_coverage_by_poses__face_not_visible_from_node_refused() -> None:
    problem = _tiny()
    with pytest.raises(PlannerError, match=r"pose 0 claims face 2, which is not visible from its node 0"):
        coverage_by_poses(problem, _poses([0], [[2]], problem))


def test_coverage_by_poses__recomputed_views_match_greedy_record() -> None:
    # a ring of faces around one point, plus a second point; recompute vs recorded
    g = np.random.default_rng(5)
    n_faces = 40
    yaw = g.uniform(-180, 180, n_faces)
    pitch = g.uniform(-80, 80, n_faces)
    cents = np.stack(
        [[5 * math.cos(math.radians(p)) * math.cos(math.radians(y)),
          5 * math.cos(math.radians(p)) * math.sin(math.radians(y)),
          5 * math.sin(math.radians(p))] for y, p in zip(yaw, pitch)]
    )
    points = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    nbr_indptr, nbr = _csr([[1], [0]])
    vis_indptr, vis = _csr([list(range(n_faces)), list(range(0, n_faces, 2))])
    problem = CoverageProblem(
        points_m=points, nbr_indptr=nbr_indptr, nbr_indices=nbr, vis_indptr=vis_indptr, vis_faces=vis,
        face_area_m2=g.uniform(0.1, 1, n_faces), face_weight=g.integers(1, 3, n_faces).astype(np.int32),
        face_centroid_m=cents, face_normal=-cents / 5, takeoff_node=0, coverage_target=0.9,
        segment_edges_m=np.array([0.0, 1.0]), top_z_m=1.0,
    )
    for cam in (CameraConfig(fov_deg=60), CameraConfig(model="rect", fov_h_deg=70, fov_v_deg=50)):
        poses = greedy_poses(problem, np.array([0, 1]), cam)
        recorded = coverage_by_poses(problem, poses)
        recomputed = coverage_by_poses(problem, poses, cam)
        assert recorded[0] == recomputed[0]
        np.testing.assert_array_equal(recorded[1], recomputed[1])
        assert recorded[0] == pytest.approx(coverage_by_points(problem, np.array([0, 1]))[0])


def test_pose_view_faces__cone_hand_case() -> None:
    problem = _tiny()
    # from node 0: face 0 at yaw 0, face 1 at yaw 45
    assert pose_view_faces(problem, 0, [1, 0, 0], CameraConfig(fov_deg=90)) == [0, 1]
    assert pose_view_faces(problem, 0, [1, 0, 0], CameraConfig(fov_deg=80)) == [0]
    assert pose_view_faces(problem, 0, [0, 1, 0], CameraConfig(fov_deg=80)) == []


def test_pose_view_faces__rect_hand_case() -> None:
    problem = _tiny()
    # face 1 is 45 deg to the left of +x: in with fov_h 90, out with 84
    assert pose_view_faces(problem, 0, [1, 0, 0], CameraConfig(model="rect", fov_h_deg=90)) == [0, 1]
    assert pose_view_faces(problem, 0, [1, 0, 0], CameraConfig(model="rect", fov_h_deg=84)) == [0]


# ---------------------------------------------------------------- length, continuity


def test_path_length__by_hand() -> None:
    problem = _tiny()
    assert path_length_m(problem.points_m, np.array([0, 1, 1, 2, 1])) == pytest.approx(5.0 + 0.0 + 2.0 + 2.0)
    assert path_length_m(problem.points_m, np.array([2])) == 0.0
    assert path_length_m(problem.points_m, np.zeros(0, np.int32)) == 0.0


def test_path_length__bad_node_refused() -> None:
    with pytest.raises(PlannerError, match=r"path\[0\] = 9"):
        path_length_m(_tiny().points_m, np.array([9]))


def test_check_continuity__finds_bad_junctions() -> None:
    problem = _tiny()
    assert check_continuity(problem, np.array([0, 1, 1, 2, 1, 0])) == []
    assert check_continuity(problem, np.array([0, 1, 1, 2, 0, 2])) == [3, 4]
    assert check_continuity(problem, np.array([0])) == []
    assert check_continuity(problem, np.zeros(0, np.int32)) == []


# ---------------------------------------------------------------- exact recount from the geometry


def _site_problem(box_bridge, distance_m: float = 6.0, backend: str = "auto"):
    from missionplan.space.grid import GridConfig, build_viewpoint_space
    from missionplan.visibility.matrix import VisibilityConfig, compute_visibility

    s = box_bridge
    b = s.target.bounds
    vs = build_viewpoint_space(s, GridConfig(), [], np.array([b[0, 0] - 4.0, b[0, 1] - 4.0, 0.0]), distance_m)
    cfg = VisibilityConfig(visible_distance_m=distance_m, pitch_min_deg=-90.0, pitch_max_deg=30.0, backend=backend)
    vis = compute_visibility(s, vs, cfg, fov_half_vertical_deg=20.0)
    problem = CoverageProblem(
        points_m=vs.points_m, nbr_indptr=vs.indptr, nbr_indices=vs.indices, vis_indptr=vis.indptr,
        vis_faces=vis.faces, face_area_m2=s.face_area_m2, face_weight=s.face_weight,
        face_centroid_m=s.face_centroid_m, face_normal=s.face_normal, takeoff_node=int(vs.takeoff_node),
        coverage_target=0.9, segment_edges_m=s.segment_edges_m, top_z_m=s.top_z_m)
    return s, cfg, problem


def test_exact_visible_faces__equal_the_default_matrix_rows(box_bridge, rng) -> None:
    from missionplan.poses.coverage import exact_visible_faces

    s, cfg, problem = _site_problem(box_bridge)
    nodes = rng.choice(problem.n_nodes, size=120, replace=False)
    ip, fc = exact_visible_faces(s, problem.points_m[nodes], cfg, fov_half_vertical_deg=20.0)
    for r, i in enumerate(nodes.tolist()):
        np.testing.assert_array_equal(fc[ip[r]:ip[r + 1]], problem.visible_faces(i))
    assert fc.size > 1000


def test_exact_coverage__recount_equals_the_claim_by_points_and_by_poses(box_bridge, rng) -> None:
    from missionplan.poses.coverage import exact_coverage

    s, cfg, problem = _site_problem(box_bridge)
    # a path: a random walk on the safe graph from the takeoff node, with repeats
    path = [problem.takeoff_node]
    for _ in range(150):
        nb = problem.neighbours(path[-1])
        path.append(int(nb[rng.integers(nb.size)]) if nb.size else path[-1])
    path = np.array(path, np.int32)
    camera = CameraConfig()
    claimed, counts = coverage_by_points(problem, path)
    poses = greedy_poses(problem, path, camera)
    claimed_poses, pose_counts = coverage_by_poses(problem, poses)
    got = exact_coverage(s, cfg, problem.points_m[path], fov_half_vertical_deg=20.0,
                         pose_points_m=poses.position_m, pose_directions=poses.direction, camera=camera)
    assert 0.05 < claimed < 1.0
    assert got.coverage_by_points == claimed
    np.testing.assert_array_equal(got.view_count, counts)
    assert got.n_points == np.unique(path).size
    assert got.coverage_by_poses == claimed_poses
    np.testing.assert_array_equal(got.pose_count, pose_counts)
    assert got.n_poses == len(poses.node)


def test_exact_coverage__catches_a_matrix_that_overstates(box_bridge) -> None:
    """The recount reads the geometry, not the matrix: sight lines through the structure do not count."""
    import dataclasses

    from missionplan._kernels import geometry as geo
    from missionplan.poses.coverage import exact_coverage

    s, cfg, problem = _site_problem(box_bridge)
    # every candidate pair visible (occlusion ignored), as a broken ray engine would claim
    ip, cf = geo._visibility_candidates_ref(problem.points_m, s.face_centroid_m, s.face_normal, 6.0,
                                            np.cos(np.radians(45.0)), False, -2.0, np.sin(np.radians(50.0)))
    loose = dataclasses.replace(problem, vis_indptr=ip, vis_faces=cf)
    path = np.arange(0, problem.n_nodes, 7, dtype=np.int32)
    claimed, _ = coverage_by_points(loose, path)
    truth = exact_coverage(s, cfg, problem.points_m[path], fov_half_vertical_deg=20.0)
    honest, _ = coverage_by_points(problem, path)
    assert truth.coverage_by_points == honest
    assert claimed > truth.coverage_by_points + 0.01


def test_exact_coverage__bad_input() -> None:
    import trimesh

    from missionplan.poses.coverage import exact_coverage
    from missionplan.structure.structure import Structure
    from missionplan.visibility.matrix import VisibilityConfig

    box = trimesh.creation.box()
    s = Structure(target=box, obstacles=None, face_weight=np.ones(12, np.int32))
    with pytest.raises(PlannerError, match="points_m must be a finite"):
        exact_coverage(s, VisibilityConfig(), np.array([[0.0, 0.0, np.nan]]))
    with pytest.raises(PlannerError, match="poses need camera="):
        exact_coverage(s, VisibilityConfig(), np.zeros((1, 3)) + 3.0, pose_points_m=np.zeros((1, 3)) + 3.0,
                       pose_directions=np.ones((1, 3)))
    empty = exact_coverage(s, VisibilityConfig(), np.zeros((0, 3)))
    assert empty.coverage_by_points == 0.0 and empty.n_points == 0 and empty.view_count.tolist() == [0] * 12
