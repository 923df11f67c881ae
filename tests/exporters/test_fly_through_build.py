"""mission.capture = 'fly_through' in the mission builder: which poses fly through, their items and speeds."""

from __future__ import annotations

import pytest

from exporters import MissionConfig, build_mission
from exporters.errors import ExportConfigError, ExportError
from exporters.profiles import CMD
from exporters.timing import estimated_flight_time_s
from exporters.validate import validate_mission
from test_build import BoxChecker, tiny_frame, tiny_plan

TAKEOFF = [-5.0, -5.0, 0.0]
FLY = MissionConfig(capture="fly_through")


def _marked(speed_m_s: float = 0.5) -> dict:
    plan = tiny_plan()
    for p in plan["poses"]:
        p["capture"], p["speed_m_s"] = "fly_through", speed_m_s
    return plan


def test_capture__fly_through_needs_ardupilot_pointing_while_approaching():
    assert MissionConfig(capture="fly_through").pointing_mode == "approach"
    for bad in (dict(firmware="px4"), dict(pointing="stop")):
        with pytest.raises(ExportConfigError, match="mission.capture = 'fly_through' needs"):
            MissionConfig(capture="fly_through", **bad)
    with pytest.raises(ExportConfigError, match="mission.capture"):
        MissionConfig(capture="glide")


def test_build__the_one_pose_that_can_fly_through_does_and_the_rest_stop():
    m = build_mission(_marked(), tiny_frame(), FLY, checker=BoxChecker())
    items = list(m)
    fly = [k for k, it in enumerate(items) if it.command == CMD.NAV_WAYPOINT and "fly through" in it.label]
    # viewpoint 5 holds two poses and viewpoint 8 is nadir (no ROI); of the rest only viewpoint 6 passes every
    # test (corner, turn, pointing time, quicker than a stop)
    assert [items[k].label for k in fly] == ["viewpoint 6 pose 3 fly through at 0.50 m/s"]
    k = fly[0]
    assert items[k].param1 == 0.0 and items[k + 1].command == CMD.IMAGE_START_CAPTURE
    # the leg into it and the leg out of it are flown at its speed, then back to the inspection speed
    speeds = [(j, it.param2) for j, it in enumerate(items) if it.command == CMD.DO_CHANGE_SPEED]
    into = max(j for j, _ in speeds if j < k)
    assert dict(speeds)[into] == 0.5
    after = min(j for j, _ in speeds if j > k)
    assert dict(speeds)[after] == 1.5
    nav_between = [j for j in range(k + 1, after) if items[j].command == CMD.NAV_WAYPOINT]
    assert len(nav_between) == 1                     # the next waypoint is reached at 0.5 m/s too
    assert validate_mission(m, tiny_frame(), BoxChecker(), FLY, TAKEOFF).ok
    # the same plan with capture = 'stop': no pose flies through, and each photo follows a hold
    stop = build_mission(_marked(), tiny_frame(), MissionConfig(), checker=BoxChecker())
    assert not any("fly through" in it.label for it in stop)


def test_build__a_slow_blur_bound_keeps_the_stop_and_a_fast_one_saves_time():
    slow = build_mission(_marked(0.05), tiny_frame(), FLY, checker=BoxChecker())
    assert not any("fly through" in it.label for it in slow)        # 0.05 m/s: slower than stopping
    fast = build_mission(_marked(1.5), tiny_frame(), FLY, checker=BoxChecker())
    stop = build_mission(_marked(1.5), tiny_frame(), MissionConfig(), checker=BoxChecker())
    assert any("fly through" in it.label for it in fast)
    assert estimated_flight_time_s(fast, FLY) < estimated_flight_time_s(stop, MissionConfig())


def test_build__a_fly_through_pose_without_a_speed_is_refused():
    plan = _marked()
    for p in plan["poses"]:
        del p["speed_m_s"]
    with pytest.raises(ExportError, match="without a numeric speed_m_s"):
        build_mission(plan, tiny_frame(), FLY, checker=BoxChecker())


def test_build__without_a_checker_no_pose_flies_through():
    m = build_mission(_marked(), tiny_frame(), FLY)
    assert not any("fly through" in it.label for it in m)
