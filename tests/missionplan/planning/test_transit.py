"""Transits: vertical climb to the transit height, penalised graph route, exact shortcuts."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from missionplan._kernels import geometry as geo
from missionplan.errors import ConfigError
from missionplan.space.grid import PLANNING_MARGIN_M, GridConfig, build_viewpoint_space
from missionplan.visibility.problem import CoverageProblem
from missionplan.space.safety import SafetyChecker
from missionplan.planning.transit import TransitPlanner
from missionplan.space.zones import BoxZone

SAFETY_M = 0.5


def _scene(structure, takeoff, zones=(), interval=1.0, margin=4.0):  # type: ignore[no-untyped-def]
    space = build_viewpoint_space(structure, GridConfig(interval_m=interval, safety_distance_m=SAFETY_M,
                                                        margin_m=margin), list(zones), np.asarray(takeoff, float), 4.0)
    n = space.n_nodes
    problem = CoverageProblem(points_m=space.points_m, nbr_indptr=space.indptr, nbr_indices=space.indices,
                              vis_indptr=np.zeros(n + 1, np.int64), vis_faces=np.zeros(0, np.int32),
                              face_area_m2=np.ones(1), face_weight=np.ones(1, np.int32),
                              face_centroid_m=np.zeros((1, 3)), face_normal=np.array([[0.0, 0.0, 1.0]]),
                              takeoff_node=space.takeoff_node, coverage_target=0.5,
                              segment_edges_m=np.array([0.0, 1.0]), top_z_m=float(structure.top_z_m))
    checker = SafetyChecker.from_structure(structure, list(zones), SAFETY_M)
    return space, problem, checker


@pytest.fixture(scope="module")
def wall_scene(geomtools):  # type: ignore[no-untyped-def]
    """A 2 m thick, 8 m high, 10 m wide wall between the takeoff point and the far side."""
    s = geomtools.make_structure(geomtools.box((2.0, 10.0, 8.0), (0.0, 0.0, 4.0)))
    takeoff = np.array([-6.0, 0.0, 0.0])
    space, problem, checker = _scene(s, takeoff)
    return s, takeoff, space, problem, checker


def _brute_clearance(s, a, b):  # type: ignore[no-untyped-def]
    tris = np.ascontiguousarray(s.all_triangles_m, np.float64)
    return geo._segments_mesh_distance_ref(np.asarray(a, float), np.asarray(b, float), tris, np.inf)


def test_transit__every_leg_keeps_the_clearance_by_brute_force(wall_scene):  # type: ignore[no-untyped-def]
    s, takeoff, space, problem, checker = wall_scene
    tp = TransitPlanner(problem, space, checker, takeoff, 5.0)
    far = np.flatnonzero(problem.points_m[:, 0] > 2.5)
    rng = np.random.default_rng(4)
    for node in rng.choice(far, 25, replace=False):
        pts = tp.transit_to(int(node)).points_m
        assert np.allclose(pts[0], takeoff) and np.allclose(pts[-1], problem.points_m[node])
        assert np.allclose(pts[1, :2], takeoff[:2])                       # vertical climb first
        clr = _brute_clearance(s, pts[1:-1], pts[2:])
        assert clr.min() >= SAFETY_M + PLANNING_MARGIN_M - 1e-9
        # the lift-off leg from the ground: clear of everything but the ground it stands on
        assert _brute_clearance(s, pts[None, 0] + [0, 0, SAFETY_M + PLANNING_MARGIN_M], pts[None, 1]).min() >= SAFETY_M


def test_transit__shortcuts_leave_few_waypoints_and_stay_at_transit_height(wall_scene):  # type: ignore[no-untyped-def]
    s, takeoff, space, problem, checker = wall_scene
    tp = TransitPlanner(problem, space, checker, takeoff, 5.0)
    assert tp.climb_top[2] == pytest.approx(5.0)
    # a node on the far side at 2 m: the route goes over the wall (8 m) or round its ends
    p = problem.points_m
    node = int(np.flatnonzero((p[:, 0] > 2.5) & (np.abs(p[:, 1]) < 0.1) & (np.abs(p[:, 2] - 2.0) < 0.1))[0])
    tr = tp.transit_to(node)
    assert tr.route_points >= 10
    assert tr.waypoints <= 5, tr.points_m
    # never below the transit height until the route itself has to go lower (the final descent)
    z = tr.points_m[1:, 2]
    first_low = int(np.argmax(z < 5.0 - 1e-9))
    assert np.all(z[:first_low] >= 5.0 - 1e-9)
    # the return is the outbound reversed
    assert np.array_equal(tp.return_from(node), tr.points_m[::-1])


def test_transit__open_field_is_one_straight_leg(wall_scene):  # type: ignore[no-untyped-def]
    s, takeoff, space, problem, checker = wall_scene
    tp = TransitPlanner(problem, space, checker, takeoff, 5.0)
    p = problem.points_m
    # a node on the near side at the transit height, well clear of the wall
    node = int(np.flatnonzero((p[:, 0] < -3.5) & (np.abs(p[:, 2] - 5.0) < 0.1) & (np.abs(p[:, 1] - 3.0) < 0.1))[0])
    tr = tp.transit_to(node)
    assert len(tr.points_m) == 3            # takeoff, climb top, the node


def test_transit__climb_into_a_no_fly_zone_is_refused(geomtools):  # type: ignore[no-untyped-def]
    s = geomtools.make_structure(geomtools.box((2.0, 4.0, 3.0), (0.0, 0.0, 1.5)))
    takeoff = np.array([-6.0, 0.0, 0.0])
    zone = BoxZone(center_m=(-6.0, 0.0, 6.0), size_m=(2.0, 2.0, 4.0))      # from 4 m up, above the takeoff
    space, problem, checker = _scene(s, takeoff, zones=[zone])
    with pytest.raises(ConfigError, match=r"mission.transit_height_m = 5: the vertical climb .* enters a no-fly "
                                          r"zone; lower mission.transit_height_m"):
        TransitPlanner(problem, space, checker, takeoff, 5.0, zones=[zone])
    tp = TransitPlanner(problem, space, checker, takeoff, 3.0, zones=[zone])
    assert tp.climb_top[2] == pytest.approx(3.0)


def test_transit__structure_above_the_takeoff_stops_the_climb(geomtools, caplog):  # type: ignore[no-untyped-def]
    # a slab 4 m up, 6 x 6 m, over the takeoff point
    s = geomtools.make_structure(geomtools.box((6.0, 6.0, 0.5), (0.0, 0.0, 4.25)))
    takeoff = np.array([0.0, 0.0, 0.0])
    space, problem, checker = _scene(s, takeoff)
    with caplog.at_level(logging.WARNING, logger="missionplan.planning.transit"):
        tp = TransitPlanner(problem, space, checker, takeoff, 5.0)
    assert tp.climb_top[2] < 4.0 - SAFETY_M + 1e-6
    assert tp.climb_top[2] >= 4.0 - SAFETY_M - PLANNING_MARGIN_M - 1e-3
    assert "climb stops at" in caplog.text
