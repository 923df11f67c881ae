"""SafetyChecker: exact clearances by brute force, inside test, polyline violations."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from missionplan.errors import PlannerError
from missionplan.space.safety import SafetyChecker
from missionplan.space.zones import BoxZone


@pytest.fixture(scope="module")
def checker_and_structure(geomtools):
    t = trimesh.util.concatenate([geomtools.box((4.0, 2.0, 2.0), (0.0, 0.0, 3.0)),
                                  geomtools.box((1.0, 1.0, 6.0), (8.0, 0.0, 3.0))])
    s = geomtools.make_structure(t)
    zones = [BoxZone(center_m=[0.0, 6.0, 3.0], size_m=[2.0, 2.0, 2.0])]
    return SafetyChecker.from_structure(s, zones, 0.5), s


def test_point_clearance__exact_vs_brute_force_near_and_far(checker_and_structure, rng, geomtools) -> None:
    chk, s = checker_and_structure
    p = np.concatenate([rng.uniform(-5, 12, size=(300, 3)), rng.uniform(-60, 60, size=(30, 3))])
    np.testing.assert_allclose(chk.point_clearance_m(p), geomtools.brute_point_distance(p, s.all_triangles_m), atol=1e-9)
    np.testing.assert_allclose(chk.point_clearance_m(p, cap_m=0.5),
                               np.minimum(geomtools.brute_point_distance(p, s.all_triangles_m), 0.5), atol=1e-9)


def test_segment_clearance__exact_vs_brute_force_short_and_long(checker_and_structure, rng, geomtools) -> None:
    chk, s = checker_and_structure
    a = rng.uniform(-5, 12, size=(200, 3))
    b = a + rng.normal(size=(200, 3)) * np.r_[np.full(100, 0.7), np.full(100, 15.0)][:, None]
    got = chk.segment_clearance_m(a, b)
    np.testing.assert_allclose(got, geomtools.brute_segment_distance(a, b, s.all_triangles_m), atol=1e-9)
    assert chk.segment_clearance_m(np.zeros((0, 3)), np.zeros((0, 3))).shape == (0,)


def test_points_inside_structure__boxes(checker_and_structure) -> None:
    chk, _ = checker_and_structure
    p = np.array([[0.0, 0.0, 3.0], [1.9, 0.9, 2.1], [2.1, 0.0, 3.0], [8.0, 0.0, 5.9], [8.0, 0.0, 6.1], [0.0, 0.0, 1.0]])
    assert chk.points_inside_structure(p).tolist() == [True, True, False, True, False, False]


def test_check_polyline__reports_each_kind(checker_and_structure) -> None:
    chk, _ = checker_and_structure
    pts = np.array([
        [-4.0, -3.0, 0.0],   # takeoff (ground)
        [-4.0, -3.0, 2.0],
        [-4.0, 3.0, 2.0],    # leg 1 clear
        [4.0, 3.0, 2.0],     # leg 2 clear (2 m from the box)
        [2.2, 0.0, 3.0],     # leg 3 ends 0.2 m from the box: too close
        [0.0, 6.0, 3.0],     # leg 4 into the zone
        [0.0, 0.0, 3.0],     # leg 5 into the box: too close + inside
        [-4.0, -3.0, 0.5],   # below min height
        [-4.0, -3.0, 0.0],   # landing
    ])
    v = chk.check_polyline(pts, min_z_m=1.0, liftoff_m=0.5)
    kinds = {(x.leg, x.kind) for x in v}
    assert (3, "too_close") in kinds and (4, "no_fly_zone") in kinds and (5, "inside") in kinds
    assert (5, "too_close") in kinds and (6, "below_min_height") in kinds
    assert not any(x.leg in (0, 1, 2) for x in v)
    too_close_3 = next(x for x in v if x.leg == 3 and x.kind == "too_close")
    assert too_close_3.value == pytest.approx(0.2)
    # the ground ends are exempt only with liftoff_m
    strict = chk.check_polyline(pts, min_z_m=1.0)
    assert any(x.kind == "below_min_height" and x.point == 0 for x in strict)
    assert any(x.kind == "too_close" and x.leg == 0 for x in strict)


def test_check_polyline__bad_input_raises(checker_and_structure) -> None:
    chk, _ = checker_and_structure
    with pytest.raises(PlannerError, match="NaN"):
        chk.check_polyline(np.array([[0.0, 0.0, np.nan], [1.0, 1.0, 1.0]]), 0.0)
    with pytest.raises(PlannerError, match=r"\(n, 3\)"):
        chk.check_polyline(np.zeros((3, 2)), 0.0)
    assert chk.check_polyline(np.zeros((0, 3)), 0.0) == []


def test_segments_touch_structure__against_brute_force_whatever_the_safety_distance(checker_and_structure, rng,
                                                                                    geomtools) -> None:
    chk, s = checker_and_structure
    zero = SafetyChecker.from_structure(s, [], 0.0)       # a checker at safety 0 still sees every touch
    a = np.concatenate([rng.uniform(-5, 12, size=(300, 3)), rng.uniform(-60, 60, size=(40, 3))])
    b = a + rng.normal(size=(340, 3)) * np.r_[np.full(150, 1.0), np.full(190, 12.0)][:, None]
    want = geomtools.brute_segment_distance(a, b, s.all_triangles_m) <= 1e-12
    inside = ~want & chk.points_inside_structure(0.5 * (a + b))
    for c in (chk, zero):
        got = c.segments_touch_structure(a, b)
        np.testing.assert_array_equal(got, want | inside)
    # built to touch: a leg grazing a box edge, one ending on a face, one wholly inside a box
    grazing = np.array([[-3.0, -1.0, 4.0], [3.0, -1.0, 4.0]])        # along the top edge y = -1, z = 4
    ending = np.array([[0.0, -3.0, 3.0], [0.0, -1.0, 3.0]])
    inner = np.array([[-1.0, 0.0, 3.0], [1.0, 0.0, 3.0]])
    clear = np.array([[-3.0, -1.01, 4.0], [3.0, -1.01, 4.0]])
    legs = np.stack([grazing, ending, inner, clear])
    assert zero.segments_touch_structure(legs[:, 0], legs[:, 1]).tolist() == [True, True, True, False]


def test_segments_touch_structure__the_leg_through_a_pier_of_the_builtin_bridge() -> None:
    """Issue 9: with safety 0 a plan flew (7.795, -0.5, 1.0) -> (7.795, 0.5, 1.0), straight through a pier column."""
    from missionplan.site import load_site
    from missionplan.planning.pipeline import prepare_structure_only

    s = prepare_structure_only(load_site(None))
    zero = SafetyChecker.from_structure(s, [], 0.0)
    a, b = np.array([[7.795, -0.5, 1.0]]), np.array([[7.795, 0.5, 1.0]])
    assert zero.segment_clearance_m(a, b)[0] == 0.0
    assert zero.segments_touch_structure(a, b)[0]
