"""Turn a plan.json dict into a flyable neutral :class:`~exporters.mission.Mission`.

Item sequence (every item carries a label)::

    NAV_TAKEOFF           vertical climb at the takeoff point to the plan's climb top
    DO_CHANGE_SPEED       cruise speed (runs when the takeoff completes)
    [WP climb top]        only when mission.takeoff_alt_m is below the climb top
    WP ...                outbound transit (plan ``transit.outbound_local_m``)
    per path point        WP, and for each pose at that path index the firmware's pose
                          items (exporters.profiles); after the first viewpoint a
                          DO_CHANGE_SPEED to the inspection (hover) speed, after the
                          last one back to cruise speed
    WP ...                return transit (plan ``transit.return_local_m``) down to the climb top
    NAV_LAND              at the takeoff point

RTL is never used (its straight line ignores the structure).  The speed item
comes right after the takeoff rather than before it: DO items act when the NAV
item before them completes (research/mavlink.md section 7), and after NAV_TAKEOFF
is where QGroundControl puts it (sample ArduPilotSITL-ArduCopter.plan).

Pose-less connector points on straight runs are dropped when
``merge_collinear`` is set and the point lies within 1 mm of the merged leg (so
the merged leg is the same set of points as the legs it replaces); when a
``checker`` is passed, every merged leg is re-checked with it as well and kept
unmerged if it fails.  :func:`exporters.validate.validate_mission` re-checks every
leg of the final mission in any case.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from exporters.config import MissionConfig
from exporters.errors import ExportError
from exporters.mission import HomePosition, Mission, MissionItem
from exporters.profiles import FRAME, FirmwareProfile, get_profile
from geo import LocalFrame

__all__ = ["build_mission", "build_missions", "COLLINEAR_TOL_M", "ENDPOINT_TOL_M"]

log = logging.getLogger(__name__)

#: a connector point is merged only when it lies this close to the merged leg (m).
COLLINEAR_TOL_M = 1e-3
#: plan polylines must start / end this close to the takeoff point and the path (m).
ENDPOINT_TOL_M = 0.5


@dataclass(frozen=True, slots=True)
class _Pt:
    """One flight position before it becomes items."""

    p: NDArray[np.float64]          # (3,) local metres
    label: str
    poses: tuple[tuple[int, Mapping[str, Any]], ...] = ()   # (pose index, pose dict)
    mergeable: bool = False
    path_index: int = -1            # >= 0 for inspection path points


def _points(plan: Mapping[str, Any], *keys: str) -> NDArray[np.float64]:
    obj: Any = plan
    for k in keys:
        if not isinstance(obj, Mapping) or k not in obj:
            raise ExportError(f"plan is missing {'.'.join(keys)} (see docs/outputs.md)")
        obj = obj[k]
    try:
        arr = np.asarray(obj, dtype=np.float64)
    except (TypeError, ValueError):
        raise ExportError(f"plan {'.'.join(keys)} is not a list of numbers") from None
    if arr.ndim == 1 and arr.shape[0] == 3:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] == 0:
        raise ExportError(f"plan {'.'.join(keys)} must be a non-empty (n, 3) list of local metres, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ExportError(f"plan {'.'.join(keys)} contains NaN or infinite coordinates")
    return arr


def _parse_poses(plan: Mapping[str, Any], n_path: int, cfg: MissionConfig) -> dict[int, list[tuple[int, Mapping[str, Any]]]]:
    poses = plan.get("poses", [])
    if not isinstance(poses, Sequence):
        raise ExportError("plan poses must be a list")
    by_index: dict[int, list[tuple[int, Mapping[str, Any]]]] = {}
    last = -1
    for k, pose in enumerate(poses):
        try:
            pi = int(pose["path_index"])
            pitch = float(pose["pitch_deg"])
            yaw = float(pose["yaw_north_deg"])
        except (KeyError, TypeError, ValueError):
            raise ExportError(f"pose {k} needs numeric path_index, pitch_deg and yaw_north_deg") from None
        if not 0 <= pi < n_path:
            raise ExportError(f"pose {k} has path_index {pi} outside the path (0..{n_path - 1})")
        if pi < last:
            raise ExportError(f"pose {k} (path_index {pi}) is out of path order (previous pose at {last})")
        last = pi
        if not (math.isfinite(pitch) and math.isfinite(yaw)):
            raise ExportError(f"pose {k} (path_index {pi}) has a non-finite pitch or yaw")
        if not cfg.pitch_min_deg <= pitch <= cfg.pitch_max_deg:
            raise ExportError(
                f"pose {k} (path_index {pi}) has gimbal pitch {pitch:.2f} deg outside the gimbal range "
                f"[{cfg.pitch_min_deg}, {cfg.pitch_max_deg}] (mission.pitch_min_deg / mission.pitch_max_deg)")
        by_index.setdefault(pi, []).append((k, pose))
    return by_index


def _horizontal(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return float(math.hypot(b[0] - a[0], b[1] - a[1]))


class _Plan:
    """The parsed plan geometry (local metres) shared by the builders."""

    def __init__(self, plan: Mapping[str, Any], cfg: MissionConfig) -> None:
        if not isinstance(plan, Mapping):
            raise ExportError(f"plan must be a dict (plan.json), got {type(plan).__name__}")
        self.takeoff = _points(plan, "takeoff", "local_m")[0]
        self.path = _points(plan, "path", "local_m")
        self.outbound = _points(plan, "transit", "outbound_local_m")
        self.ret = _points(plan, "transit", "return_local_m")
        self.poses = _parse_poses(plan, len(self.path), cfg)
        checks = [("transit.outbound_local_m[0]", self.outbound[0], self.takeoff, "the takeoff point"),
                  ("transit.outbound_local_m[-1]", self.outbound[-1], self.path[0], "path.local_m[0]"),
                  ("transit.return_local_m[0]", self.ret[0], self.path[-1], "path.local_m[-1]"),
                  ("transit.return_local_m[-1]", self.ret[-1], self.takeoff, "the takeoff point")]
        for name, a, b, what in checks:
            if np.linalg.norm(a - b) > ENDPOINT_TOL_M:
                raise ExportError(f"plan {name} = {a.tolist()} is not at {what} {b.tolist()}")
        if len(self.outbound) < 2 or len(self.ret) < 2:
            raise ExportError("plan transit legs need at least the ground point and the climb top")
        self.climb_top = self.outbound[1]
        if _horizontal(self.climb_top, self.takeoff) > ENDPOINT_TOL_M or self.climb_top[2] <= self.takeoff[2]:
            raise ExportError(f"plan transit.outbound_local_m[1] = {self.climb_top.tolist()} is not the top of a "
                              f"vertical climb from the takeoff point {self.takeoff.tolist()}")
        self.descent_top = self.ret[-2]
        if _horizontal(self.descent_top, self.takeoff) > ENDPOINT_TOL_M or self.descent_top[2] <= self.takeoff[2]:
            raise ExportError(f"plan transit.return_local_m[-2] = {self.descent_top.tolist()} is not above the "
                              f"takeoff point {self.takeoff.tolist()} (the landing must be a vertical descent)")

    def inspection_points(self, start: int, stop: int, with_poses: bool) -> list[_Pt]:
        pts = []
        for i in range(start, stop):
            poses = tuple(self.poses.get(i, ())) if with_poses else ()
            pts.append(_Pt(self.path[i], f"viewpoint {i}" if poses else f"path point {i}", poses,
                           mergeable=not poses, path_index=i if with_poses else -1))
        return pts


def _merge(points: list[_Pt], checker: Any | None) -> list[_Pt]:
    """Drop mergeable points lying on the straight leg between their kept neighbours."""
    if len(points) < 3:
        return points
    kept = [points[0]]
    dropped: list[_Pt] = []
    for i in range(1, len(points) - 1):
        cand, nxt = points[i], points[i + 1]
        a = kept[-1].p
        if cand.mergeable and _on_segment([q.p for q in dropped] + [cand.p], a, nxt.p):
            if checker is None or _leg_ok(checker, a, nxt.p):
                dropped.append(cand)
                continue
        kept.append(cand)
        dropped = []
    kept.append(points[-1])
    return kept


def _on_segment(qs: list[NDArray[np.float64]], a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
    ab = b - a
    L2 = float(ab @ ab)
    if L2 <= 1e-12:
        return all(np.linalg.norm(q - a) <= COLLINEAR_TOL_M for q in qs)
    for q in qs:
        t = float((q - a) @ ab) / L2
        if t < 0.0 or t > 1.0 or np.linalg.norm(a + t * ab - q) > COLLINEAR_TOL_M:
            return False
    return True


def _leg_ok(checker: Any, a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
    A, B = a[None], b[None]
    clear = float(np.asarray(checker.segment_clearance_m(A, B))[0])
    hit = bool(np.asarray(checker.segments_hit_zones(A, B))[0])
    return clear >= float(checker.safety_distance_m) and not hit


def _dedupe(points: list[_Pt]) -> list[_Pt]:
    """Drop pose-less points that repeat the previous position."""
    out: list[_Pt] = []
    for q in points:
        if out and q.mergeable and np.linalg.norm(q.p - out[-1].p) <= 1e-9:
            continue
        out.append(q)
    return out


class _Emitter:
    def __init__(self, plan: _Plan, frame: LocalFrame, cfg: MissionConfig, profile: FirmwareProfile) -> None:
        self.plan, self.frame, self.cfg, self.profile = plan, frame, cfg, profile
        home = frame.to_wgs84(plan.takeoff[None])[0]
        self.home = HomePosition(lat_deg=float(home[0]), lon_deg=float(home[1]), alt_amsl_m=float(home[2]))
        self.pos_frame = FRAME.GLOBAL_RELATIVE_ALT if cfg.alt_mode == "relative" else FRAME.GLOBAL

    def _geo(self, p: NDArray[np.float64]) -> dict[str, float]:
        lat, lon, amsl = self.frame.to_wgs84(p[None])[0]
        alt = amsl - self.home.alt_amsl_m if self.pos_frame == FRAME.GLOBAL_RELATIVE_ALT else amsl
        return dict(lat_deg=float(lat), lon_deg=float(lon), alt_m=float(alt), frame=self.pos_frame)

    def _leg_heading(self, a: NDArray[np.float64], b: NDArray[np.float64], previous: float | None) -> float | None:
        if _horizontal(a, b) < 0.1:
            return previous
        yaw, _ = self.frame.direction_to_yaw_pitch((b - a)[None])
        return float(yaw[0])

    def items(self, flight: list[_Pt]) -> list[MissionItem]:
        """Items of one complete flight; ``flight`` runs from the climb top to the descent top."""
        cfg, prof, plan = self.cfg, self.profile, self.plan
        flight = _dedupe(flight)
        if cfg.merge_collinear:
            flight = _merge(flight, self._checker)
        climb_h = float(plan.climb_top[2] - plan.takeoff[2])
        takeoff_geo = self._geo(plan.takeoff)
        first_heading = self._leg_heading(flight[0].p, flight[1].p, None) if len(flight) > 1 else None
        top_geo = self._geo(plan.climb_top)
        takeoff_alt = climb_h if cfg.takeoff_alt_m is None else float(cfg.takeoff_alt_m)
        if takeoff_alt > climb_h + 1e-6:
            raise ExportError(f"mission.takeoff_alt_m = {takeoff_alt} is above the plan's checked climb "
                              f"({climb_h:.2f} m): lower it or leave it unset")
        alt_top = top_geo["alt_m"] - (climb_h - takeoff_alt)
        items = [prof.takeoff(lat_deg=takeoff_geo["lat_deg"], lon_deg=takeoff_geo["lon_deg"], alt_m=alt_top,
                              frame=self.pos_frame, yaw_deg=first_heading or 0.0,
                              label=f"takeoff, climb {takeoff_alt:.2f} m"),
                 prof.change_speed(cfg.cruise_speed_m_s, label=f"cruise speed {cfg.cruise_speed_m_s:g} m/s")]
        heading: float | None = None
        inspect = [k for k, q in enumerate(flight) if q.path_index >= 0]
        first_vp, last_vp = (inspect[0], inspect[-1]) if inspect else (-1, -1)
        prev = plan.takeoff
        for k, q in enumerate(flight):
            if k == 0 and not q.poses and takeoff_alt >= climb_h - 1e-6:
                prev = q.p          # the takeoff itself reaches the climb top
                continue
            heading = self._leg_heading(prev, q.p, heading)
            geo = self._geo(q.p)
            if not q.poses:
                items.append(prof.waypoint(**geo, yaw_deg=heading or 0.0, label=q.label))
            for n_pose, (pose_k, pose) in enumerate(q.poses):
                yaw = float(pose["yaw_north_deg"])
                turn = 180.0 if heading is None else yaw - heading
                hold = cfg.hold_for_turn_s(turn)
                items += prof.pose_items(**geo, pitch_deg=float(pose["pitch_deg"]), yaw_north_deg=yaw, hold_s=hold,
                                         cfg=cfg, label=f"viewpoint {q.path_index} pose {pose_k}")
                heading = yaw
            if k == first_vp:
                items.append(prof.change_speed(cfg.hover_speed_m_s,
                                               label=f"inspection speed {cfg.hover_speed_m_s:g} m/s"))
            if k == last_vp:
                items.append(prof.change_speed(cfg.cruise_speed_m_s,
                                               label=f"cruise speed {cfg.cruise_speed_m_s:g} m/s"))
            prev = q.p
        items.append(prof.land(lat_deg=takeoff_geo["lat_deg"], lon_deg=takeoff_geo["lon_deg"],
                               alt_m=takeoff_geo["alt_m"], frame=self.pos_frame, yaw_deg=heading or 0.0,
                               label="land at the takeoff point"))
        return items

    _checker: Any = None

    def mission(self, items: list[MissionItem]) -> Mission:
        return Mission(home=self.home, items=tuple(items), firmware=self.profile.name,
                       cruise_speed_m_s=self.cfg.cruise_speed_m_s, hover_speed_m_s=self.cfg.hover_speed_m_s)


def _transit(points: NDArray[np.float64], label: str) -> list[_Pt]:
    return [_Pt(p, f"{label} {i}", mergeable=True) for i, p in enumerate(points)]


def _full_flight(plan: _Plan) -> list[_Pt]:
    climb = _Pt(plan.climb_top, "climb top")
    out = _transit(plan.outbound[2:-1], "outbound")
    path = plan.inspection_points(0, len(plan.path), True)
    back = _transit(plan.ret[1:-2], "return")
    descent = _Pt(plan.descent_top, "above the takeoff point")
    if len(plan.outbound) == 2:      # the climb top is the first path point
        return path + back + [descent] if np.allclose(path[0].p, climb.p) else [climb] + path + back + [descent]
    return [climb] + out + path + back + [descent]


def build_mission(plan: Mapping[str, Any], frame: LocalFrame, cfg: MissionConfig, *,
                  checker: Any | None = None) -> Mission:
    """Build the mission of a plan (one flight).

    Parameters
    ----------
    plan : dict
        A plan.json dict (docs/outputs.md): ``takeoff.local_m``, ``path.local_m``,
        ``transit.outbound_local_m`` / ``return_local_m`` (with the vertical climb /
        descent at the takeoff point), ``poses`` (``path_index``, ``pitch_deg``,
        ``yaw_north_deg``, in path order).
    frame : geo.LocalFrame
        The plan's georeferenced local frame.
    cfg : MissionConfig
        Firmware, speeds, holds, gimbal range, altitude mode.
    checker : object, optional
        A safety checker (``segment_clearance_m``, ``segments_hit_zones``,
        ``safety_distance_m``); when given, every merged leg is re-checked.

    Returns
    -------
    Mission
        Home = the takeoff point; items as in the module docstring.

    Raises
    ------
    ExportError
        The plan is malformed, a pose is outside the gimbal range, or the
        mission exceeds the capacity (use :func:`build_missions` with
        ``mission.split = true`` to split it).
    """
    plan_ = _Plan(plan, cfg)
    em = _Emitter(plan_, frame, cfg, get_profile(cfg.firmware))
    em._checker = checker
    items = em.items(_full_flight(plan_))
    cap = em.profile.max_mission_items(cfg)
    if len(items) > cap:
        raise ExportError(
            f"the mission has {len(items)} items but {cfg.firmware} holds {cap}"
            f"{' (+ the home item)' if em.profile.home_item else ''}: set mission.split = true (build_missions), "
            "raise mission.max_items if your board stores more (ArduPilot BRD_SD_MISSION), or plan fewer poses")
    return em.mission(items)


def build_missions(plan: Mapping[str, Any], frame: LocalFrame, cfg: MissionConfig, *,
                   checker: Any | None = None) -> list[Mission]:
    """Build one mission, or, with ``cfg.split`` and over capacity, several complete flights.

    Each part takes off, flies the outbound transit and the inspection path
    (without poses) up to its first viewpoint, does its share of the poses, and
    returns either forward along the path and the return transit or back along
    the path and the outbound transit (the shorter), then lands: every leg is a
    leg of the checked plan, flown one way or the other.

    Returns
    -------
    list of Mission
        One element unless split.

    Raises
    ------
    ExportError
        Over capacity without ``split``, or a single viewpoint's items alone exceed it.
    """
    if not cfg.split:
        return [build_mission(plan, frame, cfg, checker=checker)]
    plan_ = _Plan(plan, cfg)
    em = _Emitter(plan_, frame, cfg, get_profile(cfg.firmware))
    em._checker = checker
    full = em.items(_full_flight(plan_))
    cap = em.profile.max_mission_items(cfg)
    if len(full) <= cap:
        return [em.mission(full)]
    n = len(plan_.path)
    climb = _Pt(plan_.climb_top, "climb top")
    descent = _Pt(plan_.descent_top, "above the takeoff point")

    def part(s: int, e: int) -> list[MissionItem]:
        approach = _transit(plan_.outbound[2:-1], "outbound") + plan_.inspection_points(0, s, False)
        body = plan_.inspection_points(s, e + 1, True)
        fwd = plan_.inspection_points(e + 1, n, False) + _transit(plan_.ret[1:-2], "return")
        bwd = plan_.inspection_points(0, e, False)[::-1] + _transit(plan_.outbound[2:-1][::-1], "outbound (back)")
        lf = _length([body[-1].p] + [q.p for q in fwd] + [descent.p])
        lb = _length([body[-1].p] + [q.p for q in bwd] + [descent.p])
        leave = fwd if lf <= lb else bwd
        return em.items([climb] + approach + body + leave + [descent])

    missions: list[Mission] = []
    s = 0
    while s < n:
        lo, hi, best = s, n - 1, None
        while lo <= hi:                      # largest e with part(s, e) within capacity
            mid = (lo + hi) // 2
            its = part(s, mid)
            if len(its) <= cap:
                best, lo = (mid, its), mid + 1
            else:
                hi = mid - 1
        if best is None:
            raise ExportError(f"path point {s} alone (with its approach and return) needs more than {cap} items; "
                              "raise mission.max_items")
        e, its = best
        missions.append(em.mission(its))
        s = e + 1
    log.info("mission split into %d flights of at most %d items", len(missions), cap)
    return missions


def _length(points: list[NDArray[np.float64]]) -> float:
    return float(sum(np.linalg.norm(b - a) for a, b in zip(points[:-1], points[1:])))
