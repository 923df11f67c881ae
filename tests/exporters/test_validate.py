"""validate_mission, estimated_flight_time_s, min_rtl_alt_m, summary_notes."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from exporters import MissionConfig, MissionValidationError, build_mission
from exporters.mission import MissionItem
from exporters.validate import (WHOLE_MISSION, estimated_flight_time_s, min_rtl_alt_m, require_valid,
                                summary_notes, validate_mission)
from test_build import BoxChecker, tiny_frame, tiny_plan

TAKEOFF = [-5.0, -5.0, 0.0]


def _mission(**cfg):
    return build_mission(tiny_plan(), tiny_frame(), MissionConfig(**{"pointing": "stop", **cfg}), checker=BoxChecker())


def _validate(m, **cfg):
    return validate_mission(m, tiny_frame(), BoxChecker(), MissionConfig(**{"pointing": "stop", **cfg}), TAKEOFF)


def _moved(m, seq, local_xyz):
    frame = tiny_frame()
    lat, lon, amsl = frame.to_wgs84([local_xyz])[0]
    items = list(m.items)
    items[seq] = replace(items[seq], x_lat_deg=lat, y_lon_deg=lon, z_alt_m=amsl - m.home.alt_amsl_m)
    return m.with_items(items)


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_validate__built_missions_pass(firmware):
    report = _validate(_mission(firmware=firmware), firmware=firmware)
    assert report.ok and report.problems == () and str(report) == "mission OK"


def test_validate__waypoint_moved_inside_box_is_named():
    m = _mission()
    seq = next(i for i, it in enumerate(m) if it.label == "viewpoint 6 pose 3 arrive")
    report = _validate(_moved(m, seq, [5.0, 1.0, 3.0]))          # inside the 10 x 4 x 5 box
    assert not report.ok
    assert any(i == seq and "closer than the safety distance" in r for i, r in report.problems)
    nxt = next(i for i in range(seq + 1, len(m)) if m[i].command == 16)
    assert any(i == nxt for i, _ in report.problems)              # the leg away from it too
    with pytest.raises(MissionValidationError, match=rf"item {seq}: the leg to viewpoint 6 pose 3 arrive comes"):
        require_valid(report)


def test_validate__leg_into_no_fly_zone_is_named():
    m = _mission()
    seq = next(i for i, it in enumerate(m) if it.label == "return 1")
    report = _validate(_moved(m, seq, [25.0, 0.0, 6.0]))
    assert any(i == seq and "enters a no-fly zone" in r for i, r in report.problems)


def test_validate__nan_in_forbidden_param_reported():
    m = _mission()
    seq = next(i for i, it in enumerate(m) if it.command == 1000)
    items = list(m.items)
    items[seq] = replace(items[seq], param3=math.nan)
    report = _validate(m.with_items(items))
    assert report.problems == ((seq, "param3 of command 1000 is NaN; ardupilot allows NaN only in param4 of "
                                     "NAV_WAYPOINT / NAV_LAND / NAV_TAKEOFF"),)
    items[seq] = replace(m.items[seq])
    items[2] = replace(items[2], param4=math.nan)                   # WP p4 NaN is allowed
    assert _validate(m.with_items(items)).ok


def test_validate__over_capacity_reported():
    m = _mission()
    report = _validate(m, max_items=30)
    assert [(i, r.split(" exceed")[0]) for i, r in report.problems] == [(29, "item 29 and later")]
    px4 = _mission(firmware="px4")
    assert not _validate(px4.with_items(px4.items * 20), firmware="px4").ok


def test_validate__start_and_end_must_be_at_takeoff():
    m = _mission()
    no_takeoff = m.with_items(m.items[1:])
    assert any("must start with NAV_TAKEOFF" in r for _, r in _validate(no_takeoff).problems)
    moved_land = _moved(m, len(m) - 1, [-3.0, -5.0, 0.0])
    assert any(i == len(m) - 1 and "the landing is 2.00 m from the takeoff point" in r
               for i, r in _validate(moved_land).problems)
    moved_takeoff = _moved(m, 0, [-5.0, -4.0, 3.0])
    assert any(i == 0 and "the takeoff is 1.00 m from" in r for i, r in _validate(moved_takeoff).problems)
    rtl = m.with_items(m.items + (MissionItem(command=20, frame=2, label="rtl"),))
    problems = _validate(rtl).problems
    assert any(i == len(m) and "RTL" in r for i, r in problems)
    assert any("must end with NAV_LAND" in r for _, r in problems)
    far_home = replace(m, home=replace(m.home, lat_deg=m.home.lat_deg + 1e-4))
    assert any(i == WHOLE_MISSION and "planned home is" in r for i, r in _validate(far_home).problems)


def test_validate__pitch_height_frame_and_range_problems():
    m = _mission()
    seq = next(i for i, it in enumerate(m) if it.command == 1000 and it.param1 > 20)
    assert m[seq].param1 == 31.0                                   # 30.96 written as a whole degree
    assert any(i == seq and "gimbal pitch 31 deg is outside" in r
               for i, r in _validate(m, pitch_max_deg=20.0).problems)
    low = _moved(m, 2, [-4.0, -4.4, 1.0])
    assert any(i == 2 and "below mission.min_height_m = 2.0" in r for i, r in _validate(low).problems)
    items = list(m.items)
    items[1] = replace(items[1], frame=3)                           # DO_CHANGE_SPEED not in frame 2
    items[2] = replace(items[2], x_lat_deg=95.0)
    problems = _validate(m.with_items(items)).problems
    assert (1, "command 178 in frame 3: ardupilot needs frame 2") in problems
    assert (2, "latitude 95.0 is outside [-90, 90]") in problems
    px4_yaw = _mission(firmware="px4").with_items([MissionItem(command=115, frame=2)] + list(_mission(firmware="px4")))
    assert any(i == 0 and "command 115 is not accepted" in r for i, r in _validate(px4_yaw, firmware="px4").problems)


def test_flight_time__hand_checked_simple_mission():
    frame = tiny_frame()
    m = _mission()
    t = estimated_flight_time_s(m, MissionConfig(pointing="stop"), frame=frame)
    holds = sum(it.param1 for it in m if it.command == 16)
    assert t > holds + 3.0 / 2.5 + 6.0 / 1.5
    assert estimated_flight_time_s(m, MissionConfig(pointing="stop")) == pytest.approx(t, rel=1e-4)   # default frame at home
    # takeoff 3 m, one 10 m leg at 2 m/s, land 3 m, with the calibrated model's defaults (exporters.timing):
    # takeoff: 5 s spool-up + 2 sqrt(3 / 1) (1 m/s^2 never reaches 2.5 m/s within 3 m);
    # 10 m at 2 m/s, jerk 1: each ramp 2 sqrt(2) s over 2 sqrt(2) m, cruise (10 - 4 sqrt(2)) / 2, + 0.7 s stop;
    # land: the same 10 m back level, then 3 m at 0.5 m/s + 0.5 s touchdown
    lat, lon, amsl = frame.to_wgs84([[5.0, -5.0, 3.0]])[0]
    simple = m.with_items([m[0], MissionItem(command=178, frame=2, param1=1, param2=2.0, param3=-1),
                           MissionItem(command=16, frame=3, x_lat_deg=lat, y_lon_deg=lon,
                                       z_alt_m=amsl - m.home.alt_amsl_m), m[-1]])
    leg = 4 * math.sqrt(2.0) + (10.0 - 4 * math.sqrt(2.0)) / 2.0 + 0.7
    expected = (5.0 + 2 * math.sqrt(3.0)) + leg + leg + 3.0 / 0.5 + 0.5
    assert estimated_flight_time_s(simple, MissionConfig(pointing="stop"), frame=frame) == pytest.approx(expected, abs=0.01)


def test_min_rtl_alt_and_summary_notes():
    assert min_rtl_alt_m(5.0, TAKEOFF) == 7.0
    assert min_rtl_alt_m(25.04, [0, 0, 1.0], margin_m=0.5) == 24.6
    notes = summary_notes(MissionConfig(pointing="stop"), max_pitch_deg=30.96, rtl_alt_m=7.0)
    assert any("MNT1_PITCH_MAX must be >= 31" in n for n in notes)
    assert any("MNT1_PITCH_MIN must be <= -90" in n for n in notes)
    assert any("IMAGE_START_CAPTURE" in n for n in notes)
    assert any("RTL_ALT must be >= 700 cm" in n for n in notes)
    assert any("NOT flown" in n for n in summary_notes(MissionConfig(pointing="stop", firmware="px4")))


# --- what is written is what was checked -----------------------------------------------------

def _hand_mission(point_local, *, firmware="ardupilot"):
    """takeoff (climb to 6 m) -> WP at ``point_local`` (hold 1 s) -> WP back over the takeoff point -> land."""
    from exporters.mission import Mission

    frame = tiny_frame()
    home_lat, home_lon, home_amsl = frame.to_wgs84([TAKEOFF])[0]
    lat, lon, amsl = frame.to_wgs84([point_local])[0]
    top = frame.to_wgs84([[TAKEOFF[0], TAKEOFF[1], 6.0]])[0]
    rel = amsl - home_amsl
    # make the WRITTEN point (float64, read back through the frame) sit at or just beyond the plan point
    while frame.from_wgs84([[lat, lon, home_amsl + rel]])[0][2] < point_local[2]:
        rel += 1e-9
    from exporters.mission import HomePosition
    items = (
        MissionItem(command=22, frame=3, x_lat_deg=home_lat, y_lon_deg=home_lon, z_alt_m=top[2] - home_amsl,
                    label="takeoff"),
        MissionItem(command=16, frame=3, x_lat_deg=lat, y_lon_deg=lon, z_alt_m=rel, param1=1.0, label="the point"),
        MissionItem(command=16, frame=3, x_lat_deg=top[0], y_lon_deg=top[1], z_alt_m=top[2] - home_amsl,
                    label="back"),
        MissionItem(command=21, frame=3, x_lat_deg=home_lat, y_lon_deg=home_lon, z_alt_m=0.0, label="land"),
    )
    return Mission(home=HomePosition(lat_deg=home_lat, lon_deg=home_lon, alt_amsl_m=home_amsl), items=items,
                   firmware=firmware)


def _written_and_stored_local(m, seq):
    """The item's local position as written and as ArduPilot stores it, computed here by hand:
    lat/lon rounded to 1e-7 deg, altitude int32(float32(z) * 100.0f) cm."""
    it, frame = m[seq], tiny_frame()
    written = frame.from_wgs84([[it.x_lat_deg, it.y_lon_deg, m.home.alt_amsl_m + it.z_alt_m]])[0]
    cm = int(np.float32(it.z_alt_m) * np.float32(100.0))
    stored = frame.from_wgs84([[round(it.x_lat_deg * 1e7) / 1e7, round(it.y_lon_deg * 1e7) / 1e7,
                                m.home.alt_amsl_m + cm / 100.0]])[0]
    return written, stored


def test_validate__point_exactly_at_the_safety_distance_fails_once_stored_lower():
    m = _hand_mission([5.0, 2.0, 5.5])                       # 0.5 m above the box top (z = 5)
    written, stored = _written_and_stored_local(m, 1)
    checker = BoxChecker()
    clear_written = float(checker.segment_clearance_m(written[None], written[None])[0])
    assert 0.5 <= clear_written < 0.5 + 1e-6                 # exactly the safety distance in float64
    assert stored[2] < written[2] - 0.005                   # truncation to cm stores it lower
    report = _validate(m)
    assert not report.ok
    assert [(i, r) for i, r in report.problems if i == 1] == [
        (1, f"the leg to the point comes {float(checker.segment_clearance_m(stored[None], stored[None])[0]):.3f} m "
            "from the structure (at the positions the vehicle stores), closer than the safety distance 0.5 m")]
    from exporters.raw import ROUNDING_MARGIN_M
    assert _validate(_hand_mission([5.0, 2.0, 5.5 + ROUNDING_MARGIN_M])).ok


def test_validate__point_exactly_at_the_safety_distance_fails_once_latlon_rounded_closer():
    from exporters.raw import ROUNDING_MARGIN_M

    checker = BoxChecker()
    closer = None
    for x in np.linspace(2.0, 8.0, 61):                     # a side-face point whose lat/lon round toward the face
        m = _hand_mission([float(x), -0.5, 2.5])            # 0.5 m from the face y = 0
        written, stored = _written_and_stored_local(m, 1)
        if stored[1] > written[1] + 1e-4:
            closer = (m, written, stored)
            break
    assert closer is not None
    m, written, stored = closer
    assert 0.5 - 1e-9 <= float(checker.segment_clearance_m(written[None], written[None])[0])
    assert float(checker.segment_clearance_m(stored[None], stored[None])[0]) < 0.4999
    report = _validate(m)
    assert any(i == 1 and "closer than the safety distance 0.5 m" in r for i, r in report.problems), report
    assert _validate(_hand_mission([float(written[0]), -0.5 - ROUNDING_MARGIN_M, 2.5])).ok


def test_validate__px4_altitude_is_not_truncated():
    m = _hand_mission([5.0, 2.0, 5.5], firmware="px4")
    # PX4 keeps the float32 altitude: at most a few micrometres off, still a (tiny) shortfall or not,
    # but never the centimetre ArduPilot loses
    report = validate_mission(m, tiny_frame(), BoxChecker(), MissionConfig(pointing="stop", firmware="px4"), TAKEOFF)
    shortfalls = [r for i, r in report.problems if i == 1]
    assert all("0.49999" in r for r in shortfalls), shortfalls


def test_validate__gimbal_pitch_checked_as_ardupilot_stores_it():
    m = _mission()
    seq = next(i for i, it in enumerate(m) if it.command == 1000)
    items = list(m.items)
    items[seq] = replace(items[seq], param1=-10.6)          # stored as -10 (toward zero)
    bad = m.with_items(items)
    problems = _validate(bad, pitch_min_deg=-90.0, pitch_max_deg=-10.5).problems
    assert (seq, "gimbal pitch -10.6 deg is stored by ardupilot as -10 deg (whole degrees, truncated toward "
                 "zero), outside the gimbal range [-90, -10.5] deg (camera.pitch_min_deg / camera.pitch_max_deg): "
                 "write a whole degree") in problems


def test_summary_notes__name_the_capacity_and_brd_sd_mission():
    notes = summary_notes(MissionConfig(pointing="stop"))
    storage = [n for n in notes if n.startswith("mission storage")]
    assert len(storage) == 1
    assert "650 rows (649 mission items + home)" in storage[0] and "BRD_SD_MISSION" in storage[0]
    assert "mission.max_items" in storage[0]
    big = [n for n in summary_notes(MissionConfig(pointing="stop", max_items=5000)) if n.startswith("mission storage")][0]
    assert "mission.max_items = 5000 rows" in big and "BRD_SD_MISSION" in big and "stores 5000 rows" in big
    assert any("whole degrees" in n for n in notes)


def test_validate__a_leg_through_the_structure_is_refused_whatever_the_safety_distance():
    m = _mission()
    seq = next(k for k, it in enumerate(m) if it.command == 16 and "path point" in it.label)
    moved = _moved(m, seq, (5.0, 2.0, 2.5))            # inside the 10 x 4 x 5 m box
    for safety in (0.5, 0.0):
        rep = validate_mission(moved, tiny_frame(), BoxChecker(safety_distance_m=safety), MissionConfig(pointing="stop"), TAKEOFF)
        assert any(i == seq and "touches or passes through the structure" in r for i, r in rep.problems), rep
    assert validate_mission(m, tiny_frame(), BoxChecker(safety_distance_m=0.0), MissionConfig(pointing="stop"), TAKEOFF).ok
