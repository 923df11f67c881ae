"""build_mission(s): item sequence, merging, poses, gimbal range, capacity, sorties, profiles.

Also holds the shared test helpers (a tiny hand-made plan and an exact NumPy
box checker) that the other exporter test files import.
"""

from __future__ import annotations

import copy
import math
import subprocess
import sys

import numpy as np
import pytest

from exporters import ExportError, MissionConfig, build_mission, build_missions
from exporters.profiles import CMD
from exporters.validate import validate_mission
from geo import GeoAnchor, LocalFrame

# --------------------------------------------------------------------------- helpers (shared)

ANCHOR = GeoAnchor(lat_deg=40.0718, lon_deg=-88.2244, alt_amsl_m=230.0, heading_deg=30.0)
STRUCTURE_MIN = [[0.0, 0.0, 0.0]]
STRUCTURE_MAX = [[10.0, 4.0, 5.0]]
ZONE_MIN = [[23.0, -2.0, 0.0]]
ZONE_MAX = [[27.0, 2.0, 10.0]]


class BoxChecker:
    """Exact safety checker over axis-aligned boxes (structure) and box no-fly zones.

    The distance from a point moving along a segment to a box is convex in the
    segment parameter: golden-section search finds the exact minimum (1e-12 in t);
    intersections use the exact slab test.
    """

    def __init__(self, boxes_min=STRUCTURE_MIN, boxes_max=STRUCTURE_MAX, zones_min=ZONE_MIN, zones_max=ZONE_MAX,
                 safety_distance_m=0.5):
        self.bmin = np.asarray(boxes_min, dtype=float).reshape(-1, 3)
        self.bmax = np.asarray(boxes_max, dtype=float).reshape(-1, 3)
        self.zmin = np.asarray(zones_min, dtype=float).reshape(-1, 3)
        self.zmax = np.asarray(zones_max, dtype=float).reshape(-1, 3)
        self.safety_distance_m = float(safety_distance_m)

    @staticmethod
    def _point_box(p, lo, hi):
        return np.linalg.norm(np.maximum(np.maximum(lo - p, 0.0), p - hi), axis=-1)

    @staticmethod
    def _hits(a, b, lo, hi):
        d = b - a
        inside = (a >= lo) & (a <= hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            t0, t1 = (lo - a) / d, (hi - a) / d
        tmin = np.where(d == 0, np.where(inside, -np.inf, np.inf), np.minimum(t0, t1))
        tmax = np.where(d == 0, np.where(inside, np.inf, -np.inf), np.maximum(t0, t1))
        return np.maximum(tmin.max(axis=1), 0.0) <= np.minimum(tmax.min(axis=1), 1.0)

    def zone_distance_m(self, p):
        p = np.asarray(p, float).reshape(-1, 3)
        out = np.full(len(p), np.inf)
        for lo, hi in zip(self.zmin, self.zmax):
            out = np.minimum(out, self._point_box(p, lo, hi))
        return out

    def segment_clearance_m(self, a, b):
        a, b = np.asarray(a, float).reshape(-1, 3), np.asarray(b, float).reshape(-1, 3)
        out = np.full(len(a), np.inf)
        g = (math.sqrt(5.0) - 1.0) / 2.0
        for lo, hi in zip(self.bmin, self.bmax):
            tl, th = np.zeros(len(a)), np.ones(len(a))
            for _ in range(60):
                t1, t2 = th - g * (th - tl), tl + g * (th - tl)
                left = (self._point_box(a + t1[:, None] * (b - a), lo, hi)
                        <= self._point_box(a + t2[:, None] * (b - a), lo, hi))
                th, tl = np.where(left, t2, th), np.where(left, tl, t1)
            d = np.minimum.reduce([self._point_box(a, lo, hi), self._point_box(b, lo, hi),
                                   self._point_box(a + ((tl + th) / 2)[:, None] * (b - a), lo, hi)])
            out = np.minimum(out, np.where(self._hits(a, b, lo, hi), 0.0, d))
        return out

    def segments_hit_zones(self, a, b):
        a, b = np.asarray(a, float).reshape(-1, 3), np.asarray(b, float).reshape(-1, 3)
        out = np.zeros(len(a), dtype=bool)
        for lo, hi in zip(self.zmin, self.zmax):
            out |= self._hits(a, b, lo, hi)
        return out

    def segments_touch_structure(self, a, b):
        """The segment meets a (closed, solid) structure box: the exact slab test."""
        a, b = np.asarray(a, float).reshape(-1, 3), np.asarray(b, float).reshape(-1, 3)
        out = np.zeros(len(a), dtype=bool)
        for lo, hi in zip(self.bmin, self.bmax):
            out |= self._hits(a, b, lo, hi)
        return out

    def points_in_zones(self, p):
        p = np.asarray(p, float).reshape(-1, 3)
        out = np.zeros(len(p), dtype=bool)
        for lo, hi in zip(self.zmin, self.zmax):
            out |= np.all((p >= lo) & (p <= hi), axis=1)
        return out


def tiny_plan() -> dict:
    """A hand-made plan.json dict around a 10 x 4 x 5 m box (docs/outputs.md schema)."""
    frame = LocalFrame.from_anchor(ANCHOR)
    path = [[0, -2, 3], [1, -2, 3], [2, -2, 3], [3, -2, 3], [4, -2, 3], [5, -2, 3], [5, -2, 4], [5, -1, 6], [5, 2, 6]]
    poses_local = [(0, [0.0, 1.0, -0.2]), (5, [0.0, 1.0, 0.0]), (5, [-1.0, 1.0, -0.5]), (6, [0.0, 1.0, 0.6]),
                   (8, [0.0, 0.0, -1.0])]
    poses = []
    for k, d in poses_local:
        yaw, pitch = frame.direction_to_yaw_pitch([d])
        poses.append({"path_index": k, "local_m": path[k], "direction": d, "pitch_deg": round(float(pitch[0]), 6),
                      "yaw_north_deg": round(float(yaw[0]), 6)})
    return {
        "format": "missionplan.plan", "format_version": 1,
        "anchor": ANCHOR.to_dict(),
        "takeoff": {"local_m": [-5.0, -5.0, 0.0]},
        "no_fly_zones": [{"type": "box", "center_m": [25.0, 0.0, 5.0], "size_m": [4.0, 4.0, 10.0], "yaw_deg": 0.0},
                         {"type": "prism", "polygon_m": [[30, 30], [40, 30], [35, 38]], "z_min_m": 0.0,
                          "z_max_m": 50.0}],
        "path": {"local_m": path},
        "transit": {"outbound_local_m": [[-5, -5, 0], [-5, -5, 3], [-2.5, -3.5, 3], [0, -2, 3]],
                    "return_local_m": [[5, 2, 6], [5, 6, 6], [-5, 6, 6], [-5, -5, 6], [-5, -5, 0]]},
        "poses": poses,
    }


def tiny_frame() -> LocalFrame:
    return LocalFrame.from_anchor(ANCHOR)


def item_local(mission, frame, item):
    alt = item.z_alt_m + (mission.home.alt_amsl_m if item.frame == 3 else 0.0)
    return frame.from_wgs84([[item.x_lat_deg, item.y_lon_deg, alt]])[0]


# --------------------------------------------------------------------------- tests


def test_build__ardupilot_sequence_takeoff_speed_poses_land():
    m = build_mission(tiny_plan(), tiny_frame(), MissionConfig(pointing="stop"))
    cmds = [it.command for it in m]
    assert cmds[0] == CMD.NAV_TAKEOFF and cmds[1] == CMD.DO_CHANGE_SPEED and cmds[-1] == CMD.NAV_LAND
    assert CMD.NAV_RETURN_TO_LAUNCH not in cmds
    assert cmds.count(CMD.IMAGE_START_CAPTURE) == 5
    assert all(it.label for it in m)
    # each photo sits in the measured P5 chain: WP(0) 1000 115 112 2000 WP(H) at one position
    for i, c in enumerate(cmds):
        if c == CMD.IMAGE_START_CAPTURE:
            chain = m.items[i - 4:i + 2]
            assert [it.command for it in chain] == [16, 1000, 115, 112, 2000, 16]
            assert chain[0].param1 == 0.0 and chain[-1].param1 > 0.0
            assert chain[0].params[4:] == chain[-1].params[4:]
            assert chain[1].frame == chain[2].frame == chain[3].frame == chain[4].frame == 2
            assert chain[1].x_lat_deg == 16.0 and chain[1].param3 == chain[1].param4 == 0.0
            assert -180.0 <= chain[1].param2 < 180.0 and 0.0 <= chain[2].param1 < 360.0
            assert chain[2].param1 == pytest.approx(chain[1].param2 % 360.0)
            assert chain[3].param1 >= 1.5       # settle_s, longer after large turns (tilt-only gimbal)
            assert (chain[4].param1, chain[4].param2, chain[4].param3, chain[4].param4) == (0, 0, 1, 0)
    assert not any(math.isnan(v) for it in m for v in it.params)


def test_build__positions_match_plan_points_and_home_is_takeoff():
    plan, frame = tiny_plan(), tiny_frame()
    m = build_mission(plan, frame, MissionConfig(pointing="stop"))
    home = frame.from_wgs84([[m.home.lat_deg, m.home.lon_deg, m.home.alt_amsl_m]])[0]
    assert np.linalg.norm(home - [-5, -5, 0]) < 1e-6
    nav = [it for it in m if it.command in (16, 22, 21)]
    local = np.array([item_local(m, frame, it) for it in nav])
    assert np.linalg.norm(local[0] - [-5, -5, 3]) < 1e-4          # climb top (normal at the takeoff point: µm off)
    assert np.linalg.norm(local[-1] - [-5, -5, 0]) < 1e-6         # land at the takeoff point
    path = np.array(plan["path"]["local_m"], dtype=float)
    for p in path[[0, 5, 6, 8]]:                                   # pose viewpoints are all there
        assert np.min(np.linalg.norm(local - p, axis=1)) < 1e-6


def test_build__poses_in_path_order_and_same_index_at_same_viewpoint():
    plan, frame = tiny_plan(), tiny_frame()
    m = build_mission(plan, frame, MissionConfig(pointing="stop"))
    photos = [i for i, it in enumerate(m) if it.command == CMD.IMAGE_START_CAPTURE]
    labels = [m[i].label for i in photos]
    assert labels == [f"viewpoint {p['path_index']} pose {k} photo" for k, p in enumerate(plan["poses"])]
    pos = [item_local(m, frame, m[i + 1]) for i in photos]
    assert np.allclose(pos[1], pos[2], atol=1e-9) and np.allclose(pos[1], [5, -2, 3], atol=1e-6)
    yaws = [m[i - 3].param2 % 360.0 for i in photos]
    assert yaws == pytest.approx([p["yaw_north_deg"] for p in plan["poses"]], abs=1e-9)


def test_build__collinear_connectors_merged_only_when_asked():
    plan, frame = tiny_plan(), tiny_frame()
    merged = build_mission(plan, frame, MissionConfig(pointing="stop"), checker=BoxChecker())
    plain = build_mission(plan, frame, MissionConfig(pointing="stop", merge_collinear=False))
    labels = [it.label for it in plain]
    assert "path point 2" in labels and "outbound 0" in labels     # (-2.5, -3.5, 3) is on the straight run
    mlabels = [it.label for it in merged]
    assert not any(lbl in mlabels for lbl in ("path point 1", "path point 2", "path point 3", "path point 4",
                                              "outbound 0"))
    assert len(plain) - len(merged) == 5
    assert validate_mission(merged, frame, BoxChecker(), MissionConfig(pointing="stop"), [-5, -5, 0]).ok


def test_build__merge_refused_when_checker_rejects_the_merged_leg():
    class Rejecting(BoxChecker):
        def segment_clearance_m(self, a, b):
            return np.zeros(len(np.atleast_2d(a)))
    m = build_mission(tiny_plan(), tiny_frame(), MissionConfig(pointing="stop"), checker=Rejecting())
    assert any(it.label.startswith("path point 2") for it in m)


def test_build__hold_and_settle_sized_from_heading_change():
    cfg = MissionConfig(pointing="stop", settle_s=1.5, gimbal="pan_tilt")
    # pan-tilt: 0.5 + 90/60 + 1.5 + 1 = 4.5 s, rounded UP to whole seconds (Copter stores the hold as integer seconds)
    assert cfg.hold_for_turn_s(90.0) == 5.0
    assert cfg.hold_for_turn_s(-270.0) == 5.0      # shortest turn is 90 deg
    assert cfg.hold_for_turn_s(0.0) == 3.0
    assert MissionConfig(pointing="stop", settle_s=1.5, hold_s=2.2).hold_for_turn_s(0.0) == 3.0
    assert MissionConfig(pointing="stop", settle_s=1.5, hold_s=6.0).hold_for_turn_s(10.0) == 6.0
    for cfg in (MissionConfig(pointing="stop", settle_s=1.5, gimbal="pan_tilt"), MissionConfig(pointing="stop", settle_s=1.5, gimbal="tilt")):
        m = build_mission(tiny_plan(), tiny_frame(), cfg)
        holds = [it.param1 for it in m if it.command == 16 and it.param1 > 0 and "pose" in it.label]
        settles = [it.param1 for it in m if it.command == CMD.CONDITION_DELAY]
        assert len(holds) == len(settles) == 5
        # the second pose at viewpoint 5 turns from the first pose's yaw (45 deg here)
        assert holds[2] == cfg.hold_for_turn_s(45.0)
        assert settles[2] == pytest.approx(cfg.settle_for_turn_s(45.0))
        assert all(h >= s + 1.0 for h, s in zip(holds, settles))


def test_build__pose_outside_gimbal_range_refused_naming_the_pose():
    with pytest.raises(ExportError, match=r"pose 3 \(path_index 6\) has gimbal pitch 30\.96\d* deg outside the gimbal "
                                          r"range \[-90, 20\] deg \(camera\.pitch_min_deg / camera\.pitch_max_deg\)"):
        build_mission(tiny_plan(), tiny_frame(), MissionConfig(pointing="stop", pitch_max_deg=20.0))


def test_build__px4_profile_uses_waypoint_yaw_and_no_condition_yaw():
    m = build_mission(tiny_plan(), tiny_frame(), MissionConfig(pointing="stop", firmware="px4"))
    cmds = [it.command for it in m]
    assert CMD.CONDITION_YAW not in cmds and CMD.CONDITION_DELAY not in cmds
    for i, c in enumerate(cmds):
        if c == CMD.IMAGE_START_CAPTURE:
            chain = m.items[i - 3:i + 1]
            assert [it.command for it in chain] == [16, 1000, 16, 2000]
            assert chain[0].param4 == chain[2].param4 == pytest.approx(chain[1].param2 % 360.0)
    assert not any(math.isnan(v) for it in m for v in it.params)


def test_build__takeoff_alt_lower_adds_climb_top_higher_refused():
    frame = tiny_frame()
    m = build_mission(tiny_plan(), frame, MissionConfig(pointing="stop", takeoff_alt_m=2.0))
    assert m[0].z_alt_m == pytest.approx(2.0, abs=1e-6)
    assert m[2].label == "climb top" and np.allclose(item_local(m, frame, m[2]), [-5, -5, 3], atol=1e-6)
    with pytest.raises(ExportError, match=r"mission.takeoff_alt_m = 4.0 is above the plan's checked climb"):
        build_mission(tiny_plan(), frame, MissionConfig(pointing="stop", takeoff_alt_m=4.0))


def test_build__amsl_mode_uses_frame_0():
    m = build_mission(tiny_plan(), tiny_frame(), MissionConfig(pointing="stop", alt_mode="amsl"))
    assert {it.frame for it in m if it.command in (16, 21, 22)} == {0}
    assert m[0].z_alt_m == pytest.approx(233.0, abs=1e-3)


def test_build__over_capacity_refused_naming_the_way_out():
    plan, frame = tiny_plan(), tiny_frame()
    with pytest.raises(ExportError, match=r"the mission has \d+ items but ardupilot holds 29 \(\+ the home item\): "
                                          r"plan it again .* BRD_SD_MISSION"):
        build_mission(plan, frame, MissionConfig(pointing="stop", max_items=30))


def _two_sortie_plan() -> dict:
    """tiny_plan split after path point 5: each sortie has its own transits."""
    plan = copy.deepcopy(tiny_plan())
    t = plan.pop("transit")
    plan["sorties"] = [
        {"path_start": 0, "path_end": 5, "outbound_local_m": t["outbound_local_m"],
         "return_local_m": [[5, -2, 3], [-5, -5, 3], [-5, -5, 0]]},
        {"path_start": 6, "path_end": 8, "outbound_local_m": [[-5, -5, 0], [-5, -5, 6], [5, -2, 6], [5, -2, 4]],
         "return_local_m": t["return_local_m"]},
    ]
    return plan


def test_build__one_mission_per_sortie_each_a_complete_flight_of_its_own_share():
    plan, frame = _two_sortie_plan(), tiny_frame()
    cfg = MissionConfig(pointing="stop")
    ms = build_missions(plan, frame, cfg, checker=BoxChecker())
    assert len(ms) == 2
    whole = build_mission(tiny_plan(), frame, cfg)
    photos = [[it.label for it in m if it.command == CMD.IMAGE_START_CAPTURE] for m in ms]
    assert photos[0] + photos[1] == [it.label for it in whole if it.command == CMD.IMAGE_START_CAPTURE]
    assert all(lbl.startswith(("viewpoint 0 ", "viewpoint 5 ")) for lbl in photos[0])
    assert all(lbl.startswith(("viewpoint 6 ", "viewpoint 8 ")) for lbl in photos[1])
    for m in ms:
        cmds = [it.command for it in m]
        assert cmds[0] == CMD.NAV_TAKEOFF and cmds[-1] == CMD.NAV_LAND
        assert validate_mission(m, frame, BoxChecker(), cfg, [-5, -5, 0]).ok
        # transit corners stop (1 s hold): ArduCopter would cut a corner it flies through
        corners = [it for it in m if it.label.startswith(("outbound", "return"))]
        assert all(it.param1 == 1.0 for it in corners)
    assert [it.label for it in ms[1] if it.label.startswith(("outbound", "return"))] == ["outbound 0", "return 0",
                                                                                          "return 1"]
    # the second sortie never flies path points 0..5
    labels = [it.label for it in ms[1]]
    assert not any(lbl.startswith(("viewpoint 0", "viewpoint 5", "path point 1 ", "path point 2 ")) for lbl in labels)
    with pytest.raises(ExportError, match=r"the plan has 2 sorties; build them with build_missions"):
        build_mission(plan, frame, cfg)
    with pytest.raises(ExportError, match=r"sortie 1 of 2 has \d+ items but ardupilot holds 19"):
        build_missions(plan, frame, MissionConfig(pointing="stop", max_items=20))


def test_build__overlapping_sorties_refused():
    plan = _two_sortie_plan()
    plan["sorties"][1]["path_start"] = 5
    with pytest.raises(ExportError, match=r"increasing, non-overlapping shares"):
        build_missions(plan, tiny_frame(), MissionConfig(pointing="stop"))


def test_inspection_profile__sums_match_the_built_mission():
    from exporters.build import inspection_profile
    from exporters.timing import estimated_flight_time_s

    plan, frame, cfg = tiny_plan(), tiny_frame(), MissionConfig(pointing="stop")
    prof = inspection_profile(plan, frame, cfg)
    whole = build_mission(plan, frame, cfg)
    # the profile counts the path points' own items (not the takeoff, speeds, transit corners, landing)
    n_inspection = sum(1 for it in whole if it.label.startswith(("viewpoint", "path point")))
    assert int(prof.items.sum()) == n_inspection
    assert int(prof.photos.sum()) == 5 and list(np.flatnonzero(prof.photos)) == [0, 5, 6, 8]
    assert float((prof.leg_s + prof.dwell_s)[1:].sum()) < estimated_flight_time_s(whole, cfg)


@pytest.mark.parametrize("mutate, match", [
    (lambda p: p["transit"].__setitem__("outbound_local_m", [[0, 0, 0], [-5, -5, 3], [0, -2, 3]]),
     r"outbound_local_m\[0\] .* is not at the takeoff point"),
    (lambda p: p["path"].__setitem__("local_m", [[0, -2, float("nan")]]), "NaN or infinite"),
    (lambda p: p["poses"][1].__setitem__("path_index", 99), r"pose 1 has path_index 99 outside the path"),
    (lambda p: p["poses"].reverse(), r"out of path order"),
    (lambda p: p.pop("transit"), r"plan is missing transit.outbound_local_m"),
    (lambda p: p.__setitem__("sorties", []), r"plan sorties must be a non-empty list"),
])
def test_build__malformed_plan_refused(mutate, match):
    plan = copy.deepcopy(tiny_plan())
    mutate(plan)
    with pytest.raises(ExportError, match=match):
        build_mission(plan, tiny_frame(), MissionConfig(pointing="stop"))


def test_config__bad_values_name_the_key():
    from exporters.errors import ExportConfigError
    with pytest.raises(ExportConfigError, match=r"mission.firmware = 'inav' is out of range"):
        MissionConfig(pointing="stop", firmware="inav")
    with pytest.raises(ExportConfigError, match=r"mission.cruise_speed_m_s = 0.0 is out of range: allowed \[0.1, 20.0\]"):
        MissionConfig(pointing="stop", cruise_speed_m_s=0.0)
    with pytest.raises(ExportConfigError, match=r"camera.pitch_min_deg = 10.0 is above camera.pitch_max_deg = 0.0"):
        MissionConfig(pointing="stop", pitch_min_deg=10.0, pitch_max_deg=0.0)
    with pytest.raises(ExportConfigError, match=r"mission.max_items = 5 "):
        MissionConfig(pointing="stop", max_items=5)
    assert MissionConfig(pointing="stop", firmware="PX4").firmware == "px4"


def test_imports__exporters_pulls_in_neither_missionplan_nor_trimesh_nor_numba():
    code = ("import sys, exporters, exporters.validate, exporters.readers; "
            "bad = [m for m in ('missionplan', 'trimesh', 'numba') if m in sys.modules]; print(bad); "
            "sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
