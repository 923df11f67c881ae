"""Tests of model loading: formats, unit and axis fixes, cleaning, bad input, the six real models."""

from __future__ import annotations

from paths import DATA, EXAMPLES

import logging
from pathlib import Path

import numpy as np
import pytest
import trimesh

from missionplan.structure.bridge import BridgeParams
from missionplan.errors import ConfigError, MeshError
from missionplan.structure.model import (
    FocusZone,
    ModelConfig,
    ObstacleConfig,
    face_weights,
    load_structure,
    refine_to_edge_length,
)

MODELS = Path("/work/shared/models")


def _load(name: str, **kw):
    return load_structure(ModelConfig(source=name, **kw), base_dir=DATA)


@pytest.mark.parametrize("name", ["box_ascii.stl", "box_binary.stl", "box.off", "box_yup.obj", "two_boxes.glb"])
def test_load__formats_give_the_box(name):
    kw = {"up_axis": "y"} if "yup" in name else {}
    s, r = _load(name, ground=False, **kw)
    box = s.target if name != "two_boxes.glb" else s.target.split(only_watertight=False)[0]
    assert r.faces_in >= 12
    np.testing.assert_allclose(s.target.bounds[0], [0.0, -1.5, 0.0], atol=1e-9)
    if name == "two_boxes.glb":  # node transform of the second part applied
        np.testing.assert_allclose(s.target.bounds[1], [20.5, 1.5, 2.0], atol=1e-6)
        assert s.target.area == pytest.approx(2 * (12 * 3 + 12 * 2 + 3 * 2) + 6.0)
    else:
        np.testing.assert_allclose(s.target.bounds[1], [12.0, 1.5, 2.0], atol=1e-6)
        assert box.is_watertight and box.volume == pytest.approx(72.0)
    assert s.obstacles is None


def test_load__ascii_and_binary_stl_agree():
    a, _ = _load("box_ascii.stl")
    b, _ = _load("box_binary.stl")
    np.testing.assert_allclose(np.sort(a.face_centroid_m, axis=0), np.sort(b.face_centroid_m, axis=0), atol=1e-6)


def test_load__yup_without_fix_is_lying_down():
    s, _ = _load("box_yup.obj", ground=False)
    assert s.target.extents[1] == pytest.approx(2.0) and s.target.extents[2] == pytest.approx(3.0)


def test_load__inch_units():
    s, r = _load("box_inch.ply", units="in", ground=False)
    assert r.scale_applied == pytest.approx(0.0254)
    np.testing.assert_allclose(s.target.extents, [12.0, 3.0, 2.0], atol=1e-9)


def test_load__rotate_scale_translate():
    s, _ = _load("box_binary.stl", rotate_z_deg=90.0, scale=2.0, translate_m=(1.0, 2.0, 3.0), ground=False)
    np.testing.assert_allclose(s.target.bounds, [[-2.0, 2.0, 3.0], [4.0, 26.0, 7.0]], atol=1e-9)
    np.testing.assert_allclose(s.segment_edges_m, [-2.0, 0.0, 2.0, 4.0], atol=1e-9)


def test_load__ground_plane_and_contact_faces():
    s, r = _load("box_binary.stl")
    # the two downward faces on z = 0 touch the ground and are never seen
    assert r.ground_contact_dropped == 2 and r.ground_contact_area_m2 == pytest.approx(36.0)
    assert s.n_faces == 10
    g = s.obstacles
    assert np.all(g.vertices[:, 2] == 0.0)
    np.testing.assert_allclose(g.bounds[:, :2], [[-10.0, -11.5], [22.0, 11.5]])


def test_load__warns_below_ground(caplog):
    with caplog.at_level(logging.WARNING, logger="missionplan.structure.model"):
        _, r = _load("box_binary.stl", translate_m=(0.0, 0.0, -0.5))
    assert r.faces_below_ground > 0
    assert "below the ground" in caplog.text and "translate_m = [0, 0, 0.500]" in caplog.text


def test_load__hidden_shells_dropped():
    s, r = _load("box_with_cavity.obj", ground=False)
    actions = sorted(d.action for d in r.shells)
    assert actions == ["dropped: cavity", "dropped: enclosed"]
    outer, rail = 2 * (10 * 4 + 10 * 4 + 4 * 4), 2 * (10 * 0.2 + 10 * 0.5 + 0.2 * 0.5)
    assert s.total_area_m2 == pytest.approx(outer + rail)
    kept, r2 = _load("box_with_cavity.obj", ground=False, drop_hidden_shells=False)
    assert r2.shells == () and kept.n_faces == 48


def test_load__flips_lone_inside_out_shell(tmp_path):
    box = trimesh.creation.box([2.0, 2.0, 2.0])
    box.invert()
    box.export(tmp_path / "inv.obj")
    s, r = load_structure(ModelConfig(source="inv.obj", ground=False), base_dir=tmp_path)
    assert [d.action for d in r.shells] == ["flipped: inside out"]
    assert s.target.volume == pytest.approx(8.0)


def test_load__degenerate_and_duplicate_faces(tmp_path):
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nv 0 0 1\nf 1 2 3\nf 3 2 1\nf 1 2 4\nf 1 1 5\nf 1 3 5\n"
    (tmp_path / "m.obj").write_text(text)
    _, r = load_structure(ModelConfig(source="m.obj", ground=False, max_extent_m=10.0), base_dir=tmp_path)
    assert (r.degenerate_dropped, r.duplicate_dropped, r.faces_out) == (2, 1, 2)
    _, r = load_structure(ModelConfig(source="m.obj", ground=False, drop_degenerate=False, drop_duplicates=False),
                          base_dir=tmp_path)
    assert r.faces_out == 5


def test_load__focus_zones_and_obstacles():
    zones = [FocusZone(min_m=(-1, -5, -1), max_m=(6, 5, 5), weight=2),
             FocusZone(min_m=(5, -5, -1), max_m=(20, 5, 5), weight=3)]
    s, r = load_structure(ModelConfig(source="box_binary.stl"),
                          obstacles=[ObstacleConfig(source="box.off", translate_m=(0.0, 10.0, 0.0))],
                          focus_zones=zones, base_dir=DATA)
    x = s.face_centroid_m[:, 0]
    np.testing.assert_array_equal(s.face_weight, np.where(x > 6.0, 3, np.where(x >= 5.0, 3, 2)))
    assert r.obstacle_faces == 12 + 2
    assert s.obstacles.bounds[1, 1] == pytest.approx(11.5 + 10.0)


def test_face_weights__default_and_max():
    c = np.array([[0.0, 0, 0], [1.0, 1, 1], [5.0, 5, 5]])
    z = [FocusZone(min_m=(0.5, 0.5, 0.5), max_m=(2, 2, 2), weight=4), FocusZone(min_m=(0, 0, 0), max_m=(6, 6, 6))]
    np.testing.assert_array_equal(face_weights(c, z), [2, 4, 2])
    assert face_weights(np.zeros((0, 3)), z).shape == (0,)


def test_load__builtin_bridge():
    s, r = load_structure(ModelConfig())
    np.testing.assert_allclose(s.segment_edges_m, [0.0, 8.0, 17.3, 25.3])
    assert r.ground_contact_dropped > 0  # the column and abutment feet on the ground
    assert s.target.bounds[0, 2] >= 0.0 and s.n_faces == r.faces_out
    s2, _ = load_structure(ModelConfig(bridge={"clearance_m": 5.0}, translate_m=(1.0, 0.0, 0.0)))
    assert s2.top_z_m == pytest.approx(6.1)
    np.testing.assert_allclose(s2.segment_edges_m, [1.0, 9.0, 18.3, 26.3])


@pytest.mark.skipif(not MODELS.is_dir(), reason="shared models not present")
def test_real_models__split_remesh_bounds_edges():
    kw = REAL["truss_bridge.obj"]
    s, r = load_structure(ModelConfig(source="truss_bridge.obj", remesh="split", **kw), base_dir=MODELS)
    e = kw["remesh_max_edge_m"]
    assert s.target.edges_unique_length.max() <= e * (1 + 1e-9)
    assert s.face_area_m2.max() <= e**2 * np.sqrt(3) / 4 * 1.0001 * 1.2


def test_refine__bounds_edges_keeps_surface_and_winding():
    box = trimesh.creation.box([10.0, 3.0, 1.0])
    v, f = refine_to_edge_length(box.vertices, box.faces, 0.6)
    m = trimesh.Trimesh(v, f, process=False)
    assert m.edges_unique_length.max() <= 0.6
    assert m.area == pytest.approx(box.area)
    assert m.volume == pytest.approx(box.volume)  # winding kept (signed volume)
    with pytest.raises(MeshError, match="would exceed"):
        refine_to_edge_length(box.vertices, box.faces, 0.01, max_faces=1000)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("name", "kw", "match"),
    [
        ("missing.obj", {}, r"missing\.obj does not exist"),
        ("box.xyz", {}, r"unsupported format '\.xyz'"),
        ("garbage.stl", {}, r"garbage\.stl"),
        ("empty.obj", {}, r"empty\.obj contains no"),
        ("nan_vertex.obj", {}, r"nan_vertex\.obj has 1 vertices with NaN"),
        ("box_mm.obj", {}, r'largest extent 12000 m with model\.units = "m".*millimetres set units = "mm"'),
        ("box_binary.stl", {"units": "mm"}, r'box_binary\.stl.*0\.012 m.*too small.*units = "m"'),
    ],
)
def test_load__bad_input(name, kw, match, tmp_path):
    (tmp_path / "box.xyz").write_text("0 0 0\n")
    base = tmp_path if name == "box.xyz" else DATA
    with pytest.raises(MeshError, match=match):
        load_structure(ModelConfig(source=name, **kw), base_dir=base)


def test_load__bad_obstacle_names_it():
    with pytest.raises(MeshError, match=r"obstacles\[0\] file .*nope\.stl does not exist"):
        load_structure(ModelConfig(source="box.off"), obstacles=[ObstacleConfig(source="nope.stl")], base_dir=DATA)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"units": "yd"}, r"model\.units = 'yd'"),
        ({"source": "a.obj", "scale": 0.0}, r"model\.scale"),
        ({"source": "a.obj", "up_axis": "x"}, r"model\.up_axis"),
        ({"source": "a.obj", "translate_m": (0, 0)}, r"model\.translate_m"),
        ({"source": "a.obj", "remesh_max_edge_m": -1.0}, r"model\.remesh_max_edge_m"),
        ({"segments": 0}, r"model\.segments"),
        ({"ground": "yes"}, r"model\.ground "),
        ({"rotate_z_deg": 90.0}, r"model\.rotate_z_deg = 90\.0 applies to mesh files only"),
        ({"bridge": {"spans": 3}}, r"unknown key 'model\.bridge\.spans'"),
        ({"bridge": {"skew_deg": 80}}, r"model\.bridge\.skew_deg"),
        ({"source": ""}, r"model\.source"),
    ],
)
def test_model_config__errors(kw, match):
    with pytest.raises(ConfigError, match=match):
        ModelConfig(**kw)


def test_model_config__normalises():
    c = ModelConfig(source="a.obj", units="MM", up_axis="Y", translate_m=[1, 2, 3])
    assert (c.units, c.up_axis, c.translate_m) == ("mm", "y", (1.0, 2.0, 3.0))
    assert isinstance(ModelConfig(bridge={"skew_deg": 10}).bridge, BridgeParams)
    with pytest.raises(ConfigError, match=r"focus_zones\.min_m"):
        FocusZone(min_m=(0, 0, 0), max_m=(1, -1, 1))
    with pytest.raises(ConfigError, match=r"focus_zones\.weight"):
        FocusZone(min_m=(0, 0, 0), max_m=(1, 1, 1), weight=0)
    with pytest.raises(ConfigError, match=r"obstacles\.source"):
        ObstacleConfig(source="builtin")


# --------------------------------------------------------------------------- the six real models

REAL = {
    "truss_bridge.obj": dict(rotate_z_deg=90.0, translate_m=(0.0, 0.0, 5.0), remesh_max_edge_m=2.0),
    "girder_bridge_box_5span.obj": dict(translate_m=(0.0, 0.0, 8.20), remesh_max_edge_m=3.0),
    "girder_bridge_beamslab_5span.obj": dict(translate_m=(0.0, 0.0, 6.60), remesh_max_edge_m=3.0),
    "radio_tower.obj": dict(double_sided=True, remesh_max_edge_m=2.0),
    "water_tower.obj": dict(translate_m=(0.0, 0.0, 0.12), remesh_max_edge_m=2.0),
    "office_building.obj": dict(remesh_max_edge_m=2.0),
}


@pytest.mark.skipif(not MODELS.is_dir(), reason="shared models not present")
@pytest.mark.parametrize("name", sorted(REAL))
def test_real_models__load_with_settings(name):
    kw = REAL[name]
    s, r = load_structure(ModelConfig(source=name, **kw), base_dir=MODELS)
    assert s.n_faces > 1000
    assert r.faces_below_ground == 0 and s.target.bounds[0, 2] >= -1e-3
    ext = np.asarray(r.extents_m)
    assert 4.0 < ext.max() < 200.0
    # main axis on x for the bridges
    if "bridge" in name:
        assert ext[0] == ext.max()
    # the uniform remesh (default) keeps the area; its edges are about the target, the strips of faceted
    # cylinders and thin members up to 4x as long (same face area); faces are bounded
    e = kw["remesh_max_edge_m"]
    raw, _ = load_structure(ModelConfig(source=name, **{**kw, "remesh_max_edge_m": 0.0}), base_dir=MODELS)
    assert r.area_m2 == pytest.approx(raw.total_area_m2, rel=1e-6)
    assert np.median(s.target.edges_unique_length) <= e
    assert s.target.edges_unique_length.max() <= 5.0 * e
    assert s.face_area_m2.max() <= 1.5 * e**2
    if name == "girder_bridge_box_5span.obj":
        assert sorted(d.action for d in r.shells) == ["dropped: cavity"] * 2
        assert all(d.area_m2 == pytest.approx(2510, abs=1) for d in r.shells)
        # outer surface 8,786 m2 + two railings of 100 m2 (plus the pier feet dropped on the ground)
        assert r.area_m2 + r.ground_contact_area_m2 == pytest.approx(8786 + 200, abs=5)
    if name == "radio_tower.obj":
        assert s.double_sided


# --------------------------------------------------------------------------
# orientation of normals (model.orient_normals)


def _mixed_box(tmp_path: Path, flip: list[int], all_reversed: bool = False) -> Path:
    b = trimesh.creation.box(extents=(2.0, 3.0, 1.0))
    b.apply_translation([0.0, 0.0, 2.0])
    f = np.array(b.faces)
    if all_reversed:
        f = f[:, ::-1]
    f[flip] = f[flip][:, ::-1]
    path = tmp_path / "mixed.obj"
    trimesh.Trimesh(vertices=b.vertices, faces=f, process=False).export(path)
    return path


def test_load__closed_shell_with_mixed_winding_is_rewound_outward(tmp_path):
    path = _mixed_box(tmp_path, [1, 4, 7])
    s, r = load_structure(ModelConfig(source=str(path), ground=False))
    assert s.target.is_winding_consistent and s.target.volume == pytest.approx(6.0)
    assert r.winding_fixed_faces == 3
    # every normal points away from the box centre
    assert np.all(np.einsum("ij,ij->i", s.face_normal, s.face_centroid_m - [0.0, 0.0, 2.0]) > 0)
    keep, r2 = load_structure(ModelConfig(source=str(path), ground=False, orient_normals="none"))
    assert not keep.target.is_winding_consistent and r2.winding_fixed_faces == 0


def test_load__mixed_and_inside_out_shell_without_the_hidden_shell_pass(tmp_path):
    path = _mixed_box(tmp_path, [0, 5], all_reversed=True)
    s, r = load_structure(ModelConfig(source=str(path), ground=False, drop_hidden_shells=False))
    assert s.target.is_winding_consistent and s.target.volume == pytest.approx(6.0)
    assert r.winding_fixed_faces == 10  # the 10 reversed faces; the 2 already outward stay


def test_orient_closed_shells__leaves_open_and_non_manifold_parts(rng):
    from missionplan.structure.model import orient_closed_shells

    b = trimesh.creation.box()
    open_faces = np.array(b.faces[:-2])
    open_faces[0] = open_faces[0][::-1]
    out, n = orient_closed_shells(open_faces, b.vertices, outward=True)
    assert n == 0 and np.array_equal(out, open_faces)
    # a closed box sharing an edge with a third face (the edge is used three times): left alone
    extra = np.vstack([b.faces, [[b.faces[0][0], b.faces[0][1], 7]]])
    extra[2] = extra[2][::-1]
    out, n = orient_closed_shells(extra, np.vstack([b.vertices, [5.0, 5.0, 5.0]]), outward=True)
    assert n == 0


def test_model_config__orient_normals_checked():
    with pytest.raises(ConfigError, match=r"model\.orient_normals = 'outwards' is not allowed; use one of "
                                          r"'outward', 'viewpoints', 'none'"):
        ModelConfig(orient_normals="outwards")
    assert ModelConfig(orient_normals="ViewPoints").orient_normals == "viewpoints"


TRUSS = EXAMPLES / "truss.toml"


@pytest.fixture(scope="module")
def flipped_truss_site(tmp_path_factory) -> Path:
    """The truss example with every face of its model reversed (trimesh ``invert``)."""
    d = tmp_path_factory.mktemp("flipped_truss")
    m = trimesh.load(TRUSS.parent / "models" / "truss_bridge.obj", process=False, force="mesh")
    m.invert()
    m.export(d / "truss_flipped.obj")
    text = TRUSS.read_text().replace('source = "models/truss_bridge.obj"', 'source = "truss_flipped.obj"')
    assert "truss_flipped.obj" in text
    (d / "truss.toml").write_text(text)
    return d / "truss.toml"


@pytest.mark.slow
def test_flipped_truss__reported_by_check_and_recovered_with_viewpoints(flipped_truss_site, caplog, capsys,
                                                                        tmp_path):
    from missionplan.cli import main
    from missionplan.planning.pipeline import prepare
    from missionplan.site import load_site

    with caplog.at_level(logging.WARNING, logger="missionplan.visibility.matrix"):
        flipped = prepare(load_site(flipped_truss_site, {}))
    v = flipped.visibility
    share = v.back_side_area_m2 / flipped.structure.total_area_m2
    assert share > 0.10  # most open faces are now seen from their back only
    assert v.achievable_if_reoriented > v.achievable_coverage + 0.10
    assert any("model.orient_normals" in r.message and f"{v.back_side_area_m2:.2f} m2" in r.message
               for r in caplog.records)
    fixed = prepare(load_site(flipped_truss_site, {"model.orient_normals": "viewpoints"}))
    orig = prepare(load_site(TRUSS, {"model.orient_normals": "viewpoints"}))
    assert fixed.visibility.achievable_coverage == pytest.approx(orig.visibility.achievable_coverage, abs=1e-9)
    assert fixed.visibility.achievable_coverage == pytest.approx(v.achievable_if_reoriented, abs=1e-9)
    assert fixed.visibility.reoriented_area_m2 == pytest.approx(v.back_side_area_m2)
    # the structure handed on has those faces flipped, so its normals agree with the matrix
    re = fixed.visibility.reoriented_faces
    np.testing.assert_allclose(fixed.structure.face_normal[re], -flipped.structure.face_normal[re])
    # `missionplan check` prints the area and the setting
    code = main(["check", str(flipped_truss_site), "--out", str(tmp_path / "out"), "-q"])
    out = capsys.readouterr().out
    assert code == 0
    assert "seen only from the back" in out and 'model.orient_normals = "viewpoints"' in out
    assert f"{v.back_side_area_m2:,.2f} m2" in out


_BOM = b"\xef\xbb\xbf"


def _box_files(folder: Path) -> dict[str, bytes]:
    """The 4 x 2 x 3 m box as each text format's bytes (an OBJ with a material library beside it)."""
    box = trimesh.creation.box(extents=[4.0, 2.0, 3.0])
    obj = "mtllib box.mtl\nusemtl grey\n" + "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in box.vertices.tolist()) \
        + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in box.faces.tolist())
    (folder / "box.mtl").write_text("newmtl grey\nKd 0.5 0.5 0.5\n")
    gltf = box.export(file_type="gltf")
    for name, data in gltf.items():
        if name != "model.gltf":
            (folder / name).write_bytes(data)
    return {"obj": obj.split("usemtl grey\n", 1)[1].encode(), "mtl.obj": obj.encode(),
            "off": box.export(file_type="off").encode(),
            "ply": trimesh.exchange.ply.export_ply(box, encoding="ascii"),
            "stl": trimesh.exchange.stl.export_stl_ascii(box).encode(), "gltf": gltf["model.gltf"]}


@pytest.mark.parametrize("fmt", ["obj", "mtl.obj", "off", "ply", "stl", "gltf"])
def test_load__a_utf8_byte_order_mark_is_skipped(fmt, tmp_path):
    # Windows editors write it; before the first 'v' of an OBJ it hid the first vertex (IndexError)
    data = _box_files(tmp_path)[fmt]
    (tmp_path / f"bom.{fmt}").write_bytes(_BOM + data)
    (tmp_path / f"plain.{fmt}").write_bytes(data)
    a, _ = load_structure(ModelConfig(source=f"bom.{fmt}", ground=False), base_dir=tmp_path)
    b, _ = load_structure(ModelConfig(source=f"plain.{fmt}", ground=False), base_dir=tmp_path)
    assert a.n_faces == b.n_faces == 12
    np.testing.assert_array_equal(a.target.vertices, b.target.vertices)


def test_load__binary_files_are_not_stripped(tmp_path):
    # a binary STL's free-form header may start with the same three bytes; a binary PLY's header may carry a mark
    box = trimesh.creation.box(extents=[4.0, 2.0, 3.0])
    raw = trimesh.exchange.stl.export_stl(box)
    (tmp_path / "h.stl").write_bytes(_BOM + raw[3:])
    s, _ = load_structure(ModelConfig(source="h.stl", ground=False), base_dir=tmp_path)
    assert s.n_faces == 12
    (tmp_path / "b.ply").write_bytes(_BOM + trimesh.exchange.ply.export_ply(box, encoding="binary"))
    s, _ = load_structure(ModelConfig(source="b.ply", ground=False), base_dir=tmp_path)
    assert s.n_faces == 12


@pytest.mark.parametrize("shift", [(500_000.0, 5_000_000.0, 0.0), (1e5, 0.0, 0.0), (0.0, -12_000.0, 0.0)])
def test_load__map_coordinates_refused_with_the_translation_to_use(shift, tmp_path):
    box = trimesh.creation.box(extents=[4.0, 2.0, 3.0])
    box.apply_translation(np.array(shift) + [2.0, 1.0, 1.5])
    box.export(str(tmp_path / "utm.obj"))
    cx, cy = shift[0] + 2.0, shift[1] + 1.0
    fix = rf"model\.translate_m = \[{-cx:.1f}, {-cy:.1f}, 0\]"
    with pytest.raises(MeshError, match=rf"utm\.obj lies [\d,]+ m from the local origin .*at most 10,000 m.*"
                                        rf"map projection .*{fix} and set geo\.lat_deg / geo\.lon_deg"):
        load_structure(ModelConfig(source="utm.obj"), base_dir=tmp_path)
    # the translation it names loads the model at the origin
    s, _ = load_structure(ModelConfig(source="utm.obj", translate_m=(-cx, -cy, 0.0), ground=False), base_dir=tmp_path)
    np.testing.assert_allclose(s.target.bounds, [[-2.0, -1.0, 0.0], [2.0, 1.0, 3.0]], atol=1e-6)
    with pytest.raises(MeshError, match=r"obstacles\[0\] file .*utm\.obj lies .*obstacles\.translate_m"):
        load_structure(ModelConfig(), obstacles=[ObstacleConfig(source="utm.obj")], base_dir=tmp_path)


def test_load__within_10_km_of_the_origin_is_accepted(tmp_path):
    box = trimesh.creation.box(extents=[4.0, 2.0, 3.0])
    box.apply_translation([9_990.0, 0.0, 1.5])
    box.export(str(tmp_path / "far.obj"))
    s, _ = load_structure(ModelConfig(source="far.obj", ground=False), base_dir=tmp_path)
    assert s.n_faces == 12
    with pytest.raises(MeshError, match=r"the built-in bridge lies"):
        load_structure(ModelConfig(translate_m=(0.0, 2e5, 0.0)))
