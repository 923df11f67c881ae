"""Photos in motion (missionplan.planning.fly_through): blur speed, error model, the conservative recount."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exporters import MissionConfig
from missionplan.errors import ConfigError
from missionplan.optimise.baselines import orbit_coverage
from missionplan.planning import fly_through as F
from missionplan.space.safety import SafetyChecker
from missionplan.visibility.camera import CameraConfig
from missionplan.visibility.matrix import VisibilityConfig


def test_gsd_and_blur_speed__hand_worked():
    cam = CameraConfig()                                   # cone 90 deg, 5472 px, 1/1000 s, 0.5 px
    # GSD at 4 m: 4 * 2 tan(45 deg) / 5472 = 1.462 mm; 0.5 px of it in 1 ms: 0.731 m/s
    assert cam.gsd_m(4.0) == pytest.approx(8.0 / 5472)
    assert cam.blur_speed_m_s(4.0) == pytest.approx(0.5 * 8.0 / 5472 / 1e-3)
    rect = CameraConfig(model="rect", fov_h_deg=84.0, exposure_s=0.0005, blur_max_px=1.0, image_width_px=4000)
    assert rect.blur_speed_m_s(2.0) == pytest.approx(1.0 * 2.0 * 2 * math.tan(math.radians(42)) / 4000 / 0.0005)
    assert F.position_error_m(0.5, 0.05) == pytest.approx(F.TRACK_ERROR_M + 0.5 * (F.TRACK_LAG_S + 0.05))


@pytest.mark.parametrize("key, value", [("exposure_s", 0.0), ("exposure_s", 2.0), ("blur_max_px", -1.0),
                                        ("image_width_px", 8), ("image_width_px", 100.5),
                                        ("trigger_latency_s", 3.0), ("trigger_latency_s", math.nan)])
def test_camera_motion_keys__out_of_range_is_one_clear_error(key, value):
    with pytest.raises(ConfigError, match=rf"camera\.{key} = .* is out of range"):
        CameraConfig(**{key: value})


def _poses(structure):
    """Six photos 2.5 m beside the box bridge's deck, looking at it (one pair at one viewpoint)."""
    xs = np.array([-4.5, -2.5, -0.5, 1.5, 3.5, 3.5])
    p = np.column_stack([xs, np.full(6, -4.5), np.full(6, 4.25)])
    d = np.tile([0.0, 1.0, 0.0], (6, 1))
    d[5] = [0.3, 1.0, -0.2]
    seen = orbit_coverage(structure, p, d, CameraConfig(), VisibilityConfig())
    faces = [seen.pose_faces[seen.pose_indptr[k]:seen.pose_indptr[k + 1]] for k in range(6)]
    return p, d, faces, np.arange(6), np.array([0, 1, 2, 3, 4, 4])


def _plan(structure, target, **kw):
    p, d, faces, node, path_index = _poses(structure)
    checker = SafetyChecker.from_structure(structure, (), 0.5)
    return F.plan_fly_through(structure, p, d, node, path_index, faces, np.zeros(6), checker, CameraConfig(**kw),
                              MissionConfig(capture="fly_through"), VisibilityConfig(), fov_half_vertical_deg=45.0,
                              target=target), faces


def test_plan_fly_through__speeds_errors_and_a_recount_that_never_overstates(box_bridge):
    ft, faces = _plan(box_bridge, target=1.0)
    assert ft.capture[4] == ft.capture[5] == "stop"        # two poses at one viewpoint
    assert ft.reasons.get("several poses at one viewpoint") == 2
    fly = [k for k, c in enumerate(ft.capture) if c == "fly_through"]
    # target 1.0 is above what they see at rest: the recount may lose nothing, so every pose whose photo in
    # motion would lose a face is a stop; what flies keeps every face it has at rest
    assert ft.coverage == pytest.approx(ft.coverage_at_rest)
    for k in fly:
        assert ft.speed_m_s[k] <= 1.5 and ft.error_m[k] == pytest.approx(F.position_error_m(ft.speed_m_s[k], 0.05))
    assert all(ft.error_m[k] == 0.0 and math.isnan(ft.speed_m_s[k]) for k in range(6) if k not in fly)
    # the speed is the blur bound at the nearest photographed face: the deck's side (y = -2), 2.5 m away
    assert ft.blur_speed_m_s[0] == pytest.approx(CameraConfig().blur_speed_m_s(2.5), rel=1e-9)
    # a low target lets the photos in motion lose faces, never below it
    low, _ = _plan(box_bridge, target=0.05)
    assert low.coverage >= 0.05 - 1e-12 and low.coverage <= low.coverage_at_rest + 1e-12
    assert low.n_fly_through >= ft.n_fly_through


def test_plan_fly_through__a_larger_error_only_ever_loses_coverage(box_bridge):
    small, _ = _plan(box_bridge, target=0.0, trigger_latency_s=0.0)
    large, _ = _plan(box_bridge, target=0.0, trigger_latency_s=2.0)
    assert large.coverage <= small.coverage + 1e-12 <= small.coverage_at_rest + 2e-12
    assert large.summary()["error_m_max"] > small.summary()["error_m_max"]


def test_plan_fly_through__an_exposure_no_pose_can_meet_is_one_clear_error(box_bridge):
    # 1/10 s at 2.5 m: 0.5 px of a 0.9 mm GSD in 0.1 s is 4.6 mm/s, far below ArduCopter's slowest 0.1 m/s
    with pytest.raises(ConfigError, match=r"camera.exposure_s = 0.1 s .* below ArduCopter's slowest waypoint speed "
                                          r"0.1 m/s, so no photo can be taken in motion"):
        _plan(box_bridge, target=0.5, exposure_s=0.1)
    # 1/50 s: 23 mm/s, still too slow; the poses would all stop, which is what the error says
    with pytest.raises(ConfigError, match="shorten the exposure"):
        _plan(box_bridge, target=0.5, exposure_s=0.02)


def test_plan_poses__capture_fields_round_trip_and_a_stop_plan_is_unchanged():
    from missionplan.errors import PlanFileError
    from missionplan.planning.result import PlanPoses

    base = {"path_index": 0, "node": 3, "local_m": [0, 0, 1], "direction": [1, 0, 0], "pitch_deg": 0.0,
            "yaw_local_deg": 0.0, "yaw_north_deg": 90.0, "faces": [1, 2], "sortie": 1}
    rows = [dict(base), dict(base, path_index=1, capture="fly_through", speed_m_s=0.45, position_error_m=0.27)]
    poses = PlanPoses.from_rows(rows)
    assert poses.capture == ("stop", "fly_through")
    back = poses.rows()
    assert "capture" not in back[0] and "speed_m_s" not in back[0]          # stop plans: plan.json as before
    assert (back[1]["capture"], back[1]["speed_m_s"], back[1]["position_error_m"]) == ("fly_through", 0.45, 0.27)
    with pytest.raises(PlanFileError, match=r"poses\[0\].capture = 'drift'"):
        PlanPoses.from_rows([dict(base, capture="drift")])
