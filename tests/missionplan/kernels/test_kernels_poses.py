"""The field-of-view kernel against its NumPy reference (missionplan.visibility.camera._view_matrix), bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from missionplan.visibility.camera import (ANGLE_TOL_DEG, CameraConfig, _view_matrix, _view_matrix_kernel,
                                          _view_row_slots)

CAMERAS = [
    CameraConfig(),
    CameraConfig(fov_deg=60),
    CameraConfig(fov_deg=180),
    CameraConfig(model="rect", fov_h_deg=70, fov_v_deg=50),
    CameraConfig(model="rect", fov_h_deg=120, fov_v_deg=90),
]


def _on_the_edge(rng: np.random.Generator, dirs: np.ndarray, half_deg: float, n: int) -> np.ndarray:
    """Vectors at exactly ``half_deg`` (as float64 rounds it) from random axes among ``dirs``."""
    out = []
    for _ in range(n):
        f = dirs[rng.integers(len(dirs))]
        f = f / np.linalg.norm(f)
        side = np.cross(f, rng.normal(size=3))
        side /= np.linalg.norm(side)
        a = np.radians(half_deg)
        out.append(rng.uniform(0.5, 12.0) * (np.cos(a) * f + np.sin(a) * side))
    return np.array(out)


@pytest.mark.parametrize("camera", CAMERAS, ids=lambda c: f"{c.model}-{c.fov_deg}-{c.fov_h_deg}-{c.fov_v_deg}")
def test_view_matrix_kernel__equals_the_numpy_reference_bit_for_bit(camera: CameraConfig) -> None:
    rng = np.random.default_rng(7)
    dirs = rng.normal(size=(40, 3)) * rng.uniform(0.01, 5.0, size=(40, 1))
    dirs = np.vstack([dirs, [[0, 0, -1.0], [0, 0, 2.5], [1e-14, 0, -1], [0, 3.0, 0], [1, 1, 0]]])  # vertical, level
    half = 0.5 * (camera.fov_deg if camera.model == "cone" else camera.fov_h_deg)
    vectors = np.vstack([
        rng.normal(size=(3000, 3)) * 6.0,
        _on_the_edge(rng, dirs, half, 400),                     # on the cone / the horizontal edge
        _on_the_edge(rng, dirs, 0.5 * camera.fov_v_deg, 200),   # on the vertical edge of a rect
        _on_the_edge(rng, dirs, half + ANGLE_TOL_DEG - 1e-11, 200),   # just inside the tolerance
        _on_the_edge(rng, dirs, half + ANGLE_TOL_DEG + 1e-11, 200),   # just outside it
        np.zeros((3, 3)),                                        # zero vectors: never in view
        -dirs[:20],                                              # straight behind
        dirs[:20] * 3.0,                                         # straight ahead
    ])
    want = _view_matrix(camera, dirs, vectors)
    got = _view_matrix_kernel(camera, dirs, vectors)
    assert got.dtype == np.bool_ and got.shape == want.shape
    assert 0 < want.sum() < want.size
    np.testing.assert_array_equal(got, want)
    # one row at a time, as the greedy poses ask for it: from a camera position and face centroids
    origin = rng.normal(size=3) * 4.0
    centroids = vectors + origin          # the vector to each "face" is then centroids[f] - origin
    faces = rng.permutation(len(vectors)).astype(np.int32)[: len(vectors) // 2]
    for k in range(0, len(dirs), 5):
        np.testing.assert_array_equal(_view_matrix_kernel(camera, dirs[k:k + 1], vectors)[0], want[k])
        ref = np.flatnonzero(_view_matrix(camera, dirs[k:k + 1], centroids[faces] - origin)[0]) + 1000
        got_slots = _view_row_slots(camera, dirs[k], centroids, origin, faces, 1000)
        assert got_slots.dtype == np.int64
        np.testing.assert_array_equal(got_slots, ref)


def test_view_matrix_kernel__decides_the_edge_cases_like_the_reference() -> None:
    # hand-worked: a 90 deg cone looking along +x sees 45 deg off axis (within the tolerance), not 46 deg
    cam = CameraConfig(fov_deg=90)
    a45, a46 = np.radians(45.0), np.radians(46.0)
    vec = np.array([[np.cos(a45), np.sin(a45), 0], [np.cos(a46), 0, np.sin(a46)], [0, 0, 0], [-1, 0, 0]])
    got = _view_matrix_kernel(cam, np.array([[2.0, 0, 0]]), vec)[0]
    assert got.tolist() == [True, False, False, False]
    np.testing.assert_array_equal(got, _view_matrix(cam, np.array([[2.0, 0, 0]]), vec)[0])
