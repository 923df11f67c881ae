"""The corner rule for waypoints ArduCopter flies through (exporters.corners), worked by hand."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from exporters import MissionConfig, build_mission
from exporters.validate import validate_mission
from exporters.corners import corner_radius_m, pass_through_corners, unclear_corners
from exporters.mission import MissionItem
from test_build import BoxChecker, tiny_frame, tiny_plan

TAKEOFF = [-5.0, -5.0, 0.0]


def _wp(hold_s: float = 0.0) -> MissionItem:
    return MissionItem(command=16, frame=3, param1=hold_s)


def test_corner_radius__hand_worked():
    c = np.zeros(3)
    # straight on, legs 2 m and 4 m: the parallelogram degenerates to the legs; farthest vertex 2 m out
    assert corner_radius_m([-2, 0, 0], c, [4, 0, 0]) == pytest.approx(2.0)
    # right angle, legs 2 and 2: vertices at 1, 1 and hypot(1, 1)
    assert corner_radius_m([-2, 0, 0], c, [0, 2, 0]) == pytest.approx(math.sqrt(2.0))
    # reversal, legs 2 and 6: C - 1 d_in + 3 d_out with d_out = -d_in: 4 m back
    assert corner_radius_m([-2, 0, 0], c, [-6, 0, 0]) == pytest.approx(4.0)
    # 45 deg turn with 1 m legs (the viewpoint grid): |0.5 (d_out - d_in)| = sin(22.5 deg)
    d = np.array([math.cos(math.radians(45)), math.sin(math.radians(45)), 0.0])
    assert corner_radius_m([-1, 0, 0], c, d) == pytest.approx(0.5)


def test_pass_through__only_hold_free_waypoints_between_waypoints():
    pts = np.array([[0, 0, 5], [3, 0, 5], [3, 3, 5], [3, 3, 5], [6, 3, 5], [6, 6, 5], [0, 0, 0]], float)
    items = [MissionItem(command=22, frame=3), _wp(), _wp(), _wp(2.0), _wp(), _wp(),
             MissionItem(command=21, frame=3)]
    # item 1: hold 0, next a WP elsewhere -> flown through; 2: next WP at the same position -> a stop;
    # 3: hold; 4: flown through; 5: next is NAV_LAND -> a stop
    assert pass_through_corners(items, pts, np.array([0, 0, 0.0])) == [1, 4]


class _Ball:
    """Distance to one point obstacle at the origin and to a zone: point clearance is |p|."""

    safety_distance_m = 0.5

    def __init__(self, zone_m: float = math.inf) -> None:
        self.zone_m = zone_m

    def segment_clearance_m(self, a, b):
        a, b = np.asarray(a, float), np.asarray(b, float)
        d = b - a
        L2 = np.sum(d * d, axis=1)
        t = np.clip(np.where(L2 > 0, -np.sum(a * d, axis=1) / np.where(L2 > 0, L2, 1.0), 0.0), 0.0, 1.0)
        return np.linalg.norm(a + t[:, None] * d, axis=1)

    def zone_distance_m(self, p):
        return np.full(len(p), self.zone_m)


def test_unclear_corners__clearance_must_cover_safety_plus_radius():
    items = [MissionItem(command=22, frame=3), _wp(), _wp(), MissionItem(command=21, frame=3)]
    # corner at (0, 2.5, 5) -> |C| = 5.59 m from the obstacle; right angle with 4 m legs: radius 2 sqrt(2) = 2.83
    start = np.array([-4.0, 2.5, 5.0])
    pts = np.array([start, [0, 2.5, 5], [0, 6.5, 5], [0, 0, 0]], float)
    assert unclear_corners(items, pts, start, _Ball()) == []
    # the same corner 1.2 m above the obstacle: the ball fails (1.2 < 0.5 + 2.83) and so does the blend's diagonal
    # (-2, 0, 1.2) -> (0, 2, 1.2), 1.855 m from it, less than 0.5 + its half-width sqrt(2)
    pts2 = np.array([[-4, 0, 1.2], [0, 0, 1.2], [0, 4, 1.2], [0, 0, 0]], float)
    bad = unclear_corners(items, pts2, pts2[0], _Ball())
    assert [(k, round(r, 6), round(c, 6)) for k, r, c in bad] == [(1, round(2 * math.sqrt(2), 6), 1.2)]
    # at 3.0 m the ball still fails (3.0 < 3.33) but the diagonal, 3.32 m away, proves it (>= 0.5 + 1.41)
    pts3 = pts2.copy()
    pts3[:3, 2] = 3.0
    assert unclear_corners(items, pts3, pts3[0], _Ball()) == []
    # a zone within the radius fails it too, one beyond it does not
    assert [k for k, _, _ in unclear_corners(items, pts, start, _Ball(zone_m=2.8))] == [1]
    assert unclear_corners(items, pts, start, _Ball(zone_m=2.9)) == []


def test_build_and_validate__a_corner_too_close_to_round_is_held_and_a_missing_hold_is_refused():
    plan, frame = tiny_plan(), tiny_frame()
    cfg = MissionConfig(pointing="stop")
    checker = BoxChecker()
    held = build_mission(plan, frame, cfg, checker=checker)
    corner = next(k for k, it in enumerate(held) if it.label.startswith("path point 7"))
    # path point 7 is 1.41 m from the 10 x 4 x 5 box with 3 m legs: 1.41 < 0.5 + 1.5, so it is a stop
    assert held[corner].param1 == 1.0 and "stop: the rounded corner" in held[corner].label
    assert validate_mission(held, frame, checker, cfg, TAKEOFF).ok
    items = list(held.items)
    items[corner] = replace(items[corner], param1=0.0)
    report = validate_mission(held.with_items(items), frame, checker, cfg, TAKEOFF)
    assert [k for k, _ in report.problems] == [corner]
    assert "flies through" in report.problems[0][1] and "give it a hold" in report.problems[0][1]
    # PX4 passes waypoints by its acceptance radius: the ArduCopter bound is not applied there
    px4 = build_mission(plan, frame, MissionConfig(pointing="stop", firmware="px4"), checker=checker)
    assert not any("stop: the rounded corner" in it.label for it in px4)


def test_corner_diagonal__hand_worked_and_proves_a_gentle_turn_the_ball_cannot():
    from exporters.corners import corner_diagonal, corners_clear

    c = np.zeros(3)
    s0, s1, h = corner_diagonal([-2, 0, 0], c, [0, 2, 0])        # right angle, halves 1 and 1
    assert s0 == pytest.approx([-1, 0, 0]) and s1 == pytest.approx([0, 1, 0]) and h == pytest.approx(1 / math.sqrt(2))
    assert corner_diagonal([-2, 0, 0], c, [6, 0, 0])[2] == 0.0    # collinear: the blend stays on the legs

    class Wall:
        """The plane y = 1.3 (a wall beside a straight run)."""

        safety_distance_m = 0.5

        def segment_clearance_m(self, a, b):
            a, b = np.asarray(a, float), np.asarray(b, float)
            return np.minimum(np.abs(1.3 - a[:, 1]), np.abs(1.3 - b[:, 1]))

        def zone_distance_m(self, p):
            return np.full(len(p), np.inf)

    # a 10 deg bend with 4 m legs, 1.3 m from the wall: the ball (radius 2 m) fails, the diagonal (h ~ 0.17 m,
    # itself within 0.18 m of the corner on the far side from the wall) proves it
    t = math.radians(10.0)
    a, b = np.array([-4.0, 0, 0]), np.array([4 * math.cos(t), -4 * math.sin(t), 0])
    ok, radius, clear = corners_clear(a[None], c[None], b[None], Wall())
    assert radius[0] == pytest.approx(2.0) and clear[0] == pytest.approx(1.3) and ok[0]
    # the same bend toward the wall 0.8 m away: neither test proves it
    b2 = np.array([4 * math.cos(t), 4 * math.sin(t), 0])
    W = Wall()
    W.segment_clearance_m = lambda a_, b_: np.minimum(np.abs(0.8 - np.asarray(a_)[:, 1]), np.abs(0.8 - np.asarray(b_)[:, 1]))
    assert not corners_clear(a[None], c[None], b2[None], W)[0][0]
