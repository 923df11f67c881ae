"""Layered-orbit baseline (QGC Structure Scan-like): geometry, safety by brute force, coverage by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from missionplan.optimise.baselines import footprint_polygon, layered_orbit, offset_loop, orbit_coverage
from missionplan.visibility.camera import CameraConfig
from missionplan.errors import PlannerError
from missionplan.space.safety import SafetyChecker
from missionplan.structure.structure import Structure
from missionplan.visibility.matrix import VisibilityConfig, embree_available
from missionplan.space.zones import BoxZone

SAFETY = 0.5
BACKENDS = ["exact"] + (["embree"] if embree_available() else [])


def _box_structure() -> Structure:
    """A 4 x 2 x 3 m box standing on the ground (z in [0, 3]) and a ground sheet obstacle."""
    target = trimesh.creation.box(extents=(4.0, 2.0, 3.0))
    target.apply_translation((0.0, 0.0, 1.5))
    v = np.array([[-30, -30, 0], [30, -30, 0], [30, 30, 0], [-30, 30, 0]], float)
    ground = trimesh.Trimesh(vertices=v, faces=[[0, 1, 2], [0, 2, 3]], process=False)
    return Structure(target=target, obstacles=ground, face_weight=np.ones(len(target.faces), np.int32))


@pytest.fixture(scope="module")
def box_setup():
    s = _box_structure()
    return s, SafetyChecker.from_structure(s, (), SAFETY)


def _brute_clearance(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Independent brute force: trimesh's closest point on every triangle, minimum distance per point."""
    n, t = points.shape[0], tris.shape[0]
    q = np.repeat(points, t, axis=0)
    c = trimesh.triangles.closest_point(np.tile(tris, (n, 1, 1)), q)
    return np.linalg.norm(c - q, axis=1).reshape(n, t).min(axis=1)


def _rect_distance(xy: np.ndarray, hx: float, hy: float) -> tuple[np.ndarray, np.ndarray]:
    """Distance from points outside the rectangle [-hx, hx] x [-hy, hy] and the nearest rectangle point."""
    near = np.stack([np.clip(xy[:, 0], -hx, hx), np.clip(xy[:, 1], -hy, hy)], axis=1)
    return np.linalg.norm(xy - near, axis=1), near


def test_layered_orbit__loops_at_standoff_and_layers(box_setup) -> None:
    s, chk = box_setup
    o = layered_orbit(s, chk, CameraConfig(), 1.5, 1.0, 0.0, SAFETY, photo_spacing_m=0.8, min_height_m=1.0,
                      evaluate=False)
    dist, _ = _rect_distance(o.positions_m[:, :2], 2.0, 1.0)
    np.testing.assert_allclose(dist, 1.5, atol=1e-9)
    np.testing.assert_allclose(o.layer_z_m, [1.0, 2.0, 3.0])  # min height 1 m .. first layer at the top (3 m)
    assert set(np.unique(o.positions_m[:, 2]).round(12)) == {1.0, 2.0, 3.0}
    assert o.n_dropped == 0 and o.n_planned == o.n_photos and o.is_safe
    # photos at most photo_spacing apart along each loop (closing leg included)
    curve = 12.0 + 2 * math.pi * 1.5
    for li in range(3):
        q = o.positions_m[o.layer == li]
        steps = np.linalg.norm(np.diff(np.vstack([q, q[:1]]), axis=0), axis=1)
        assert steps.max() <= 0.8 + 1e-9
        assert q.shape[0] == math.ceil(curve / 0.8)
    # path length = the flown polyline (3 closed loops + 2 vertical climbs of 1 m)
    wp = o.waypoints_m
    assert o.path_length_m == pytest.approx(np.linalg.norm(np.diff(wp, axis=0), axis=1).sum(), rel=1e-12)
    assert 3 * 0.99 * curve + 2.0 < o.path_length_m <= 3 * curve + 2.0
    # every photo keeps the safety distance (independent brute force over target and ground triangles)
    assert np.all(_brute_clearance(o.positions_m, s.all_triangles_m) >= SAFETY)


def test_layered_orbit__directions_horizontal_inward_at_pitch_0(box_setup) -> None:
    s, chk = box_setup
    o = layered_orbit(s, chk, CameraConfig(), 1.5, 1.0, 0.0, SAFETY, evaluate=False)
    d = o.directions
    np.testing.assert_allclose(d[:, 2], 0.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(o.pitch_deg, 0.0, atol=1e-12)
    dist, near = _rect_distance(o.positions_m[:, :2], 2.0, 1.0)
    to_hull = (near - o.positions_m[:, :2]) / dist[:, None]
    np.testing.assert_allclose(d[:, :2], to_hull, atol=1e-9)  # straight at the nearest footprint point


def test_layered_orbit__pitch_tilts_the_inward_direction(box_setup) -> None:
    s, chk = box_setup
    o = layered_orbit(s, chk, CameraConfig(), 1.5, 1.0, -30.0, SAFETY, evaluate=False)
    np.testing.assert_allclose(o.pitch_deg, -30.0, atol=1e-9)
    np.testing.assert_allclose(o.directions[:, 2], -0.5, atol=1e-12)
    _, near = _rect_distance(o.positions_m[:, :2], 2.0, 1.0)
    assert np.all(np.einsum("ij,ij->i", o.directions[:, :2], near - o.positions_m[:, :2]) > 0)


def test_layered_orbit__small_footprint_drops_and_flags(box_setup) -> None:
    """A user footprint smaller than the box (a Structure Scan around part of it) puts loops too close."""
    s, chk = box_setup
    fp = np.array([[-1.0, -0.5], [1.0, -0.5], [1.0, 0.5], [-1.0, 0.5]])
    o = layered_orbit(s, chk, CameraConfig(), 1.2, 1.0, 0.0, SAFETY, footprint=fp, evaluate=False)
    assert o.n_dropped > 0
    assert o.n_dropped == sum(o.dropped_by_reason.values()) == o.n_planned - o.n_photos
    assert o.dropped_by_reason["too_close"] == o.n_dropped
    kept = _brute_clearance(o.positions_m, s.all_triangles_m)
    gone = _brute_clearance(o.dropped_positions_m, s.all_triangles_m)
    assert np.all(kept >= SAFETY) and np.all(gone < SAFETY)
    # the remaining points are joined across the gap: those legs cut the box and are counted, not repaired
    assert o.unsafe_legs > 0 and not o.is_safe


def test_layered_orbit__no_fly_zone_points_dropped(box_setup) -> None:
    s, _ = box_setup
    zone = BoxZone(center_m=[0.0, 2.5, 2.0], size_m=[2.0, 1.0, 1.0])  # across the +y side, layer z = 2 only
    chk = SafetyChecker.from_structure(s, [zone], SAFETY)
    o = layered_orbit(s, chk, CameraConfig(), 1.5, 1.0, 0.0, SAFETY, [zone], evaluate=False)
    inside = (np.abs(o.dropped_positions_m[:, 0]) <= 1.0) & (np.abs(o.dropped_positions_m[:, 1] - 2.5) <= 0.5)
    assert o.dropped_by_reason["no_fly_zone"] == o.n_dropped > 0 and np.all(inside)
    assert np.all(o.dropped_positions_m[:, 2] == 2.0)
    assert not zone.contains(o.positions_m).any()
    assert o.unsafe_legs >= 1  # the chord across the gap still crosses the zone: flagged


def test_layered_orbit__top_layer_nadir_above_the_top(box_setup) -> None:
    s, chk = box_setup
    o = layered_orbit(s, chk, CameraConfig(), 1.5, 1.0, 0.0, SAFETY, top_layer=True, evaluate=False)
    top = o.layer == len(o.layer_z_m)
    assert top.sum() > 0
    np.testing.assert_allclose(o.positions_m[top, 2], 3.0 + 1.5)
    np.testing.assert_allclose(o.directions[top], np.tile([0.0, 0.0, -1.0], (int(top.sum()), 1)))
    assert np.all(np.abs(o.positions_m[top, 0]) <= 2.0 + 1e-9) and np.all(np.abs(o.positions_m[top, 1]) <= 1.0 + 1e-9)
    assert np.all(_brute_clearance(o.positions_m, s.all_triangles_m) >= SAFETY)


def test_layered_orbit__bad_input_raises(box_setup) -> None:
    s, chk = box_setup
    with pytest.raises(PlannerError, match="gimbal_pitch_deg = 30.0 is outside"):
        layered_orbit(s, chk, CameraConfig(pitch_max_deg=20.0), 1.5, 1.0, 30.0, SAFETY, evaluate=False)
    with pytest.raises(PlannerError, match="standoff_m = 0.0 must be"):
        layered_orbit(s, chk, CameraConfig(), 0.0, 1.0, 0.0, SAFETY, evaluate=False)
    with pytest.raises(PlannerError, match="exceeds the checker's safety distance"):
        layered_orbit(s, chk, CameraConfig(), 1.5, 1.0, 0.0, 1.0, evaluate=False)
    with pytest.raises(PlannerError, match="footprint = 'circle' is unknown"):
        layered_orbit(s, chk, CameraConfig(), 1.5, 1.0, 0.0, SAFETY, footprint="circle", evaluate=False)


def test_offset_loop__segment_and_point_footprints() -> None:
    poly = footprint_polygon(np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]]))  # collinear -> a 2-gon
    assert poly.shape == (2, 2)
    pts, inward, length = offset_loop(poly, 2.0, 0.5)
    assert length == pytest.approx(2 * 3.0 + 2 * math.pi * 2.0)
    t = np.clip(pts[:, 0], 0.0, 3.0)
    near = np.stack([t, np.zeros_like(t)], axis=1)
    np.testing.assert_allclose(np.linalg.norm(pts - near, axis=1), 2.0, atol=1e-9)
    np.testing.assert_allclose(inward, (near - pts) / 2.0, atol=1e-9)
    pts1, _, length1 = offset_loop(footprint_polygon(np.array([[1.0, 1.0]])), 1.0, 0.1)
    assert length1 == pytest.approx(2 * math.pi)
    np.testing.assert_allclose(np.linalg.norm(pts1 - 1.0, axis=1), 1.0)


def _wall_structure(weight0: int = 1) -> Structure:
    """One vertical wall quad at x = 0 (y in [0, 2], z in [1, 3], normal +x) in 2 faces, and a far face."""
    v = np.array([[0, 0, 1], [0, 2, 1], [0, 2, 3], [0, 0, 3],  # wall
                  [20, 0, 1], [20, 1, 1], [20, 0, 2]], float)   # far triangle, area 0.5
    f = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6]])
    m = trimesh.Trimesh(vertices=v, faces=f, process=False)
    return Structure(target=m, obstacles=None, face_weight=np.array([weight0, 1, 1], np.int32))


@pytest.mark.parametrize("backend", BACKENDS)
def test_orbit_coverage__hand_computed_wall(backend: str) -> None:
    s = _wall_structure()
    np.testing.assert_allclose(s.face_normal[:2], [[1, 0, 0], [1, 0, 0]])
    total = 2.0 + 2.0 + 0.5
    vis = VisibilityConfig(visible_distance_m=3.0, max_incidence_deg=45.0, backend=backend)
    p = np.array([[2.0, 1.0, 2.0]])
    # centroids (0, 4/3, 5/3) and (0, 2/3, 7/3): 2.055 m away, 13.3 deg incidence -> both visible
    cov = orbit_coverage(s, p, [[-1.0, 0.0, 0.0]], CameraConfig(fov_deg=90.0), vis)
    assert cov.vis_faces.tolist() == [0, 1] and cov.pose_faces.tolist() == [0, 1]
    assert cov.coverage_by_points == pytest.approx(4.0 / total)
    assert cov.coverage_by_poses == pytest.approx(4.0 / total)
    assert cov.view_count.tolist() == [1, 1, 0]
    # a 20 deg cone aimed at face 0's centroid: face 1 is 26.6 deg off the axis -> out of view
    c0 = s.face_centroid_m[0]
    cov = orbit_coverage(s, p, [c0 - p[0]], CameraConfig(fov_deg=20.0), vis)
    assert cov.pose_faces.tolist() == [0]
    assert cov.coverage_by_points == pytest.approx(4.0 / total)
    assert cov.coverage_by_poses == pytest.approx(2.0 / total)
    # oblique position: (1, 3.5, 2) - c0 = (1, 2.17, 0.33): 65 deg incidence -> nothing visible
    cov = orbit_coverage(s, [[1.0, 3.5, 2.0]], [[-1.0, 0.0, 0.0]], CameraConfig(), vis)
    assert cov.vis_faces.size == 0 and cov.coverage_by_points == 0.0 and cov.coverage_by_poses == 0.0


def test_orbit_coverage__weights_count_distinct_positions() -> None:
    s = _wall_structure(weight0=2)
    total = 4.5
    vis = VisibilityConfig(backend="exact")
    cam = CameraConfig()
    same = orbit_coverage(s, [[2.0, 1.0, 2.0], [2.0, 1.0, 2.0]], [[-1, 0, 0], [-1, 0, 0]], cam, vis)
    assert same.view_count.tolist() == [1, 1, 0]  # two photos at one position count once
    assert same.coverage_by_points == pytest.approx(2.0 / total)  # face 0 needs 2 distinct positions
    two = orbit_coverage(s, [[2.0, 1.0, 2.0], [2.0, 0.9, 2.0]], [[-1, 0, 0], [-1, 0, 0]], cam, vis)
    assert two.view_count.tolist() == [2, 2, 0]
    assert two.coverage_by_points == pytest.approx(4.0 / total)
    assert two.coverage_by_poses == pytest.approx(4.0 / total)
    empty = orbit_coverage(s, np.zeros((0, 3)), np.zeros((0, 3)), cam, vis)
    assert empty.coverage_by_points == 0.0 and empty.pose_indptr.tolist() == [0]


def test_orbit_coverage__occluded_face_not_seen() -> None:
    """A small plate between the photo and the wall hides one wall face (rule 3, first ray hit)."""
    s0 = _wall_structure()
    c1 = s0.face_centroid_m[1]
    p = np.array([2.0, 1.0, 2.0])
    mid = 0.5 * (p + c1)
    plate = trimesh.creation.box(extents=(0.02, 0.2, 0.2))
    plate.apply_translation(mid)
    m = trimesh.util.concatenate([s0.target, plate])
    s = Structure(target=m, obstacles=None, face_weight=np.ones(len(m.faces), np.int32))
    cov = orbit_coverage(s, p[None], [[-1.0, 0.0, 0.0]], CameraConfig(), VisibilityConfig(backend="exact"))
    seen = set(cov.vis_faces.tolist())
    assert 0 in seen and 1 not in seen
