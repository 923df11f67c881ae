"""``mission.pointing = 'approach'``: the camera is pointed by an ROI while the vehicle flies to the pose.

Checked against hand-worked values (the hold rule), the geometry of the stored
items (the direction from the stored pose waypoint to the stored ROI is the
flown pose direction), the exact box checker (shortcut legs), and the
validator; the stop pattern is the reference for the counts.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from exporters import ExportConfigError, MissionConfig, build_mission
from exporters.build import ROI_DISTANCE_M, ROI_MAX_ABS_PITCH_DEG
from exporters.profiles import ARDUPILOT, CMD
from exporters.timing import estimated_flight_time_s
from exporters.validate import validate_mission
from missionplan.testing import mission_photos
from test_build import BoxChecker, item_local, tiny_frame, tiny_plan

#: the settings the hand-worked values below were worked with (the defaults before issue 15's flight-time work)
APPROACH = MissionConfig(pointing="approach", settle_s=1.5, hover_speed_m_s=2.0)


def _photo_chains(m):  # type: ignore[no-untyped-def]
    cmds = [it.command for it in m]
    return [i for i, c in enumerate(cmds) if c == CMD.IMAGE_START_CAPTURE], cmds


# ------------------------------------------------------------------ the hold rule, by hand


def test_approach_hold__hand_worked_values() -> None:
    # tilt-only, a 90 deg turn: it takes 0.5 + 90 / 60 = 2.0 s and its extra settle 1.0 * 90 / 60 = 1.5 s; a 1 s
    # approach absorbs 1 s of those 3.5 s: 1.5 + 2.5 = 4.0 s
    assert APPROACH.approach_hold_s(90.0, 1.0) == 4.0
    # a long approach absorbs the whole turn: only the settle at the stop is left, 1.5 -> 2 whole seconds
    assert APPROACH.approach_hold_s(90.0, 30.0) == 2.0
    # no turn: settle 1.5 -> 2; -270 deg is the same 90 deg turn as +90; a 180 deg turn at the same viewpoint:
    # 1.5 + 0.5 + 3.0 + 3.0 = 8.0
    assert APPROACH.approach_hold_s(0.0, 0.0) == 2.0
    assert APPROACH.approach_hold_s(-270.0, 1.0) == 4.0
    assert APPROACH.approach_hold_s(180.0, 0.0) == 8.0
    # pan-tilt: the gimbal pans during the leg, whatever the turn
    pan = MissionConfig(pointing="approach", gimbal="pan_tilt", settle_s=1.5)
    assert pan.approach_hold_s(180.0, 0.0) == 2.0
    # never below 1 s (a hold-0 waypoint is flown through), also when the user sets hold_s
    assert MissionConfig(pointing="approach", gimbal="pan_tilt", settle_s=0.0).approach_hold_s(0.0, 5.0) == 1.0
    assert MissionConfig(pointing="approach", hold_s=0.0).approach_hold_s(180.0, 0.0) == 1.0
    assert MissionConfig(pointing="approach", hold_s=2.2).approach_hold_s(180.0, 0.0) == 3.0


def test_approach__refused_for_px4_and_unknown_values() -> None:
    with pytest.raises(ExportConfigError, match=r"mission.pointing = 'approach' is ArduPilot only"):
        MissionConfig(pointing="approach", firmware="px4")
    with pytest.raises(ExportConfigError, match=r"mission.pointing"):
        MissionConfig(pointing="fly")


# ------------------------------------------------------------------ the items


def test_approach__three_items_a_pose_roi_sent_when_leaving_the_previous_pose() -> None:
    plan, frame = tiny_plan(), tiny_frame()
    m = build_mission(plan, frame, APPROACH, checker=BoxChecker())
    photos, cmds = _photo_chains(m)
    assert len(photos) == len(plan["poses"]) == 5
    roi_poses = [k for k, p in enumerate(plan["poses"]) if abs(p["pitch_deg"]) <= ROI_MAX_ABS_PITCH_DEG]
    assert roi_poses == [0, 1, 2, 3]                    # pose 4 looks straight down: the stop pattern
    for n, i in enumerate(photos[:4]):
        wp = m.items[i - 1]
        assert wp.command == CMD.NAV_WAYPOINT and wp.param1 >= 1.0 and wp.param1 == math.floor(wp.param1)
        # the ROI of this pose is the last item before the NAV item that precedes the pose's waypoint
        # (it starts when the vehicle leaves there) and nothing re-points the camera in between
        k_roi = max(k for k in range(i) if cmds[k] == CMD.DO_SET_ROI_LOCATION)
        between = cmds[k_roi + 1:i - 1]
        assert all(c in (CMD.NAV_WAYPOINT, CMD.DO_CHANGE_SPEED) for c in between)
        if n > 0:
            assert k_roi == photos[n - 1] + 1           # right after the previous photo
    # the last ROI pose is followed by ROI off before the stop-pattern pose points the gimbal itself
    assert cmds[photos[3] + 1] == CMD.DO_SET_ROI_NONE
    assert cmds[photos[4] - 4:photos[4] + 2] == [16, 1000, 115, 112, 2000, 16]
    assert cmds.count(CMD.DO_SET_ROI_LOCATION) == 4 and cmds.count(CMD.DO_SET_ROI_NONE) == 1
    assert CMD.CONDITION_YAW not in cmds[:photos[3]]


def test_approach__the_stored_roi_points_along_the_flown_pose_direction() -> None:
    plan, frame = tiny_plan(), tiny_frame()
    cfg = APPROACH
    m = build_mission(plan, frame, cfg, checker=BoxChecker())
    pos, dirs, idx = mission_photos(m, frame)           # stored positions, ROI directions
    assert len(idx) == 5
    for k, pose in enumerate(plan["poses"]):
        pitch, yaw = ARDUPILOT.flown_pose_angles(pose["pitch_deg"], pose["yaw_north_deg"], cfg)
        want = frame.yaw_pitch_to_direction([yaw], [pitch])[0]
        err_deg = math.degrees(math.acos(min(1.0, float(dirs[k] @ want))))
        # ROI and waypoint are stored to 1e-7 deg (about 1 cm) and whole centimetres: at 200 m, < 0.01 deg
        assert err_deg < 0.01, (k, err_deg)
        assert np.linalg.norm(pos[k] - np.asarray(plan["path"]["local_m"][pose["path_index"]], float)) < 0.02
    rois = [it for it in m if it.command == CMD.DO_SET_ROI_LOCATION]
    wps = [m.items[i - 1] for i in idx[:4]]
    for roi, wp in zip(rois, wps):
        d = np.linalg.norm(item_local(m, frame, roi) - item_local(m, frame, wp))
        assert d == pytest.approx(ROI_DISTANCE_M, abs=0.05)


def test_approach__shorter_than_stop_and_every_leg_valid() -> None:
    plan, frame = tiny_plan(), tiny_frame()
    checker = BoxChecker()
    stop = build_mission(plan, frame, MissionConfig(pointing="stop"), checker=checker)
    appr = build_mission(plan, frame, APPROACH, checker=checker)
    assert len(appr) < len(stop)
    assert estimated_flight_time_s(appr, APPROACH, frame=frame) < estimated_flight_time_s(stop, MissionConfig(pointing="stop"),
                                                                                        frame=frame)
    rep = validate_mission(appr, frame, checker, APPROACH, [-5, -5, 0])
    assert rep.ok, rep


def test_approach__pose_less_points_shortcut_only_where_the_direct_leg_is_clear() -> None:
    plan, frame = tiny_plan(), tiny_frame()
    # path point 7 (5, -1, 6) lies between the pose points 6 (5, -2, 4) and 8 (5, 2, 6). The direct leg from
    # 6 to 8 passes (5, 0, 5), an edge of the box (x 0..10, y 0..4, z 0..5): not clear, so point 7 stays. It is
    # 1.41 m from the box with legs of 2.24 and 3 m (corner radius 1.5 m > 1.41 - 0.5), so it gets a stop (1 s
    # hold): the S-curve could round the corner into the safety distance (exporters.corners).
    m = build_mission(plan, frame, APPROACH, checker=BoxChecker())
    pt7 = [it for it in m if it.label.startswith("path point 7")]
    assert len(pt7) == 1 and pt7[0].param1 == 1.0 and "stop: the rounded corner" in pt7[0].label
    # with no structure near that corner the same point is flown past
    far = BoxChecker(boxes_min=[[0.0, 10.0, 0.0]], boxes_max=[[10.0, 14.0, 5.0]])
    m2 = build_mission(plan, frame, APPROACH, checker=far)
    assert not [it for it in m2 if it.label == "path point 7"]
    assert validate_mission(m2, frame, far, APPROACH, [-5, -5, 0]).ok
    # without a checker nothing is shortcut (the leg could not be checked)
    m3 = build_mission(plan, frame, APPROACH)
    assert [it.param1 for it in m3 if it.label == "path point 7"] == [0.0]


def test_approach__same_poses_as_stop_when_every_pose_is_near_vertical() -> None:
    plan, frame = tiny_plan(), tiny_frame()
    for pose in plan["poses"]:
        pose["pitch_deg"] = -90.0
    stop = build_mission(plan, frame, MissionConfig(pointing="stop"))
    appr = build_mission(plan, frame, APPROACH)
    assert [it.command for it in appr] == [it.command for it in stop]
    assert CMD.DO_SET_ROI_LOCATION not in [it.command for it in appr]


def test_approach__validator_refuses_an_roi_that_points_outside_the_gimbal_range() -> None:
    plan, frame = tiny_plan(), tiny_frame()
    m = build_mission(plan, frame, APPROACH, checker=BoxChecker())
    assert validate_mission(m, frame, BoxChecker(), APPROACH, [-5, -5, 0]).ok
    # pose 3 looks up at 31 deg: with the gimbal limited to 20 deg the same ROI is refused, naming the keys
    narrow = MissionConfig(pointing="approach", pitch_max_deg=20.0)
    rep = validate_mission(m, frame, BoxChecker(), narrow, [-5, -5, 0])
    rois = [i for i, it in enumerate(m) if it.command == CMD.DO_SET_ROI_LOCATION]
    bad = [(i, r) for i, r in rep.problems if "the ROI makes the camera look at pitch" in r]
    assert len(bad) == 1 and bad[0][0] == rois[3]
    assert "31" in bad[0][1] and "camera.pitch_max_deg" in bad[0][1]


def test_approach_hold__default_settle_is_one_second() -> None:
    cfg = MissionConfig(pointing="approach")
    assert cfg.settle_s == 1.0 and cfg.hover_speed_m_s == 1.5
    # no turn, or a turn the leg absorbs: the 1 s settle; a 90 deg turn with a 1 s approach:
    # 1.0 + (0.5 + 1.5 + 1.5 - 1.0) = 3.5 -> 4 whole seconds
    assert cfg.approach_hold_s(0.0, 0.0) == 1.0
    assert cfg.approach_hold_s(90.0, 30.0) == 1.0
    assert cfg.approach_hold_s(90.0, 1.0) == 4.0
    # an inspection leg at the default 1.5 m/s is not a fast arrival
    from exporters.config import FAST_ARRIVAL_M_S

    assert cfg.hover_speed_m_s <= FAST_ARRIVAL_M_S
    assert cfg.approach_hold_s(0.0, 5.0, cfg.hover_speed_m_s) == 1.0


def test_approach__a_fast_arrival_holds_longer() -> None:
    from exporters.config import FAST_ARRIVAL_EXTRA_S, FAST_ARRIVAL_M_S
    from exporters.timing import DEFAULT_TIME_MODEL as M, reachable_speed_m_s

    assert APPROACH.approach_hold_s(0.0, 5.0, FAST_ARRIVAL_M_S + 0.01) == 2.0 + FAST_ARRIVAL_EXTRA_S
    assert APPROACH.approach_hold_s(0.0, 5.0, FAST_ARRIVAL_M_S) == 2.0
    # in the tiny plan the first pose is reached from the takeoff climb top, 5.4 m away at the 3 m/s cruise
    # speed (peak ~1.6 m/s), the second 5 m further at the 2 m/s inspection speed (peak above 1.5 m/s too); the
    # third is at the second's viewpoint (no leg: no extra), a 45 deg turn there
    plan, frame = tiny_plan(), tiny_frame()
    assert reachable_speed_m_s(0.0, 0.5 * math.hypot(5.0, 3.0), 3.0, M.accel_m_s2, M.jerk_m_s3) > FAST_ARRIVAL_M_S
    m = build_mission(plan, frame, APPROACH, checker=BoxChecker())
    holds = [it.param1 for it in m if it.command == CMD.NAV_WAYPOINT and "arrive, hold" in it.label]
    turn0 = APPROACH.approach_hold_s(180.0, 0.0)            # unknown heading at the first pose: a 180 deg turn
    assert holds[0] >= 2.0 + FAST_ARRIVAL_EXTRA_S and holds[0] <= turn0 + FAST_ARRIVAL_EXTRA_S
    assert holds[1] == 2.0 + FAST_ARRIVAL_EXTRA_S              # same yaw as pose 0
    assert holds[2] == APPROACH.approach_hold_s(45.0, 0.0)


def test_approach__files_carry_the_roi_position_and_read_back() -> None:
    """The .plan gives the ROI its Altitude like a waypoint (QGC flies the key); the .waypoints reads back."""
    from exporters.qgc_plan import to_plan_dict
    from exporters.readers import read_mission_file
    import tempfile
    from pathlib import Path

    from exporters.qgc_plan import write_plan
    from exporters.qgc_wpl import write_waypoints

    plan, frame = tiny_plan(), tiny_frame()
    m = build_mission(plan, frame, APPROACH, checker=BoxChecker())
    items = to_plan_dict(m)["mission"]["items"]
    rois = [it for it in items if it["command"] == CMD.DO_SET_ROI_LOCATION]
    assert len(rois) == 4
    for it in rois:
        assert it["frame"] == 3 and it["AltitudeMode"] == 1 and it["Altitude"] == it["params"][6]
    want = [it for it in m.items if it.command == CMD.DO_SET_ROI_LOCATION]
    for name, write in (("m.waypoints", write_waypoints), ("m.plan", write_plan)):
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / name
            write(m, path)
            back = read_mission_file(path)
        assert [it.command for it in back.items] == [it.command for it in m.items], name
        got = [it for it in back.items if it.command == CMD.DO_SET_ROI_LOCATION]
        for a, b in zip(got, want):
            assert abs(a.x_lat_deg - b.x_lat_deg) < 1e-8 and abs(a.y_lon_deg - b.y_lon_deg) < 1e-8, name
            assert abs(a.z_alt_m - b.z_alt_m) < 1e-3 and a.frame == 3, name
