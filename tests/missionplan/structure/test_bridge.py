"""Tests of the built-in reference bridge and save_mesh."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from missionplan.structure.bridge import BridgeParams, build_reference_bridge, save_mesh
from missionplan.errors import ConfigError, MeshError


@pytest.fixture(scope="module")
def bridge():
    return build_reference_bridge()


def _expected_volume(p: BridgeParams) -> float:
    n_piers = len(p.span_lengths_m) - 1
    return (
        p.length_m * p.deck_width_m * p.slab_thickness_m
        + p.girder_count * p.girder_width_m * p.girder_depth_m * p.length_m
        + n_piers * p.cap_width_m * p.cap_length_m * p.cap_depth_m
        + n_piers * p.column_count * p.column_width_m**2 * (p.clearance_m - p.cap_depth_m)
        + 2 * p.abutment_width_m * p.deck_width_m * p.clearance_m
    )


def test_bridge__length_along_centreline(bridge):
    deck_mid_z = 4.0 + 0.8 + 0.15
    loc, _, _ = bridge.target.ray.intersects_location([[-5.0, 0.0, deck_mid_z]], [[1.0, 0.0, 0.0]])
    xs = np.sort(loc[:, 0])
    assert xs[0] == pytest.approx(0.0, abs=1e-9)
    assert xs[-1] == pytest.approx(25.3, abs=1e-9)
    np.testing.assert_allclose(bridge.span_edges_x_m, [0.0, 8.0, 17.3, 25.3])
    assert bridge.span_edges_x_m.shape == (4,) and bridge.span_edges_x_m.dtype == np.float64


def test_bridge__skew_from_pier_cap_faces(bridge):
    m = bridge.target
    c, n = m.triangles_center, m.face_normals
    cap = (np.abs(c[:, 0] - 8.0) < 3.0) & (c[:, 2] > 3.15) & (c[:, 2] < 3.95) & (np.abs(n[:, 2]) < 1e-9)
    cap &= np.abs(n[:, 0]) > 0.5  # the long faces of the cap beam, not its ends
    assert cap.sum() > 20
    angle = np.degrees(np.arctan2(-n[cap, 1] * np.sign(n[cap, 0]), np.abs(n[cap, 0])))
    np.testing.assert_allclose(angle, 15.0, atol=1e-9)


def test_bridge__clearance_and_width(bridge):
    m = bridge.target
    # girder soffit above mid-span: first hit of an upward ray from the ground under a girder
    girder_y = -4.5 + 0.9
    loc, _, _ = m.ray.intersects_location([[12.65, girder_y, 0.01]], [[0.0, 0.0, 1.0]])
    assert np.min(loc[:, 2]) == pytest.approx(4.0, abs=1e-9)
    top = m.triangles_center[:, 2] > 5.1 - 1e-6
    assert m.vertices[m.faces[top]][..., 1].min() == pytest.approx(-4.5)
    assert m.vertices[m.faces[top]][..., 1].max() == pytest.approx(4.5)
    assert m.bounds[1, 2] == pytest.approx(5.1)
    assert m.bounds[0, 2] == pytest.approx(0.0)


def test_bridge__one_watertight_outward_shell(bridge):
    m = bridge.target
    assert m.is_watertight and m.is_winding_consistent and m.is_volume
    assert m.body_count == 1
    assert m.volume == pytest.approx(_expected_volume(BridgeParams()), rel=1e-9)  # no overlap, no hidden part
    assert len(np.unique(np.sort(m.faces, axis=1), axis=0)) == len(m.faces)
    rng = np.random.default_rng(0)
    idx = rng.choice(len(m.faces), 400, replace=False)
    c, n = m.triangles_center[idx], m.face_normals[idx]
    # outward ray: escapes, or first meets another face from its front (entering solid)
    tri, ray, _ = m.ray.intersects_id(c + 1e-5 * n, n, multiple_hits=False, return_locations=True)
    assert np.all(np.einsum("ij,ij->i", m.face_normals[tri], n[ray]) < 0)
    # inward ray: always hits, from behind (leaving the solid)
    tri, ray, _ = m.ray.intersects_id(c - 1e-5 * n, -n, multiple_hits=False, return_locations=True)
    assert len(ray) == len(idx)
    assert np.all(np.einsum("ij,ij->i", m.face_normals[tri], -n[ray]) > 0)


def test_bridge__face_areas_near_uniform(bridge):
    a = bridge.target.area_faces
    assert 4000 < len(a) < 15000
    assert np.mean((a >= 0.05) & (a <= 0.3)) > 0.95
    assert a.max() <= 0.6**2 / 2 * (1 + 1e-9) / math.cos(math.radians(15.0))


def test_bridge__ground_is_flat_and_covers_footprint(bridge):
    g = bridge.ground
    assert np.all(g.vertices[:, 2] == 0.0)
    assert np.all(g.face_normals[:, 2] > 0.99)
    tb = bridge.target.bounds
    np.testing.assert_allclose(g.bounds[0, :2], tb[0, :2] - 10.0)
    np.testing.assert_allclose(g.bounds[1, :2], tb[1, :2] + 10.0)


def test_bridge__parameters_change_geometry():
    p = BridgeParams(span_lengths_m=(10.0, 12.0, 10.0), skew_deg=0.0, deck_width_m=11.0, clearance_m=5.0,
                     girder_count=5, face_size_m=0.8)
    b = build_reference_bridge(p)
    m = b.target
    assert m.is_watertight and m.body_count == 1
    np.testing.assert_allclose(b.span_edges_x_m, [0.0, 10.0, 22.0, 32.0])
    np.testing.assert_allclose(m.bounds[:, 0], [0.0, 32.0])  # no skew: the box is the span
    np.testing.assert_allclose(m.bounds[:, 1], [-5.5, 5.5])
    assert m.bounds[1, 2] == pytest.approx(5.0 + 0.8 + 0.3)
    assert m.volume == pytest.approx(_expected_volume(p), rel=1e-9)
    skewed = build_reference_bridge(BridgeParams(skew_deg=30.0)).target
    assert skewed.bounds[1, 0] - skewed.bounds[0, 0] == pytest.approx(25.3 + 9.0 * math.tan(math.radians(30.0)))


def test_bridge__two_span_variant():
    b = build_reference_bridge(BridgeParams(span_lengths_m=(12.0, 12.0)))
    assert b.span_edges_x_m.shape == (3,)
    assert b.target.is_watertight and b.target.body_count == 1


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"skew_deg": 60.0}, r"model\.bridge\.skew_deg"),
        ({"deck_width_m": -1.0}, r"model\.bridge\.deck_width_m"),
        ({"girder_count": 2.5}, r"model\.bridge\.girder_count"),
        ({"span_lengths_m": ()}, r"model\.bridge\.span_lengths_m"),
        ({"span_lengths_m": (1.0, 20.0)}, r"model\.bridge\.span_lengths_m"),
        ({"cap_depth_m": 4.5}, r"model\.bridge\.cap_depth_m"),
        ({"column_count": 5}, r"model\.bridge\.column_spacing_m"),
        ({"girder_count": 16}, r"model\.bridge\.girder_count = 16 girders"),
        ({"face_size_m": float("nan")}, r"model\.bridge\.face_size_m"),
        ({"span_lengths_m": (8.0, 2.0, 8.0), "cap_width_m": 2.5, "column_width_m": 0.8}, r"too short"),
    ],
)
def test_bridge_params__range_errors(kw, match):
    with pytest.raises(ConfigError, match=match):
        BridgeParams(**kw)


@pytest.mark.parametrize("fmt", ["obj", "stl", "ply", "glb", "off"])
def test_save_mesh__round_trip(tmp_path, bridge, fmt):
    path = save_mesh(bridge.target, tmp_path / f"bridge.{fmt}")
    back = trimesh.load(path, force="mesh")
    assert len(back.faces) == len(bridge.target.faces)
    assert back.area == pytest.approx(bridge.target.area, rel=1e-5)
    assert back.volume == pytest.approx(bridge.target.volume, rel=1e-5)
    assert [p.name for p in tmp_path.iterdir()] == [f"bridge.{fmt}"]  # no temp file left


def test_save_mesh__refuses_overwrite(tmp_path, bridge):
    path = tmp_path / "b.stl"
    path.write_text("keep me")
    with pytest.raises(MeshError, match="exists"):
        save_mesh(bridge.target, path)
    assert path.read_text() == "keep me"
    save_mesh(bridge.target, path, overwrite=True)
    assert len(trimesh.load(path, force="mesh").faces) == len(bridge.target.faces)


def test_save_mesh__bad_format_and_folder(tmp_path, bridge):
    with pytest.raises(MeshError, match="format 'xyz'"):
        save_mesh(bridge.target, tmp_path / "b.xyz")
    with pytest.raises(MeshError, match="does not exist"):
        save_mesh(bridge.target, tmp_path / "nope" / "b.obj")
