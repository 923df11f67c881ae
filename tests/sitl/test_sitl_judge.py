"""The SITL checker's judgement without a simulator: camera axis, photo matching, a whole judged flight.

benchmarks/_sitl.py computes the camera direction as the x axis of R(vehicle roll, pitch, yaw) x
R(gimbal quaternion) in NED (research/ardupilot_sitl.md section 2) and matches CAMERA_FEEDBACK to
the photo items; these are checked here on hand-worked cases, and :func:`judge` on a synthetic
flight that took every photo exactly where and how the mission says.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from sitl_module import load_sitl


sitl = load_sitl()


def _q_pitch(deg: float) -> tuple[float, float, float, float]:
    h = math.radians(deg) / 2
    return (math.cos(h), 0.0, math.sin(h), 0.0)


def _q_yaw_pitch(yaw_deg: float, pitch_deg: float) -> tuple[float, float, float, float]:
    y, p = math.radians(yaw_deg) / 2, math.radians(pitch_deg) / 2
    # q = q_yaw * q_pitch (yaw about z, then pitch about the yawed y)
    return (math.cos(y) * math.cos(p), -math.sin(y) * math.sin(p), math.cos(y) * math.sin(p),
            math.sin(y) * math.cos(p))


def test_camera_axes_ned__hand_worked() -> None:
    c30, s30 = math.cos(math.radians(30)), math.sin(math.radians(30))
    # facing east, gimbal pitched up 30 deg: east and up (NED z negative)
    got = sitl.camera_axes_ned([0.0], [0.0], [90.0], [_q_pitch(30.0)])[0]
    assert np.allclose(got, [0.0, c30, -s30], atol=1e-12)
    # nose 10 deg down, the servo gimbal compensates with +10 (body-relative): level, north
    got = sitl.camera_axes_ned([0.0], [-10.0], [0.0], [_q_pitch(10.0)])[0]
    assert np.allclose(got, [1.0, 0.0, 0.0], atol=1e-12)
    # facing north, pan gimbal 120 deg right, pitched down 45: south-east-ish, down
    got = sitl.camera_axes_ned([0.0], [0.0], [0.0], [_q_yaw_pitch(120.0, -45.0)])[0]
    h = math.cos(math.radians(45))
    assert np.allclose(got, [h * math.cos(math.radians(120)), h * math.sin(math.radians(120)), h], atol=1e-12)
    # a roll does not move an axis along the body x
    got = sitl.camera_axes_ned([25.0], [0.0], [200.0], [(1.0, 0.0, 0.0, 0.0)])[0]
    assert np.allclose(got, [math.cos(math.radians(200)), math.sin(math.radians(200)), 0.0], atol=1e-12)


def _photo(t: float) -> Any:
    return sitl.Photo(t_s=t, img_idx=0, lat_deg=0.0, lon_deg=0.0, alt_rel_m=0.0, roll_deg=0.0, pitch_deg=0.0,
                      yaw_deg=0.0, gimbal_q=(1.0, 0.0, 0.0, 0.0), gimbal_age_s=0.0, speed_m_s=0.0, speed_age_s=0.0)


def test_match_photos__order_texts_and_a_missing_photo() -> None:
    f = sitl.FlightLog(photos=[_photo(10.0), _photo(20.0), _photo(30.0)])
    assert sitl.match_photos(f, [5, 9, 13]) == ([0, 1, 2], "order")
    f.texts = [(10.0, 6, "Mission: 5 ImageStartCapture"), (20.0, 6, "Mission: 9 ImageStartCapture"),
               (30.05, 6, "Mission: 13 ImageStartCapture")]
    assert sitl.match_photos(f, [5, 9, 13]) == ([0, 1, 2], "order, texts agree")
    # item 9's photo skipped: three feedbacks for four items, the texts place them
    f.texts.append((40.0, 6, "Mission: 17 ImageStartCapture"))
    f.photos = [_photo(10.0), _photo(30.0), _photo(40.0)]
    f.texts = [t for t in f.texts if "9 " not in t[2]]
    assert sitl.match_photos(f, [5, 9, 13, 17]) == ([0, None, 1, 2], "texts")
    # no texts and one short: by order, the last one missing
    f.texts = []
    assert sitl.match_photos(f, [5, 9, 13, 17]) == ([0, 1, 2, None], "order (counts differ)")


@pytest.mark.parametrize("gimbal", ["tilt", "pan_tilt"])
def test_extra_parm_text__servo_mount_and_camera(gimbal: str) -> None:
    p = dict(line.split() for line in sitl.extra_parm_text(gimbal).splitlines())
    assert p["MNT1_PITCH_MIN"] == "-90" and p["MNT1_PITCH_MAX"] == "90" and p["CAM1_TYPE"] == "1"
    assert p["SERVO7_FUNCTION"] == ("6" if gimbal == "pan_tilt" else "0")
    with pytest.raises(ValueError, match="gimbal must be one of"):
        sitl.extra_parm_text("pan")  # type: ignore[arg-type]


def test_judge__a_flight_that_took_every_photo_as_planned() -> None:
    from exporters import HomePosition, Mission, MissionConfig, MissionItem
    from exporters.profiles import CMD, FRAME
    from geo import GeoAnchor, LocalFrame

    frame = LocalFrame.from_anchor(GeoAnchor(lat_deg=40.0718, lon_deg=-88.2244, alt_amsl_m=230.0, heading_deg=90.0))
    home = np.round(frame.to_wgs84([[0.0, 0.0, 0.0]])[0], 7)       # on the 1e-7 deg grid the vehicle stores
    vp = np.round(frame.to_wgs84([[3.0, 4.0, 5.0]])[0], 7)
    items = [MissionItem(command=CMD.NAV_TAKEOFF, frame=FRAME.GLOBAL_RELATIVE_ALT, x_lat_deg=home[0],
                         y_lon_deg=home[1], z_alt_m=5.0),
             MissionItem(command=CMD.NAV_WAYPOINT, frame=FRAME.GLOBAL_RELATIVE_ALT, x_lat_deg=vp[0], y_lon_deg=vp[1],
                         z_alt_m=5.0),
             MissionItem(command=CMD.DO_GIMBAL_MANAGER_PITCHYAW, frame=FRAME.MISSION, param1=20.0, param2=-90.0,
                         x_lat_deg=16.0),
             MissionItem(command=CMD.IMAGE_START_CAPTURE, frame=FRAME.MISSION, param3=1.0),
             MissionItem(command=CMD.NAV_LAND, frame=FRAME.GLOBAL_RELATIVE_ALT, x_lat_deg=home[0], y_lon_deg=home[1],
                         z_alt_m=0.0)]
    mission = Mission(home=HomePosition(lat_deg=home[0], lon_deg=home[1], alt_amsl_m=home[2]), items=tuple(items))
    # tilt-only: the vehicle faces west (270), the gimbal pitches up 20
    ph = sitl.Photo(t_s=50.0, img_idx=1, lat_deg=vp[0], lon_deg=vp[1], alt_rel_m=5.0, roll_deg=0.0, pitch_deg=0.0,
                    yaw_deg=270.0, gimbal_q=_q_pitch(20.0), gimbal_age_s=0.0, speed_m_s=0.03, speed_age_s=0.0)
    f = sitl.FlightLog(photos=[ph], texts=[(50.0, 6, "Mission: 4 ImageStartCapture")], armed_t_s=10.0,
                       airborne_t_s=12.0, disarm_t_s=110.0, landed=(home[0], home[1], 0.0))
    r = sitl.judge(f, mission, frame, MissionConfig(), estimate_s=100.0)
    assert (r["photos"], r["expected"], r["missing_items"], r["extra_photos"]) == (1, 1, [], [])
    assert r["matched_by"] == "order, texts agree"
    assert r["pos_err_max_m"] < 1e-6 and r["axis_err_max_deg"] < 1e-6 and r["landing_m"] < 1e-6
    assert r["flown_s"] == 100.0 and r["time_ratio"] == 1.0 and r["ok"]
    # the same photo with the vehicle facing north instead: a 90 deg yaw error, an axis error of
    # acos(cos^2(20) cos(90) + sin^2(20))
    ph.yaw_deg = 0.0
    r = sitl.judge(f, mission, frame, MissionConfig(), estimate_s=100.0)
    want = math.degrees(math.acos(math.sin(math.radians(20)) ** 2))
    assert r["axis_err_max_deg"] == pytest.approx(want, abs=1e-6)
