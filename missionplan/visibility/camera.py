"""Camera model for the greedy poses: field of view, gimbal pitch limits, view tests.

Two field-of-view models:

* ``'cone'`` (the paper's): a vector is in view when its angle to the camera
  axis is at most ``fov_deg / 2`` (``fov_deg`` is the FULL cone angle).
* ``'rect'``: a pinhole camera with a rectangular image and no roll. The
  camera's right axis is horizontal, perpendicular to the viewing direction and
  to local +z. A vector is in view when it lies in front of the camera
  (positive forward component) and both its horizontal image angle
  ``atan(right / forward)`` and its vertical image angle ``atan(up / forward)``
  are at most half of ``fov_h_deg`` and ``fov_v_deg``.

Angles are degrees in the public API; a tolerance of ``ANGLE_TOL_DEG``
(1e-9 deg) makes the "at most" comparisons robust to rounding, so a vector
exactly on the FOV boundary is in view.

Conventions (local frame, metres, right-handed, z up)
-----------------------------------------------------
* pitch_deg: elevation of the direction above the horizontal plane, + up,
  - down, in [-90, 90].
* yaw_local_deg: ``atan2(dy, dx)``, counter-clockwise from local +x, in
  (-180, 180]. A vertical direction (zero horizontal part) has yaw 0 by
  definition.
* Right axis of the ``'rect'`` camera for direction ``d`` with yaw ``psi``:
  ``(sin psi, -cos psi, 0)``; up axis = right x d. For a non-vertical ``d``
  this is the normalised ``d x z``; for a vertical ``d`` it follows from the
  yaw-0 convention, i.e. the image's up edge points to local +x when looking
  straight down (-x when looking straight up), which is the limit of a camera
  at yaw 0 pitched towards the vertical.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from missionplan.errors import ConfigError

__all__ = [
    "ANGLE_TOL_DEG",
    "CameraConfig",
    "camera_axes",
    "direction_pitch_yaw",
    "half_vertical_fov_deg",
    "in_view",
]

logger = logging.getLogger(__name__)

#: Tolerance (degrees) of every "angle at most X" test in this module.
ANGLE_TOL_DEG = 1e-9

#: Horizontal-part norm below which a unit direction counts as vertical.
_VERTICAL_EPS = 1e-12

CameraModel = Literal["cone", "rect"]
_MODELS = ("cone", "rect")


def _check_real(key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"camera.{key} must be a number of degrees, got {value!r}")
    return float(value)


@dataclass(frozen=True, kw_only=True, slots=True)
class CameraConfig:
    """The ``[camera]`` table of the site file.

    Parameters
    ----------
    model : {'cone', 'rect'}
        Field-of-view model (case-insensitive). ``'cone'`` is the paper's.
    fov_deg : float
        Full cone angle of the ``'cone'`` model, degrees, in (0, 180].
        Default 90, the paper's baseline (Table 2).
    fov_h_deg, fov_v_deg : float
        Full horizontal / vertical angles of the ``'rect'`` model, degrees,
        in (0, 180]. Defaults 84 x 62 are the project brief's "typical wide
        inspection camera". Note on their source: with a pinhole model they
        describe a 3:2 image (tan 31 deg / tan 42 deg = 0.667), not 4:3 (a 4:3
        image 84 deg wide is 68 deg tall). Camera makers usually quote the
        DIAGONAL angle: a 24 mm-equivalent lens sold as "84 deg" is
        73.7 x 53.1 deg on 3:2. Set these from your own camera:
        ``fov = 2 * atan(sensor_size_mm / (2 * focal_length_mm))``.
    pitch_min_deg, pitch_max_deg : float
        Gimbal pitch limits (+ up), degrees, in [-90, 90], min <= max.
        Defaults -90 / 90: any direction, as in the paper. ArduPilot's mount
        default is -90 / +20 (MNT1_PITCH_MAX), which forbids upward shots.
    image_width_px : int
        Image width, pixels, [16, 100000]; default 5472 (a 20 MP 1-inch
        inspection camera). With the horizontal angle (``fov_deg`` for the
        cone, ``fov_h_deg`` for the rect) it gives the ground sample distance
        ``GSD = d * 2 tan(fov_h / 2) / image_width_px`` at distance ``d``.
    exposure_s : float
        Shutter (exposure) time, s, (0, 1]; default 0.001 (1/1000 s, a daylight
        inspection setting). Only ``mission.capture = "fly_through"`` uses it.
    blur_max_px : float
        Largest motion blur a photo taken in motion may have, pixels, (0, 10];
        default 0.5. A photo taken at speed ``v`` from distance ``d`` smears
        ``v * exposure_s / GSD(d)`` pixels, so the speed at a pose is at most
        ``blur_max_px * GSD(d) / exposure_s`` (:meth:`blur_speed_m_s`).
    trigger_latency_s : float
        Time from the autopilot's trigger to the exposure, s, [0, 2]; default
        0.05 (a camera triggered by MAVLink or a hot-shoe line without
        autofocus). In motion the photo is taken this much later, that is
        ``v * trigger_latency_s`` metres past the trigger point.

    Raises
    ------
    ConfigError
        A value is not a number or is out of range; the message names
        ``camera.<key>``, the value and the allowed range.
    """

    model: CameraModel = "cone"
    fov_deg: float = 90.0
    fov_h_deg: float = 84.0
    fov_v_deg: float = 62.0
    pitch_min_deg: float = -90.0
    pitch_max_deg: float = 90.0
    image_width_px: int = 5472
    exposure_s: float = 0.001
    blur_max_px: float = 0.5
    trigger_latency_s: float = 0.05

    def __post_init__(self) -> None:
        if not isinstance(self.model, str) or self.model.lower() not in _MODELS:
            raise ConfigError(f"camera.model must be one of {_MODELS}, got {self.model!r}")
        object.__setattr__(self, "model", self.model.lower())
        for key in ("fov_deg", "fov_h_deg", "fov_v_deg"):
            value = _check_real(key, getattr(self, key))
            if not 0.0 < value <= 180.0:
                raise ConfigError(
                    f"camera.{key} = {value!r} is out of range: a full field-of-view angle "
                    "must be in (0, 180] degrees"
                )
            object.__setattr__(self, key, value)
        for key in ("pitch_min_deg", "pitch_max_deg"):
            value = _check_real(key, getattr(self, key))
            if not -90.0 <= value <= 90.0:
                raise ConfigError(
                    f"camera.{key} = {value!r} is out of range: a gimbal pitch limit must be "
                    "in [-90, 90] degrees (+ up)"
                )
            object.__setattr__(self, key, value)
        if self.pitch_min_deg > self.pitch_max_deg:
            raise ConfigError(
                f"camera.pitch_min_deg = {self.pitch_min_deg!r} is above camera.pitch_max_deg = "
                f"{self.pitch_max_deg!r}: the minimum pitch must be <= the maximum"
            )
        w = self.image_width_px
        if isinstance(w, bool) or not isinstance(w, (int, np.integer)) or not 16 <= int(w) <= 100000:
            raise ConfigError(f"camera.image_width_px = {w!r} is out of range: an image width in pixels, an "
                              "integer in [16, 100000]")
        object.__setattr__(self, "image_width_px", int(w))
        for key, lo, hi, lo_open, what in (("exposure_s", 0.0, 1.0, True, "an exposure time in seconds"),
                                           ("blur_max_px", 0.0, 10.0, True, "a blur in pixels"),
                                           ("trigger_latency_s", 0.0, 2.0, False, "a latency in seconds")):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(float(value)) or (value <= lo if lo_open else value < lo) or value > hi:
                raise ConfigError(f"camera.{key} = {value!r} is out of range: {what} in "
                                  f"{'(' if lo_open else '['}{lo:g}, {hi:g}]")
            object.__setattr__(self, key, float(value))

    @property
    def horizontal_fov_deg(self) -> float:
        """Full horizontal image angle, degrees: ``fov_deg`` (cone) or ``fov_h_deg`` (rect)."""
        return self.fov_deg if self.model == "cone" else self.fov_h_deg

    def gsd_m(self, distance_m: "float | NDArray[np.float64]") -> "float | NDArray[np.float64]":
        """Ground sample distance (metres a pixel) at ``distance_m`` along the axis, (n,) or scalar."""
        return np.asarray(distance_m, np.float64) * 2.0 * math.tan(math.radians(0.5 * self.horizontal_fov_deg)) \
            / self.image_width_px

    def blur_speed_m_s(self, distance_m: "float | NDArray[np.float64]") -> "float | NDArray[np.float64]":
        """Highest speed whose motion blur at ``distance_m`` is ``blur_max_px``: ``blur_max_px * GSD / exposure_s``."""
        return self.blur_max_px * self.gsd_m(distance_m) / self.exposure_s


def half_vertical_fov_deg(camera: CameraConfig) -> float:
    """Half of the camera's vertical field of view, degrees.

    ``fov_deg / 2`` for ``'cone'``, ``fov_v_deg / 2`` for ``'rect'``. A face
    whose elevation from a viewpoint is more than this above ``pitch_max_deg``
    (or below ``pitch_min_deg``) is outside every pose that keeps within the
    gimbal limits: exactly so for the cone, and for the rect camera along its
    image's centre column (points off that column appear further from the
    image centre vertically when the camera is level).

    Parameters
    ----------
    camera : CameraConfig

    Returns
    -------
    float
        Degrees, in (0, 90].
    """
    if camera.model == "cone":
        return 0.5 * camera.fov_deg
    return 0.5 * camera.fov_v_deg


def _as_vectors(name: str, a: object) -> NDArray[np.float64]:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must be an (n, 3) array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def direction_pitch_yaw(directions: object) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gimbal pitch and local yaw of viewing directions.

    Parameters
    ----------
    directions : (n, 3) float64
        Direction vectors in the local frame (any non-zero length).

    Returns
    -------
    pitch_deg : (n,) float64
        Elevation above the horizontal, + up, in [-90, 90].
    yaw_local_deg : (n,) float64
        ``atan2(dy, dx)`` in degrees, counter-clockwise from local +x, in
        (-180, 180]; 0 for a vertical direction (by definition, see module notes).

    Raises
    ------
    ValueError
        Wrong shape, non-finite values or a zero vector.
    """
    d = _as_vectors("directions", directions)
    horiz = np.hypot(d[:, 0], d[:, 1])
    norm = np.hypot(horiz, d[:, 2])
    if np.any(norm == 0.0):
        raise ValueError("directions contains a zero vector, which has no pitch or yaw")
    pitch_deg = np.degrees(np.arctan2(d[:, 2], horiz))
    vertical = horiz <= _VERTICAL_EPS * norm
    yaw_local_deg = np.where(vertical, 0.0, np.degrees(np.arctan2(d[:, 1], d[:, 0])))
    # atan2 returns -180 for (-0.0, negative x); keep the documented (-180, 180].
    yaw_local_deg = np.where(yaw_local_deg <= -180.0, 180.0, yaw_local_deg)
    return pitch_deg, yaw_local_deg + 0.0


def camera_axes(pose_dir: object) -> NDArray[np.float64]:
    """Forward, right and up unit axes of a camera without roll.

    Parameters
    ----------
    pose_dir : (3,) float64
        Viewing direction (any non-zero length), local frame.

    Returns
    -------
    (3, 3) float64
        Rows: forward (unit ``pose_dir``), right (horizontal,
        ``(sin yaw, -cos yaw, 0)``), up (``right x forward``).
    """
    f = np.asarray(pose_dir, dtype=np.float64).reshape(-1)
    if f.shape != (3,) or not np.all(np.isfinite(f)):
        raise ValueError(f"pose_dir must be a finite (3,) vector, got {pose_dir!r}")
    norm = float(np.linalg.norm(f))
    if norm == 0.0:
        raise ValueError("pose_dir is a zero vector")
    f = f / norm
    horiz = math.hypot(f[0], f[1])
    if horiz <= _VERTICAL_EPS:
        right = np.array([0.0, -1.0, 0.0])  # yaw 0 by convention
    else:
        right = np.array([f[1] / horiz, -f[0] / horiz, 0.0])
    up = np.cross(right, f)
    return np.stack([f, right, up])


def _view_matrix(
    camera: CameraConfig, dirs: NDArray[np.float64], vectors: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """``in_view`` for many directions at once: (c, 3) x (m, 3) -> (c, m) bool.

    ``dirs`` rows must be non-zero; no checks (internal, used by the greedy poses).
    """
    norm = np.linalg.norm(dirs, axis=1)
    f = dirs / norm[:, None]
    horiz = np.hypot(f[:, 0], f[:, 1])
    vertical = horiz <= _VERTICAL_EPS
    safe = np.where(vertical, 1.0, horiz)
    right = np.stack(
        [np.where(vertical, 0.0, f[:, 1] / safe), np.where(vertical, -1.0, -f[:, 0] / safe), np.zeros(len(f))],
        axis=1,
    )
    up = np.cross(right, f)
    # element by element, not by BLAS matrix products: each entry is then computed the same way whatever
    # the block of rows it is part of (the greedy poses recompute single rows), on every machine
    vx, vy, vz = vectors[None, :, 0], vectors[None, :, 1], vectors[None, :, 2]

    def dot(a: NDArray[np.float64]) -> NDArray[np.float64]:
        return a[:, 0, None] * vx + a[:, 1, None] * vy + a[:, 2, None] * vz

    fwd, rc, uc = dot(f), dot(right), dot(up)
    nonzero = np.any(vectors != 0.0, axis=1)[None, :]
    if camera.model == "cone":
        angle_deg = np.degrees(np.arctan2(np.hypot(rc, uc), fwd))
        return nonzero & (angle_deg <= 0.5 * camera.fov_deg + ANGLE_TOL_DEG)
    h_deg = np.degrees(np.arctan2(np.abs(rc), fwd))
    v_deg = np.degrees(np.arctan2(np.abs(uc), fwd))
    return (
        (fwd > 0.0)
        & (h_deg <= 0.5 * camera.fov_h_deg + ANGLE_TOL_DEG)
        & (v_deg <= 0.5 * camera.fov_v_deg + ANGLE_TOL_DEG)
    )


def _view_limits(camera: CameraConfig) -> tuple[bool, float, float]:
    """(cone model?, first limit, second limit) in degrees, as :func:`_view_matrix` compares them."""
    if camera.model == "cone":
        return True, 0.5 * camera.fov_deg + ANGLE_TOL_DEG, 0.0
    return False, 0.5 * camera.fov_h_deg + ANGLE_TOL_DEG, 0.5 * camera.fov_v_deg + ANGLE_TOL_DEG


def _view_matrix_kernel(
    camera: CameraConfig, dirs: NDArray[np.float64], vectors: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """:func:`_view_matrix` computed by a numba kernel, bit for bit the same (fewer rows: less overhead).

    The kernel saves NumPy's per-call overhead (most of the cost of a single row) and
    costs a compilation on first use.
    """
    from missionplan._kernels.poses import view_matrix

    cone, a, b = _view_limits(camera)
    return view_matrix(np.asarray(dirs, np.float64), np.asarray(vectors, np.float64), cone, a, b,
                       float(_VERTICAL_EPS))


def _view_row_slots(camera: CameraConfig, axis: NDArray[np.float64], centroids_m: NDArray[np.float64],
                    origin_m: NDArray[np.float64], faces: NDArray[np.int32], first_slot: int) -> NDArray[np.int64]:
    """``flatnonzero(_view_matrix(camera, axis[None], centroids_m[faces] - origin_m)[0]) + first_slot``, by a kernel.

    Parameters
    ----------
    axis : (3,) float64
        Camera axis (non-zero).
    centroids_m : (F, 3) float64
    origin_m : (3,) float64
        Camera position.
    faces : (m,) int32
        Faces tested, indices into ``centroids_m``.
    first_slot : int
        Added to the positions ``j`` of the faces in view.

    Returns
    -------
    (k,) int64, ascending
    """
    from missionplan._kernels.poses import view_row_slots

    cone, a, b = _view_limits(camera)
    return view_row_slots(np.asarray(axis, np.float64), centroids_m, np.asarray(origin_m, np.float64),
                          np.asarray(faces, np.int32), int(first_slot), cone, a, b, float(_VERTICAL_EPS))


def in_view(camera: CameraConfig, pose_dir: object, vectors: object) -> NDArray[np.bool_]:
    """Which vectors from the camera lie inside its field of view.

    Parameters
    ----------
    camera : CameraConfig
    pose_dir : (3,) float64
        Camera axis direction (any non-zero length), local frame.
    vectors : (m, 3) float64
        Vectors from the camera position to the points tested, metres.

    Returns
    -------
    (m,) bool
        ``'cone'``: angle to ``pose_dir`` <= ``fov_deg / 2``.
        ``'rect'``: forward component > 0 and horizontal and vertical image
        angles <= half of ``fov_h_deg`` / ``fov_v_deg``.
        A zero vector is never in view. Empty input gives an empty array.
    """
    axes = camera_axes(pose_dir)  # validates pose_dir
    v = np.asarray(vectors, dtype=np.float64)
    if v.size == 0:
        return np.zeros(0, dtype=bool)
    v = _as_vectors("vectors", v)
    return _view_matrix(camera, axes[:1], v)[0]
