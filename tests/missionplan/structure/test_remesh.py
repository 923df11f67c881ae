"""Tests of the uniform remesher: planar facets re-triangulated at one spacing, conforming, same area."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import trimesh
from trimesh.creation import extrude_triangulation

from missionplan.errors import ConfigError, MeshError
from missionplan.structure.model import ModelConfig, load_structure
from missionplan.structure.remesh import (
    LATTICE_FRACTION,
    _constrained_triangulation,
    _orient,
    planar_facets,
    remesh_uniform,
    sample_boundary_edges,
)

MODELS = Path("/work/shared/models")
E = 0.6  # target edge, metres


def _l_extrusion() -> trimesh.Trimesh:
    poly = np.array([[0.0, 0], [6, 0], [6, 2], [2, 2], [2, 5], [0, 5]])
    m = extrude_triangulation(poly, np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]]), 3.0)
    m.merge_vertices()
    return m


def _shapes() -> dict[str, trimesh.Trimesh]:
    return {
        "box": trimesh.creation.box((10.0, 3.0, 1.0)),
        "l_extrusion": _l_extrusion(),
        "cylinder": trimesh.creation.cylinder(radius=0.6, height=5.0, sections=126),  # a CAD pier: 30 mm strips
    }


def _remeshed(m: trimesh.Trimesh, **kw):
    r = remesh_uniform(m.vertices, m.faces, E, **kw)
    return r, trimesh.Trimesh(np.array(r.vertices), np.array(r.faces), process=False)


def _min_angles_deg(m: trimesh.Trimesh) -> np.ndarray:
    return np.degrees(m.face_angles.min(axis=1))


@pytest.mark.parametrize("name", ["box", "l_extrusion", "cylinder"])
def test_remesh__area_watertight_normals_no_degenerates(name):
    m = _shapes()[name]
    r, o = _remeshed(m)
    assert o.area == pytest.approx(m.area, rel=1e-9)
    assert m.is_watertight and o.is_watertight and o.is_winding_consistent
    assert o.volume == pytest.approx(m.volume, rel=1e-9)  # outward, like the input
    # every face keeps the orientation of the input facet it lies in
    labels = planar_facets(m.vertices, m.faces)
    fac_normal = np.zeros((labels.max() + 1, 3))
    np.add.at(fac_normal, labels, m.face_normals)
    fac_normal /= np.linalg.norm(fac_normal, axis=1)[:, None]
    assert np.all(np.einsum("ij,ij->i", o.face_normals, fac_normal[r.face_facet]) > 1 - 1e-9)
    assert np.all(o.area_faces > 1e-9)
    assert len(np.unique(np.sort(o.faces, axis=1), axis=0)) == len(o.faces)
    assert r.n_fallback_facets == 0
    assert not r.vertices.flags.writeable and not r.faces.flags.writeable


@pytest.mark.parametrize("name", ["box", "l_extrusion"])
def test_remesh__edges_and_angles_on_flat_shapes(name):
    m = _shapes()[name]
    r, o = _remeshed(m)
    el = o.edges_unique_length
    ang = _min_angles_deg(o)
    print(f"{name}: {len(m.faces)} -> {len(o.faces)} faces, max edge {el.max():.3f} m (target {E}), "
          f"edges > target {(el > E).mean():.2%}, min angle deg min/5%/median "
          f"{ang.min():.1f}/{np.percentile(ang, 5):.1f}/{np.median(ang):.1f}")
    assert el.max() <= E * 1.05
    assert ang.min() >= 15.0 and np.median(ang) >= 40.0
    lattice_area = math.sqrt(3) / 4 * (LATTICE_FRACTION * E) ** 2
    assert 0.5 * m.area / lattice_area < len(o.faces) < 2.0 * m.area / lattice_area


def test_remesh__cylinder_strips_do_not_explode():
    m = _shapes()["cylinder"]
    r, o = _remeshed(m)
    el = o.edges_unique_length
    ang = _min_angles_deg(o)
    print(f"cylinder: {len(m.faces)} -> {len(o.faces)} faces, max edge {el.max():.3f} m, min angle deg "
          f"min/5%/median {ang.min():.2f}/{np.percentile(ang, 5):.2f}/{np.median(ang):.2f}")
    # 126 strips 30 mm wide, 5 m long: each strip's long edges are sampled for faces of about the lattice
    # area, capped at 4 * E = 2.4 m: 3 steps, 6 faces a strip
    side = np.abs(o.face_normals[:, 2]) < 0.5
    assert side.sum() == 126 * 6
    assert el.max() <= 4 * E * 1.01
    # the two caps (126-gons, 0.6 m radius) get lattice points; their edges stay short
    caps = o.faces[~side]
    cap_edges = np.linalg.norm(o.vertices[caps] - o.vertices[np.roll(caps, 1, axis=1)], axis=2)
    assert cap_edges.max() <= E * 1.05
    # the plain edge bound on request: strips sampled at the step, about 3x more side faces
    r2, o2 = _remeshed(m, max_strip_edge_m=E)
    assert o2.edges_unique_length.max() <= E * 1.05
    assert (np.abs(o2.face_normals[:, 2]) < 0.5).sum() == 126 * 2 * math.ceil(5.0 / E)
    assert o2.is_watertight and o2.area == pytest.approx(m.area, rel=1e-9)


def test_planar_facets__box_cylinder_and_tolerance():
    assert planar_facets(trimesh.creation.box().vertices, trimesh.creation.box().faces).max() + 1 == 6
    c = trimesh.creation.cylinder(radius=0.6, height=5.0, sections=126)
    assert planar_facets(c.vertices, c.faces).max() + 1 == 126 + 2  # 2.9 deg between strips: separate
    assert planar_facets(c.vertices, c.faces, angle_tol_deg=3.0, distance_tol_m=0.1).max() + 1 < 128
    assert planar_facets(np.zeros((0, 3)), np.zeros((0, 3), np.int64)).shape == (0,)


def test_sample_boundary_edges__steps_and_order():
    v = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.0, 2.5, 0]])
    new, chains = sample_boundary_edges(v, np.array([[0, 1], [2, 0]]), 0.5)
    assert [len(c) for c in chains] == [3, 6]
    np.testing.assert_array_equal(chains[0], [0, 3, 1])
    np.testing.assert_allclose(new[0], [0.5, 0, 0])
    assert chains[1][0] == 2 and chains[1][-1] == 0
    np.testing.assert_allclose(np.vstack([v, new])[chains[1]][:, 1], [2.5, 2.0, 1.5, 1.0, 0.5, 0.0])


def _polygon_area(p, loops):
    return sum(0.5 * np.sum(p[l, 0] * np.roll(p[l, 1], -1) - np.roll(p[l, 0], -1) * p[l, 1]) for l in loops)


def test_constrained_triangulation__hole_and_recovered_segment():
    # square with a square hole (clockwise): the hole is not triangulated
    p = np.array([[0.0, 0], [4, 0], [4, 4], [0, 4], [1, 1], [1, 3], [3, 3], [3, 1]])
    seg = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4]])
    t, rec = _constrained_triangulation(p, seg, 4.0)
    area = 0.5 * _orient(p[t[:, 0]], p[t[:, 1]], p[t[:, 2]])
    assert np.all(area > 0) and area.sum() == pytest.approx(12.0) and rec == 0
    # non-convex: a long thin notch cut in from the right side
    p = np.array([[0.0, 0], [10, 0], [5, 0.3], [10, 0.5], [10, 3], [0, 3], [0, 0.5]])
    seg = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5], [5, 6], [6, 0]])
    loop = [0, 1, 2, 3, 4, 5, 6]
    t, rec = _constrained_triangulation(p, seg, 10.0)
    area = 0.5 * _orient(p[t[:, 0]], p[t[:, 1]], p[t[:, 2]])
    assert np.all(area > 0) and area.sum() == pytest.approx(_polygon_area(p, [loop]))
    edges = {tuple(sorted(e)) for e in np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]).tolist()}
    assert all(tuple(sorted(s)) in edges for s in seg.tolist())


def test_constrained_triangulation__flip_recovery_is_exercised():
    # a long segment (0, 1) with a shallow arc of points just above it: they lie inside its diametral
    # circle, so the plain Delaunay triangulation does not have the segment; edge flips recover it
    x = np.linspace(0.5, 9.5, 10)
    top = np.column_stack([x, 0.2 + 0.01 * (x - 5) ** 2])
    p = np.vstack([[[0.0, 0.0], [10.0, 0.0]], top[::-1]])
    n = len(p)
    seg = np.column_stack([np.arange(n), np.roll(np.arange(n), -1)])
    t, rec = _constrained_triangulation(p, seg, 10.0)
    assert rec >= 1
    area = 0.5 * _orient(p[t[:, 0]], p[t[:, 1]], p[t[:, 2]])
    assert np.all(area > 0) and area.sum() == pytest.approx(_polygon_area(p, [list(range(n))]))
    edges = {tuple(sorted(e)) for e in np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]).tolist()}
    assert all(tuple(sorted(s)) in edges for s in seg.tolist())


def test_remesh__bad_arguments():
    b = trimesh.creation.box()
    with pytest.raises(ValueError, match="max_edge_m must be a finite number > 0"):
        remesh_uniform(b.vertices, b.faces, 0.0)
    with pytest.raises(MeshError, match="remesh_max_edge_m = 0.01 m would give about"):
        remesh_uniform(b.vertices, b.faces, 0.01, max_faces=1000)
    r = remesh_uniform(np.zeros((0, 3)), np.zeros((0, 3), np.int64), 0.5)
    assert r.faces.shape == (0, 3) and r.vertices.shape == (0, 3)


def test_model_config__remesh_choice(tmp_path):
    assert ModelConfig(source="a.obj", remesh="SPLIT").remesh == "split"
    with pytest.raises(ConfigError, match=r"model\.remesh = 'fine' is not allowed; use one of 'uniform', 'split'"):
        ModelConfig(source="a.obj", remesh="fine")
    trimesh.creation.box((6.0, 3.0, 2.0)).export(tmp_path / "box.obj")
    s, r = load_structure(ModelConfig(source="box.obj", remesh_max_edge_m=0.6, ground=False), base_dir=tmp_path)
    assert s.target.is_watertight and s.total_area_m2 == pytest.approx(2 * (18 + 12 + 6))
    s2, _ = load_structure(ModelConfig(source="box.obj", remesh_max_edge_m=0.6, remesh="split", ground=False),
                           base_dir=tmp_path)
    assert s2.target.edges_unique_length.max() <= 0.6 and s2.total_area_m2 == pytest.approx(s.total_area_m2)


BRIDGES = {
    "girder_bridge_box_5span.obj": ((0.0, 0.0, 8.20), 1.5),
    # the beam-slab deck has long 70-140 mm chamfer strips beside wide faces: their two long edges are
    # sampled at the step for the wide neighbours, giving ~3x their share of faces
    "girder_bridge_beamslab_5span.obj": ((0.0, 0.0, 6.60), 1.8),
}


@pytest.mark.skipif(not MODELS.is_dir(), reason="shared models not present")
@pytest.mark.parametrize("name", sorted(BRIDGES))
def test_remesh__real_girder_bridges_face_count(name):
    shift, factor = BRIDGES[name]
    s, rep = load_structure(ModelConfig(source=name, translate_m=shift, ground=False), base_dir=MODELS)
    m = s.target
    r, o = _remeshed(m)
    lattice_area = math.sqrt(3) / 4 * (LATTICE_FRACTION * E) ** 2
    ratio = len(o.faces) / (m.area / lattice_area)
    ang = _min_angles_deg(o)
    el = o.edges_unique_length
    print(f"{name}: {len(m.faces)} -> {len(o.faces)} faces; area / lattice face area = {m.area / lattice_area:.0f}; "
          f"ratio {ratio:.2f}; min angle deg 5%/median {np.percentile(ang, 5):.1f}/{np.median(ang):.1f}; "
          f"edges > {E} m: {(el > E).mean():.2%}, max {el.max():.2f} m; facets {r.n_facets}, with lattice "
          f"{r.n_lattice_facets}, recovered segments {r.n_recovered_segments}, fallback {r.n_fallback_facets}")
    assert ratio < factor
    assert o.area == pytest.approx(m.area, rel=1e-9)
    assert o.is_watertight == m.is_watertight and o.volume == pytest.approx(m.volume, rel=1e-6)
    assert r.n_fallback_facets == 0
    assert el.max() <= 4 * E * 1.01


def test_remesh__progress_per_facet_and_the_same_mesh() -> None:
    """Issue 16 item 9: a long remesh reports as it goes (the share of the area done), and the mesh is unchanged."""
    m = _shapes()["cylinder"]
    want = remesh_uniform(m.vertices, m.faces, E)
    calls: list[float] = []
    got = remesh_uniform(m.vertices, m.faces, E, progress=calls.append)
    np.testing.assert_array_equal(got.vertices, want.vertices)
    np.testing.assert_array_equal(got.faces, want.faces)
    assert len(calls) == 1 + got.n_facets and calls[0] == 0.0
    assert calls == sorted(calls) and calls[-1] == pytest.approx(1.0)


def test_load_structure__reports_its_steps_and_the_remesh(tmp_path: Path) -> None:
    trimesh.creation.box((4.0, 2.0, 1.0)).export(tmp_path / "box.obj")
    calls: list[tuple[str, float]] = []
    load_structure(ModelConfig(source="box.obj", remesh_max_edge_m=0.6, ground=False), base_dir=tmp_path,
                   progress=lambda stage, f: calls.append((stage, f)))
    assert [f for s, f in calls if s == "load"] == [0.4, 0.6, 0.7, 0.9]
    remesh = [f for s, f in calls if s == "load.remesh"]
    assert len(remesh) == 7 and remesh[-1] == pytest.approx(1.0)     # the start and the box's six facets
