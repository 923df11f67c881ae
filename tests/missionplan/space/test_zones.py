"""No-fly zones: exact predicates against dense sampling, and site-table parsing."""

from __future__ import annotations

import numpy as np
import pytest

from missionplan.errors import ConfigError
from missionplan.space.zones import (BoxZone, PrismZone, points_in_zones, segments_hit_zones, zone_from_dict,
                               zone_to_dict)

L_SHAPE = [[0, 0], [4, 0], [4, 1], [1, 1], [1, 3], [0, 3]]  # CCW, non-convex


def _sampled_hit(zone: BoxZone | PrismZone, a: np.ndarray, b: np.ndarray, k: int = 400) -> np.ndarray:
    t = np.linspace(0, 1, k)
    pts = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]
    return zone.contains(pts.reshape(-1, 3)).reshape(len(a), k).any(axis=1)


def test_box_contains__rotated_box_hand_points() -> None:
    z = BoxZone(center_m=[1.0, 2.0, 3.0], size_m=[4.0, 2.0, 2.0], yaw_deg=90.0)
    # rotated: long axis along y
    pts = np.array([[1.0, 3.9, 3.0], [2.9, 2.0, 3.0], [1.0, 4.0, 4.0], [1.0, 4.01, 3.0], [1.0, 2.0, 4.01]])
    assert z.contains(pts).tolist() == [True, False, True, False, False]


def test_prism_contains__closed_boundary_and_hole_of_l_shape() -> None:
    z = PrismZone(polygon_m=L_SHAPE, z_min_m=0.0, z_max_m=2.0)
    pts = np.array([[0.5, 2.5, 1.0], [2.0, 2.0, 1.0], [4.0, 0.5, 0.0], [1.0, 2.0, 2.0], [0.5, 0.5, 2.01]])
    assert z.contains(pts).tolist() == [True, False, True, True, False]


@pytest.mark.parametrize("winding", [1, -1])
def test_segments_hit_zones__exact_agrees_with_dense_sampling(rng: np.random.Generator, winding: int) -> None:
    zones = [BoxZone(center_m=[0.0, 0.0, 0.0], size_m=[2.0, 1.0, 1.5], yaw_deg=30.0),
             PrismZone(polygon_m=np.array(L_SHAPE, float)[::winding], z_min_m=-1.0, z_max_m=1.0)]
    a = rng.uniform(-2, 4.5, size=(2000, 3))
    b = a + rng.normal(size=(2000, 3)) * 1.5
    for z in zones:
        exact = z.hit_by(a, b)
        sampled = _sampled_hit(z, a, b)
        # sampling can only miss hits (grazes); it never finds one the exact test misses
        assert not np.any(sampled & ~exact)
        miss = exact & ~sampled
        assert miss.sum() <= 0.01 * len(a)
        assert exact.sum() > 60
    assert np.array_equal(segments_hit_zones(zones, a, b), zones[0].hit_by(a, b) | zones[1].hit_by(a, b))


def test_segments_hit_zones__touching_and_vertical_and_degenerate() -> None:
    box = BoxZone(center_m=[0.0, 0.0, 0.0], size_m=[2.0, 2.0, 2.0])
    prism = PrismZone(polygon_m=L_SHAPE, z_min_m=0.0, z_max_m=2.0)
    a = np.array([[-3.0, 1.0, 0.0], [-3.0, 1.0 + 1e-9, 0.0], [0.5, 0.5, 5.0], [3.0, 3.0, 0.5], [2.0, 2.0, 1.0]])
    b = np.array([[3.0, 1.0, 0.0], [3.0, 1.0 + 1e-9, 0.0], [0.5, 0.5, 2.0], [0.5, 0.5, 0.5], [2.0, 2.0, 1.0]])
    assert box.hit_by(a, b).tolist() == [True, False, False, True, False]
    # along the L's edge, through its arm, down onto its top, into it from the notch, zero-length in the notch
    assert prism.hit_by(a, b).tolist() == [True, True, True, True, False]


@pytest.mark.parametrize("winding", [1, -1])
def test_segments_hit_zones__zero_length_leg_hits_only_from_inside(rng: np.random.Generator, winding: int) -> None:
    """A hold at a waypoint is a zero-length leg: it touches a zone exactly when its point is in the closed zone.

    Found on a random scene: a waypoint 0.31 m beside a slanted prism wall, inside that wall's bounding box, was
    refused as "enters a no-fly zone".
    """
    slanted = np.array([[9.5735, -0.6010], [8.5939, -0.5832], [7.9546, -2.8040], [9.4793, -2.1906]])
    zones = [PrismZone(polygon_m=np.array(L_SHAPE, float)[::winding], z_min_m=-1.0, z_max_m=1.0),
             PrismZone(polygon_m=slanted[::winding], z_min_m=0.0, z_max_m=7.5),
             BoxZone(center_m=[0.0, 0.0, 0.0], size_m=[2.0, 1.0, 1.5], yaw_deg=30.0)]
    p = np.concatenate([rng.uniform(-2, 4.5, size=(3000, 3)), rng.uniform([7.5, -3.2, 0.0], [10.0, 0.0, 8.0], (3000, 3)),
                        [[8.00603333, -1.51890823, 1.99999167]]])
    for z in zones:
        assert np.array_equal(z.hit_by(p, p.copy()), z.contains(p))
    assert not segments_hit_zones(zones, p[-1:], p[-1:].copy())[0]


def test_points_in_zones__empty_zones_all_false(rng: np.random.Generator) -> None:
    p = rng.normal(size=(10, 3))
    assert not points_in_zones([], p).any()
    assert not segments_hit_zones([], p, p + 1).any()
    assert points_in_zones([BoxZone(center_m=[0, 0, 0], size_m=[1, 1, 1])], np.zeros((0, 3))).shape == (0,)


def test_zone_from_dict__round_trip() -> None:
    for d in ({"type": "box", "center_m": [1.0, 2.0, 3.0], "size_m": [1.0, 2.0, 3.0], "yaw_deg": 15.0},
              {"type": "prism", "polygon_m": [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], "z_min_m": 0.0, "z_max_m": 9.0}):
        assert zone_to_dict(zone_from_dict(d, "no_fly_zones[0]")) == d


@pytest.mark.parametrize(
    ("d", "match"),
    [
        ({"type": "box", "center_m": [0, 0, 0], "size_m": [1, 0, 1]}, r"no_fly_zones\[2\]\.size_m must be > 0"),
        ({"type": "box", "center_m": [0, 0, float("nan")], "size_m": [1, 1, 1]}, r"no_fly_zones\[2\]\.center_m must be finite"),
        ({"type": "box", "center_m": [0, 0], "size_m": [1, 1, 1]}, r"no_fly_zones\[2\]\.center_m must be 3 numbers"),
        ({"type": "box", "size_m": [1, 1, 1]}, r"no_fly_zones\[2\]\.center_m is missing"),
        ({"type": "box", "center_m": [0, 0, 0], "size_m": [1, 1, 1], "colour": 1}, r"unknown key\(s\) \['colour'\]"),
        ({"type": "sphere"}, r"no_fly_zones\[2\]\.type must be 'box' or 'prism'"),
        ({"type": "prism", "polygon_m": [[0, 0], [1, 0]], "z_min_m": 0, "z_max_m": 1},
         r"no_fly_zones\[2\]\.polygon_m needs at least 3"),
        ({"type": "prism", "polygon_m": [[0, 0], [1, 1], [1, 0], [0, 1]], "z_min_m": 0, "z_max_m": 1},
         r"no_fly_zones\[2\]\.polygon_m is self-intersecting"),
        ({"type": "prism", "polygon_m": [[0, 0], [1, 0], [0, 1]], "z_min_m": 2, "z_max_m": 1},
         r"no_fly_zones\[2\]\.z_min_m .* must be below"),
        ({"type": "prism", "polygon_m": [[0, 0], [1, 0], [0, 1]], "z_min_m": "a", "z_max_m": 1},
         r"no_fly_zones\[2\]\.z_min_m must be a number"),
    ],
)
def test_zone_from_dict__bad_tables_name_the_key(d: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        zone_from_dict(d, "no_fly_zones[2]")


def test_zone_distance__hand_worked_box_and_l_shape() -> None:
    box = BoxZone(center_m=[1.0, 2.0, 3.0], size_m=[4.0, 2.0, 2.0], yaw_deg=90.0)   # x 0..2, y 0..4, z 2..4
    pts = np.array([[1.0, 2.0, 3.0], [5.0, 2.0, 3.0], [5.0, 8.0, 3.0], [1.0, 2.0, 7.0], [2.0, 4.0, 4.0]])
    assert box.distance_m(pts) == pytest.approx([0.0, 3.0, 5.0, 3.0, 0.0])
    lz = PrismZone(polygon_m=L_SHAPE, z_min_m=0.0, z_max_m=2.0)
    # (2, 2): in the L's notch, 1 m from the edge x = 1 and from y = 1; (2, 2, 5): hypot(1, 3)
    pts = np.array([[2.0, 2.0, 1.0], [2.0, 2.0, 5.0], [0.5, 0.5, 1.0], [6.0, 0.5, -1.0], [0.5, 2.5, 3.0]])
    assert lz.distance_m(pts) == pytest.approx([1.0, np.hypot(1.0, 3.0), 0.0, np.hypot(2.0, 1.0), 1.0])


@pytest.mark.parametrize("winding", [1, -1])
def test_zone_distance__agrees_with_dense_boundary_sampling(rng: np.random.Generator, winding: int) -> None:
    from missionplan.space.zones import zones_distance_m

    poly = np.array(L_SHAPE, float)[::winding]
    lz = PrismZone(polygon_m=poly, z_min_m=0.5, z_max_m=2.0)
    box = BoxZone(center_m=[8.0, 1.0, 1.0], size_m=[2.0, 1.0, 1.0], yaw_deg=30.0)
    # points of the prism: a fine grid inside its footprint and height (closed)
    g = np.linspace(0.0, 4.0, 161)
    xy = np.array([[x, y] for x in g for y in np.linspace(0.0, 3.0, 121)])
    xy = xy[lz.contains(np.column_stack([xy, np.full(len(xy), 1.0)]))]
    zs = np.linspace(0.5, 2.0, 16)
    solid = np.array([[x, y, z] for x, y in xy for z in zs])
    q = rng.uniform([-2, -2, -1], [6, 5, 4], size=(40, 3))
    brute = np.min(np.linalg.norm(q[:, None, :] - solid[None, :, :], axis=2), axis=1)
    exact = lz.distance_m(q)
    assert np.all(exact <= brute + 1e-9)                     # exact is the infimum over the solid
    assert np.all(brute - exact <= 0.06)                     # half the grid cell diagonal (0.025, 0.025, 0.1 m)
    both = zones_distance_m([lz, box], q)
    assert both == pytest.approx(np.minimum(exact, box.distance_m(q)))
    assert np.all(np.isinf(zones_distance_m([], q)))
