"""Photos in motion (``mission.capture = "fly_through"``): which poses, how fast, and what they still see.

A pose is *flown through* when the vehicle does not stop there: the mission
has a waypoint without a hold at the pose, the camera was pointed on the leg
into it (``pointing = 'approach'``, an ROI), and the photo is triggered when
ArduCopter counts the waypoint reached (``IMAGE_START_CAPTURE`` after the
waypoint; research/ardupilot_sitl.md section 3 item 1).  Two things then
differ from a photo at rest, and both are planned here:

**Speed (motion blur).**  A photo taken at speed ``v`` with exposure ``t``
smears ``v t / GSD(d)`` pixels, ``GSD(d) = d * 2 tan(fov_h / 2) / width_px``
at distance ``d``.  No point of the faces a pose is planned for is nearer
than ``d`` = the exact distance to the nearest of them, so the speed at the
pose is at most ``blur_max_px * GSD(d) / exposure_s`` (``camera.*``) and at most
``mission.hover_speed_m_s``; both legs next to the pose are flown at that
speed (the exporter's DO_CHANGE_SPEED items).

**Position error.**  The photo is not taken exactly at the pose: ArduCopter
counts a pass-through waypoint reached half way through its blend into the
next leg, the vehicle lags its target, and the camera fires
``camera.trigger_latency_s`` after the trigger.  The error is modelled as at
most ``e = TRACK_ERROR_M + v * (TRACK_LAG_S + trigger_latency_s)`` in any
direction (:func:`position_error_m`; the constants come from the flights
below), its camera axis within :data:`AXIS_ERROR_DEG`, and the coverage is
*recounted* with both: a face counts for a flown-through pose only if the pose
sees it from the planned position AND, with the field of view narrowed by the
axis error on every side, from each of the six positions ``e`` away along the
local axes (the same visibility rules as the grid,
:func:`missionplan.optimise.baselines.orbit_coverage`).
Where that recount falls below what the stops would give (or the target),
poses are turned back into stops, the one that gives back the most coverage
first, until it does not; a stop sees exactly what the plan says.

Poses that are never flown through: a viewpoint with several poses (the
second is at the same position, so the vehicle stops anyway), a pose steeper
than :data:`MAX_ABS_PITCH_DEG` (80 deg; beyond
:data:`exporters.build.ROI_MAX_ABS_PITCH_DEG` no ROI can point it at all).  The
exporter makes more poses stops where the corner at the pose is not provably
clear or the approach leg is too short for the turn (:mod:`exporters.build`);
a stop only removes error, so the recount stays a lower bound.

Calibration (ArduCopter 4.7-dev SITL, ``--speedup 10``, the built-in bridge
flown with ``capture = "fly_through"`` and a pan-tilt gimbal, every photo
matched to its pose by ``benchmarks/sitl_fly.py``): 73 photos in motion at
0.09-0.71 m/s were within 0.172 m of their poses, 35 at up to 1.07 m/s
within 0.357 m (at 0.97 m/s); every one within 0.91 of ``0.10 + 0.30 v``,
so the model keeps ``0.10 + 0.35 v`` (within 0.81).  Their camera axes were
within 4.44 deg (0.17 deg at the stops of the same flights) but for three
tilt-only poses at -84 deg (4.7-5.9 deg: hence :data:`MAX_ABS_PITCH_DEG`).
With a tilt-only gimbal 37 photos in motion at up to 1.24 m/s were within
0.301 m (0.88 of the bound).  The SITL camera
exposes at the trigger; a real one adds ``camera.trigger_latency_s``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["AXIS_ERROR_DEG", "FlyThrough", "MAX_ABS_PITCH_DEG", "MIN_SPEED_M_S", "TRACK_ERROR_M", "TRACK_LAG_S", "narrowed_camera",
           "plan_fly_through", "position_error_m"]

log = logging.getLogger(__name__)

#: photo position error at any speed (S-curve blend and position-controller error), metres; with
#: :data:`TRACK_LAG_S` a bound of what ArduCopter SITL flew (module docstring)
TRACK_ERROR_M = 0.10
#: photo position error per m/s of speed (the vehicle's lag behind its target and the blend), seconds
TRACK_LAG_S = 0.35
#: poses steeper than this (|pitch|, deg) are never flown through: in SITL a tilt-only photo in motion at -84 deg
#: was 4.7-5.9 deg off its axis (the vehicle's tilt and yaw at the blend), every other one within 4.44 deg
MAX_ABS_PITCH_DEG = 80.0
#: ArduCopter ignores a DO_CHANGE_SPEED below this (AC_WPNav WPNAV_WP_SPEED_MIN_CMS = 10 cm/s, 4.7): it would
#: keep flying faster, so a pose whose blur bound is lower stops, m/s
MIN_SPEED_M_S = 0.1
#: camera-axis error of a photo in motion, degrees (the gimbal lags the vehicle's turn at the blend): the recount
#: narrows the field of view by this much on every side
AXIS_ERROR_DEG = 5.0


def position_error_m(speed_m_s: NDArray[np.float64] | float, trigger_latency_s: float) -> NDArray[np.float64]:
    """Modelled bound of a flown-through photo's distance from its pose, metres, for ``speed_m_s`` (n,) m/s."""
    return TRACK_ERROR_M + np.asarray(speed_m_s, np.float64) * (TRACK_LAG_S + float(trigger_latency_s))


@dataclass(frozen=True, eq=False)
class FlyThrough:
    """The capture plan of every pose.

    Attributes
    ----------
    capture : tuple of str
        Per pose, ``"fly_through"`` or ``"stop"``.
    speed_m_s : (n,) float64
        Speed at a flown-through pose (NaN for a stop), m/s.
    blur_speed_m_s : (n,) float64
        The motion-blur bound at each pose (its clearance), m/s.
    error_m : (n,) float64
        Modelled position error of a flown-through photo (0 for a stop), m.
    clearance_m : (n,) float64
        Exact distance of each pose to the structure, m.
    coverage : float
        Coverage by the poses as flown: flown-through poses by their recounted faces.
    coverage_at_rest : float
        Coverage by the same poses all taken at rest.
    reasons : dict
        Poses that stop, by reason.
    """

    capture: tuple[str, ...]
    speed_m_s: NDArray[np.float64]
    blur_speed_m_s: NDArray[np.float64]
    error_m: NDArray[np.float64]
    clearance_m: NDArray[np.float64]
    coverage: float
    coverage_at_rest: float
    reasons: dict[str, int] = field(default_factory=dict)

    @property
    def n_fly_through(self) -> int:
        return sum(c == "fly_through" for c in self.capture)

    def summary(self) -> dict[str, Any]:
        """plan.json ``summary.fly_through``: counts, speeds, errors and the recounted coverage."""
        ft = np.array([c == "fly_through" for c in self.capture], bool)
        v = self.speed_m_s[ft]
        e = self.error_m[ft]
        q = (lambda a: [float(x) for x in np.percentile(a, [10, 50, 90])]) if ft.any() else (lambda a: [])
        return {"poses_flown_through": int(ft.sum()), "poses_stopped": int((~ft).sum()),
                "stop_reasons": dict(self.reasons), "speed_m_s_p10_p50_p90": q(v),
                "error_m_max": float(e.max()) if ft.any() else 0.0, "error_m_p10_p50_p90": q(e),
                "coverage_as_flown": self.coverage, "coverage_at_rest": self.coverage_at_rest}


def _pair_counts(n_faces: int, node: Sequence[int], faces: Sequence[NDArray[np.int32]]
                 ) -> tuple[dict[tuple[int, int], int], NDArray[np.int32]]:
    """(node, face) -> poses at that node that see the face, and per face its distinct nodes (the coverage rule of
    missionplan.poses.coverage)."""
    pair: dict[tuple[int, int], int] = {}
    for i, fa in zip(node, faces):
        for j in fa.tolist():
            pair[(int(i), j)] = pair.get((int(i), j), 0) + 1
    counts = np.zeros(n_faces, np.int32)
    for (_, j) in pair:
        counts[j] += 1
    return pair, counts


def _share(area: NDArray[np.float64], weight: NDArray[np.int64], counts: NDArray[np.int32]) -> float:
    total = float(np.sum(area))
    return float(np.sum(area[counts >= weight])) / total if total > 0 else 0.0


def narrowed_camera(camera: Any) -> Any:
    """``camera`` with its field of view narrowed by :data:`AXIS_ERROR_DEG` on every side (at least 1 deg left)."""
    import dataclasses

    cut = 2.0 * AXIS_ERROR_DEG
    return dataclasses.replace(camera, fov_deg=max(1.0, camera.fov_deg - cut),
                               fov_h_deg=max(1.0, camera.fov_h_deg - cut), fov_v_deg=max(1.0, camera.fov_v_deg - cut))


def _nearest_face_m(structure: Any, positions_m: NDArray[np.float64], faces: Sequence[NDArray[np.int32]],
                    clearance_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Exact distance of each pose to the nearest face it photographs (its clearance when it sees none), metres.

    The faces a pose is planned for are the ones whose blur matters; every one of their points is at least
    this far, so their GSD is at least ``GSD(distance)`` (nearer surface elsewhere in the frame, not inspected
    by this photo, may blur more).
    """
    from missionplan._kernels import geometry as _geo

    tris = np.asarray(structure.target.triangles, np.float64)
    out = np.asarray(clearance_m, np.float64).copy()
    for k, fa in enumerate(faces):
        if fa.size:
            d = _geo.point_triangle_distance(np.ascontiguousarray(np.repeat(positions_m[k:k + 1], fa.size, axis=0)),
                                             np.ascontiguousarray(tris[fa]))
            out[k] = float(np.min(d))
    return out


def plan_fly_through(structure: Any, positions_m: NDArray[np.float64], directions: NDArray[np.float64],
                     node: NDArray[np.int64], path_index: NDArray[np.int64], pose_faces: Sequence[NDArray[np.int32]],
                     pitch_deg: NDArray[np.float64], checker: Any, camera: Any, mcfg: Any, visibility: Any, *,
                     fov_half_vertical_deg: float, target: float) -> FlyThrough:
    """Which poses are flown through, at what speed, and the coverage they keep (module docstring).

    Parameters
    ----------
    structure : missionplan.structure.Structure
    positions_m : (n, 3) float64
        Pose positions, local metres.
    directions : (n, 3) float64
        Camera axes as flown.
    node, path_index : (n,) int
        Grid node and path index of each pose.
    pose_faces : sequence of (k_i,) int32
        The faces each pose sees at rest.
    pitch_deg : (n,) float64
        Gimbal pitch as flown.
    checker : missionplan.space.safety.SafetyChecker
    camera : CameraConfig
    mcfg : exporters.MissionConfig
    visibility : VisibilityConfig
        The grid's visibility rules (the recount applies the same).
    fov_half_vertical_deg : float
        As for the grid's visibility.
    target : float
        Coverage target (share): the recount must keep ``min(target, coverage at rest)``.

    Returns
    -------
    FlyThrough
    """
    from exporters.build import ROI_MAX_ABS_PITCH_DEG
    from missionplan.optimise.baselines import orbit_coverage

    p = np.asarray(positions_m, np.float64).reshape(-1, 3)
    d = np.asarray(directions, np.float64).reshape(-1, 3)
    n = p.shape[0]
    area = np.asarray(structure.face_area_m2, np.float64)
    weight = np.asarray(structure.face_weight, np.int64)
    f = area.shape[0]
    faces = [np.asarray(x, np.int32) for x in pose_faces]
    at_rest = _share(area, weight, _pair_counts(f, node.tolist(), faces)[1])
    clear = np.asarray(checker.point_clearance_m(p), np.float64) if n else np.zeros(0)
    near = _nearest_face_m(structure, p, faces, clear)
    blur_v = np.asarray(camera.blur_speed_m_s(near), np.float64).reshape(-1)
    speed = np.minimum(blur_v, float(mcfg.hover_speed_m_s))
    reasons: dict[str, int] = {}
    fly = np.ones(n, bool)
    per_vp = np.bincount(np.asarray(path_index, np.int64), minlength=int(np.max(path_index)) + 1 if n else 0)
    for k in range(n):
        why = None
        if per_vp[path_index[k]] > 1:
            why = "several poses at one viewpoint"
        elif abs(float(pitch_deg[k])) > ROI_MAX_ABS_PITCH_DEG:
            why = f"steeper than {ROI_MAX_ABS_PITCH_DEG:g} deg (no ROI)"
        elif abs(float(pitch_deg[k])) > MAX_ABS_PITCH_DEG:
            why = f"steeper than {MAX_ABS_PITCH_DEG:g} deg (the camera axis strays in motion)"
        elif speed[k] < MIN_SPEED_M_S:
            why = f"its blur bound is below ArduCopter's slowest speed {MIN_SPEED_M_S:g} m/s"
        if why is not None:
            fly[k] = False
            reasons[why] = reasons.get(why, 0) + 1
    slow = [k for k in range(n) if speed[k] < MIN_SPEED_M_S]
    if n and len(slow) == n:
        from missionplan.errors import ConfigError

        raise ConfigError(
            f"mission.capture = 'fly_through': camera.exposure_s = {camera.exposure_s:g} s with camera.blur_max_px = "
            f"{camera.blur_max_px:g} allows at most {float(np.max(speed)):.3f} m/s at any pose (GSD "
            f"{float(np.max(camera.gsd_m(near))) * 1000:.2f} mm at the farthest), below ArduCopter's slowest "
            f"waypoint speed {MIN_SPEED_M_S:g} m/s, so no photo can be taken in motion: shorten the exposure, "
            f"accept more blur, or set mission.capture = 'stop'")
    err = np.where(fly, position_error_m(speed, camera.trigger_latency_s), 0.0)
    robust = list(faces)
    cand = np.flatnonzero(fly)
    if cand.size:
        axes = np.vstack([np.eye(3), -np.eye(3)])                        # (6, 3)
        shifted = (p[cand, None, :] + err[cand, None, None] * axes[None, :, :]).reshape(-1, 3)
        seen = orbit_coverage(structure, shifted, np.repeat(d[cand], 6, axis=0), narrowed_camera(camera),
                              visibility, fov_half_vertical_deg=fov_half_vertical_deg)
        ptr, pf = seen.pose_indptr, seen.pose_faces
        for j, k in enumerate(cand):
            keep = faces[k]
            for s in range(6):
                r = 6 * j + s
                keep = np.intersect1d(keep, pf[ptr[r]:ptr[r + 1]], assume_unique=True)
            robust[k] = keep.astype(np.int32)

    goal = min(float(target), at_rest)
    # the photos as flown; a stop brings back what its pose lost, the one that gives back the most first
    pair, counts = _pair_counts(f, node.tolist(), [robust[k] if fly[k] else faces[k] for k in range(n)])
    cov = _share(area, weight, counts)
    lost = {k: np.setdiff1d(faces[k], robust[k], assume_unique=True) for k in np.flatnonzero(fly).tolist()}
    switched = 0

    def gain(k: int) -> float:
        back = [j for j in lost[k].tolist() if pair.get((int(node[k]), j), 0) == 0 and counts[j] == weight[j] - 1]
        return float(np.sum(area[back])) if back else 0.0

    while cov < goal - 1e-12 and lost:
        best = max(lost, key=lambda k: (gain(k), -k))
        if gain(best) <= 0.0:
            break                                          # no single stop helps (weights above 1 need two)
        for j in lost.pop(best).tolist():
            key = (int(node[best]), j)
            if pair.get(key, 0) == 0:
                counts[j] += 1
            pair[key] = pair.get(key, 0) + 1
        fly[best] = False
        cov = _share(area, weight, counts)
        switched += 1
    if switched:
        reasons["its photo in motion would lose coverage the target needs"] = switched
    err = np.where(fly, err, 0.0)
    log.info("fly-through: %d of %d poses in motion (speed p50 %.2f m/s), coverage as flown %.2f %% (at rest "
             "%.2f %%)", int(fly.sum()), n, float(np.median(speed[fly])) if fly.any() else 0.0, 100 * cov,
             100 * at_rest)
    return FlyThrough(capture=tuple("fly_through" if x else "stop" for x in fly),
                      speed_m_s=np.where(fly, speed, np.nan), blur_speed_m_s=blur_v, error_m=err,
                      clearance_m=clear, coverage=cov, coverage_at_rest=at_rest, reasons=reasons)
