"""How long a mission takes to fly: a kinematic model of ArduCopter's AUTO mode, calibrated in SITL.

The estimate walks the mission item by item as ArduCopter executes it
(research/ardupilot_sitl.md sections 3 and 6):

* **Legs.** Between consecutive navigation items the vehicle flies a straight
  leg with a trapezoidal speed profile (acceleration ``accel_m_s2``, top speed
  the latest DO_CHANGE_SPEED, vertical speed capped at WPNAV_SPEED_UP / _DN).
* **Stops.** It comes to rest at a waypoint with a hold (``param1 > 0``), at a
  waypoint followed by another at the same position (the per-pose arrival),
  before NAV_LAND and at the end of NAV_TAKEOFF: ArduCopter only blends into
  the next leg when the current waypoint has no hold and the next navigation
  item is a waypoint (``ModeAuto::set_next_wp``). Each stop costs
  ``stop_overhead_s`` on top of the profile (the jerk-limited S-curve tail and
  the arrival check).
* **Pass-through waypoints** (hold 0, next item a waypoint) are flown at a
  corner speed that falls with the turn: ``v = V * max(0, cos(turn))``, plus
  ``pass_overhead_s``. A turn of 90 deg or more is a stop.
* **Holds, turns and delays.** DO / CONDITION items after a navigation item
  run while the next one flies or holds; the next item then takes the longer
  of its own time and the chain's (CONDITION_DELAY seconds, CONDITION_YAW
  turns at ``turn_rate_deg_s`` plus ``turn_overhead_s``).
* **Takeoff and landing.** NAV_TAKEOFF climbs at WPNAV_SPEED_UP after
  ``takeoff_overhead_s`` (spool-up, arming checks); NAV_LAND flies level to
  its position, descends at WPNAV_SPEED_DN down to LAND_ALT_LOW and at
  LAND_SPEED below it, then spends ``land_overhead_s`` on touchdown detection.

Calibration (:data:`SITL_CALIBRATION` holds the figures): the built-in
bridge's mission flown in ArduCopter SITL (4.7-dev, quad, ``--speedup 10``)
took 191 s from mission start to the first photo (143.6 m over 80 grid
waypoints) and 138 s from the last photo to touchdown (109.3 m over 56
waypoints), i.e. about 0.75 m/s at a 3 m/s cruise; single turns took 0.8 s
(31 deg), 1.7-1.8 s (90 deg), 1.9 s (100 deg), 2.0-2.1 s (110 deg). The yaw
figures give ``turn_rate_deg_s`` and ``turn_overhead_s`` by a straight-line
fit; the transit figures give ``pass_overhead_s`` and ``stop_overhead_s``
(``benchmarks/bench_flight_time.py`` re-derives them from the planned
missions and prints the residuals). The parameters are ArduPilot defaults
otherwise (WPNAV_ACCEL 250 cm/s/s, WPNAV_SPEED_UP 250 cm/s, WPNAV_SPEED_DN
150 cm/s, LAND_SPEED 50 cm/s, LAND_ALT_LOW 10 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from exporters.config import MissionConfig
from exporters.mission import Mission, MissionItem
from exporters.profiles import CMD, FRAME, NAV_COMMANDS
from geo import GeoAnchor, LocalFrame

__all__ = ["FlightTimeModel", "DEFAULT_TIME_MODEL", "SITL_CALIBRATION", "item_times_s", "estimated_flight_time_s",
           "leg_time_s", "polyline_time_s", "takeoff_time_s", "landing_time_s", "reachable_speed_m_s", "sitl_residuals"]

#: positions closer than this are "the same position" (the per-pose arrival + hold pair), metres
_SAME_POSITION_M = 0.05


@dataclass(frozen=True, kw_only=True, slots=True)
class FlightTimeModel:
    """Parameters of the flight-time estimate (ArduCopter defaults, calibrated in SITL).

    Attributes
    ----------
    accel_m_s2 : float
        Horizontal acceleration along a leg (WPNAV_ACCEL), m/s^2.
    jerk_m_s3 : float
        Jerk limit of the S-curves (WPNAV_JERK), m/s^3.
    speed_up_m_s, speed_dn_m_s : float
        Vertical speed limits (WPNAV_SPEED_UP / WPNAV_SPEED_DN), m/s.
    accel_z_m_s2 : float
        Vertical acceleration (WPNAV_ACCEL_Z), m/s^2.
    land_speed_m_s : float
        Final descent speed below ``land_alt_low_m`` (LAND_SPEED), m/s.
    land_alt_low_m : float
        Height above home where the landing slows to ``land_speed_m_s`` (LAND_ALT_LOW), m.
    stop_overhead_s : float
        Extra time of each stop beyond the trapezoidal profile, s (calibrated).
    pass_overhead_s : float
        Extra time of each pass-through waypoint, s (calibrated).
    turn_rate_deg_s : float
        Yaw rate of a CONDITION_YAW turn, deg/s (fitted to the measured turn times).
    turn_overhead_s : float
        Fixed part of a CONDITION_YAW turn (start and the final 2 deg), s.
    takeoff_overhead_s : float
        Spool-up and takeoff checks before the climb, s.
    land_overhead_s : float
        Touchdown detection and disarm after the descent, s.
    """

    accel_m_s2: float = 2.5
    jerk_m_s3: float = 1.0
    speed_up_m_s: float = 2.5
    speed_dn_m_s: float = 1.5
    accel_z_m_s2: float = 1.0
    land_speed_m_s: float = 0.5
    land_alt_low_m: float = 10.0
    stop_overhead_s: float = 0.7
    pass_overhead_s: float = 0.2
    turn_rate_deg_s: float = 63.2
    turn_overhead_s: float = 0.31
    takeoff_overhead_s: float = 5.0
    land_overhead_s: float = 0.5

    def turn_s(self, heading_change_deg: float) -> float:
        """Time of a CONDITION_YAW turn by ``heading_change_deg`` (sign ignored, wrapped to [0, 180]), s."""
        turn = abs((float(heading_change_deg) + 180.0) % 360.0 - 180.0)
        return 0.0 if turn < 1e-9 else self.turn_overhead_s + turn / self.turn_rate_deg_s


DEFAULT_TIME_MODEL = FlightTimeModel()

#: The SITL figures the model is calibrated on (research/ardupilot_sitl.md section 6).
SITL_CALIBRATION = {
    "transit_to_first_photo": {"length_m": 143.6, "waypoints": 80, "seconds": 191.0},
    "last_photo_to_landing": {"length_m": 109.3, "waypoints": 56, "seconds": 138.0},
    "turns_deg_s": [(31.0, 0.8), (90.0, 1.75), (100.0, 1.9), (110.0, 2.05)],
    "flights_s": [1024.5, 962.4],
    "flight_items": [698, 682],
}


def _ramp(dv_m_s: float, accel_m_s2: float, jerk_m_s3: float) -> float:
    """Time of a jerk-limited speed change by ``dv_m_s`` (S-curve: jerk, [constant accel], jerk), s."""
    dv = abs(float(dv_m_s))
    if dv <= 0.0:
        return 0.0
    if jerk_m_s3 <= 0.0 or not math.isfinite(jerk_m_s3):
        return dv / accel_m_s2
    if dv <= accel_m_s2 * accel_m_s2 / jerk_m_s3:
        return 2.0 * math.sqrt(dv / jerk_m_s3)
    return dv / accel_m_s2 + accel_m_s2 / jerk_m_s3


def _ramp_distance(v0: float, v1: float, accel_m_s2: float, jerk_m_s3: float) -> float:
    """Distance of a jerk-limited change from ``v0`` to ``v1`` (the S-curve is symmetric: mean speed), m."""
    return 0.5 * (v0 + v1) * _ramp(v1 - v0, accel_m_s2, jerk_m_s3)


def reachable_speed_m_s(v0_m_s: float, distance_m: float, v_max_m_s: float, accel_m_s2: float,
                        jerk_m_s3: float) -> float:
    """Highest speed reachable from ``v0_m_s`` within ``distance_m`` (also: lowest it can brake from, mirrored)."""
    lo, hi = float(v0_m_s), float(v_max_m_s)
    if hi <= lo or _ramp_distance(lo, hi, accel_m_s2, jerk_m_s3) <= distance_m:
        return max(lo, hi) if hi > lo else hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _ramp_distance(v0_m_s, mid, accel_m_s2, jerk_m_s3) <= distance_m:
            lo = mid
        else:
            hi = mid
    return lo


def leg_time_s(distance_m: float, v_max_m_s: float, accel_m_s2: float, v_in_m_s: float = 0.0,
               v_out_m_s: float = 0.0, jerk_m_s3: float = math.inf) -> float:
    """Time over a straight leg with a jerk-limited (S-curve) speed profile.

    Parameters
    ----------
    distance_m : float
        Leg length, m (>= 0).
    v_max_m_s : float
        Top speed, m/s (> 0).
    accel_m_s2 : float
        Largest acceleration and deceleration, m/s^2 (> 0).
    v_in_m_s, v_out_m_s : float
        Speeds at the start and the end, m/s; they must be reachable from each
        other within the leg (the callers' forward / backward passes ensure it).
    jerk_m_s3 : float
        Jerk limit, m/s^3 (inf: a trapezoidal profile).

    Returns
    -------
    float
        Seconds.
    """
    d = float(distance_m)
    if d <= 0.0:
        return 0.0
    a, j = float(accel_m_s2), float(jerk_m_s3)
    v0 = min(float(v_in_m_s), v_max_m_s)
    v1 = min(float(v_out_m_s), v_max_m_s)

    def ramps(vp: float) -> float:
        return _ramp_distance(v0, vp, a, j) + _ramp_distance(v1, vp, a, j)

    lo, hi = max(v0, v1), float(v_max_m_s)
    if ramps(hi) <= d:
        vp = hi
    else:
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if ramps(mid) <= d:
                lo = mid
            else:
                hi = mid
        vp = lo
    t = _ramp(vp - v0, a, j) + _ramp(vp - v1, a, j)
    rest = d - ramps(vp)
    if rest > 0 and vp > 0:
        t += rest / vp
    return float(t)


@dataclass(slots=True)
class _Nav:
    seq: int
    kind: int                     # the NAV command
    p: NDArray[np.float64]        # end position, local metres
    speed_m_s: float              # horizontal speed limit on the leg to it
    hold_s: float
    chain_s: float = 0.0          # DO/CONDITION work that runs while this item flies / holds


def _leg_speed_cap(d: NDArray[np.float64], speed_m_s: float, m: FlightTimeModel) -> tuple[float, float]:
    """(length, top speed along the leg) with the vertical component within the climb / sink limits."""
    L = float(np.linalg.norm(d))
    if L <= 1e-12:
        return 0.0, speed_m_s
    vz = abs(float(d[2])) / L
    vh = math.hypot(float(d[0]), float(d[1])) / L
    lim_z = m.speed_up_m_s if d[2] > 0 else m.speed_dn_m_s
    v = speed_m_s if vh > 1e-9 else lim_z
    if vz > 1e-9:
        v = min(v, lim_z / vz)
    return L, v


def _turn_cos(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na < 1e-9 or nb < 1e-9:
        return -1.0
    return float(a @ b) / (na * nb)


def _simulate(start_m: NDArray[np.float64], navs: Sequence[_Nav], m: FlightTimeModel) -> NDArray[np.float64]:
    """Seconds spent on each navigation item (its leg, its stop, its hold, and its chain)."""
    n = len(navs)
    times = np.zeros(n)
    if n == 0:
        return times
    pts = [np.asarray(start_m, np.float64)] + [q.p for q in navs]
    legs = [pts[k + 1] - pts[k] for k in range(n)]
    lengths = np.zeros(n)
    vmax = np.zeros(n)
    for k, q in enumerate(navs):
        lengths[k], vmax[k] = _leg_speed_cap(legs[k], q.speed_m_s, m)
    # speed at the end of each leg: 0 at a stop, the corner speed at a pass-through
    v_end = np.zeros(n)
    stop = np.ones(n, bool)
    for k, q in enumerate(navs):
        if k + 1 >= n or q.kind != CMD.NAV_WAYPOINT or q.hold_s > 0 or navs[k + 1].kind != CMD.NAV_WAYPOINT:
            continue
        if lengths[k + 1] < _SAME_POSITION_M or lengths[k] < _SAME_POSITION_M:
            continue
        c = _turn_cos(legs[k], legs[k + 1])
        if c <= 0.0:
            continue
        stop[k] = False
        v_end[k] = min(vmax[k], vmax[k + 1]) * c
    # forward / backward passes: each end speed reachable within its legs
    v_start = 0.0
    for k in range(n):
        v_end[k] = min(v_end[k], reachable_speed_m_s(v_start, lengths[k], vmax[k], m.accel_m_s2, m.jerk_m_s3))
        v_start = v_end[k]
    for k in range(n - 1, 0, -1):
        v_end[k - 1] = min(v_end[k - 1], reachable_speed_m_s(v_end[k], lengths[k], vmax[k], m.accel_m_s2, m.jerk_m_s3))
    v_in = 0.0
    for k, q in enumerate(navs):
        if q.kind == CMD.NAV_TAKEOFF:
            t = takeoff_time_s(max(0.0, float(legs[k][2])), m)
        elif q.kind == CMD.NAV_LAND:
            horiz = math.hypot(float(legs[k][0]), float(legs[k][1]))
            t = ((leg_time_s(horiz, q.speed_m_s, m.accel_m_s2, v_in, 0.0, m.jerk_m_s3) + m.stop_overhead_s
                  if horiz >= _SAME_POSITION_M else 0.0) + landing_time_s(max(0.0, -float(legs[k][2])), m))
        else:
            t = 0.0
            if lengths[k] >= _SAME_POSITION_M:         # shorter: the same position (coordinate rounding)
                t = leg_time_s(lengths[k], vmax[k], m.accel_m_s2, v_in, v_end[k], m.jerk_m_s3)
                t += m.stop_overhead_s if stop[k] else m.pass_overhead_s
            t += max(0.0, q.hold_s)
        times[k] = max(t, q.chain_s)
        v_in = v_end[k]
    return times


def takeoff_time_s(climb_m: float, model: FlightTimeModel = DEFAULT_TIME_MODEL) -> float:
    """NAV_TAKEOFF: spool-up and a vertical climb of ``climb_m`` metres, seconds."""
    return float(model.takeoff_overhead_s + leg_time_s(climb_m, model.speed_up_m_s, model.accel_z_m_s2))


def landing_time_s(drop_m: float, model: FlightTimeModel = DEFAULT_TIME_MODEL) -> float:
    """NAV_LAND's vertical descent of ``drop_m`` metres and touchdown detection, seconds."""
    fast = max(0.0, float(drop_m) - model.land_alt_low_m)
    return float(fast / model.speed_dn_m_s + (float(drop_m) - fast) / model.land_speed_m_s + model.land_overhead_s)


def _local_frame(mission: Mission) -> LocalFrame:
    h = mission.home
    return LocalFrame.from_anchor(GeoAnchor(lat_deg=h.lat_deg, lon_deg=h.lon_deg, alt_amsl_m=h.alt_amsl_m))


def _navs(mission: Mission, cfg: MissionConfig, frame: LocalFrame, m: FlightTimeModel,
          heading_deg: float | None) -> tuple[NDArray[np.float64], list[_Nav], float]:
    """The mission as navigation events; DO/CONDITION chains attached to the item they run beside."""
    home = mission.home
    home_local = frame.from_wgs84([[home.lat_deg, home.lon_deg, home.alt_amsl_m]])[0]
    nav_items: list[tuple[int, MissionItem]] = [(s, it) for s, it in mission.enumerated() if it.command in NAV_COMMANDS]
    if not nav_items:
        return home_local, [], 0.0
    q = np.array([[it.x_lat_deg, it.y_lon_deg,
                   it.z_alt_m + (home.alt_amsl_m if it.frame == FRAME.GLOBAL_RELATIVE_ALT else 0.0)]
                  for _, it in nav_items], np.float64)
    local = frame.from_wgs84(q)
    speed = cfg.cruise_speed_m_s
    chain = 0.0
    heading = heading_deg
    navs: list[_Nav] = []
    k_nav = 0
    cur = home_local
    for seq, it in mission.enumerated():
        if it.command == CMD.DO_CHANGE_SPEED and it.param2 > 0:
            speed = float(it.param2)
        elif it.command == CMD.CONDITION_DELAY:
            chain += max(0.0, float(it.param1))
        elif it.command == CMD.CONDITION_YAW:
            if heading is not None:
                chain += m.turn_s(float(it.param1) - heading)
            else:
                chain += m.turn_s(180.0)
            heading = float(it.param1)
        if it.command in NAV_COMMANDS:
            p = local[k_nav].copy()
            if it.command == CMD.NAV_TAKEOFF:
                p = np.array([cur[0], cur[1], p[2]])
            elif it.command == CMD.NAV_LAND:
                p = np.array([p[0], p[1], home_local[2]])
            hold = float(it.param1) if it.command == CMD.NAV_WAYPOINT and math.isfinite(it.param1) else 0.0
            navs.append(_Nav(seq=seq, kind=it.command, p=p, speed_m_s=speed, hold_s=hold, chain_s=chain))
            chain = 0.0
            cur = p
            k_nav += 1
    return home_local, navs, chain


def item_times_s(mission: Mission, cfg: MissionConfig, *, model: FlightTimeModel = DEFAULT_TIME_MODEL,
                 frame: LocalFrame | None = None, heading_deg: float | None = None) -> NDArray[np.float64]:
    """Estimated seconds booked on each mission item (the sum is the flight time).

    A navigation item carries its leg, stop or corner, hold, and the DO /
    CONDITION chain that runs beside it; DO / CONDITION items carry 0 (their
    work is booked on the navigation item they run beside).

    Parameters
    ----------
    mission : Mission
    cfg : MissionConfig
        For the default cruise speed (until the first DO_CHANGE_SPEED).
    model : FlightTimeModel
    frame : geo.LocalFrame, optional
        Any frame near the mission; default: one anchored at the mission's home.
    heading_deg : float, optional
        Vehicle heading before the first CONDITION_YAW (default: unknown, the
        first turn is counted as 180 deg).

    Returns
    -------
    (len(mission),) float64
        Seconds per item.
    """
    fr = frame if frame is not None else _local_frame(mission)
    start, navs, tail = _navs(mission, cfg, fr, model, heading_deg)
    out = np.zeros(len(mission))
    t = _simulate(start, navs, model)
    for k, q in enumerate(navs):
        out[q.seq] = t[k]
    if len(mission):
        out[-1] += tail
    return out


def estimated_flight_time_s(mission: Mission, cfg: MissionConfig, *, model: FlightTimeModel = DEFAULT_TIME_MODEL,
                            frame: LocalFrame | None = None) -> float:
    """Estimated flight time of ``mission`` from takeoff to touchdown, seconds (see the module notes)."""
    return float(item_times_s(mission, cfg, model=model, frame=frame).sum())


def polyline_time_s(points_m: NDArray[np.float64], speed_m_s: float, *, hold_s: float = 0.0,
                    model: FlightTimeModel = DEFAULT_TIME_MODEL) -> float:
    """Time to fly ``points_m`` (k, 3) as waypoints from rest to rest, each corner a stop with ``hold_s``.

    Used to cost transits before their items exist (they are flown with a hold
    at every corner, see :mod:`exporters.build`).
    """
    p = np.asarray(points_m, np.float64).reshape(-1, 3)
    total = 0.0
    for k in range(len(p) - 1):
        L, v = _leg_speed_cap(p[k + 1] - p[k], speed_m_s, model)
        if L < _SAME_POSITION_M:
            continue
        total += leg_time_s(L, v, model.accel_m_s2, jerk_m_s3=model.jerk_m_s3) + model.stop_overhead_s
        if k + 1 < len(p) - 1:
            total += hold_s
    return float(total)


def sitl_residuals(flight1: Mission, flight2: Mission, cfg: MissionConfig, *,
                   model: FlightTimeModel = DEFAULT_TIME_MODEL) -> dict[str, dict[str, float]]:
    """The model against the SITL flights of :data:`SITL_CALIBRATION`, segment by segment.

    ``flight1`` / ``flight2`` are the built-in bridge's two grid-transit flights
    (tests/data/sitl): the first ends with the long return along the grid, the
    second starts with the long approach. They are the same kind of mission as
    the flown ones but not the same files, so each SITL figure is scaled to them
    (segments by the mean of the waypoint and the length ratios, flights by the
    item ratio).

    Returns
    -------
    dict
        ``{segment: {"estimate_s", "sitl_scaled_s", "relative_error"}}`` for
        ``transit_to_first_photo``, ``last_photo_to_landing``, ``flight_1`` and ``flight_2``.
    """
    cal = SITL_CALIBRATION
    out: dict[str, dict[str, float]] = {}

    def seg(mission: Mission, first: bool) -> tuple[float, float, int]:
        fr = _local_frame(mission)
        t = item_times_s(mission, cfg, model=model, frame=fr)
        cmds = [it.command for it in mission.items]
        photos = [i for i, c in enumerate(cmds) if c == CMD.IMAGE_START_CAPTURE]
        k_photo = photos[0] if first else photos[-1]
        navs = [i for i, c in enumerate(cmds) if c in NAV_COMMANDS]
        arrive = max(i for i in navs if i < k_photo)
        hold = min(i for i in navs if i > k_photo)
        yaw = next(mission.items[i].param1 for i in range(arrive, k_photo) if cmds[i] == CMD.CONDITION_YAW)
        settle = sum(mission.items[i].param1 for i in range(arrive, k_photo) if cmds[i] == CMD.CONDITION_DELAY)
        prev = max(i for i in navs if i < arrive)
        pos = fr.from_wgs84([[mission.items[i].x_lat_deg, mission.items[i].y_lon_deg,
                              mission.items[i].z_alt_m + mission.home.alt_amsl_m] for i in (prev, arrive)])
        d = pos[1] - pos[0]
        heading = float(fr.direction_to_yaw_pitch(d[None])[0][0]) if math.hypot(d[0], d[1]) > 1e-6 else yaw
        chain = model.turn_s(yaw - heading) + settle
        sel = navs[:navs.index(arrive) + 1] if first else navs[navs.index(hold):]
        pts = fr.from_wgs84([[mission.items[i].x_lat_deg, mission.items[i].y_lon_deg,
                              mission.items[i].z_alt_m + mission.home.alt_amsl_m] for i in sel])
        length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        if first:
            est = float(t[:arrive + 1].sum()) + chain
        else:
            est = float(t[hold] - chain + t[hold + 1:].sum())
        return est, length, len(sel)

    for name, mission, first in (("transit_to_first_photo", flight2, True), ("last_photo_to_landing", flight1, False)):
        est, length, wps = seg(mission, first)
        ref = cal[name]
        scale = 0.5 * (wps / ref["waypoints"] + length / ref["length_m"])
        sitl = ref["seconds"] * scale
        out[name] = {"estimate_s": est, "sitl_scaled_s": sitl, "relative_error": est / sitl - 1.0}
    sitl_items = cal["flight_items"]
    for k, mission in enumerate((flight1, flight2)):
        est = estimated_flight_time_s(mission, cfg, model=model)
        sitl = cal["flights_s"][k] * len(mission) / sitl_items[k]
        out[f"flight_{k + 1}"] = {"estimate_s": est, "sitl_scaled_s": sitl, "relative_error": est / sitl - 1.0}
    return out
