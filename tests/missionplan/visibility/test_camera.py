"""Tests of missionplan.visibility.camera: config checks, pitch/yaw, cone and rect view tests."""

from __future__ import annotations

import math

import numpy as np
import pytest

from missionplan.visibility.camera import (
    CameraConfig,
    camera_axes,
    direction_pitch_yaw,
    half_vertical_fov_deg,
    in_view,
)
from missionplan.errors import ConfigError


def _dir(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    y, p = math.radians(yaw_deg), math.radians(pitch_deg)
    return np.array([math.cos(p) * math.cos(y), math.cos(p) * math.sin(y), math.sin(p)])


def _camera_frame(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """Forward/right/up written out from yaw and pitch (independent of camera_axes)."""
    y, p = math.radians(yaw_deg), math.radians(pitch_deg)
    fwd = [math.cos(p) * math.cos(y), math.cos(p) * math.sin(y), math.sin(p)]
    right = [math.sin(y), -math.cos(y), 0.0]
    up = [-math.sin(p) * math.cos(y), -math.sin(p) * math.sin(y), math.cos(p)]
    return np.array([fwd, right, up])


# ---------------------------------------------------------------- config


def test_camera_config__defaults_are_the_paper_baseline() -> None:
    cam = CameraConfig()
    assert cam.model == "cone"
    assert cam.fov_deg == 90.0
    assert (cam.fov_h_deg, cam.fov_v_deg) == (84.0, 62.0)
    assert (cam.pitch_min_deg, cam.pitch_max_deg) == (-90.0, 90.0)


def test_camera_config__model_is_case_insensitive() -> None:
    assert CameraConfig(model="RECT").model == "rect"  # type: ignore[arg-type]


def test_camera_config__is_frozen() -> None:
    cam = CameraConfig()
    with pytest.raises(AttributeError):
        cam.fov_deg = 10.0  # type: ignore[misc]


@pytest.mark.parametrize("key", ["fov_deg", "fov_h_deg", "fov_v_deg"])
@pytest.mark.parametrize("value", [0.0, 181.0, -5.0, float("nan")])
def test_camera_config__bad_fov_refused_by_name(key: str, value: float) -> None:
    with pytest.raises(ConfigError, match=rf"camera\.{key}.*\(0, 180\]"):
        CameraConfig(**{key: value})


def test_camera_config__fov_180_accepted() -> None:
    assert CameraConfig(fov_deg=180.0, fov_h_deg=180, fov_v_deg=180).fov_h_deg == 180.0


@pytest.mark.parametrize("value", ["90", True, None])
def test_camera_config__fov_not_a_number_refused(value: object) -> None:
    with pytest.raises(ConfigError, match=r"camera\.fov_deg must be a number"):
        CameraConfig(fov_deg=value)  # type: ignore[arg-type]


def test_camera_config__pitch_min_above_max_refused() -> None:
    with pytest.raises(ConfigError, match=r"camera\.pitch_min_deg = 10.0 is above camera\.pitch_max_deg = -10.0"):
        CameraConfig(pitch_min_deg=10.0, pitch_max_deg=-10.0)


@pytest.mark.parametrize("key,value", [("pitch_min_deg", -91.0), ("pitch_max_deg", 90.5)])
def test_camera_config__pitch_out_of_range_refused(key: str, value: float) -> None:
    with pytest.raises(ConfigError, match=rf"camera\.{key}.*\[-90, 90\]"):
        CameraConfig(**{key: value})


def test_camera_config__unknown_model_refused() -> None:
    with pytest.raises(ConfigError, match=r"camera\.model must be one of"):
        CameraConfig(model="fisheye")  # type: ignore[arg-type]


def test_half_vertical_fov__cone_and_rect() -> None:
    assert half_vertical_fov_deg(CameraConfig(fov_deg=70.0)) == 35.0
    assert half_vertical_fov_deg(CameraConfig(model="rect", fov_v_deg=50.0)) == 25.0


# ---------------------------------------------------------------- pitch / yaw


def test_direction_pitch_yaw__known_directions() -> None:
    d = np.array([[1, 0, 0], [0, 2, 0], [-1, 0, 0], [0, -1, 0], [1, 1, math.sqrt(2)], [0, 0, -3], [0, 0, 1]], float)
    pitch, yaw = direction_pitch_yaw(d)
    np.testing.assert_allclose(pitch, [0, 0, 0, 0, 45, -90, 90], atol=1e-12)
    np.testing.assert_allclose(yaw, [0, 90, 180, -90, 45, 0, 0], atol=1e-12)


def test_direction_pitch_yaw__minus_zero_gives_plus_180() -> None:
    _, yaw = direction_pitch_yaw(np.array([[-1.0, -0.0, 0.0]]))
    assert yaw[0] == 180.0


def test_direction_pitch_yaw__zero_vector_refused() -> None:
    with pytest.raises(ValueError, match="zero vector"):
        direction_pitch_yaw(np.zeros((1, 3)))


def test_direction_pitch_yaw__round_trip_random() -> None:
    g = np.random.default_rng(3)
    yaw = g.uniform(-179.9, 179.9, 200)
    pitch = g.uniform(-89.9, 89.9, 200)
    d = np.stack([_dir(y, p) * g.uniform(0.1, 10) for y, p in zip(yaw, pitch)])
    p2, y2 = direction_pitch_yaw(d)
    np.testing.assert_allclose(p2, pitch, atol=1e-9)
    np.testing.assert_allclose(y2, yaw, atol=1e-9)


# ---------------------------------------------------------------- cone


def test_in_view_cone__half_angle_inclusive() -> None:
    cam = CameraConfig(fov_deg=90.0)
    vecs = np.stack([_dir(a, 0.0) * 3.0 for a in (0.0, 44.0, 45.0, 46.0, 180.0)])
    np.testing.assert_array_equal(in_view(cam, [1, 0, 0], vecs), [True, True, True, False, False])


def test_in_view_cone__zero_vector_and_empty() -> None:
    cam = CameraConfig()
    assert not in_view(cam, [1, 0, 0], np.zeros((1, 3)))[0]
    assert in_view(cam, [1, 0, 0], np.zeros((0, 3))).shape == (0,)


def test_in_view_cone__fov_180_is_the_front_half_space() -> None:
    cam = CameraConfig(fov_deg=180.0)
    vecs = np.array([[1, 5, 0], [0, 1, 0], [-0.01, 1, 0]], float)
    np.testing.assert_array_equal(in_view(cam, [1, 0, 0], vecs), [True, True, False])


def test_in_view__zero_direction_refused() -> None:
    with pytest.raises(ValueError, match="zero vector"):
        in_view(CameraConfig(), [0, 0, 0], np.ones((1, 3)))


# ---------------------------------------------------------------- rect


def test_in_view_rect__hand_cases_horizontal() -> None:
    cam = CameraConfig(model="rect", fov_h_deg=84.0, fov_v_deg=62.0)
    # 40 deg to the right (right of +x with z up is -y) is in, 43 deg is out; same to the left.
    vecs = np.stack([_dir(-40.0, 0.0), _dir(-43.0, 0.0), _dir(40.0, 0.0), _dir(43.0, 0.0)])
    np.testing.assert_array_equal(in_view(cam, [1, 0, 0], vecs), [True, False, True, False])


def test_in_view_rect__hand_cases_vertical_and_behind() -> None:
    cam = CameraConfig(model="rect", fov_h_deg=84.0, fov_v_deg=62.0)
    vecs = np.stack([_dir(0, 30.0), _dir(0, 32.0), _dir(0, -30.0), _dir(0, -32.0), _dir(180, 0)])
    np.testing.assert_array_equal(in_view(cam, [1, 0, 0], vecs), [True, False, True, False, False])


def test_in_view_rect__corner_uses_image_angles() -> None:
    """A vector at image angles (40, 30) is in although it is 47 deg from the axis."""
    cam = CameraConfig(model="rect", fov_h_deg=84.0, fov_v_deg=62.0)
    v = np.array([[1.0, -math.tan(math.radians(40)), math.tan(math.radians(30))]])
    assert math.degrees(math.acos(v[0, 0] / np.linalg.norm(v))) > 45.0
    assert in_view(cam, [1, 0, 0], v)[0]
    assert not in_view(CameraConfig(fov_deg=90.0), [1, 0, 0], v)[0]


def test_in_view_rect__straight_down_uses_yaw_zero() -> None:
    """Looking down: right axis is -y, image up is +x (yaw-0 convention)."""
    cam = CameraConfig(model="rect", fov_h_deg=84.0, fov_v_deg=62.0)
    toward_minus_y = np.array([[0.0, -math.tan(math.radians(40)), -1.0]])  # 40 deg horizontally
    toward_plus_x = np.array([[math.tan(math.radians(40)), 0.0, -1.0]])  # 40 deg vertically
    assert in_view(cam, [0, 0, -1], toward_minus_y)[0]
    assert not in_view(cam, [0, 0, -1], toward_plus_x)[0]
    # continuity: a direction just off the vertical at yaw 0 gives the same answers
    near = _dir(0.0, -89.999)
    assert in_view(cam, near, toward_minus_y)[0]
    assert not in_view(cam, near, toward_plus_x)[0]
    np.testing.assert_allclose(camera_axes([0, 0, -1])[1:], [[0, -1, 0], [1, 0, 0]], atol=0)


def test_in_view_rect__matches_rotation_reference_on_random_poses() -> None:
    g = np.random.default_rng(7)
    for _ in range(40):
        fov_h, fov_v = g.uniform(10, 170), g.uniform(10, 170)
        cam = CameraConfig(model="rect", fov_h_deg=fov_h, fov_v_deg=fov_v)
        yaw, pitch = g.uniform(-180, 180), g.uniform(-89, 89)
        vecs = g.normal(size=(300, 3))
        got = in_view(cam, _dir(yaw, pitch) * 2.0, vecs)
        comp = vecs @ _camera_frame(yaw, pitch).T
        h = np.degrees(np.arctan2(np.abs(comp[:, 1]), comp[:, 0]))
        v = np.degrees(np.arctan2(np.abs(comp[:, 2]), comp[:, 0]))
        want = (comp[:, 0] > 0) & (h <= fov_h / 2) & (v <= fov_v / 2)
        margin = np.minimum(np.abs(h - fov_h / 2), np.abs(v - fov_v / 2)) > 1e-6
        np.testing.assert_array_equal(got[margin], want[margin])
        assert margin.mean() > 0.99


def test_in_view_cone__matches_acos_reference_on_random_poses() -> None:
    g = np.random.default_rng(8)
    for _ in range(40):
        fov = g.uniform(5, 180)
        cam = CameraConfig(fov_deg=fov)
        axis = g.normal(size=3)
        vecs = g.normal(size=(300, 3))
        got = in_view(cam, axis, vecs)
        cosang = vecs @ axis / np.linalg.norm(vecs, axis=1) / np.linalg.norm(axis)
        ang = np.degrees(np.arccos(np.clip(cosang, -1, 1)))
        margin = np.abs(ang - fov / 2) > 1e-6
        np.testing.assert_array_equal(got[margin], (ang <= fov / 2)[margin])
