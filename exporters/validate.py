"""Check a mission before it is written: safety of every leg, firmware rules, start / end.

``checker`` is duck-typed (missionplan.safety.SafetyChecker has these names)::

    checker.segment_clearance_m(a_m (n, 3), b_m (n, 3)) -> (n,) float   # min distance to any mesh
    checker.segments_touch_structure(a_m, b_m) -> (n,) bool             # touches / crosses / inside a mesh
    checker.segments_hit_zones(a_m, b_m) -> (n,) bool                   # leg enters a no-fly zone
    checker.points_in_zones(p_m (n, 3)) -> (n,) bool
    checker.zone_distance_m(p_m (n, 3)) -> (n,) float                   # distance to the nearest zone (inf: none)
    checker.safety_distance_m : float

Flown geometry assumed: NAV_TAKEOFF climbs vertically at the takeoff point;
waypoints are joined by straight legs; NAV_LAND flies level to its position and
descends vertically.  On ArduPilot a waypoint without a hold that leads to
another waypoint is flown through on a rounded corner: each one must be
provably clear (:mod:`exporters.corners`: the corner's distance to the
structure at least the safety distance plus the blend's radius, and the zones
farther than that radius), else it needs a hold.  The lowest ``safety_distance_m`` of the takeoff climb
and of the final descent are not checked for clearance (the ground is there by
definition); they are still checked for no-fly zones.  Whatever the safety
distance, no leg may touch, cross or lie inside a mesh
(``segments_touch_structure``, a second test by another algorithm; only the
lowest centimetre of the lift-off and touchdown legs, where the vehicle stands
on the ground, is left out).

What is checked is what the vehicle will store: positions are re-read from the
items' lat/lon/alt (so a hand-edited file is checked as it is) and quantised as
the vehicle stores them (:func:`exporters.raw.stored_position`: int32 1e-7 deg
lat/lon exactly as the upload rounds them, the altitude as float32 and, on
ArduPilot, truncated toward zero to whole centimetres); every leg between these
positions must keep at least the safety distance, with NO tolerance.  A planner
keeps ``safety + ROUNDING_MARGIN_M`` (:data:`exporters.raw.ROUNDING_MARGIN_M`) so
that the rounding can never eat into it.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from exporters.config import MissionConfig
from exporters.corners import unclear_corners
from exporters.errors import MissionValidationError
from exporters.mission import Mission, MissionItem
from exporters.timing import estimated_flight_time_s
from exporters.profiles import CMD, FRAME, NAV_COMMANDS, POSITIONAL_COMMANDS, get_profile
from exporters.raw import ROUNDING_MARGIN_M, stored_position
from geo import GeoAnchor, LocalFrame

__all__ = ["ValidationReport", "validate_mission", "require_valid", "estimated_flight_time_s", "min_rtl_alt_m",
           "summary_notes", "WHOLE_MISSION", "ROUNDING_MARGIN_M"]

log = logging.getLogger(__name__)

#: item index used for problems of the mission as a whole (home position).
WHOLE_MISSION = -1
_END_TOL_M = 0.5
#: the ground end of the lift-off and touchdown legs left out of the touch test, metres
_GROUND_TRIM_M = 0.01



@dataclass(frozen=True, slots=True)
class ValidationReport:
    """Result of :func:`validate_mission`.

    Attributes
    ----------
    ok : bool
        No problem found.
    problems : tuple of (int, str)
        ``(item index, reason)``; index = seq in ``mission.items`` (0-based), or
        :data:`WHOLE_MISSION` (-1) for the home position.
    """

    ok: bool
    problems: tuple[tuple[int, str], ...]

    def __str__(self) -> str:
        if self.ok:
            return "mission OK"
        return "\n".join(f"item {i}: {r}" if i >= 0 else f"mission: {r}" for i, r in self.problems)


def stored_positions_local(mission: Mission, frame: LocalFrame, items: Sequence[tuple[int, MissionItem]], *,
                           stored: bool = True) -> NDArray[np.float64]:
    """Local positions of ``items``: as the vehicle stores them (:func:`exporters.raw.stored_position`)
    or, with ``stored=False``, as written."""
    raw = np.array([[it.x_lat_deg, it.y_lon_deg, it.z_alt_m] for _, it in items], dtype=np.float64).reshape(-1, 3)
    if stored:
        lat, lon, alt = stored_position(raw[:, 0], raw[:, 1], raw[:, 2], mission.firmware)
    else:
        lat, lon, alt = raw[:, 0], raw[:, 1], raw[:, 2]
    relative = np.array([it.frame == FRAME.GLOBAL_RELATIVE_ALT for _, it in items], dtype=bool)
    amsl = alt + np.where(relative, mission.home.alt_amsl_m, 0.0)
    return frame.from_wgs84(np.column_stack([lat, lon, amsl]))


def validate_mission(mission: Mission, frame: LocalFrame, checker: Any, cfg: MissionConfig,
                     takeoff_local_m: ArrayLike) -> ValidationReport:
    """Check everything the exporter promises before a file is written.

    Checks: firmware profile (commands, frames, NaN, inf), lat/lon ranges, capacity,
    home at the takeoff point, first NAV item a NAV_TAKEOFF at the takeoff point,
    last item a NAV_LAND there (within 0.5 m horizontally), no RTL, waypoint
    altitudes >= ``cfg.min_height_m`` above the takeoff point, gimbal pitch within
    ``cfg.pitch_min_deg .. pitch_max_deg`` (as sent and, on ArduPilot, as stored:
    whole degrees truncated toward zero), and every leg between consecutive
    positions AS THE VEHICLE STORES THEM (module docstring; takeoff climb and
    landing too) keeps at least ``checker.safety_distance_m``, with no tolerance,
    and enters no no-fly zone.  The minimum height is a planning floor applied to
    the plan's points (which sit exactly on it), so it is checked on the altitude
    as written (the ground itself, where it is a mesh, is covered by the
    clearance check at the stored positions).

    Parameters
    ----------
    mission : Mission
    frame : geo.LocalFrame
        The plan's local frame (the checker works in it).
    checker : object
        See the module docstring.
    cfg : MissionConfig
    takeoff_local_m : (3,) float64, local metres
        The takeoff ground point.

    Returns
    -------
    ValidationReport
    """
    profile = get_profile(mission.firmware)
    takeoff = np.asarray(takeoff_local_m, dtype=np.float64).reshape(3)
    problems: list[tuple[int, str]] = []
    items = list(mission.enumerated())

    # -- per item: firmware rules, ranges, pitch
    for seq, it in items:
        problems += [(seq, r) for r in profile.check_item(it)]
        if it.command in POSITIONAL_COMMANDS and it.frame != FRAME.MISSION:
            if not (math.isfinite(it.x_lat_deg) and -90.0 <= it.x_lat_deg <= 90.0):
                problems.append((seq, f"latitude {it.x_lat_deg} is outside [-90, 90]"))
            if not (math.isfinite(it.y_lon_deg) and -180.0 <= it.y_lon_deg <= 180.0):
                problems.append((seq, f"longitude {it.y_lon_deg} is outside [-180, 180]"))
            if not math.isfinite(it.z_alt_m):
                problems.append((seq, f"altitude {it.z_alt_m} is not finite"))
        if it.command == CMD.NAV_RETURN_TO_LAUNCH:
            problems.append((seq, "RTL flies a straight line that ignores the structure; end with the checked "
                                  "return leg and NAV_LAND instead"))
        if it.command == CMD.DO_GIMBAL_MANAGER_PITCHYAW and math.isfinite(it.param1):
            stored = float(math.trunc(float(np.float32(it.param1)))) if profile.gimbal_whole_degrees else it.param1
            if not cfg.pitch_allowed(it.param1):
                problems.append((seq, f"gimbal pitch {it.param1:.6g} deg is outside the gimbal range "
                                      f"{cfg.pitch_range_text()}"))
            elif not cfg.pitch_allowed(stored):
                problems.append((seq, f"gimbal pitch {it.param1:.6g} deg is stored by {mission.firmware} as "
                                      f"{stored:g} deg (whole degrees, truncated toward zero), outside the gimbal "
                                      f"range {cfg.pitch_range_text()}: write a whole degree"))
            if not -180.0 <= it.param2 <= 180.0:
                problems.append((seq, f"gimbal yaw {it.param2} deg is outside [-180, 180]"))
        if it.command == CMD.CONDITION_YAW and math.isfinite(it.param1) and not 0.0 <= it.param1 <= 360.0:
            problems.append((seq, f"CONDITION_YAW angle {it.param1} is outside [0, 360]"))

    # -- capacity
    cap = profile.max_mission_items(cfg)
    if len(items) > cap:
        problems.append((cap, f"item {cap} and later exceed the {mission.firmware} capacity of {cap} mission items "
                              f"({len(items)} items): split the mission or raise mission.max_items"))

    # -- home
    try:
        home_local = frame.from_wgs84([[mission.home.lat_deg, mission.home.lon_deg, mission.home.alt_amsl_m]])[0]
        if np.linalg.norm(home_local - takeoff) > _END_TOL_M:
            problems.append((WHOLE_MISSION, f"planned home is {np.linalg.norm(home_local - takeoff):.2f} m from the "
                                            "takeoff point"))
    except ValueError as exc:
        problems.append((WHOLE_MISSION, f"planned home cannot be located: {exc}"))

    # -- navigation positions
    nav = [(seq, it) for seq, it in items if it.command in NAV_COMMANDS and it.frame != FRAME.MISSION
           and all(math.isfinite(v) for v in (it.x_lat_deg, it.y_lon_deg, it.z_alt_m))
           and abs(it.x_lat_deg) <= 90.0]
    if not nav:
        problems.append((0, "the mission has no takeoff, waypoint or landing"))
        return _report(problems)
    pos = stored_positions_local(mission, frame, nav)
    written = stored_positions_local(mission, frame, nav, stored=False)
    first_nav = next(seq for seq, it in items if it.command in NAV_COMMANDS or it.command == CMD.NAV_RETURN_TO_LAUNCH)
    if nav[0][1].command != CMD.NAV_TAKEOFF or nav[0][0] != first_nav:
        problems.append((first_nav, "the mission must start with NAV_TAKEOFF at the takeoff point"))
    elif math.hypot(*(pos[0, :2] - takeoff[:2])) > _END_TOL_M:
        problems.append((nav[0][0], f"the takeoff is {math.hypot(*(pos[0, :2] - takeoff[:2])):.2f} m from the "
                                    "takeoff point (max 0.5 m)"))
    last = len(items) - 1
    if items[-1][1].command != CMD.NAV_LAND or nav[-1][0] != last:
        problems.append((last, "the mission must end with NAV_LAND at the takeoff point"))
    elif math.hypot(*(pos[-1, :2] - takeoff[:2])) > _END_TOL_M:
        problems.append((last, f"the landing is {math.hypot(*(pos[-1, :2] - takeoff[:2])):.2f} m from the "
                               "takeoff point (max 0.5 m)"))

    # -- the flown polyline: (a, b, item index of the leg's end, clearance checked?)
    safety = float(checker.safety_distance_m)
    a_list, b_list, who, clear_check = [], [], [], []
    cur = takeoff.copy()
    for k, (seq, it) in enumerate(nav):
        p = pos[k]
        if it.command == CMD.NAV_TAKEOFF:
            top = np.array([cur[0], cur[1], p[2]])
            low = np.array([cur[0], cur[1], min(cur[2] + safety, top[2])])
            a_list += [cur, low]; b_list += [low, top]; who += [seq, seq]; clear_check += [False, True]
            cur = top
        elif it.command == CMD.NAV_LAND:
            above = np.array([p[0], p[1], cur[2]])
            ground = np.array([p[0], p[1], takeoff[2]])
            low = np.array([p[0], p[1], min(ground[2] + safety, above[2])])
            a_list += [cur, above, low]; b_list += [above, low, ground]; who += [seq] * 3
            clear_check += [True, True, False]
            cur = ground
        else:
            height = written[k, 2] - takeoff[2]
            if height < cfg.min_height_m - 1e-6:
                problems.append((seq, f"waypoint is {height:.2f} m above the takeoff point, below "
                                      f"mission.min_height_m = {cfg.min_height_m}"))
            a_list.append(cur); b_list.append(p); who.append(seq); clear_check.append(True)
            cur = p
    A, B = np.array(a_list), np.array(b_list)
    clear = np.asarray(checker.segment_clearance_m(A, B), dtype=np.float64)
    hit = np.asarray(checker.segments_hit_zones(A, B), dtype=bool)
    # Whatever the safety distance says: no leg may touch or enter a mesh (a second, independent test). The
    # lift-off and touchdown legs stand on the ground at one end: their lowest centimetre is not tested.
    At, Bt = A.copy(), B.copy()
    for j in np.flatnonzero(~np.asarray(clear_check, bool)):
        d = B[j] - A[j]
        L = float(np.linalg.norm(d))
        if L > 0:
            f = min(1.0, _GROUND_TRIM_M / L)
            if abs(A[j, 2] - takeoff[2]) <= abs(B[j, 2] - takeoff[2]):
                At[j] = A[j] + f * d
            else:
                Bt[j] = B[j] - f * d
    touch = np.asarray(checker.segments_touch_structure(At, Bt), dtype=bool)
    reported: set[tuple[int, str]] = set()
    for j in range(len(A)):
        seq = who[j]
        if touch[j] and (seq, "touch") not in reported:
            reported.add((seq, "touch"))
            problems.append((seq, f"the leg to {items[seq][1].label or f'mission item {seq}'} touches or passes "
                                  "through the structure (or lies inside it)"))
        if clear_check[j] and clear[j] < safety and (seq, "clear") not in reported:
            reported.add((seq, "clear"))
            problems.append((seq, f"the leg to {items[seq][1].label or f'mission item {seq}'} comes "
                                  f"{_metres(clear[j], safety)} from the structure (at the positions the vehicle "
                                  f"stores), closer than the safety distance {safety} m"))
        if hit[j] and (seq, "zone") not in reported:
            reported.add((seq, "zone"))
            problems.append((seq, f"the leg to {items[seq][1].label or f'mission item {seq}'} enters a no-fly zone"))
    if np.asarray(checker.points_in_zones(takeoff[None]), dtype=bool)[0]:
        problems.append((nav[0][0], "the takeoff point is inside a no-fly zone"))
    if profile.name == "ardupilot" and cfg.firmware == "ardupilot":
        # a waypoint flown through (no hold) is a rounded corner, not the checked one (exporters.corners)
        for j, radius_m, clear_m in unclear_corners([it for _, it in nav], pos, takeoff, checker):
            seq = nav[j][0]
            problems.append((seq, f"ArduCopter flies through {items[seq][1].label or f'mission item {seq}'} "
                                  f"without stopping (no hold) and its rounded corner may stray {radius_m:.2f} m "
                                  f"from it, but it is {clear_m:.2f} m from the structure (needs safety "
                                  f"{safety} m + {radius_m:.2f} m) or within {radius_m:.2f} m of a no-fly zone: "
                                  "give it a hold"))
    problems += _roi_pitch_problems(mission, frame, items, cfg)
    return _report(problems)


#: a photo under an ROI looks from the STORED waypoint to the STORED ROI (1e-7 deg, whole centimetres: about
#: 1 cm each, 0.003 deg at 200 m), so a pose planned exactly at a gimbal limit can come out this far beyond it;
#: the gimbal stops at its limit, 0.003 deg from the planned direction, so that much is accepted (degrees)
ROI_PITCH_TOLERANCE_DEG = 0.01


def _roi_pitch_problems(mission: Mission, frame: LocalFrame, items: list[tuple[int, MissionItem]],
                        cfg: MissionConfig) -> list[tuple[int, str]]:
    """A photo taken under an ROI looks from the stored waypoint to the stored ROI: that pitch must be in range."""
    rows = [(seq, it) for seq, it in items if (it.command in NAV_COMMANDS or it.command == CMD.DO_SET_ROI_LOCATION)
            and it.frame != FRAME.MISSION and all(math.isfinite(v) for v in (it.x_lat_deg, it.y_lon_deg, it.z_alt_m))
            and abs(it.x_lat_deg) <= 90.0]
    if not any(it.command == CMD.DO_SET_ROI_LOCATION for _, it in rows):
        return []
    local = dict(zip((seq for seq, _ in rows), stored_positions_local(mission, frame, rows)))
    out: list[tuple[int, str]] = []
    pos = roi = None
    for seq, it in items:
        if it.command in NAV_COMMANDS and it.command != CMD.NAV_TAKEOFF and seq in local:
            pos = local[seq]
        elif it.command == CMD.DO_SET_ROI_LOCATION:
            roi = (seq, local.get(seq))
        elif it.command in (CMD.DO_SET_ROI_NONE, CMD.DO_GIMBAL_MANAGER_PITCHYAW):
            roi = None
        elif it.command == CMD.IMAGE_START_CAPTURE and roi is not None and pos is not None and roi[1] is not None:
            d = roi[1] - pos
            if float(np.linalg.norm(d)) < 1.0:
                out.append((roi[0], "the ROI lies within 1 m of the photo position: its direction is undefined"))
                continue
            _, pitch = frame.direction_to_yaw_pitch(d[None])
            p = float(pitch[0])
            if not cfg.pitch_allowed(p) and not (cfg.pitch_min_deg - ROI_PITCH_TOLERANCE_DEG <= p
                                                 <= cfg.pitch_max_deg + ROI_PITCH_TOLERANCE_DEG):
                out.append((roi[0], f"the ROI makes the camera look at pitch {float(pitch[0]):.6g} deg from the photo "
                                    f"position (item {seq}), outside the gimbal range {cfg.pitch_range_text()}"))
    return out


def _metres(value: float, safety: float) -> str:
    """A clearance with enough decimals to show it is below ``safety`` (0.499996 m, not 0.500 m)."""
    for decimals in (3, 4, 5, 6, 7, 8, 9):
        if round(value, decimals) < safety:
            return f"{value:.{decimals}f} m"
    return f"{value!r} m"


def _report(problems: list[tuple[int, str]]) -> ValidationReport:
    for i, r in problems:
        log.info("mission item %d: %s", i, r)
    return ValidationReport(ok=not problems, problems=tuple(problems))


def require_valid(report: ValidationReport) -> None:
    """Raise :class:`MissionValidationError` listing the problems unless ``report.ok``."""
    if not report.ok:
        shown = "; ".join(f"item {i}: {r}" if i >= 0 else f"mission: {r}" for i, r in report.problems[:5])
        more = f"; and {len(report.problems) - 5} more" if len(report.problems) > 5 else ""
        raise MissionValidationError(
            f"the mission failed validation ({len(report.problems)} problem(s)), nothing was written: {shown}{more}",
            report.problems)


def min_rtl_alt_m(structure_top_z_m: float, takeoff_local_m: ArrayLike, *, margin_m: float = 2.0) -> float:
    """Minimum RTL altitude above home that clears the structure on a straight return.

    Parameters
    ----------
    structure_top_z_m : float
        Highest point of the structure and obstacles, local z, metres.
    takeoff_local_m : (3,) float64
        The takeoff / home ground point, local metres.
    margin_m : float
        Clearance above the top (use at least the safety distance; the default 2 m
        also covers barometric altitude drift).

    Returns
    -------
    float
        Metres above home, rounded up to 0.1 m (ArduPilot RTL_ALT is in cm: x 100).
    """
    z0 = float(np.asarray(takeoff_local_m, dtype=np.float64).reshape(3)[2])
    return math.ceil((float(structure_top_z_m) - z0 + float(margin_m)) * 10.0 - 1e-9) / 10.0


def summary_notes(cfg: MissionConfig, *, max_pitch_deg: float | None = None, min_pitch_deg: float | None = None,
                  rtl_alt_m: float | None = None) -> list[str]:
    """Autopilot settings the mission assumes, one line each (for the user / the report).

    Parameters
    ----------
    cfg : MissionConfig
    max_pitch_deg, min_pitch_deg : float, optional
        Extreme gimbal pitches in the mission (default: the configured range).
    rtl_alt_m : float, optional
        From :func:`min_rtl_alt_m`.
    """
    top = cfg.pitch_max_deg if max_pitch_deg is None else max_pitch_deg
    low = cfg.pitch_min_deg if min_pitch_deg is None else min_pitch_deg
    notes: list[str] = []
    if cfg.firmware == "ardupilot":
        notes += [
            f"MNT1_PITCH_MAX must be >= {math.ceil(top)} (the firmware default +20 silently clamps upward shots)",
            f"MNT1_PITCH_MIN must be <= {math.floor(low)} (-90 for nadir shots)",
            "a mount must be configured (MNT1_TYPE) and a camera (CAM1_TYPE) such that IMAGE_START_CAPTURE "
            "(camera id 0 = all) triggers it; check with one test shot",
            ("WP_YAW_BEHAVIOR: any value (2, the default, is fine); a DO_SET_ROI_LOCATION sent when the vehicle "
             "leaves a pose points the gimbal (and, tilt-only, the heading) at the next one during the leg "
             "(mission.pointing = 'approach'); poses steeper than 85 deg use CONDITION_YAW at the stop"
             if cfg.pointing_mode == "approach" else
             "WP_YAW_BEHAVIOR: the default (2) is fine; CONDITION_YAW sets each pose's heading"),
            "ATC_SLEW_YAW default (6000 cdeg/s) is assumed by the hold sizing "
            f"({cfg.yaw_rate_deg_s:g} deg/s, mission.yaw_rate_deg_s)",
        ]
        if cfg.pointing_mode == "approach":
            notes.append("the photo is triggered when the hold at the pose ends and the next pose's ROI follows "
                         "at once: a camera that exposes later than its trigger (shutter lag) may see the gimbal "
                         "already turning; the SITL servo camera exposes at the trigger")
        if cfg.capture == "fly_through":
            notes.append("mission.capture = 'fly_through': a pose flown through is a waypoint without a hold and "
                         "its photo is triggered when ArduCopter counts it reached (mid-way through the blend into "
                         "the next leg), at the pose's speed (DO_CHANGE_SPEED, from camera.exposure_s and "
                         "camera.blur_max_px); WPNAV_RADIUS, WPNAV_ACCEL and WPNAV_JERK may keep their defaults "
                         "(the corner-rounding bound does not depend on them), and the camera must expose within "
                         "camera.trigger_latency_s of the trigger (the coverage recount assumes it)")
        if cfg.gimbal == "pan_tilt" and cfg.pointing_mode == "approach":
            notes.append("pan-tilt gimbal: the ROI pans the gimbal (MNT1_YAW_MIN/MAX must allow the full circle: "
                         "-180 / 180); the vehicle heading follows WP_YAW_BEHAVIOR")
        elif cfg.gimbal == "pan_tilt":
            notes.append("pan-tilt gimbal: MNT1_YAW_MIN/MAX may be limited; the vehicle turns to each pose anyway")
        elif cfg.pointing_mode == "approach":
            notes.append("tilt-only gimbal: the camera yaw is the vehicle heading, which the ROI turns during each "
                         "leg; what the leg leaves of the turn is waited out in the hold at the pose")
        else:
            notes.append("tilt-only gimbal: the camera yaw comes from the vehicle heading (CONDITION_YAW); the "
                         "settle after each turn grows with the turn (mission.turn_settle_factor)")
        notes.append("gimbal angles are written as whole degrees: ArduPilot stores DO_GIMBAL_MANAGER_PITCHYAW "
                     "pitch / yaw as whole degrees (truncated toward zero) and flies the stored value")
        profile = get_profile(cfg.firmware)
        if cfg.max_items is None:
            notes.append(f"mission storage: a stock ArduPilot Copter holds {profile.capacity_items} rows "
                         f"({profile.capacity_items - 1} mission items + home); each mission here fits in it. "
                         "For longer missions set BRD_SD_MISSION (kB of SD card for missions) and then "
                         "mission.max_items to the capacity it gives")
        elif cfg.max_items <= profile.capacity_items:
            notes.append(f"mission storage: mission.max_items = {cfg.max_items} rows (home included), within the "
                         f"{profile.capacity_items} rows a stock ArduPilot Copter holds (BRD_SD_MISSION raises that)")
        else:
            notes.append(f"mission storage: mission.max_items = {cfg.max_items} rows (home included) is assumed; "
                         f"a stock ArduPilot Copter holds {profile.capacity_items}, so BRD_SD_MISSION (kB of SD "
                         f"card for missions) must be set to a size that stores {cfg.max_items} rows")
        if rtl_alt_m is not None:
            notes.append(f"RTL_ALT must be >= {math.ceil(rtl_alt_m * 100):d} cm ({rtl_alt_m:.1f} m) so an RTL clears "
                         "the structure; set RTL_CONE_SLOPE 0 so RTL does not lower it near home")
        notes.append("altitudes are relative to the home set at arming: arm at the planned takeoff point"
                     if cfg.alt_mode == "relative" else "altitudes are AMSL (frame 0): check the GPS altitude datum")
    else:
        notes += [
            "PX4 profile: designed from the MAVLink notes, NOT flown in a simulator; fly it in SITL first",
            "the gimbal must be driven by PX4's gimbal manager (MNT_MODE_IN / MNT_MODE_OUT set) for "
            "DO_GIMBAL_MANAGER_PITCHYAW, and its pitch range must cover "
            f"[{math.floor(low)}, {math.ceil(top)}] deg",
            "a camera must be configured so IMAGE_START_CAPTURE triggers it",
            "the vehicle heading comes from NAV_WAYPOINT yaw (param 4); MIS_YAW_TMT / MIS_YAW_ERR decide how long "
            "PX4 waits for it",
            f"mission storage: {get_profile('px4').capacity_items if cfg.max_items is None else cfg.max_items} "
            "items assumed (PX4 default NuttX builds hold 500; mission.max_items)",
        ]
        if rtl_alt_m is not None:
            notes.append(f"RTL_RETURN_ALT must be >= {rtl_alt_m:.1f} m so an RTL clears the structure")
    return notes
