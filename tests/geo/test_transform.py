"""Tests of geo: anchor checks, the pyproj pipeline, yaw / pitch of directions."""

from __future__ import annotations

import doctest
import math
import subprocess
import sys

import numpy as np
import pytest
from pyproj import Geod, Transformer

import geo
import geo.anchor
import geo.transform
from geo import GeoAnchor, GeoreferenceError, LocalFrame


def _ecef_reference(anchor: GeoAnchor, points_m: np.ndarray) -> np.ndarray:
    """Independent local -> WGS84: hand ENU->ECEF rotation + pyproj EPSG:4978 -> EPSG:4979."""
    h = math.radians(anchor.heading_deg)
    e = points_m[:, 0] * math.sin(h) - points_m[:, 1] * math.cos(h)
    n = points_m[:, 0] * math.cos(h) + points_m[:, 1] * math.sin(h)
    u = points_m[:, 2]
    to_ecef = Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
    to_geo = Transformer.from_crs("EPSG:4978", "EPSG:4979", always_xy=True)
    x0, y0, z0 = to_ecef.transform(anchor.lon_deg, anchor.lat_deg, anchor.alt_amsl_m)
    lat, lon = math.radians(anchor.lat_deg), math.radians(anchor.lon_deg)
    r = np.array([[-math.sin(lon), -math.sin(lat) * math.cos(lon), math.cos(lat) * math.cos(lon)],
                  [math.cos(lon), -math.sin(lat) * math.sin(lon), math.cos(lat) * math.sin(lon)],
                  [0.0, math.cos(lat), math.sin(lat)]])
    ecef = (r @ np.vstack([e, n, u])).T + np.array([x0, y0, z0])
    lo, la, hh = to_geo.transform(ecef[:, 0], ecef[:, 1], ecef[:, 2])
    return np.column_stack([la, lo, hh])


@pytest.mark.parametrize("heading", [0.0, 37.5, 90.0, 200.0, -45.0, 719.0])
@pytest.mark.parametrize("latlon", [(40.0718, -88.2244), (-35.36, 149.16), (68.0, 179.999), (0.0, 0.0)])
def test_transform__round_trip_below_1mm_over_1km(heading, latlon):
    anchor = GeoAnchor(lat_deg=latlon[0], lon_deg=latlon[1], alt_amsl_m=230.0, heading_deg=heading)
    frame = LocalFrame.from_anchor(anchor)
    rng = np.random.default_rng(1)
    pts = rng.uniform([-500, -500, -20], [500, 500, 120], size=(500, 3))
    back = frame.from_wgs84(frame.to_wgs84(pts))
    assert np.max(np.linalg.norm(back - pts, axis=1)) < 1e-3


@pytest.mark.parametrize("heading", [0.0, 90.0, 123.4, 270.0])
def test_transform__matches_independent_ecef_computation(heading):
    anchor = GeoAnchor(lat_deg=47.3, lon_deg=8.5, alt_amsl_m=410.0, heading_deg=heading)
    frame = LocalFrame.from_anchor(anchor)
    pts = np.array([[0, 0, 0], [100, 0, 0], [0, 250, 30], [-700, 300, 5.0]])
    ours = frame.to_wgs84(pts)
    ref = _ecef_reference(anchor, pts)
    np.testing.assert_allclose(ours[:, :2], ref[:, :2], atol=1e-9)   # ~0.1 mm
    np.testing.assert_allclose(ours[:, 2], ref[:, 2], atol=1e-4)


def test_transform__100m_east_matches_geod_forward():
    geod = Geod(ellps="WGS84")
    anchor = GeoAnchor(lat_deg=40.0718, lon_deg=-88.2244, alt_amsl_m=0.0, heading_deg=90.0)  # +x = east
    lat, lon, alt = LocalFrame.from_anchor(anchor).to_wgs84([[100.0, 0.0, 0.0]])[0]
    lon2, lat2, _ = geod.fwd(anchor.lon_deg, anchor.lat_deg, 90.0, 100.0)
    # a tangent-plane point and a geodesic differ by d^3/R^2 terms: far below 1 mm at 100 m
    assert geod.inv(lon, lat, lon2, lat2)[2] < 1e-5
    assert alt == pytest.approx(100.0 ** 2 / (2 * 6.37e6), abs=2e-4)   # curvature drop d^2 / 2R


def test_transform__geodesic_distance_shrinks_with_anchor_height():
    # 100 m at 230 m AMSL spans 100 R / (R + h) metres on the ellipsoid (Geod measures on the ellipsoid)
    geod = Geod(ellps="WGS84")
    anchor = GeoAnchor(lat_deg=40.0718, lon_deg=-88.2244, alt_amsl_m=230.0, heading_deg=90.0)
    lat, lon, _ = LocalFrame.from_anchor(anchor).to_wgs84([[100.0, 0.0, 0.0]])[0]
    az, _, dist = geod.inv(anchor.lon_deg, anchor.lat_deg, lon, lat)
    assert dist == pytest.approx(100.0 * 6.37e6 / (6.37e6 + 230.0), abs=2e-4)
    assert az == pytest.approx(90.0, abs=1e-6)


@pytest.mark.parametrize("heading, axis, azimuth", [
    (0.0, [1, 0, 0], 0.0), (0.0, [0, 1, 0], 270.0), (90.0, [0, 1, 0], 0.0),
    (30.0, [1, 0, 0], 30.0), (30.0, [0, -1, 0], 120.0), (-90.0, [1, 0, 0], 270.0), (450.0, [1, 0, 0], 90.0)])
def test_transform__heading_cases_point_along_compass(heading, axis, azimuth):
    anchor = GeoAnchor(lat_deg=10.0, lon_deg=20.0, alt_amsl_m=0.0, heading_deg=heading)
    frame = LocalFrame.from_anchor(anchor)
    lat, lon, _ = frame.to_wgs84(50.0 * np.asarray([axis], dtype=float))[0]
    az12, _, dist = Geod(ellps="WGS84").inv(20.0, 10.0, lon, lat)
    assert dist == pytest.approx(50.0, abs=1e-3)
    assert (az12 - azimuth + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-4)
    yaw, pitch = frame.direction_to_yaw_pitch([axis])
    assert yaw[0] == pytest.approx(azimuth % 360.0, abs=1e-9)
    assert pitch[0] == pytest.approx(0.0, abs=1e-9)


def test_transform__yaw_pitch_ranges_and_inverse():
    frame = LocalFrame.from_anchor(GeoAnchor(lat_deg=1.0, lon_deg=2.0, alt_amsl_m=3.0, heading_deg=77.0))
    rng = np.random.default_rng(5)
    d = rng.normal(size=(1000, 3))
    yaw, pitch = frame.direction_to_yaw_pitch(d)
    assert np.all((yaw >= 0) & (yaw < 360)) and np.all(np.abs(pitch) <= 90)
    back = frame.yaw_pitch_to_direction(yaw, pitch)
    np.testing.assert_allclose(back, d / np.linalg.norm(d, axis=1)[:, None], atol=1e-12)
    up_yaw, up_pitch = frame.direction_to_yaw_pitch([[0, 0, 2.0], [0, 0, -1.0]])
    assert up_yaw.tolist() == [0.0, 0.0] and up_pitch.tolist() == [90.0, -90.0]


def test_transform__zero_direction_refused():
    frame = LocalFrame.from_anchor(GeoAnchor(lat_deg=1.0, lon_deg=2.0, alt_amsl_m=3.0))
    with pytest.raises(GeoreferenceError, match="row 1 is the zero vector"):
        frame.direction_to_yaw_pitch([[1, 0, 0], [0, 0, 0]])


def test_transform__bad_shapes_and_nan_refused():
    frame = LocalFrame.from_anchor(GeoAnchor(lat_deg=1.0, lon_deg=2.0, alt_amsl_m=3.0))
    with pytest.raises(GeoreferenceError, match=r"shape \(n, 3\)"):
        frame.to_wgs84(np.zeros((4, 2)))
    with pytest.raises(GeoreferenceError, match="row 1 is not finite"):
        frame.to_wgs84([[0, 0, 0], [np.nan, 0, 0]])
    with pytest.raises(GeoreferenceError, match="latitude 95.0 outside"):
        frame.from_wgs84([[95.0, 0, 0]])
    assert frame.to_wgs84(np.empty((0, 3))).shape == (0, 3)


@pytest.mark.parametrize("kwargs, match", [
    (dict(lat_deg=90.5, lon_deg=0.0, alt_amsl_m=0.0), r"geo\.lat_deg = 90.5 is off the globe"),
    (dict(lat_deg=-91.0, lon_deg=0.0, alt_amsl_m=0.0), r"geo\.lat_deg"),
    (dict(lat_deg=0.0, lon_deg=float("nan"), alt_amsl_m=0.0), r"geo\.lon_deg = nan is not finite"),
    (dict(lat_deg=0.0, lon_deg=0.0, alt_amsl_m=float("inf")), r"geo\.alt_amsl_m = inf is not finite"),
    (dict(lat_deg=0.0, lon_deg=0.0, alt_amsl_m=1e7), r"geo\.alt_amsl_m = 10000000.0 is off the globe"),
    (dict(lat_deg=0.0, lon_deg=0.0, alt_amsl_m=0.0, heading_deg="north"), r"geo\.heading_deg = 'north' is not a number"),
])
def test_anchor__off_the_globe_raises(kwargs, match):
    with pytest.raises(GeoreferenceError, match=match):
        GeoAnchor(**kwargs)


def test_anchor__normalises_lon_and_heading():
    a = GeoAnchor(10.0, 540.0, 5.0, -30.0)
    assert (a.lon_deg, a.heading_deg) == (-180.0, 330.0)
    assert GeoAnchor.from_dict(a.to_dict()) == a
    with pytest.raises(GeoreferenceError, match="missing geo.alt_amsl_m"):
        GeoAnchor.from_dict({"lat_deg": 1.0, "lon_deg": 2.0})


@pytest.mark.parametrize("module", [geo, geo.anchor, geo.transform])
def test_doctests__pass(module):
    result = doctest.testmod(module)
    assert result.attempted > 0 and result.failed == 0


def test_imports__geo_pulls_in_neither_missionplan_nor_exporters():
    code = ("import sys, geo; bad = [m for m in ('missionplan', 'exporters', 'trimesh', 'numba', 'pymavlink', 'mavsdk') "
            "if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
