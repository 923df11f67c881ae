"""Tests of missionplan.poses: the greedy camera poses (Algorithm 2)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from missionplan.visibility.camera import CameraConfig, direction_pitch_yaw
from missionplan.poses.coverage import coverage_by_points, coverage_by_poses, pose_view_faces
from missionplan.errors import PlannerError
from missionplan.poses.greedy import (
    Poses,
    _build_candidates,
    _demand,
    _GainState,
    _greedy_eager_ref,
    _greedy_lazy,
    greedy_poses,
)
from missionplan.visibility.problem import CoverageProblem

# ---------------------------------------------------------------- problem builders


def _csr(rows: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    indptr = np.zeros(len(rows) + 1, np.int64)
    np.cumsum([len(r) for r in rows], out=indptr[1:])
    flat = np.array([x for r in rows for x in sorted(r)], np.int32)
    return indptr, flat


def _problem(points, vis_rows, centroids, areas=None, weights=None, normals=None) -> CoverageProblem:
    points = np.asarray(points, float)
    centroids = np.asarray(centroids, float)
    f = len(centroids)
    n = len(points)
    vis_indptr, vis_faces = _csr(vis_rows)
    nbr_indptr, nbr = _csr([[j for j in range(n) if j != i] for i in range(n)])  # complete graph
    return CoverageProblem(
        points_m=points,
        nbr_indptr=nbr_indptr,
        nbr_indices=nbr,
        vis_indptr=vis_indptr,
        vis_faces=vis_faces,
        face_area_m2=np.ones(f) if areas is None else np.asarray(areas, float),
        face_weight=np.ones(f, np.int32) if weights is None else np.asarray(weights, np.int32),
        face_centroid_m=centroids,
        face_normal=np.tile([0.0, 0.0, 1.0], (f, 1)) if normals is None else normals,
        takeoff_node=0,
        coverage_target=0.9,
        segment_edges_m=np.array([0.0, 1.0]),
        top_z_m=1.0,
    )


def _box_problem(size=(6.0, 2.0, 1.5), z0=3.0, cell=0.5, grid=1.0, visible_m=3.0, weight2_share=0.0, seed=0):
    """Convex box target (so no occlusion), 2 triangles per cell, 1 m grid around it."""
    lo = np.array([0.0, 0.0, z0])
    hi = lo + np.asarray(size)
    cents, norms, areas = [], [], []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        nu, nv = max(1, round(size[u] / cell)), max(1, round(size[v] / cell))
        du, dv = size[u] / nu, size[v] / nv
        a, b = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
        for side in (0, 1):
            for t in (1 / 3, 2 / 3):
                c = np.zeros((a.size, 3))
                c[:, axis] = hi[axis] if side else lo[axis]
                c[:, u] = lo[u] + (a.ravel() + t) * du
                c[:, v] = lo[v] + (b.ravel() + t) * dv
                nrm = np.zeros((a.size, 3))
                nrm[:, axis] = 1.0 if side else -1.0
                cents.append(c)
                norms.append(nrm)
                areas.append(np.full(a.size, du * dv / 2))
    C, N, A = np.concatenate(cents), np.concatenate(norms), np.concatenate(areas)
    axes = [np.arange(lo[k] - visible_m, hi[k] + visible_m + 1e-9, grid) for k in range(3)]
    P = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    clear = np.linalg.norm(np.maximum(np.maximum(lo - P, P - hi), 0), axis=1)
    P = P[(clear >= 0.5) & (P[:, 2] >= 1.0)]
    V = P[:, None, :] - C[None, :, :]
    R = np.linalg.norm(V, axis=2)
    ok = (R <= visible_m) & (np.einsum("ijk,jk->ij", V, N) >= math.cos(math.radians(45)) * R)
    rows = [list(np.flatnonzero(r)) for r in ok]
    rng = np.random.default_rng(seed)
    W = np.where(rng.random(len(A)) < weight2_share, 2, 1)
    return _problem(P, rows, C, areas=A, weights=W, normals=N)


def _random_problem(rng: np.random.Generator, n_nodes=6, n_faces=25, p_vis=0.35, equal_areas=False):
    points = rng.uniform(-3, 3, (n_nodes, 3))
    dirs = rng.normal(size=(n_faces, 3))
    centroids = dirs / np.linalg.norm(dirs, axis=1)[:, None] * 0.2
    rows = [list(np.flatnonzero(rng.random(n_faces) < p_vis)) for _ in range(n_nodes)]
    areas = np.ones(n_faces) * 0.1 if equal_areas else rng.uniform(0.01, 0.3, n_faces)
    weights = rng.integers(1, 3, n_faces)
    return _problem(points, rows, centroids, areas=areas, weights=weights)


@pytest.fixture(scope="module")
def box() -> CoverageProblem:
    return _box_problem(weight2_share=0.25)


def _box_path(problem: CoverageProblem, k: int, seed: int) -> np.ndarray:
    nv = np.diff(problem.vis_indptr)
    rng = np.random.default_rng(seed)
    return rng.choice(np.flatnonzero(nv > 0), k, replace=False).astype(np.int32)


def _union_faces(poses: Poses) -> set[int]:
    return set(poses.faces.tolist())


def _path_faces(problem: CoverageProblem, path) -> set[int]:
    return {j for i in set(np.asarray(path).tolist()) for j in problem.visible_faces(i).tolist()}


CAMERAS = {
    "cone90": CameraConfig(),
    "cone30": CameraConfig(fov_deg=30.0),
    "rect": CameraConfig(model="rect"),
    "rect_narrow": CameraConfig(model="rect", fov_h_deg=40.0, fov_v_deg=20.0),
}

# ---------------------------------------------------------------- stopping rule


@pytest.mark.parametrize("cam_name", list(CAMERAS))
def test_greedy_poses__see_every_face_the_path_sees(box: CoverageProblem, cam_name: str) -> None:
    path = _box_path(box, 30, seed=1)
    poses = greedy_poses(box, path, CAMERAS[cam_name])
    assert poses.n_poses > 0
    assert _union_faces(poses) == _path_faces(box, path)
    assert poses.not_seeable_faces.size == 0


@pytest.mark.parametrize("cam_name", list(CAMERAS))
def test_greedy_poses__weights_give_coverage_by_poses_equal_to_points(box: CoverageProblem, cam_name: str) -> None:
    path = _box_path(box, 30, seed=2)
    poses = greedy_poses(box, path, CAMERAS[cam_name])
    cov_pts, view_count = coverage_by_points(box, path)
    cov_poses, pose_count = coverage_by_poses(box, poses)
    assert cov_poses == pytest.approx(cov_pts, abs=1e-12)
    assert np.all(pose_count >= np.minimum(view_count, box.face_weight))  # every weight met where it can be
    assert np.all(pose_count <= view_count)
    assert np.any(box.face_weight[view_count >= 2] == 2)  # the example does exercise weight 2


def test_greedy_poses__without_weights_each_face_once_and_not_more_poses(box: CoverageProblem) -> None:
    path = _box_path(box, 30, seed=3)
    cam = CameraConfig(fov_deg=60.0)
    weighted = greedy_poses(box, path, cam)
    plain = greedy_poses(box, path, cam, honour_weights=False)
    assert _union_faces(plain) == _path_faces(box, path)
    assert plain.n_poses <= weighted.n_poses
    assert not plain.honour_weights


def test_greedy_poses__recorded_faces_match_independent_reference(box: CoverageProblem) -> None:
    path = _box_path(box, 20, seed=4)
    for cam in CAMERAS.values():
        poses = greedy_poses(box, path, cam)
        for k in range(poses.n_poses):
            ref = pose_view_faces(box, int(poses.node[k]), poses.direction[k], cam)
            assert poses.faces_of(k).tolist() == ref


# ---------------------------------------------------------------- lazy greedy == plain greedy


@pytest.mark.parametrize("seed", range(12))
def test_greedy_lazy__same_picks_as_eager_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    problem = _random_problem(rng, equal_areas=seed % 3 == 0)  # equal areas: many exact ties
    path = rng.integers(0, problem.n_nodes, 8).astype(np.int32)
    cams = [CameraConfig(fov_deg=float(rng.uniform(10, 180))), CameraConfig(model="rect", fov_h_deg=60, fov_v_deg=40)]
    for cam in cams:
        for honour in (True, False):
            cand = _build_candidates(problem, path, cam)
            demand = _demand(problem, cand, honour)
            lazy = _greedy_lazy(_GainState(problem, cand, demand))
            eager = _greedy_eager_ref(_GainState(problem, cand, demand))
            assert lazy == eager


def test_greedy_lazy__same_picks_as_eager_on_box(box: CoverageProblem) -> None:
    path = _box_path(box, 25, seed=5)
    cand = _build_candidates(box, path, CameraConfig(fov_deg=75.0))
    demand = _demand(box, cand, True)
    assert _greedy_lazy(_GainState(box, cand, demand)) == _greedy_eager_ref(_GainState(box, cand, demand))


# ---------------------------------------------------------------- pitch limits


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10_000),
    lo=st.floats(-90, 90),
    span=st.floats(0, 180),
    fov=st.floats(5, 180),
    rect=st.booleans(),
)
def test_greedy_poses__pitch_limits_never_exceeded(seed: int, lo: float, span: float, fov: float, rect: bool) -> None:
    hi = min(90.0, lo + span)
    cam = (
        CameraConfig(model="rect", fov_h_deg=fov, fov_v_deg=fov / 2, pitch_min_deg=lo, pitch_max_deg=hi)
        if rect
        else CameraConfig(fov_deg=fov, pitch_min_deg=lo, pitch_max_deg=hi)
    )
    rng = np.random.default_rng(seed)
    problem = _random_problem(rng)
    path = rng.integers(0, problem.n_nodes, 7).astype(np.int32)
    poses = greedy_poses(problem, path, cam)
    assert np.all(poses.pitch_deg >= lo) and np.all(poses.pitch_deg <= hi)
    # seeable = seen by some candidate aimed at a face centroid, its pitch clamped into the limits (yaw kept),
    # by brute force: one float64 direction per (node, face)
    seeable: set[int] = set()
    for i in set(path.tolist()):
        p = problem.points_m[i]
        for j in problem.visible_faces(i).tolist():
            d = problem.face_centroid_m[j] - p
            pitch = math.degrees(math.atan2(d[2], math.hypot(d[0], d[1])))
            if not lo <= pitch <= hi:
                yaw = math.atan2(d[1], d[0])
                c = math.radians(min(hi, max(lo, pitch)))
                d = np.array([math.cos(c) * math.cos(yaw), math.cos(c) * math.sin(yaw), math.sin(c)])
            seeable.update(pose_view_faces(problem, i, d, cam))
    assert _union_faces(poses) == seeable
    assert set(poses.not_seeable_faces.tolist()) == _path_faces(problem, path) - seeable


def test_greedy_poses__face_only_visible_upward_is_not_seeable_with_level_gimbal() -> None:
    # node 0 at the origin; face 0 ahead (level), face 1 straight above (pitch +90)
    problem = _problem([[0, 0, 0]], [[0, 1]], [[5, 0, 0], [0, 0, 5]])
    cam = CameraConfig(fov_deg=90.0, pitch_min_deg=-90.0, pitch_max_deg=20.0)
    poses = greedy_poses(problem, np.array([0], np.int32), cam)
    assert poses.n_poses == 1 and poses.faces_of(0).tolist() == [0]
    assert poses.not_seeable_faces.tolist() == [1]
    # with the whole sphere allowed both are seen
    assert greedy_poses(problem, np.array([0], np.int32), CameraConfig()).not_seeable_faces.size == 0


def test_greedy_poses__face_outside_limits_seen_through_a_neighbouring_pose() -> None:
    # face 1 is at pitch +50 (outside max 30) but within 45 deg of face 0 at pitch +20
    problem = _problem([[0, 0, 0]], [[0, 1]], [_ang(0, 20), _ang(0, 50)])
    cam = CameraConfig(fov_deg=90.0, pitch_max_deg=30.0)
    poses = greedy_poses(problem, np.array([0], np.int32), cam)
    assert poses.target_face.tolist() == [0] and poses.faces_of(0).tolist() == [0, 1]
    assert poses.not_seeable_faces.size == 0


# ---------------------------------------------------------------- hand-worked examples


def _ang(yaw_deg: float, pitch_deg: float, r: float = 4.0) -> list[float]:
    y, p = math.radians(yaw_deg), math.radians(pitch_deg)
    return [r * math.cos(p) * math.cos(y), r * math.cos(p) * math.sin(y), r * math.sin(p)]


def test_greedy_poses__two_faces_40_deg_apart_fov_90_one_pose_fov_30_two() -> None:
    problem = _problem([[0, 0, 0]], [[0, 1]], [_ang(0, 0), _ang(40, 0)], areas=[1.0, 1.0])
    path = np.array([0], np.int32)
    wide = greedy_poses(problem, path, CameraConfig(fov_deg=90.0))
    assert wide.n_poses == 1
    assert wide.target_face.tolist() == [0]  # tie on area: lowest face id
    assert wide.faces_of(0).tolist() == [0, 1]
    narrow = greedy_poses(problem, path, CameraConfig(fov_deg=30.0))
    assert narrow.n_poses == 2
    assert narrow.target_face.tolist() == [0, 1]
    np.testing.assert_allclose(narrow.yaw_local_deg, [0.0, 40.0], atol=1e-12)
    np.testing.assert_allclose(narrow.pitch_deg, [0.0, 0.0], atol=1e-12)


def test_greedy_poses__largest_unseen_area_first() -> None:
    # faces at yaw 0 / 50 / 90, areas 1 / 1 / 3, cone 90: aimed at 0 sees {0}; aimed at 50 or 90
    # sees {1, 2} (area 4, tie -> lowest face id 1); face 0 then needs its own pose.
    problem = _problem([[0, 0, 0]], [[0, 1, 2]], [_ang(0, 0), _ang(50, 0), _ang(90, 0)], areas=[1, 1, 3])
    poses = greedy_poses(problem, np.array([0], np.int32), CameraConfig(fov_deg=90.0))
    assert poses.target_face.tolist() == [0, 1]
    assert poses.faces_of(1).tolist() == [1, 2]


def test_greedy_lazy__area_before_face_count() -> None:
    # three small faces at yaw 0/20/40 (0.1 m2 each) and a big one at yaw 100 (5 m2):
    # the pose on the big face (1 face, 5 m2) is taken before a pose seeing 3 small faces.
    problem = _problem(
        [[0, 0, 0]], [[0, 1, 2, 3]], [_ang(0, 0), _ang(20, 0), _ang(40, 0), _ang(100, 0)], areas=[0.1, 0.1, 0.1, 5.0]
    )
    cand = _build_candidates(problem, np.array([0], np.int32), CameraConfig(fov_deg=90.0))
    order = _greedy_lazy(_GainState(problem, cand, _demand(problem, cand, True)))
    assert cand.cand_face[order].tolist() == [3, 0]


def test_greedy_poses__tie_goes_to_lowest_path_index() -> None:
    # nodes 0 and 1 both see face 0 only: path [1, 0] -> the pose is at node 1 (path index 0)
    problem = _problem([[0, 0, 0], [0, 1, 0]], [[0], [0]], [[3, 0, 0]])
    poses = greedy_poses(problem, np.array([1, 0], np.int32), CameraConfig())
    assert poses.node.tolist() == [1] and poses.path_index.tolist() == [0]


def test_greedy_poses__repeated_node_counts_once_at_first_index() -> None:
    # weight 2 face seen from node 0 only: visiting node 0 twice does not give two poses
    problem = _problem([[0, 0, 0], [0, 5, 0]], [[0], [1]], [[3, 0, 0], [0, 8, 0]], weights=[2, 1])
    poses = greedy_poses(problem, np.array([0, 1, 0], np.int32), CameraConfig())
    assert poses.node.tolist() == [0, 1]
    assert poses.path_index.tolist() == [0, 1]
    same = greedy_poses(problem, np.array([0, 1], np.int32), CameraConfig())
    np.testing.assert_array_equal(poses.direction, same.direction)


def test_greedy_poses__weight_two_face_gets_poses_at_two_nodes() -> None:
    problem = _problem([[0, 0, 0], [0, 1, 0]], [[0], [0]], [[3, 0, 0]], weights=[2])
    poses = greedy_poses(problem, np.array([0, 1], np.int32), CameraConfig())
    assert poses.node.tolist() == [0, 1]
    once = greedy_poses(problem, np.array([0, 1], np.int32), CameraConfig(), honour_weights=False)
    assert once.node.tolist() == [0]


def test_greedy_poses__zero_area_face_still_gets_a_pose() -> None:
    problem = _problem([[0, 0, 0]], [[0, 1]], [_ang(0, 0), _ang(90, 0)], areas=[1.0, 0.0])
    poses = greedy_poses(problem, np.array([0], np.int32), CameraConfig(fov_deg=60.0))
    assert _union_faces(poses) == {0, 1}


# ---------------------------------------------------------------- FOV monotonic on examples


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_greedy_poses__larger_fov_needs_no_more_poses(box: CoverageProblem, seed: int) -> None:
    path = _box_path(box, 25, seed=seed)
    counts = [greedy_poses(box, path, CameraConfig(fov_deg=f)).n_poses for f in (20.0, 45.0, 90.0, 150.0)]
    assert counts == sorted(counts, reverse=True)
    assert counts[0] > counts[-1]
    rect = [
        greedy_poses(box, path, CameraConfig(model="rect", fov_h_deg=h, fov_v_deg=0.75 * h)).n_poses
        for h in (30.0, 60.0, 120.0)
    ]
    assert rect == sorted(rect, reverse=True)


# ---------------------------------------------------------------- result structure


def test_greedy_poses__result_fields_consistent(box: CoverageProblem) -> None:
    path = _box_path(box, 20, seed=6)
    path = np.concatenate([path, path[:5]])  # revisits
    poses = greedy_poses(box, path, CameraConfig(model="rect"))
    assert poses.path_index.dtype == np.int32 and poses.node.dtype == np.int32
    assert poses.faces.dtype == np.int32 and poses.faces_indptr.dtype == np.int64
    np.testing.assert_array_equal(path[poses.path_index], poses.node)
    first = {int(n): t for t, n in reversed(list(enumerate(path.tolist())))}
    assert poses.path_index.tolist() == [first[int(n)] for n in poses.node]
    assert np.all(np.diff(poses.path_index) >= 0)  # ordered along the path
    np.testing.assert_array_equal(poses.position_m, box.points_m[poses.node])
    np.testing.assert_allclose(np.linalg.norm(poses.direction, axis=1), 1.0, atol=1e-12)
    pitch, yaw = direction_pitch_yaw(poses.direction)
    np.testing.assert_array_equal(poses.pitch_deg, pitch)
    np.testing.assert_array_equal(poses.yaw_local_deg, yaw)
    for k in range(poses.n_poses):
        seen = poses.faces_of(k)
        assert poses.target_face[k] in seen
        assert np.all(np.diff(seen) > 0)
        assert set(seen.tolist()) <= set(box.visible_faces(int(poses.node[k])).tolist())
        aim = box.face_centroid_m[poses.target_face[k]] - poses.position_m[k]
        np.testing.assert_allclose(poses.direction[k], aim / np.linalg.norm(aim), atol=1e-12)
    with pytest.raises(ValueError):
        poses.direction[0, 0] = 1.0


def test_greedy_poses__deterministic(box: CoverageProblem) -> None:
    path = _box_path(box, 20, seed=7)
    a = greedy_poses(box, path, CameraConfig())
    b = greedy_poses(box, path.copy(), CameraConfig())
    np.testing.assert_array_equal(a.direction, b.direction)
    np.testing.assert_array_equal(a.faces, b.faces)


@pytest.mark.parametrize("cam_name", list(CAMERAS))
def test_greedy_poses__full_view_cache_gives_the_same_poses(box: CoverageProblem, cam_name: str,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    # with no room in the view cache every row comes from the single-row kernel, not the NumPy blocks
    import missionplan.poses.greedy as greedy

    path = _box_path(box, 25, seed=3)
    want = greedy_poses(box, path, CAMERAS[cam_name])
    monkeypatch.setattr(greedy, "_VIEW_CACHE_ENTRIES", 0)
    got = greedy_poses(box, path, CAMERAS[cam_name])
    assert got.n_poses == want.n_poses > 0
    for name in ("path_index", "node", "target_face", "direction", "pitch_deg", "yaw_local_deg", "faces_indptr",
                 "faces", "not_seeable_faces"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)


def test_greedy_poses__empty_path_and_blind_path() -> None:
    problem = _problem([[0, 0, 0], [1, 0, 0]], [[0], []], [[3, 0, 0]])
    empty = greedy_poses(problem, np.zeros(0, np.int32), CameraConfig())
    assert empty.n_poses == 0 and empty.faces_indptr.tolist() == [0] and empty.direction.shape == (0, 3)
    blind = greedy_poses(problem, np.array([1, 1], np.int32), CameraConfig())
    assert blind.n_poses == 0 and blind.not_seeable_faces.size == 0


@pytest.mark.parametrize(
    "path,match",
    [
        (np.array([0, 7]), r"path\[1\] = 7 is not a node id"),
        (np.array([[0]]), r"1-D array"),
        (np.array([0.0, 1.0]), r"integer node ids"),
        (np.array([-1]), r"path\[0\] = -1"),
    ],
)
def test_greedy_poses__bad_path_refused(path: np.ndarray, match: str) -> None:
    problem = _problem([[0, 0, 0], [1, 0, 0]], [[0], []], [[3, 0, 0]])
    with pytest.raises(PlannerError, match=match):
        greedy_poses(problem, path, CameraConfig())


# ---------------------------------------------------------------- progress and the up-front estimate (issue 16 item 9)

POSE_FIELDS = ("path_index", "node", "target_face", "position_m", "direction", "pitch_deg", "yaw_local_deg",
               "faces_indptr", "faces", "not_seeable_faces")


@pytest.fixture(scope="module")
def mid_box() -> CoverageProblem:
    """A mid-size case: 2,480 faces, 4 m visible distance (a few hundred faces per viewpoint)."""
    return _box_problem(cell=0.2, visible_m=4.0, weight2_share=0.25)


def test_greedy_poses__progress_during_the_work_and_the_same_poses(mid_box: CoverageProblem,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    import missionplan.poses.greedy as greedy

    path = _box_path(mid_box, 30, seed=5)
    want = greedy_poses(mid_box, path, CameraConfig())
    # count the view tests done between two reports (the work-bound, machine-independent cadence)
    tests_done = [0]
    view_matrix = greedy._view_matrix

    def counting(camera, dirs, vectors):  # type: ignore[no-untyped-def]
        tests_done[0] += len(dirs) * len(vectors)
        return view_matrix(camera, dirs, vectors)

    monkeypatch.setattr(greedy, "_view_matrix", counting)
    monkeypatch.setattr(greedy, "_VIEW_BLOCK_ELEMENTS", 20_000)
    calls: list[tuple[float, int]] = []
    got = greedy_poses(mid_box, path, CameraConfig(), progress=lambda f: calls.append((f, tests_done[0])))
    for name in POSE_FIELDS:
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    fractions = [f for f, _ in calls]
    assert fractions == sorted(fractions) and 0.0 < fractions[0] and fractions[-1] == 1.0
    scan_total = greedy.pose_work(mid_box, path).work
    assert scan_total > 10 * 20_000
    # the scan reports after every block: never more than one block of view tests without a word
    scan = [(f, n) for f, n in calls if 0.02 < f <= 0.42]
    assert len(scan) >= scan_total / 20_000
    assert max(b - a for (_, a), (_, b) in zip(scan[:-1], scan[1:])) <= 20_000
    # the greedy reports as it goes, not only at the end
    assert sum(1 for f in fractions if 0.42 < f < 1.0) >= 3
    # without a callback: the same poses
    again = greedy_poses(mid_box, path, CameraConfig(), progress=None)
    np.testing.assert_array_equal(again.faces, want.faces)


def test_greedy_poses__over_large_estimate_warned_before_the_work(mid_box: CoverageProblem,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    import logging

    import missionplan.poses.greedy as greedy

    path = _box_path(mid_box, 10, seed=2)
    events: list[str] = []

    class Catch(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if record.levelno >= logging.WARNING:
                events.append(record.getMessage())

    handler = Catch()
    logging.getLogger("missionplan.poses.greedy").addHandler(handler)
    try:
        greedy_poses(mid_box, path, CameraConfig(), progress=lambda f: events.append("progress"))
        assert "progress" in events and not [e for e in events if e != "progress"]   # an ordinary size: no word
        events.clear()
        # a machine 1e9 times slower: the same work is far beyond an hour
        monkeypatch.setattr(greedy, "POSE_VIEW_TESTS_PER_S", greedy.POSE_VIEW_TESTS_PER_S * 1e-9)
        greedy_poses(mid_box, path, CameraConfig(), progress=lambda f: events.append("progress"))
    finally:
        logging.getLogger("missionplan.poses.greedy").removeHandler(handler)
    warning = events[0]
    assert events[1:] and all(e == "progress" for e in events[1:])       # before any progress of the stage
    assert re.search(r"the camera-pose stage is estimated to take about [\d.]+ (h|days)", warning), warning
    assert "view tests" in warning and "visibility.visible_distance_m" in warning and "model.remesh_max_edge_m" in warning
