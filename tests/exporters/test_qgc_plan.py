"""QGC .plan writer: layout per research section 1.7, MAVSDK's importer reads it back, golden file, fence."""

from __future__ import annotations

from paths import DATA

import json
import math
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from exporters import ExportError, MissionConfig, build_mission, export
from exporters.qgc_plan import plan_text, to_plan_dict, write_plan, zones_to_fence
from exporters.readers import read_mission_file
from test_build import tiny_frame, tiny_plan

GOLDEN = DATA / "golden"
SAMPLES = Path("/work/shared/research/samples")
REGEN = os.environ.get("MISSIONPLAN_REGEN_GOLDEN") == "1"


@pytest.fixture(scope="module")
def mavsdk_importer():
    """MAVSDK's native MissionRaw plugin on a System found over UDP on 127.0.0.1.

    (An in-process ``raw://`` byte link worked on its own but found no autopilot when other
    test modules had run first in a fresh environment; UDP on loopback, as the upload tests
    use, is reliable.)
    """
    import socket

    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw.mission_raw import MissionRaw
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    gcs = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    vehicle = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
    server = vehicle.server_component()  # kept referenced: the vehicle must keep sending heartbeats
    gcs.add_any_connection(f"udpin://127.0.0.1:{port}")
    vehicle.add_any_connection(f"udpout://127.0.0.1:{port}")
    system = gcs.first_autopilot(10.0)
    assert system is not None, "MAVSDK found no autopilot on 127.0.0.1"
    plugin = MissionRaw(system)
    yield plugin
    plugin.destroy()
    gcs.destroy()
    del server
    vehicle.destroy()


def _mission(**cfg):
    return build_mission(tiny_plan(), tiny_frame(), MissionConfig(**{"pointing": "stop", **cfg}))


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_plan__mavsdk_importer_reads_back_every_item(tmp_path, mavsdk_importer, firmware):
    m = _mission(firmware=firmware)
    items = list(m.items)
    items[2] = replace(items[2], param4=math.nan)       # a null param survives as NaN
    m = m.with_items(items)
    path = write_plan(m, tmp_path / "m.plan")
    data = mavsdk_importer.import_qgroundcontrol_mission(str(path))
    got = data.mission_items
    # the importer prepends plannedHomePosition only when the connected autopilot is ArduPilot (it is not here)
    assert len(got) == len(m)
    for seq, (g, it) in enumerate(zip(got, m)):
        assert (g.seq, g.frame, g.command, bool(g.autocontinue)) == (seq, it.frame, it.command, it.autocontinue)
        for a, b in zip((g.param1, g.param2, g.param3, g.param4), it.params[:4]):
            assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, abs=1e-4)
        if it.frame == 2:                                  # not scaled by 1e7 in frame 2
            assert (g.x, g.y) == (int(it.x_lat_deg), int(it.y_lon_deg))
        else:
            assert abs(g.x - it.x_lat_deg * 1e7) <= 1 and abs(g.y - it.y_lon_deg * 1e7) <= 1
        assert g.z == pytest.approx(it.z_alt_m, abs=1e-4)


def test_plan__layout_matches_the_safe_recipe():
    m = _mission()
    d = to_plan_dict(m)
    assert (d["fileType"], d["groundStation"], d["version"]) == ("Plan", "QGroundControl", 1)
    assert d["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert d["rallyPoints"] == {"points": [], "version": 2}
    mi = d["mission"]
    assert (mi["version"], mi["firmwareType"], mi["vehicleType"], mi["globalPlanAltitudeMode"]) == (2, 3, 2, 1)
    assert (mi["cruiseSpeed"], mi["hoverSpeed"]) == (3, 1.5)
    assert mi["plannedHomePosition"] == [m.home.lat_deg, m.home.lon_deg, m.home.alt_amsl_m]
    assert [it["doJumpId"] for it in mi["items"]] == list(range(1, len(m) + 1))
    for it, src in zip(mi["items"], m):
        assert it["type"] == "SimpleItem" and it["autoContinue"] is True and len(it["params"]) == 7
        if src.command in (16, 21, 22):
            assert (it["AltitudeMode"], it["AMSLAltAboveTerrain"]) == (1, None)
            assert it["Altitude"] == it["params"][6] and it["frame"] == 3
        else:
            assert "Altitude" not in it and it["frame"] == 2
    assert to_plan_dict(_mission(firmware="px4"))["mission"]["firmwareType"] == 12
    assert to_plan_dict(_mission(alt_mode="amsl"))["mission"]["globalPlanAltitudeMode"] == 2
    items = list(m.items)
    items[2] = replace(items[2], param4=math.nan)
    text = plan_text(m.with_items(items))
    assert json.loads(text)["mission"]["items"][2]["params"][3] is None and "NaN" not in text


def test_plan__fence_from_no_fly_zones_reports_the_height_approximation():
    frame = tiny_frame()
    polys, notes = zones_to_fence(tiny_plan()["no_fly_zones"] + [{"type": "sphere"}], frame)
    assert len(polys) == 2 and [len(p.vertices_deg) for p in polys] == [4, 3]
    corners = frame.from_wgs84(np.column_stack([polys[0].vertices_deg, np.full(4, 230.0)]))[:, :2]
    np.testing.assert_allclose(corners, [[23, -2], [27, -2], [27, 2], [23, 2]], atol=1e-6)
    assert any("no-fly zone 0 (box): the fence polygon is infinite in height" in n for n in notes)
    assert any("no-fly zone 2: type 'sphere' cannot be written" in n for n in notes)
    rotated, _ = zones_to_fence([{"type": "box", "center_m": [0, 0, 0], "size_m": [2, 2, 2], "yaw_deg": 45}], frame)
    xy = frame.from_wgs84(np.column_stack([rotated[0].vertices_deg, np.full(4, 230.0)]))[:, :2]
    np.testing.assert_allclose(xy, [[0, -math.sqrt(2)], [math.sqrt(2), 0], [0, math.sqrt(2)], [-math.sqrt(2), 0]],
                               atol=1e-6)
    d = to_plan_dict(_mission(), no_fly_zones_wgs84=polys)
    assert [p["inclusion"] for p in d["geoFence"]["polygons"]] == [False, False]
    assert all(p["version"] == 1 and len(p["polygon"][0]) == 2 for p in d["geoFence"]["polygons"])
    with pytest.raises(ExportError, match=">= 3 finite"):
        to_plan_dict(_mission(), no_fly_zones_wgs84=[[[0.0, 0.0], [1.0, 1.0]]])


def test_plan__mavsdk_reads_fence_polygons(tmp_path, mavsdk_importer):
    polys, _ = zones_to_fence(tiny_plan()["no_fly_zones"], tiny_frame())
    path = write_plan(_mission(), tmp_path / "f.plan", no_fly_zones_wgs84=polys)
    data = mavsdk_importer.import_qgroundcontrol_mission(str(path))
    assert len(data.geofence_items) == 7                 # 4 + 3 polygon vertices


def test_plan__golden_file():
    polys, _ = zones_to_fence(tiny_plan()["no_fly_zones"], tiny_frame())
    text = plan_text(_mission(), polys)
    golden = GOLDEN / "tiny.plan"
    if REGEN:
        golden.write_text(text, encoding="utf-8")
    assert text == golden.read_text(encoding="utf-8"), "regenerate with MISSIONPLAN_REGEN_GOLDEN=1 if intended"


def test_plan__own_reader_round_trip_and_atomic_failure(tmp_path):
    m = _mission()
    path = export(m, tmp_path / "m.plan")
    back = read_mission_file(path)
    assert back.firmware == "ardupilot" and back.home == m.home and len(back) == len(m)
    assert all(a.same_as(b, latlon_tol_deg=0.0, tol=0.0) for a, b in zip(back, m))
    bad = m.with_items([replace(m.items[0], param1=math.inf)] + list(m.items[1:]))
    with pytest.raises(ExportError, match="infinite"):
        write_plan(bad, tmp_path / "bad.plan")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.plan"]


def _sample_without_terrain_calc(tmp_path):
    """QGC's ArduCopter sample with its one CalcAboveTerrain item (item 6) made Absolute at 80 m AMSL."""
    doc = json.loads((SAMPLES / "qgc_test_plans_ArduPilotSITL-ArduCopter.plan").read_text())
    item = doc["mission"]["items"][5]
    assert (item["AltitudeMode"], item["Altitude"], item["params"][6]) == (3, 80, None)
    item["AltitudeMode"], item["params"][6] = 2, 80
    path = tmp_path / "ArduCopter-absolute.plan"
    path.write_text(json.dumps(doc))
    return path


def test_readers__sample_terrain_calculated_altitude_refused():
    from exporters.errors import MissionFileError

    with pytest.raises(MissionFileError, match=r"item 6 \(mission.items\[5\], command 16\) has AltitudeMode 3 "
                                               r"\(CalcAboveTerrain\): QGroundControl computes its AMSL altitude"):
        read_mission_file(SAMPLES / "qgc_test_plans_ArduPilotSITL-ArduCopter.plan")


@pytest.mark.parametrize("name, n_items, firmware", [
    ("qgc_test_plans_ArduPilotSITL-ArduCopter.plan", 11, "ardupilot"),
    ("qgc_test_SITL_simple_square.plan", 5, "px4"),
    ("qgc_custom_geofence_home_base.plan", None, None),
])
def test_readers__sample_plans(name, n_items, firmware, mavsdk_importer, tmp_path):
    path = _sample_without_terrain_calc(tmp_path) if "ArduCopter" in name else SAMPLES / name
    m = read_mission_file(path)
    doc = json.loads(path.read_text())
    assert len(m) == len(doc["mission"]["items"])
    if n_items is not None:
        assert len(m) == n_items and m.firmware == firmware
        got = mavsdk_importer.import_qgroundcontrol_mission(str(path)).mission_items
        assert [(g.command, g.frame) for g in got] == [(it.command, it.frame) for it in m]
        for g, it in zip(got, m):
            for a, b in zip((g.param1, g.param2, g.param3, g.param4, g.z), it.params[:4] + (it.z_alt_m,)):
                assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, abs=1e-4)


def test_readers__bad_plan_files_refused(tmp_path):
    from exporters.errors import MissionFileError
    p = tmp_path / "a.plan"
    p.write_text("{")
    with pytest.raises(MissionFileError, match="cannot read .* as a .plan"):
        read_mission_file(p)
    doc = json.loads(plan_text(_mission()))
    doc["mission"]["items"][0] = {"type": "ComplexItem", "complexItemType": "survey"}
    p.write_text(json.dumps(doc))
    with pytest.raises(MissionFileError, match=r"items\[0\] is 'survey'; only SimpleItem"):
        read_mission_file(p)
    doc["fileType"] = "Mission"
    p.write_text(json.dumps(doc))
    with pytest.raises(MissionFileError, match="fileType must be 'Plan'"):
        read_mission_file(p)


# --- the Altitude key QGroundControl flies ---------------------------------------------------

def _edited(tmp_path, edit):
    """Write the tiny mission's .plan, apply ``edit(items)`` to its JSON items, return the path."""
    doc = json.loads(plan_text(_mission()))
    edit(doc["mission"]["items"])
    path = tmp_path / "edited.plan"
    path.write_text(json.dumps(doc))
    return path


def test_plan__writer_keeps_altitude_key_equal_to_param7_in_every_frame():
    for alt_mode in ("relative", "amsl"):
        items = to_plan_dict(_mission(alt_mode=alt_mode))["mission"]["items"]
        positional = [it for it in items if it["command"] in (16, 21, 22)]
        assert positional and all(it["Altitude"] == it["params"][6] for it in positional)
        assert {it["AltitudeMode"] for it in positional} == {1 if alt_mode == "relative" else 2}
        assert {it["frame"] for it in positional} == {3 if alt_mode == "relative" else 0}
    m = _mission()
    bad = m.with_items([replace(m.items[0], frame=1)] + list(m.items[1:]))
    with pytest.raises(ExportError, match=r"item 0 .* frame 1, which a .plan cannot express"):
        to_plan_dict(bad)


def test_readers__altitude_key_disagreeing_with_param7_refused(tmp_path):
    from exporters.errors import MissionFileError

    m = _mission()
    k = next(i for i, it in enumerate(m) if it.command == 16)      # the third item in the file
    p7 = m[k].z_alt_m

    def raise_altitude(items):
        items[k]["Altitude"] = items[k]["Altitude"] + 1.5          # moved in QGC's altitude field only
    with pytest.raises(MissionFileError, match=rf"item {k + 1} \(mission.items\[{k}\], command 16\): Altitude "
                                               rf"{p7 + 1.5!r} disagrees with params\[6\] {p7!r}; QGroundControl "
                                               r"flies the Altitude key"):
        read_mission_file(_edited(tmp_path, raise_altitude))

    def lower_param7(items):
        items[k]["params"][6] = 0.25
    with pytest.raises(MissionFileError, match=rf"item {k + 1} .*Altitude {p7!r} disagrees with params\[6\] 0.25"):
        read_mission_file(_edited(tmp_path, lower_param7))

    def null_param7(items):
        items[k]["params"][6] = None
    with pytest.raises(MissionFileError, match=r"disagrees with params\[6\] null"):
        read_mission_file(_edited(tmp_path, null_param7))

    def both_moved(items):                                          # a consistent hand edit is fine
        items[k]["params"][6] = items[k]["Altitude"] = 7.25
    back = read_mission_file(_edited(tmp_path, both_moved))
    assert back[k].z_alt_m == 7.25 and back[k].label == f"item {k + 1} (from edited.plan)"

    def float_noise(items):                                         # 1e-9 m is float noise, not an edit
        items[k]["Altitude"] = items[k]["params"][6] + 1e-9
    assert read_mission_file(_edited(tmp_path, float_noise))[k].z_alt_m == p7


def test_readers__altitude_mode_must_match_the_frame(tmp_path):
    from exporters.errors import MissionFileError

    def absolute_mode(items):
        items[0]["AltitudeMode"] = 2                               # frame stays 3 (relative)
    with pytest.raises(MissionFileError, match=r"item 1 \(mission.items\[0\], command 22\): AltitudeMode 2 "
                                               r"\(Absolute\) disagrees with frame 3, which needs AltitudeMode 1 "
                                               r"\(Relative\)"):
        read_mission_file(_edited(tmp_path, absolute_mode))

    def keys_on_a_do_item(items):
        items[1].update(AltitudeMode=1, Altitude=0, AMSLAltAboveTerrain=None)
    with pytest.raises(MissionFileError, match=r"item 2 .*disagrees with frame 2, which needs no altitude keys"):
        read_mission_file(_edited(tmp_path, keys_on_a_do_item))

    def one_key_missing(items):
        del items[0]["AMSLAltAboveTerrain"]
    with pytest.raises(MissionFileError, match=r"item 1 .*has AltitudeMode, Altitude but not AMSLAltAboveTerrain"):
        read_mission_file(_edited(tmp_path, one_key_missing))

    def keys_removed(items):                                       # QGC then derives them from frame / params[6]
        for it in items:
            for key in ("AltitudeMode", "Altitude", "AMSLAltAboveTerrain"):
                it.pop(key, None)
    assert len(read_mission_file(_edited(tmp_path, keys_removed))) == len(_mission())


def test_readers__plan_with_a_byte_order_mark(tmp_path):
    m = build_mission(tiny_plan(), tiny_frame(), MissionConfig(pointing="stop"))
    path = export(m, tmp_path / "m.plan")
    marked = tmp_path / "bom.plan"
    marked.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    a, b = read_mission_file(path), read_mission_file(marked)
    assert len(a) == len(b) and all(x.same_as(y, latlon_tol_deg=0.0, tol=0.0) for x, y in zip(a, b))
