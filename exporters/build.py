"""Turn a plan.json dict into flyable neutral :class:`~exporters.mission.Mission` objects, one per sortie.

A plan holds the ordered inspection path, the camera poses and its sorties
(docs/outputs.md): each sortie inspects a contiguous share of the path
(``path_start`` .. ``path_end``) between an outbound and a return transit that
the planner checked. Item sequence of one sortie (every item carries a label)::

    NAV_TAKEOFF           vertical climb at the takeoff point to the sortie's climb top
    DO_CHANGE_SPEED       cruise speed (runs when the takeoff completes)
    [WP climb top]        only when mission.takeoff_alt_m is below the climb top
    WP(hold 1 s) ...      outbound transit corners (a stop at each, see below)
    per path point        WP, and for each pose at that path index the firmware's pose
                          items (exporters.profiles); after the first viewpoint a
                          DO_CHANGE_SPEED to the inspection (hover) speed, after the
                          last one back to cruise speed
    WP(hold 1 s) ...      return transit corners
    WP                    above the takeoff point (the climb top)
    NAV_LAND              at the takeoff point

Transit corners carry a 1 s hold (:data:`TRANSIT_CORNER_HOLD_S`): ArduCopter
blends into the next leg at a waypoint without a hold (``ModeAuto::set_next_wp``),
and at cruise speed its S-curve would cut a corner that the planner placed a
safety distance from the structure; with a hold it stops there and every leg is
flown as the straight segment that was checked.

Inspection points without a pose are flown through (no hold) where the corner
rounding provably keeps the safety distance (:mod:`exporters.corners`), and get
the same 1 s hold otherwise (:meth:`_Emitter.stop_at_unclear_corners`, with a
checker; :func:`exporters.validate.validate_mission` refuses an unproven one).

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

A plan without ``sorties`` (a hand-made dict with ``transit.outbound_local_m`` /
``return_local_m``) is read as one sortie over the whole path.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from exporters.config import MissionConfig
from exporters.errors import ExportError
from exporters.mission import HomePosition, Mission, MissionItem
from exporters.profiles import CMD, FRAME, NAV_COMMANDS, FirmwareProfile, get_profile
from exporters.raw import ROUNDING_MARGIN_M
from geo import LocalFrame

__all__ = ["build_mission", "build_missions", "inspection_profile", "InspectionProfile", "COLLINEAR_TOL_M",
           "ENDPOINT_TOL_M", "TRANSIT_CORNER_HOLD_S",
           "ROI_DISTANCE_M", "ROI_MAX_ABS_PITCH_DEG"]

log = logging.getLogger(__name__)

#: a connector point is merged only when it lies this close to the merged leg (m).
COLLINEAR_TOL_M = 1e-3
#: plan polylines must start / end this close to the takeoff point and the path (m).
ENDPOINT_TOL_M = 0.5
#: ``pointing = 'approach'``: the ROI that points a pose lies this far along its direction, m. The camera
#: direction error is the position error over this distance (0.1 m -> 0.03 deg); ArduPilot stores the ROI
#: position in 1e-7 deg (about 1 cm).
ROI_DISTANCE_M = 200.0
#: a pose steeper than this (|pitch|, deg) cannot get its yaw from an ROI (the ROI is almost straight above or
#: below: at 85 deg, 0.1 m of position error turns the yaw by 0.3 deg) and is flown with ``pointing = 'stop'``.
ROI_MAX_ABS_PITCH_DEG = 85.0
#: ArduCopter ignores a DO_CHANGE_SPEED below this (AC_WPNav WPNAV_WP_SPEED_MIN_CMS, 4.7), m/s
ARDUCOPTER_MIN_SPEED_M_S = 0.1
#: hold at every transit corner, s: a whole second (Copter stores holds as integer seconds),
#: the shortest hold that makes ArduCopter stop there instead of cutting the corner.
TRANSIT_CORNER_HOLD_S = 1.0


@dataclass(frozen=True, slots=True)
class _Pt:
    """One flight position before it becomes items."""

    p: NDArray[np.float64]          # (3,) local metres
    label: str
    poses: tuple[tuple[int, Mapping[str, Any]], ...] = ()   # (pose index, pose dict)
    mergeable: bool = False
    path_index: int = -1            # >= 0 for inspection path points
    hold_s: float = 0.0             # hold of a pose-less waypoint (transit corners)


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
        if not cfg.pitch_allowed(pitch):
            raise ExportError(
                f"pose {k} (path_index {pi}) has gimbal pitch {pitch:.6g} deg outside the gimbal range "
                f"{cfg.pitch_range_text()}")
        by_index.setdefault(pi, []).append((k, pose))
    return by_index


def _horizontal(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return float(math.hypot(b[0] - a[0], b[1] - a[1]))



@dataclass(frozen=True, slots=True)
class _Sortie:
    """One sortie's share of the path and its checked transits (local metres)."""

    start: int
    end: int                          # inclusive
    outbound: NDArray[np.float64]     # takeoff point, climb top, ..., path[start]
    ret: NDArray[np.float64]          # path[end], ..., descent top, takeoff point
    takeoff: NDArray[np.float64]      # its launch point (the plan's takeoff, or one of its launch_points)

    @property
    def climb_top(self) -> NDArray[np.float64]:
        return self.outbound[1]

    @property
    def descent_top(self) -> NDArray[np.float64]:
        return self.ret[-2]


class _Plan:
    """The parsed plan geometry (local metres) shared by the builders."""

    def __init__(self, plan: Mapping[str, Any], cfg: MissionConfig, *, need_sorties: bool = True) -> None:
        if not isinstance(plan, Mapping):
            raise ExportError(f"plan must be a dict (plan.json), got {type(plan).__name__}")
        self.takeoff = _points(plan, "takeoff", "local_m")[0]
        # several launch points ([[takeoff]]): each sortie names the one it flies from (plan.json "launch")
        raw_launch = plan.get("launch_points")
        self.launches = ([self.takeoff] if not raw_launch else
                         [_points({"x": [lp.get("local_m") if isinstance(lp, Mapping) else lp]}, "x")[0]
                          for lp in raw_launch])
        self.path = _points(plan, "path", "local_m")
        self.poses = _parse_poses(plan, len(self.path), cfg)
        self.sorties: list[_Sortie] = []
        if not need_sorties:
            return
        raw = plan.get("sorties")
        if raw is None:
            specs = [{"path_start": 0, "path_end": len(self.path) - 1, "_keys": ("transit",),
                      "outbound_local_m": _points(plan, "transit", "outbound_local_m"),
                      "return_local_m": _points(plan, "transit", "return_local_m")}]
        elif isinstance(raw, Sequence) and not isinstance(raw, (str, bytes)) and len(raw) > 0:
            specs = list(raw)
        else:
            raise ExportError("plan sorties must be a non-empty list (docs/outputs.md)")
        prev_end = -1
        for k, sp in enumerate(specs):
            name = "transit" if sp.get("_keys") else f"sorties[{k}]"
            try:
                start, end = int(sp["path_start"]), int(sp["path_end"])
            except (KeyError, TypeError, ValueError):
                raise ExportError(f"plan {name} needs integer path_start and path_end") from None
            if not (0 <= start <= end < len(self.path)) or start <= prev_end:
                raise ExportError(f"plan {name} covers path points {start}..{end}: the sorties must take "
                                  f"increasing, non-overlapping shares of the path (0..{len(self.path) - 1})")
            prev_end = end
            out = _points({"x": sp.get("outbound_local_m")}, "x") if sp.get("outbound_local_m") is not None else None
            ret = _points({"x": sp.get("return_local_m")}, "x") if sp.get("return_local_m") is not None else None
            if out is None or ret is None:
                raise ExportError(f"plan {name} is missing outbound_local_m / return_local_m")
            o_name = "transit.outbound_local_m" if sp.get("_keys") else f"sorties[{k}].outbound_local_m"
            r_name = "transit.return_local_m" if sp.get("_keys") else f"sorties[{k}].return_local_m"
            launch = sp.get("launch", 0)
            if isinstance(launch, bool) or not isinstance(launch, int) or not 0 <= launch < len(self.launches):
                raise ExportError(f"plan {name}.launch = {launch!r} is not a launch point index in "
                                  f"[0, {len(self.launches)}) (plan launch_points)")
            takeoff = self.launches[launch]
            where_t = "the takeoff point" if len(self.launches) == 1 else f"launch point {launch}"
            checks = [(f"{o_name}[0]", out[0], takeoff, where_t),
                      (f"{o_name}[-1]", out[-1], self.path[start], f"path.local_m[{start}]"),
                      (f"{r_name}[0]", ret[0], self.path[end], f"path.local_m[{end}]"),
                      (f"{r_name}[-1]", ret[-1], takeoff, where_t)]
            for what, a, b, where in checks:
                if np.linalg.norm(a - b) > ENDPOINT_TOL_M:
                    raise ExportError(f"plan {what} = {a.tolist()} is not at {where} {b.tolist()}")
            if len(out) < 2 or len(ret) < 2:
                raise ExportError(f"plan {name}: transit legs need at least the ground point and the climb top")
            top = out[1]
            if _horizontal(top, takeoff) > ENDPOINT_TOL_M or top[2] <= takeoff[2]:
                raise ExportError(f"plan {o_name}[1] = {top.tolist()} is not the top of a vertical climb from "
                                  f"{where_t} {takeoff.tolist()}")
            down = ret[-2]
            if _horizontal(down, takeoff) > ENDPOINT_TOL_M or down[2] <= takeoff[2]:
                raise ExportError(f"plan {r_name}[-2] = {down.tolist()} is not above {where_t} "
                                  f"{takeoff.tolist()} (the landing must be a vertical descent)")
            self.sorties.append(_Sortie(start, end, out, ret, takeoff))

    def inspection_points(self, start: int, stop: int) -> list[_Pt]:
        pts = []
        for i in range(start, stop):
            poses = tuple(self.poses.get(i, ()))
            pts.append(_Pt(self.path[i], f"viewpoint {i}" if poses else f"path point {i}", poses,
                           mergeable=not poses, path_index=i))
        return pts

    def flight(self, s: _Sortie) -> list[_Pt]:
        """The flown positions of one sortie, climb top to descent top."""
        climb = _Pt(s.climb_top, "climb top")
        out = _transit(s.outbound[2:-1], "outbound")
        path = self.inspection_points(s.start, s.end + 1)
        back = _transit(s.ret[1:-2], "return")
        descent = _Pt(s.descent_top, "above the takeoff point")
        head = [] if len(s.outbound) == 2 and np.allclose(path[0].p, climb.p) else [climb]
        return head + out + path + back + [descent]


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


def _shortcut(points: list[_Pt], checker: Any) -> list[_Pt]:
    """Fly straight past pose-less inspection points where the direct leg is clear (``pointing = 'approach'``).

    From each kept point the leg is stretched over the following pose-less path
    points for as long as the straight leg to the point after them keeps the safety
    distance and enters no zone (the checker's exact test, as for every leg).  A
    pose-less point that stays is a corner the direct leg would cut too close; it
    is flown through where its rounding is provably clear and gets a stop
    (:data:`TRANSIT_CORNER_HOLD_S`) otherwise (:meth:`_Emitter.stop_at_unclear_corners`).
    """
    if len(points) < 3:
        return points
    kept = [points[0]]
    i = 0
    while i < len(points) - 1:
        j = i + 1
        while (j + 1 < len(points) and points[j].mergeable and points[j].path_index >= 0
               and _leg_ok(checker, kept[-1].p, points[j + 1].p)):
            j += 1
        kept.append(points[j])
        i = j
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
    def __init__(self, plan: _Plan, frame: LocalFrame, cfg: MissionConfig, profile: FirmwareProfile,
                 checker: Any | None = None) -> None:
        self.plan, self.frame, self.cfg, self.profile = plan, frame, cfg, profile
        self.checker = checker
        self.set_home(plan.takeoff)
        self.pos_frame = FRAME.GLOBAL_RELATIVE_ALT if cfg.alt_mode == "relative" else FRAME.GLOBAL

    def set_home(self, takeoff_m: NDArray[np.float64]) -> None:
        """The home of the missions emitted next: their launch point (altitudes are relative to it)."""
        home = self.frame.to_wgs84(np.asarray(takeoff_m, np.float64)[None])[0]
        self.home = HomePosition(lat_deg=float(home[0]), lon_deg=float(home[1]), alt_amsl_m=float(home[2]))

    def _geo(self, p: NDArray[np.float64]) -> dict[str, float]:
        lat, lon, amsl = self.frame.to_wgs84(p[None])[0]
        alt = amsl - self.home.alt_amsl_m if self.pos_frame == FRAME.GLOBAL_RELATIVE_ALT else amsl
        return dict(lat_deg=float(lat), lon_deg=float(lon), alt_m=float(alt), frame=self.pos_frame)

    def _leg_heading(self, a: NDArray[np.float64], b: NDArray[np.float64], previous: float | None) -> float | None:
        if _horizontal(a, b) < 0.1:
            return previous
        yaw, _ = self.frame.direction_to_yaw_pitch((b - a)[None])
        return float(yaw[0])

    def body(self, flight: list[_Pt], prev: NDArray[np.float64], heading: float | None,
             owners: list[int] | None = None, speed_changes: bool = True) -> tuple[list[MissionItem], float | None]:
        """Items of the positions ``flight`` (after ``prev``); ``owners`` gets each item's path index (-1: none)."""
        cfg, prof = self.cfg, self.profile
        items: list[MissionItem] = []
        inspect = [k for k, q in enumerate(flight) if q.path_index >= 0]
        first_vp, last_vp = (inspect[0], inspect[-1]) if inspect else (-1, -1)
        approach = cfg.pointing_mode == "approach" and prof.name == "ardupilot"
        order = [(k, pk, pose) for k, q in enumerate(flight) for pk, pose in q.poses]
        rois = [self._roi(flight[k].p, pose, f"viewpoint {flight[k].path_index} pose {pk}") if approach else None
                for k, pk, pose in order]
        fly = self._fly_through(flight, prev, heading, order, rois) if approach else {}
        # speed of the leg INTO each point: the inspection speed, lower next to a pose flown through
        leg_speed = {k: min([cfg.hover_speed_m_s] + [fly[i] for i in (k - 1, k) if i in fly])
                     for k in range(len(flight))}
        cur_speed = cfg.cruise_speed_m_s if speed_changes else cfg.hover_speed_m_s
        j = 0                        # next pose in ``order``
        roi_on = False               # an ROI is active (set, not yet cleared)
        since_m = 0.0                # flown distance since the current pointing started
        for k, q in enumerate(flight):
            n0 = len(items)
            leg_m = float(np.linalg.norm(q.p - prev))
            heading_leg = self._leg_heading(prev, q.p, heading)
            if j == 0 and order and order[0][0] == k and rois[0] is not None:
                items.append(rois[0])          # the first pose: pointed on the leg into it (later ones: below)
                roi_on, since_m = True, 0.0
            since_m += leg_m
            if not approach or not roi_on:
                heading = heading_leg
            geo = self._geo(q.p)
            if not q.poses:
                hold = q.hold_s
                items.append(prof.waypoint(**geo, hold_s=hold, yaw_deg=heading or 0.0, label=q.label))
            for pose_k, pose in q.poses:
                yaw = float(pose["yaw_north_deg"])
                turn = 180.0 if heading is None else yaw - heading
                label = f"viewpoint {q.path_index} pose {pose_k}"
                if k in fly:
                    items += prof.fly_through_pose_items(**geo, speed_m_s=leg_speed[k], cfg=cfg, label=label)
                elif rois[j] is not None:
                    # the leg into this pose (none for a second pose at the same viewpoint), at the speed in force
                    speed = cfg.cruise_speed_m_s if k <= first_vp or first_vp < 0 else cfg.hover_speed_m_s
                    hold = cfg.approach_hold_s(turn, self._approach_s(since_m),
                                               self._peak_speed_m_s(min(leg_m, since_m), speed))
                    items += prof.approach_pose_items(**geo, hold_s=hold, cfg=cfg, label=label)
                else:
                    items += prof.pose_items(**geo, pitch_deg=float(pose["pitch_deg"]), yaw_north_deg=yaw,
                                             hold_s=cfg.hold_for_turn_s(turn), cfg=cfg, label=label,
                                             heading_change_deg=float(turn))
                heading = yaw
                j += 1
                since_m = 0.0
                if approach and j < len(order) and rois[j] is not None:
                    items.append(rois[j])      # point at the next pose as the vehicle leaves this one
                    roi_on = True
                elif roi_on:
                    items.append(prof.roi_none(label=f"{label} ROI off"))
                    roi_on = False
            if speed_changes and k == first_vp:
                want = leg_speed[k + 1] if k + 1 < len(flight) and k != last_vp else cfg.hover_speed_m_s
                items.append(self._speed_item(want))
                cur_speed = want
            elif (not speed_changes or first_vp < k < last_vp) and k + 1 < len(flight):
                want = leg_speed[k + 1]           # a pose flown through ahead or just passed sets it
                if abs(want - cur_speed) > 1e-9:
                    items.append(self._speed_item(want))
                    cur_speed = want
            if k == last_vp and speed_changes:
                items.append(prof.change_speed(cfg.cruise_speed_m_s,
                                               label=f"cruise speed {cfg.cruise_speed_m_s:g} m/s"))
            if owners is not None:
                owners += [q.path_index] * (len(items) - n0)
            prev = q.p
        return items, heading

    def _speed_item(self, speed_m_s: float) -> MissionItem:
        """DO_CHANGE_SPEED to the inspection speed, or to a lower one next to a pose flown through."""
        if speed_m_s == self.cfg.hover_speed_m_s:
            return self.profile.change_speed(speed_m_s, label=f"inspection speed {speed_m_s:g} m/s")
        return self.profile.change_speed(speed_m_s, label=f"fly-through speed {speed_m_s:.2f} m/s")

    def _fly_through(self, flight: list[_Pt], prev: NDArray[np.float64], heading: float | None,
                     order: list[tuple[int, int, Mapping[str, Any]]], rois: list[MissionItem | None]
                     ) -> dict[int, float]:
        """Flight indices whose pose is photographed in motion -> the pose's speed (``mission.capture``).

        A pose the plan marks ``capture = "fly_through"`` (with its ``speed_m_s``,
        :mod:`missionplan.planning.fly_through`) is flown through when it is the only
        pose at its viewpoint, an ROI points it, the vehicle comes from and goes on
        to other positions, its corner is provably clear (:mod:`exporters.corners`,
        with a checker only), the path turns less than 90 deg there, the leg since
        the previous pose, flown at the inspection speed (the fastest it can be),
        leaves time for the turn (of the vehicle, or of a pan-tilt gimbal at the
        same rate) and the settle (:meth:`MissionConfig.approach_hold_s`'s terms),
        and it is quicker than a stop (:meth:`_faster_in_motion`); otherwise it is
        a stop.
        """
        from exporters.corners import SAME_POSITION_M, corners_clear

        cfg = self.cfg
        if cfg.capture != "fly_through" or self.checker is None:
            return {}
        out: dict[int, float] = {}
        pos = {k: j for j, (k, _, _) in enumerate(order)}
        since_m, last = 0.0, prev
        for k, q in enumerate(flight):
            since_m += float(np.linalg.norm(q.p - last))
            last = q.p
            if not q.poses:
                continue
            j = pos[k]
            pose = order[j][2]
            yaw = float(pose["yaw_north_deg"])
            before = heading
            heading = yaw
            approach_m, since_m = since_m, 0.0
            if len(q.poses) != 1 or pose.get("capture") != "fly_through" or rois[j] is None:
                continue
            a = flight[k - 1].p if k > 0 else prev
            if k + 1 >= len(flight) or min(np.linalg.norm(q.p - a), np.linalg.norm(flight[k + 1].p - q.p)) \
                    < SAME_POSITION_M:
                continue
            if not corners_clear(a[None], q.p[None], flight[k + 1].p[None], self.checker,
                                 margin_m=ROUNDING_MARGIN_M)[0][0]:
                continue
            # tilt-only: the vehicle turns; pan-tilt: the gimbal pans, no faster than the vehicle turns (in SITL a
            # pan-tilt photo in motion after a short leg was up to 44 deg of pan short of its yaw)
            turn = cfg._turn_deg(180.0 if before is None else yaw - before)
            need = float(cfg.settle_s) + cfg.turning_s(turn)
            if self._approach_s(approach_m) < need:
                continue
            try:
                speed = float(pose.get("speed_m_s"))
            except (TypeError, ValueError):
                raise ExportError(f"pose {order[j][1]} is marked capture = 'fly_through' without a numeric "
                                  "speed_m_s (plan it again with mission.capture = 'fly_through')") from None
            if not (math.isfinite(speed) and speed > 0.0):
                raise ExportError(f"pose {order[j][1]} has speed_m_s = {speed!r}; a pose flown through needs a "
                                  "positive speed")
            speed = min(speed, float(cfg.hover_speed_m_s))
            if speed < ARDUCOPTER_MIN_SPEED_M_S:
                continue                       # ArduCopter would ignore the DO_CHANGE_SPEED and fly faster
            vin, vout = q.p - a, flight[k + 1].p - q.p
            bend = float(vin @ vout) / float(np.linalg.norm(vin) * np.linalg.norm(vout))   # cos of the path's turn
            if bend <= 0.0 or not self._faster_in_motion(float(np.linalg.norm(vin)), float(np.linalg.norm(vout)),
                                                         speed * 0.5 * (1.0 + bend), turn, approach_m):
                continue                       # a turn of 90 deg or more stops the vehicle anyway
            out[k] = speed
        return out

    def _faster_in_motion(self, leg_in_m: float, leg_out_m: float, speed_m_s: float, turn_deg: float,
                          approach_m: float) -> bool:
        """Whether flying through a pose at ``speed_m_s`` beats stopping there (halves of both legs and the hold).

        A photo in motion is slow where the blur bound is low: a stop-and-go leg at the inspection speed with
        the hold at the pose (:meth:`MissionConfig.approach_hold_s`) can be quicker than the legs at the
        blur-bound speed, and then the pose is a stop (no time gained, no position error).
        """
        from exporters.timing import DEFAULT_TIME_MODEL as m, leg_time_s

        hover = float(self.cfg.hover_speed_m_s)
        t_stop = (0.5 * (leg_time_s(leg_in_m, hover, m.accel_m_s2, jerk_m_s3=m.jerk_m_s3)
                         + leg_time_s(leg_out_m, hover, m.accel_m_s2, jerk_m_s3=m.jerk_m_s3))
                  + self.cfg.approach_hold_s(turn_deg, self._approach_s(approach_m)) + m.stop_overhead_s)
        t_fly = 0.5 * (leg_in_m + leg_out_m) / speed_m_s + m.pass_overhead_s
        return t_fly < t_stop

    def _roi(self, p: NDArray[np.float64], pose: Mapping[str, Any], label: str) -> MissionItem | None:
        """The DO_SET_ROI_LOCATION that points the camera of ``pose`` from ``p``; None for a near-vertical pose."""
        pitch, yaw = self.profile.flown_pose_angles(float(pose["pitch_deg"]), float(pose["yaw_north_deg"]), self.cfg)
        if abs(pitch) > ROI_MAX_ABS_PITCH_DEG:
            return None
        d = self.frame.yaw_pitch_to_direction([yaw], [pitch])[0]
        return self.profile.roi(**self._geo(np.asarray(p, np.float64) + ROI_DISTANCE_M * d),
                                label=f"{label} point: ROI {ROI_DISTANCE_M:g} m along pitch {pitch:g} yaw {yaw:g}")

    @staticmethod
    def _peak_speed_m_s(distance_m: float, speed_m_s: float) -> float:
        """Highest speed of a stop-to-stop leg of ``distance_m`` at the speed limit ``speed_m_s`` (S-curve)."""
        from exporters.timing import DEFAULT_TIME_MODEL, reachable_speed_m_s

        m = DEFAULT_TIME_MODEL
        return reachable_speed_m_s(0.0, 0.5 * max(0.0, distance_m), speed_m_s, m.accel_m_s2, m.jerk_m_s3)

    def _approach_s(self, distance_m: float) -> float:
        """A lower bound of the seconds flown over ``distance_m`` at the inspection speed (one straight leg)."""
        from exporters.timing import DEFAULT_TIME_MODEL, leg_time_s

        m = DEFAULT_TIME_MODEL
        return leg_time_s(distance_m, self.cfg.hover_speed_m_s, m.accel_m_s2, jerk_m_s3=m.jerk_m_s3)

    def items(self, flight: list[_Pt], sortie: _Sortie) -> list[MissionItem]:
        """Items of one complete flight; ``flight`` runs from the climb top to the descent top."""
        cfg, prof, plan = self.cfg, self.profile, self.plan
        flight = _dedupe(flight)
        if cfg.merge_collinear:
            flight = _merge(flight, self.checker)
        if cfg.pointing_mode == "approach" and self.checker is not None:
            flight = _shortcut(flight, self.checker)
        self.set_home(sortie.takeoff)
        climb_h = float(sortie.climb_top[2] - sortie.takeoff[2])
        takeoff_geo = self._geo(sortie.takeoff)
        first_heading = self._leg_heading(flight[0].p, flight[1].p, None) if len(flight) > 1 else None
        top_geo = self._geo(sortie.climb_top)
        takeoff_alt = climb_h if cfg.takeoff_alt_m is None else float(cfg.takeoff_alt_m)
        if takeoff_alt > climb_h + 1e-6:
            raise ExportError(f"mission.takeoff_alt_m = {takeoff_alt} is above the plan's checked climb "
                              f"({climb_h:.2f} m): lower it or leave it unset")
        alt_top = top_geo["alt_m"] - (climb_h - takeoff_alt)
        items = [prof.takeoff(lat_deg=takeoff_geo["lat_deg"], lon_deg=takeoff_geo["lon_deg"], alt_m=alt_top,
                              frame=self.pos_frame, yaw_deg=first_heading or 0.0,
                              label=f"takeoff, climb {takeoff_alt:.2f} m"),
                 prof.change_speed(cfg.cruise_speed_m_s, label=f"cruise speed {cfg.cruise_speed_m_s:g} m/s")]
        prev = sortie.takeoff
        if flight and not flight[0].poses and takeoff_alt >= climb_h - 1e-6:
            prev = flight[0].p          # the takeoff itself reaches the climb top
            flight = flight[1:]
        body, heading = self.body(flight, prev, None)
        items += body
        items.append(prof.land(lat_deg=takeoff_geo["lat_deg"], lon_deg=takeoff_geo["lon_deg"],
                               alt_m=takeoff_geo["alt_m"], frame=self.pos_frame, yaw_deg=heading or 0.0,
                               label="land at the takeoff point"))
        return self.stop_at_unclear_corners(items, sortie.takeoff)

    def stop_at_unclear_corners(self, items: list[MissionItem], start_m: NDArray[np.float64]) -> list[MissionItem]:
        """Give a hold to every pass-through waypoint whose rounded corner is not provably clear (exporters.corners).

        ArduPilot only (the bound is derived from ArduCopter's S-curves); without a checker nothing changes
        (the validator then reports such corners). ``start_m`` is where the vehicle is before ``items``.
        """
        if self.checker is None or self.profile.name != "ardupilot":
            return items
        from exporters.corners import unclear_corners
        from exporters.validate import stored_positions_local

        nav = [(k, it) for k, it in enumerate(items) if it.command in NAV_COMMANDS]
        if len(nav) < 2:
            return items
        pos = stored_positions_local(self.mission(items), self.frame, nav)
        out = list(items)
        for j, radius_m, clear_m in unclear_corners([it for _, it in nav], pos, start_m, self.checker):
            k, it = nav[j]
            out[k] = dataclasses.replace(
                it, param1=TRANSIT_CORNER_HOLD_S,
                label=f"{it.label} (stop: the rounded corner may come within {radius_m:.2f} m of it, "
                      f"{clear_m:.2f} m from the structure)")
        return out

    def mission(self, items: list[MissionItem]) -> Mission:
        return Mission(home=self.home, items=tuple(items), firmware=self.profile.name,
                       cruise_speed_m_s=self.cfg.cruise_speed_m_s, hover_speed_m_s=self.cfg.hover_speed_m_s)


def _transit(points: NDArray[np.float64], label: str) -> list[_Pt]:
    return [_Pt(p, f"{label} {i}", mergeable=True, hold_s=TRANSIT_CORNER_HOLD_S) for i, p in enumerate(points)]


def _capacity_error(n_items: int, cap: int, profile: FirmwareProfile, cfg: MissionConfig, what: str) -> ExportError:
    extra = " (+ the home item)" if profile.home_item else ""
    hint = (" (ArduPilot: BRD_SD_MISSION moves missions to the SD card; then set mission.max_items)"
            if profile.name == "ardupilot" else "")
    return ExportError(f"{what} has {n_items} items but {cfg.firmware} holds {cap}{extra}: plan it again so that "
                       f"its sorties fit (missionplan plan splits the inspection by battery and capacity), or raise "
                       f"mission.max_items if your board stores more{hint}")


def build_missions(plan: Mapping[str, Any], frame: LocalFrame, cfg: MissionConfig, *,
                   checker: Any | None = None) -> list[Mission]:
    """Build one mission per sortie of a plan.

    Parameters
    ----------
    plan : dict
        A plan.json dict (docs/outputs.md): ``takeoff.local_m``, ``path.local_m``,
        ``poses`` (``path_index``, ``pitch_deg``, ``yaw_north_deg``, in path
        order) and ``sorties`` (``path_start``, ``path_end``,
        ``outbound_local_m``, ``return_local_m`` with the vertical climb /
        descent at the takeoff point); without ``sorties``, one sortie over the
        whole path from ``transit.outbound_local_m`` / ``return_local_m``.
    frame : geo.LocalFrame
        The plan's georeferenced local frame.
    cfg : MissionConfig
        Firmware, speeds, holds, gimbal range, altitude mode, capacity.
    checker : object, optional
        A safety checker (``segment_clearance_m``, ``segments_hit_zones``,
        ``safety_distance_m``); when given, every merged leg is re-checked.

    Returns
    -------
    list of Mission
        One per sortie, in order.

    Raises
    ------
    ExportError
        The plan is malformed, a pose is outside the gimbal range, or a sortie
        exceeds the firmware's capacity.
    """
    plan_ = _Plan(plan, cfg)
    em = _Emitter(plan_, frame, cfg, get_profile(cfg.firmware), checker)
    cap = em.profile.max_mission_items(cfg)
    out = []
    for k, s in enumerate(plan_.sorties):
        items = em.items(plan_.flight(s), s)
        if len(items) > cap:
            what = "the mission" if len(plan_.sorties) == 1 else f"sortie {k + 1} of {len(plan_.sorties)}"
            raise _capacity_error(len(items), cap, em.profile, cfg, what)
        out.append(em.mission(items))
    return out


def build_mission(plan: Mapping[str, Any], frame: LocalFrame, cfg: MissionConfig, *,
                  checker: Any | None = None) -> Mission:
    """Build the mission of a one-sortie plan (see :func:`build_missions`).

    Raises
    ------
    ExportError
        As :func:`build_missions`, or the plan has more than one sortie.
    """
    missions = build_missions(plan, frame, cfg, checker=checker)
    if len(missions) != 1:
        raise ExportError(f"the plan has {len(missions)} sorties; build them with build_missions")
    return missions[0]


@dataclass(frozen=True, slots=True)
class InspectionProfile:
    """Per path point: mission items and estimated seconds of the inspection path flown as one piece.

    Built by :func:`inspection_profile` for the planner's sortie split: the items
    and time of a share ``s .. e`` of the path are sums over its points (exact
    but for merges across the share's ends, which the planner re-checks on the
    built missions).

    Attributes
    ----------
    items : (n,) int64
        Mission items each path point produces (its waypoint(s) and pose items; the
        two speed changes of a sortie are not included).
    leg_s : (n,) float64
        Seconds of the leg into each point (from the previous path point).
    dwell_s : (n,) float64
        Seconds spent at each point (holds, turns, settles).
    photos : (n,) int64
        Photos taken at each point.
    """

    items: NDArray[np.int64]
    leg_s: NDArray[np.float64]
    dwell_s: NDArray[np.float64]
    photos: NDArray[np.int64]


def inspection_profile(plan: Mapping[str, Any], frame: LocalFrame, cfg: MissionConfig, *,
                       checker: Any | None = None, model: Any | None = None) -> InspectionProfile:
    """Items and time per path point of ``plan``'s inspection path (``takeoff``, ``path``, ``poses``).

    Parameters
    ----------
    plan : dict
        ``takeoff.local_m``, ``path.local_m`` and ``poses`` as in plan.json (sorties not needed).
    frame : geo.LocalFrame
    cfg : MissionConfig
    checker : object, optional
        As for :func:`build_missions` (merged legs re-checked).
    model : exporters.timing.FlightTimeModel, optional
        Default: :data:`exporters.timing.DEFAULT_TIME_MODEL`.
    """
    from exporters.timing import DEFAULT_TIME_MODEL, item_times_s

    plan_ = _Plan(plan, cfg, need_sorties=False)
    em = _Emitter(plan_, frame, cfg, get_profile(cfg.firmware), checker)
    pts = _dedupe(plan_.inspection_points(0, len(plan_.path)))
    if cfg.merge_collinear:
        pts = _merge(pts, checker)
    if cfg.pointing_mode == "approach" and checker is not None:
        pts = _shortcut(pts, checker)
    owners: list[int] = []
    body, _ = em.body(pts, plan_.path[0], None, owners, speed_changes=False)
    body = em.stop_at_unclear_corners(body, plan_.path[0])
    n = len(plan_.path)
    mission = em.mission([em.profile.change_speed(cfg.hover_speed_m_s, label="inspection speed")] + body)
    t = item_times_s(mission, cfg, model=model or DEFAULT_TIME_MODEL, frame=frame)[1:]
    own = np.asarray(owners, np.int64)
    items = np.bincount(own, minlength=n).astype(np.int64)
    total = np.bincount(own, weights=t, minlength=n)
    leg = np.zeros(n)
    first = {}
    for k, (o, it) in enumerate(zip(owners, body)):
        if o not in first and it.command in NAV_COMMANDS:
            first[o] = k
    for o, k in first.items():
        leg[o] = t[k]
    photos = np.bincount(own[[it.command == CMD.IMAGE_START_CAPTURE for it in body]], minlength=n).astype(np.int64)
    return InspectionProfile(items=items, leg_s=leg, dwell_s=total - leg, photos=photos)
