"""The flight-time model: hand-worked profiles, the item bookkeeping, and the SITL calibration."""

from __future__ import annotations

from paths import DATA

import math
from pathlib import Path

import numpy as np
import pytest

from exporters import MissionConfig
from exporters.readers import read_mission_file
from exporters.timing import (DEFAULT_TIME_MODEL, FlightTimeModel, estimated_flight_time_s, item_times_s,
                              landing_time_s, leg_time_s, polyline_time_s, reachable_speed_m_s, sitl_residuals,
                              takeoff_time_s)

SITL = DATA / "sitl"


def test_leg_time__trapezoid_by_hand():
    # no jerk limit: 1 m from rest to rest at a = 2.5 never reaches 2 m/s: t = 2 sqrt(d / a)
    assert leg_time_s(1.0, 2.0, 2.5) == pytest.approx(2 * math.sqrt(1 / 2.5), rel=1e-9)
    # 50 m at 3 m/s: d / v + v / a
    assert leg_time_s(50.0, 3.0, 2.5) == pytest.approx(50 / 3 + 3 / 2.5, rel=1e-9)
    # flying through: 10 m at constant 3 m/s
    assert leg_time_s(10.0, 3.0, 2.5, 3.0, 3.0) == pytest.approx(10 / 3, rel=1e-9)


def test_leg_time__jerk_limited_by_hand():
    # pure-jerk rest-to-rest (no constant-acceleration phase): d = 2 J tau^3, t = 4 tau
    d, j = 1.0, 1.0
    tau = (d / (2 * j)) ** (1 / 3)
    assert leg_time_s(d, 3.0, 100.0, jerk_m_s3=j) == pytest.approx(4 * tau, rel=1e-6)
    # long leg, cruise reached: each ramp 0 -> 3 m/s with a = 2.5, J = 1 takes 2 sqrt(3 / 1) = 3.46 s
    # (3 < a^2 / J = 6.25: no constant-acceleration phase) and covers 1.5 m/s x 3.46 s
    ramp_t, ramp_d = 2 * math.sqrt(3.0), 1.5 * 2 * math.sqrt(3.0)
    assert leg_time_s(100.0, 3.0, 2.5, jerk_m_s3=1.0) == pytest.approx(2 * ramp_t + (100 - 2 * ramp_d) / 3, rel=1e-6)
    # the reachable speed inverts the ramp distance
    v = reachable_speed_m_s(0.0, ramp_d, 5.0, 2.5, 1.0)
    assert v == pytest.approx(3.0, rel=1e-6)


def test_takeoff_and_landing_by_hand():
    m = FlightTimeModel()
    # 5 m climb with 1 m/s^2 never reaches 2.5 m/s (that needs 6.25 m): 2 sqrt(5 / 1), plus the spool-up
    assert takeoff_time_s(5.0, m) == pytest.approx(m.takeoff_overhead_s + 2 * math.sqrt(5.0))
    # 20 m: 20 / 2.5 + 2.5 / 1 = 10.5 s
    assert takeoff_time_s(20.0, m) == pytest.approx(m.takeoff_overhead_s + 10.5)
    # 15 m descent: 5 m at WPNAV_SPEED_DN 1.5, the last 10 m at LAND_SPEED 0.5, then touchdown
    assert landing_time_s(15.0, m) == pytest.approx(5 / 1.5 + 10 / 0.5 + m.land_overhead_s)


def test_polyline_time__one_stop_per_corner():
    m = DEFAULT_TIME_MODEL
    pts = np.array([[0, 0, 5], [20, 0, 5], [20, 20, 5]], float)
    one = leg_time_s(20.0, 3.0, m.accel_m_s2, jerk_m_s3=m.jerk_m_s3) + m.stop_overhead_s
    assert polyline_time_s(pts, 3.0, hold_s=1.0) == pytest.approx(2 * one + 1.0)


def test_item_times__sum_is_the_estimate_and_do_items_carry_nothing():
    from test_build import tiny_frame, tiny_plan
    from exporters import build_mission
    from exporters.profiles import NAV_COMMANDS

    cfg = MissionConfig(pointing="stop")
    m = build_mission(tiny_plan(), tiny_frame(), cfg)
    t = item_times_s(m, cfg)
    assert t.sum() == pytest.approx(estimated_flight_time_s(m, cfg))
    for it, ti in zip(m, t[:-1]):
        if it.command not in NAV_COMMANDS:
            assert ti == 0.0
    # a hold adds exactly its seconds when the chain is shorter
    holds = [(k, it) for k, it in enumerate(m) if it.command == 16 and it.param1 > 0]
    assert all(t[k] >= it.param1 for k, it in holds)


@pytest.fixture(scope="module")
def sitl_missions():  # type: ignore[no-untyped-def]
    return (read_mission_file(SITL / "bridge_grid_transits_part1of2.waypoints"),
            read_mission_file(SITL / "bridge_grid_transits_part2of2.waypoints"))


def test_calibration__within_10_percent_of_every_sitl_figure(sitl_missions):  # type: ignore[no-untyped-def]
    res = sitl_residuals(*sitl_missions, MissionConfig(pointing="stop"))
    assert set(res) == {"transit_to_first_photo", "last_photo_to_landing", "flight_1", "flight_2"}
    for name, r in res.items():
        assert abs(r["relative_error"]) <= 0.10, (name, r)
    # whole flights are what the battery split relies on: within 5 %
    assert abs(res["flight_1"]["relative_error"]) <= 0.05 and abs(res["flight_2"]["relative_error"]) <= 0.05


def test_calibration__the_old_trapezoid_model_missed_by_a_third(sitl_missions):  # type: ignore[no-untyped-def]
    # no jerk limit and no overheads: what the first estimate assumed (24.3 min against 33.1 min flown)
    naive = FlightTimeModel(jerk_m_s3=math.inf, stop_overhead_s=0.0, pass_overhead_s=0.0, takeoff_overhead_s=0.0,
                            land_overhead_s=0.0)
    res = sitl_residuals(*sitl_missions, MissionConfig(pointing="stop"), model=naive)
    assert res["flight_1"]["relative_error"] < -0.15
