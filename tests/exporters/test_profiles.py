"""Firmware profiles: capacity, gimbal angles as the firmware stores them, the turn-sized settle.

Expected values are worked by hand from the measurements in
research/ardupilot_sitl.md (section 6): ArduPilot stores DO_GIMBAL_MANAGER_PITCHYAW
pitch / yaw as whole degrees truncated toward zero, holds 650 rows including home,
and ends CONDITION_YAW within 2 deg of its target.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from exporters import ExportError, MissionConfig
from exporters.profiles import ARDUPILOT, CMD, PX4, get_profile

POS = dict(lat_deg=40.0718, lon_deg=-88.2244, alt_m=5.0, frame=3)


def _pose(profile, pitch, yaw, cfg=MissionConfig(pointing="stop"), hold_s=6.0, **kw):
    return profile.pose_items(**POS, pitch_deg=pitch, yaw_north_deg=yaw, hold_s=hold_s, cfg=cfg, label="pose 7", **kw)


# --- capacity -------------------------------------------------------------------------------

def test_capacity__ardupilot_650_rows_including_home_px4_500():
    assert (ARDUPILOT.capacity_items, ARDUPILOT.home_item) == (650, True)
    assert ARDUPILOT.max_mission_items() == 649                      # + the home row = 650
    assert ARDUPILOT.max_mission_items(MissionConfig(pointing="stop", max_items=2000)) == 1999
    assert (PX4.capacity_items, PX4.max_mission_items()) == (500, 500)


# --- flown angles ---------------------------------------------------------------------------

@pytest.mark.parametrize(("pitch", "yaw", "flown"), [
    (-1.1048, 103.3804, (-1.0, 103.0)),        # the measured read-backs: stored == sent once whole
    (-0.855, -0.855, (-1.0, 359.0)),           # nearest, not toward zero; yaw wrapped to [0, 360)
    (-0.4, 359.6, (0.0, 0.0)),                 # 359.6 rounds to 360 = north
    (44.5, 179.5, (45.0, 180.0)),              # halves round up
    (-89.6, 720.2, (-90.0, 0.0)),
    (0.0, -180.0, (0.0, 180.0)),
])
def test_flown_pose_angles__ardupilot_whole_degrees_nearest(pitch, yaw, flown):
    got = ARDUPILOT.flown_pose_angles(pitch, yaw, MissionConfig(pointing="stop"))
    assert got == flown and all(isinstance(v, float) for v in got)
    assert all(math.copysign(1.0, v) == 1.0 for v in got if v == 0.0)   # no -0 in the files


def test_flown_pose_angles__never_rounds_a_pitch_out_of_the_gimbal_range():
    cfg = MissionConfig(pointing="stop", pitch_min_deg=-89.7, pitch_max_deg=30.5)
    pitch, yaw = ARDUPILOT.flown_pose_angles(np.array([30.5, 30.4, -89.7, -89.4, 0.2]), np.zeros(5), cfg)
    np.testing.assert_array_equal(pitch, [30.0, 30.0, -89.0, -89.0, 0.0])    # 31 and -90 are outside
    assert pitch.dtype == np.float64 and yaw.shape == (5,)
    with pytest.raises(ExportError, match=r"the gimbal range \[10.2, 10.8\] deg \(camera.pitch_min_deg / camera.pitch_max_deg\) holds no whole degree"):
        ARDUPILOT.flown_pose_angles(10.5, 0.0, MissionConfig(pointing="stop", pitch_min_deg=10.2, pitch_max_deg=10.8))
    with pytest.raises(ExportError, match=r"gimbal pitch 31 deg is outside the gimbal range \[-89.7, 30.5\]"):
        ARDUPILOT.flown_pose_angles([0.0, 31.0], 0.0, cfg)
    with pytest.raises(ExportError, match="must be finite"):
        ARDUPILOT.flown_pose_angles(0.0, math.nan, cfg)


def test_flown_pose_angles__vectorised_equals_scalar_and_px4_unchanged():
    rng = np.random.default_rng(4)
    pitch, yaw = rng.uniform(-90, 90, 200), rng.uniform(-720, 720, 200)
    for prof in (ARDUPILOT, PX4):
        vp, vy = prof.flown_pose_angles(pitch, yaw, MissionConfig(pointing="stop"))
        sp = [prof.flown_pose_angles(float(p), float(y), MissionConfig(pointing="stop")) for p, y in zip(pitch, yaw)]
        np.testing.assert_array_equal(vp, [s[0] for s in sp])
        np.testing.assert_array_equal(vy, [s[1] for s in sp])
        assert np.all((vy >= 0) & (vy < 360))
    ap, ay = ARDUPILOT.flown_pose_angles(pitch, yaw, MissionConfig(pointing="stop"))
    assert np.all(np.abs(ap - pitch) <= 0.5) and np.all(ap == np.round(ap)) and np.all(ay == np.round(ay))
    pp, py = PX4.flown_pose_angles(pitch, yaw, MissionConfig(pointing="stop"))
    np.testing.assert_array_equal(pp, pitch)
    np.testing.assert_allclose(py, np.mod(yaw, 360.0), atol=0)


def test_pose_items__write_the_flown_angles_and_gimbal_yaw_equals_vehicle_yaw():
    for pitch, yaw in [(-1.1048, 103.3804), (-0.855, -0.855), (30.49, 200.7), (12.0, 359.7)]:
        items = _pose(ARDUPILOT, pitch, yaw)
        assert [it.command for it in items] == [16, 1000, 115, 112, 2000, 16]
        gimbal, cond_yaw = items[1], items[2]
        want = ARDUPILOT.flown_pose_angles(pitch, yaw, MissionConfig(pointing="stop"))
        assert (gimbal.param1, cond_yaw.param1) == want
        assert gimbal.param2 == (want[1] + 180.0) % 360.0 - 180.0 and gimbal.param2 % 360.0 == cond_yaw.param1
        # what ArduPilot stores (int8 / int16, truncated toward zero) is what was sent
        assert float(int(np.float32(gimbal.param1))) == gimbal.param1
        assert float(int(np.float32(gimbal.param2))) == gimbal.param2
    px4 = _pose(PX4, -1.1048, 103.3804)
    assert [it.command for it in px4] == [16, 1000, 16, 2000]
    assert px4[1].param1 == -1.1048 and px4[1].param2 == pytest.approx(103.3804, abs=1e-9)
    assert px4[0].param4 == pytest.approx(103.3804, abs=1e-9)      # PX4 stores floats: as planned
    with pytest.raises(ExportError, match=r"pose 7: gimbal pitch 25 deg is outside the gimbal range \[-90, 20\]"):
        _pose(ARDUPILOT, 25.0, 0.0, cfg=MissionConfig(pointing="stop", pitch_max_deg=20.0))


# --- settle sized from the turn (hand-worked at settle_s = 1.5 s, the default before issue 15) ---------

@pytest.mark.parametrize(("turn", "settle", "hold"), [
    # settle = 1.5 + turn / 60 rounded up to 0.1 s; hold = ceil(0.5 + turn / 60 + settle + 1)
    (0.0, 1.5, 3.0),
    (10.0, 1.7, 4.0),          # 1.5 + 0.167 -> 1.7; 0.5 + 0.167 + 1.7 + 1 = 3.37 -> 4
    (58.0, 2.5, 5.0),          # 1.5 + 0.967 -> 2.5; 0.5 + 0.967 + 2.5 + 1 = 4.97 -> 5
    (74.0, 2.8, 6.0),          # the measured worst turns: 2.8 s instead of 1.5 s
    (90.0, 3.0, 6.0),
    (-270.0, 3.0, 6.0),        # shortest turn is 90 deg
    (180.0, 4.5, 9.0),
])
def test_settle_for_turn__tilt_only_grows_with_the_turn(turn, settle, hold):
    cfg = MissionConfig(pointing="stop", settle_s=1.5)                       # gimbal = "tilt"
    assert cfg.settle_for_turn_s(turn) == settle
    assert cfg.hold_for_turn_s(turn) == hold
    t = abs((turn + 180.0) % 360.0 - 180.0)
    assert hold >= 0.5 + t / 60.0 + settle + 1.0          # the hold covers turn + settle + margin


def test_settle_for_turn__pan_tilt_and_factor_zero_keep_the_plain_settle():
    pan = MissionConfig(pointing="stop", settle_s=1.5, gimbal="pan_tilt")
    assert [pan.settle_for_turn_s(t) for t in (0.0, 74.0, 180.0)] == [1.5, 1.5, 1.5]
    assert pan.hold_for_turn_s(90.0) == 5.0                  # 0.5 + 1.5 + 1.5 + 1 = 4.5 -> 5
    flat = MissionConfig(pointing="stop", settle_s=1.5, turn_settle_factor=0.0)
    assert flat.settle_for_turn_s(180.0) == 1.5
    double = MissionConfig(pointing="stop", settle_s=1.5, turn_settle_factor=2.0, yaw_rate_deg_s=30.0)
    assert double.settle_for_turn_s(45.0) == 4.5            # 1.5 + 2 * 45 / 30
    with pytest.raises(ExportError, match="heading change nan deg must be a finite number"):
        MissionConfig(pointing="stop", settle_s=1.5).settle_for_turn_s(math.nan)
    from exporters.errors import ExportConfigError
    with pytest.raises(ExportConfigError, match=r"mission.turn_settle_factor = -1 is out of range"):
        MissionConfig(pointing="stop", settle_s=1.5, turn_settle_factor=-1)


def test_pose_items__settle_from_the_turn_and_always_inside_the_hold():
    cfg = MissionConfig(pointing="stop", settle_s=1.5)
    for turn in (0.0, 10.0, 30.0, 58.0, 74.0, 120.0, 180.0):
        hold = cfg.hold_for_turn_s(turn)
        exact = _pose(ARDUPILOT, -10.0, 0.0, cfg=cfg, hold_s=hold, heading_change_deg=turn)
        assert exact[3].command == CMD.CONDITION_DELAY and exact[3].param1 == cfg.settle_for_turn_s(turn)
        assert exact[-1].param1 == hold
        # without the turn: the largest turn the hold covers, so never shorter and still inside the hold
        inferred = _pose(ARDUPILOT, -10.0, 0.0, cfg=cfg, hold_s=hold)[3].param1
        assert cfg.settle_for_turn_s(turn) <= inferred
        assert 0.5 + turn / 60.0 + inferred + 1.0 <= hold
    fixed = MissionConfig(pointing="stop", settle_s=1.5, hold_s=6.0)
    assert _pose(ARDUPILOT, 0.0, 0.0, cfg=fixed, hold_s=6.0)[3].param1 == 1.5
    assert _pose(ARDUPILOT, 0.0, 0.0, cfg=fixed, hold_s=6.0, heading_change_deg=90.0)[3].param1 == 3.0


def test_get_profile__unknown_firmware_named():
    assert get_profile("ArduPilot") is ARDUPILOT
    with pytest.raises(ExportError, match="unknown firmware 'inav'; valid: ardupilot, px4"):
        get_profile("inav")
