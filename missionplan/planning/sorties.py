"""Sorties: split the ordered inspection into flights that each fit one battery and the autopilot's memory.

Every sortie takes off at the takeoff point, flies the shortest safe transit
(:mod:`missionplan.planning.transit`) to its first pose, inspects a contiguous share of
the ordered path, returns by the shortest safe transit and lands. The split is
chosen to minimise the total estimated flight time subject to, per sortie,

* estimated time <= ``battery_time_s * (1 - battery_reserve)`` and
* mission items <= the firmware's capacity (``mission.max_items`` or the profile's),

plus ``battery_swap_s`` of ground time per extra sortie in the objective (a
split that saves less flight time than a battery swap costs is not worth a
landing; 0 minimises the flown time alone).

**Method: the optimal split of the ordered tour by dynamic programming.** The
path optimiser already ordered the viewpoints for a short path; keeping that
order, the best split is found exactly: ``best[b] = min_a best[a - 1] +
time(a, b)`` over the pose-bearing path points, where ``time(a, b)`` is the
outbound transit to point ``a``, the inspection from ``a`` to ``b`` (prefix sums
of :func:`exporters.build.inspection_profile`) and the return from ``b``. It
costs O(poses x poses per sortie) evaluations and gives the same answer on
every machine. A routing model with time and item dimensions (OR-Tools) could
also re-order viewpoints between sorties, but its answer depends on search
limits and on beamslab-size bridges it would cost minutes for what the tour
already decided; the DP is exact for the order the optimiser chose.

The DP's item counts and times are sums over path points; merges of connector
points across a share's ends can change a sortie by an item or a fraction of a
second, so every chosen sortie is built and measured exactly and the split is
repeated with tightened limits if one came out over (at most a few rounds).
The connector points between two sorties' shares are not flown: no sortie flies
inspection path it does not inspect.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from missionplan.errors import InfeasiblePlanError
from missionplan.planning.transit import Transit, TransitPlanner

__all__ = ["Sortie", "SortiePlan", "plan_sorties", "sortie_dicts"]

log = logging.getLogger(__name__)

_ROUNDS = 6


@dataclass(frozen=True, slots=True)
class Sortie:
    """One planned flight.

    Attributes
    ----------
    path_start, path_end : int
        Inclusive range of path indices it inspects (both carry poses).
    outbound_m : (k, 3) float64
        Takeoff point, climb top, transit corners, ``path[path_start]``.
    return_m : (k, 3) float64
        ``path[path_end]``, transit corners, climb top, takeoff point.
    outbound_route_points, return_route_points : int
        Waypoints of the graph routes before shortcutting.
    lengths_m : dict
        ``outbound``, ``inspection``, ``return``, ``total`` (metres).
    time_s : float
        Estimated flight time (exporters.timing), seconds.
    items : int
        Mission items (home excluded).
    photos : int
        Photos taken.
    battery_share : float
        ``time_s / battery_time_s``.
    launch : int
        The launch point it takes off from and lands at (0: ``[takeoff]`` or the
        first ``[[takeoff]]``); ``outbound_m[0]`` and ``return_m[-1]`` are on it.
    """

    path_start: int
    path_end: int
    outbound_m: NDArray[np.float64]
    return_m: NDArray[np.float64]
    outbound_route_points: int
    return_route_points: int
    lengths_m: dict[str, float]
    time_s: float
    items: int
    photos: int
    battery_share: float
    launch: int = 0


@dataclass(frozen=True, slots=True)
class SortiePlan:
    """The sorties of a plan and the limits they were split under."""

    sorties: tuple[Sortie, ...]
    time_limit_s: float
    item_limit: int
    rounds: int
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def total_time_s(self) -> float:
        return float(sum(s.time_s for s in self.sorties))

    @property
    def flown_length_m(self) -> float:
        return float(sum(s.lengths_m["total"] for s in self.sorties))

    @property
    def relocations(self) -> int:
        """Moves of the crew between launch points (consecutive sorties from different points)."""
        return int(sum(a.launch != b.launch for a, b in zip(self.sorties, self.sorties[1:])))


def _length(p: NDArray[np.float64]) -> float:
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def _transit_cost(tr: Transit, cfg: Any, model: Any) -> tuple[float, float, int, int]:
    """(outbound s, return s, outbound items, return items) of a transit flown with a stop at each corner."""
    from exporters.build import TRANSIT_CORNER_HOLD_S
    from exporters.timing import landing_time_s, polyline_time_s, takeoff_time_s

    pts = tr.points_m
    climb = float(pts[1, 2] - pts[0, 2])
    legs = pts[1:]                                   # climb top .. viewpoint
    t_out = takeoff_time_s(climb, model) + polyline_time_s(legs, cfg.cruise_speed_m_s,
                                                           hold_s=TRANSIT_CORNER_HOLD_S, model=model)
    t_ret = polyline_time_s(legs[::-1], cfg.cruise_speed_m_s, hold_s=TRANSIT_CORNER_HOLD_S,
                            model=model) + landing_time_s(climb, model)
    corners = max(0, len(pts) - 3)
    items_out = 2 + corners + 1                      # takeoff, cruise speed, corners, inspection speed
    items_ret = 1 + corners + 1 + 1                  # cruise speed, corners, descent top, land
    return t_out, t_ret, items_out, items_ret


def plan_sorties(plan: Mapping[str, Any], path_nodes: NDArray[np.integer],
                 planner: TransitPlanner | Sequence[TransitPlanner], frame: Any, cfg: Any, *,
                 checker: Any | None = None,
                 measure: Callable[[list[Sortie]], list[tuple[int, float, int]]] | None = None) -> SortiePlan:
    """Split the plan's inspection into sorties (see the module notes).

    Parameters
    ----------
    plan : dict
        ``takeoff.local_m``, ``path.local_m`` and ``poses`` as in plan.json.
    path_nodes : (n,) int
        Graph node of each path point.
    planner : TransitPlanner or sequence of TransitPlanner
        Transits from the takeoff point, or one planner per launch point
        (``[[takeoff]]``): each sortie then flies from the one that makes the
        total least, with ``cfg.relocation_s`` per move between two points.
    frame : geo.LocalFrame
    cfg : exporters.MissionConfig
        Speeds, firmware capacity, battery.
    checker : SafetyChecker, optional
        Passed to the mission builder (merged legs re-checked).
    measure : callable, optional
        ``measure(sorties) -> [(items, seconds, photos)]`` of the built missions (default:
        build them with :func:`exporters.build.build_missions` and estimate with
        :func:`exporters.timing.estimated_flight_time_s`).

    Returns
    -------
    SortiePlan

    Raises
    ------
    InfeasiblePlanError
        A single pose with its two transits exceeds the battery or the capacity
        (from every launch point).
    """
    from exporters.build import inspection_profile
    from exporters.profiles import get_profile
    from exporters.timing import DEFAULT_TIME_MODEL

    planners = [planner] if isinstance(planner, TransitPlanner) or not isinstance(planner, Sequence) else list(planner)
    model = DEFAULT_TIME_MODEL
    budget_s = float(cfg.battery_time_s) * (1.0 - float(cfg.battery_reserve))
    cap = int(get_profile(cfg.firmware).max_mission_items(cfg))
    path = np.asarray(plan["path"]["local_m"], np.float64)
    nodes = np.asarray(path_nodes, np.int64)
    prof = inspection_profile(plan, frame, cfg, checker=checker, model=model)
    vps = np.flatnonzero(prof.photos > 0)
    if vps.size == 0:
        vps = np.array([0, len(path) - 1]) if len(path) > 1 else np.array([0])
    m = int(vps.size)
    n_launch = len(planners)
    # per launch point and candidate viewpoint: transit costs
    t_out = np.zeros((n_launch, m))
    t_ret = np.zeros((n_launch, m))
    i_out = np.zeros((n_launch, m), np.int64)
    i_ret = np.zeros((n_launch, m), np.int64)
    transits: list[list[Transit]] = []
    for L, pl in enumerate(planners):
        row: list[Transit] = []
        for k, v in enumerate(vps):
            tr = _snap(pl.transit_to(int(nodes[v])), path[v])
            row.append(tr)
            t_out[L, k], t_ret[L, k], i_out[L, k], i_ret[L, k] = _transit_cost(tr, cfg, model)
        transits.append(row)
    # prefix sums over path points: items and time of the share s..e = item[s..e], dwell[s] + (leg+dwell)[s+1..e]
    c_items = np.concatenate([[0], np.cumsum(prof.items)])
    c_time = np.concatenate([[0.0], np.cumsum(prof.leg_s + prof.dwell_s)])

    def share(a: int, b: int) -> tuple[int, float]:
        s, e = int(vps[a]), int(vps[b])
        items = int(c_items[e + 1] - c_items[s])
        secs = float(c_time[e + 1] - c_time[s + 1] + prof.dwell_s[s])
        return items, secs

    # a single pose must fit on its own, from some launch point
    worst_t, worst_i = -1.0, -1
    for a in range(m):
        it, t = share(a, a)
        tt = float((t_out[:, a] + t + t_ret[:, a]).min())
        ii = int((i_out[:, a] + it + i_ret[:, a]).min())
        if tt > budget_s and tt > worst_t:
            worst_t = tt
            wt = a
        if ii > cap and ii > worst_i:
            worst_i = ii
            wi = a
    if worst_t > 0:
        raise InfeasiblePlanError(
            f"the viewpoint at path point {int(vps[wt])} alone needs {worst_t / 60:.1f} min with its transits, more "
            f"than one battery allows ({cfg.battery_time_s / 60:g} min with a {cfg.battery_reserve * 100:g} % "
            f"reserve = {budget_s / 60:.1f} min): raise mission.battery_time_s or lower mission.battery_reserve")
    if worst_i > 0:
        raise InfeasiblePlanError(
            f"the viewpoint at path point {int(vps[wi])} alone needs {worst_i} mission items with its transits, more "
            f"than {cfg.firmware} holds ({cap}): raise mission.max_items (ArduPilot: BRD_SD_MISSION moves missions "
            "to the SD card)")

    time_limit, item_limit = budget_s, cap
    notes: list[str] = []
    for rnd in range(1, _ROUNDS + 1):
        cuts = _split(m, share, t_out, t_ret, i_out, i_ret, time_limit, item_limit, float(cfg.battery_swap_s),
                      float(getattr(cfg, "relocation_s", 0.0)))
        sorties = [_make_sortie(a, b, L, vps, transits, path, share, t_out, t_ret, i_out, i_ret, cfg)
                   for a, b, L in cuts]
        exact = (measure or _default_measure(plan, frame, cfg, checker))(sorties)
        sorties = [_with_exact(s, items, secs, cfg, photos) for s, (items, secs, photos) in zip(sorties, exact)]
        over_t = max(s.time_s - budget_s for s in sorties)
        over_i = max(s.items - cap for s in sorties)
        if over_t <= 1e-9 and over_i <= 0:
            return SortiePlan(tuple(sorties), budget_s, cap, rnd, tuple(notes))
        if over_t > 1e-9:
            time_limit -= over_t + 1.0
        if over_i > 0:
            item_limit -= over_i
        log.info("sortie split round %d: a built sortie came out %.1f s / %d items over; tightening", rnd,
                 max(over_t, 0.0), max(over_i, 0))
    raise InfeasiblePlanError("the sortie split did not converge within the battery and capacity limits after "
                              f"{_ROUNDS} rounds; raise mission.battery_time_s or mission.max_items")


def _snap(tr: Transit, end_m: NDArray[np.float64]) -> Transit:
    """The transit with its last point exactly at the path point (they are the same graph node)."""
    pts = tr.points_m.copy()
    pts[-1] = end_m
    return Transit(points_m=pts, route_points=tr.route_points, length_m=_length(pts))


def _split(m: int, share: Callable[[int, int], tuple[int, float]], t_out: NDArray[np.float64],
           t_ret: NDArray[np.float64], i_out: NDArray[np.int64], i_ret: NDArray[np.int64], time_limit: float,
           item_limit: int, swap_s: float = 0.0, move_s: float = 0.0) -> list[tuple[int, int, int]]:
    """Optimal contiguous split of ``m`` viewpoints with a launch point per sortie: ``(first, last, launch)`` each.

    ``t_out``, ``t_ret``, ``i_out``, ``i_ret`` are ``(launch points, m)``. The
    objective is the total time, plus ``swap_s`` per sortie and ``move_s`` per
    change of launch point between consecutive sorties (the first sortie may
    use any point); ties go to fewer sorties, then the earlier launch point.
    """
    INF = float("inf")
    t_out, t_ret = np.atleast_2d(t_out), np.atleast_2d(t_ret)
    i_out, i_ret = np.atleast_2d(i_out), np.atleast_2d(i_ret)
    n_launch = t_out.shape[0]
    best = np.full((m + 1, n_launch), INF)      # best[a, L]: viewpoints 0..a-1 done, the crew at L
    count = np.zeros((m + 1, n_launch), np.int64)
    prev = np.full((m + 1, n_launch, 2), -1, np.int64)
    best[0, :] = 0.0
    for b in range(m):
        for a in range(b, -1, -1):
            items, secs = share(a, b)
            if secs > time_limit or items > item_limit:     # the share alone is over: longer ones are too
                break
            for L in range(n_launch):
                tt = t_out[L, a] + secs + t_ret[L, b]
                ii = i_out[L, a] + items + i_ret[L, b]
                if tt > time_limit or ii > item_limit:
                    continue
                for Lp in range(n_launch):
                    if not np.isfinite(best[a, Lp]):
                        continue
                    cand = best[a, Lp] + tt + swap_s + (move_s if a > 0 and Lp != L else 0.0)
                    c_new = count[a, Lp] + 1
                    if cand < best[b + 1, L] - 1e-9 or (abs(cand - best[b + 1, L]) <= 1e-9 and c_new < count[b + 1, L]):
                        best[b + 1, L], count[b + 1, L] = cand, c_new
                        prev[b + 1, L] = (a, Lp)
    if not np.isfinite(best[m]).any():
        raise InfeasiblePlanError("no split of the inspection fits the battery and the item capacity; raise "
                                  "mission.battery_time_s or mission.max_items")
    L = min(range(n_launch), key=lambda k: (best[m, k], count[m, k], k))
    cuts = []
    b = m
    while b > 0:
        a, Lp = (int(x) for x in prev[b, L])
        cuts.append((a, b - 1, L))
        b, L = a, Lp
    return cuts[::-1]


def _make_sortie(a: int, b: int, L: int, vps: NDArray[np.int64], transits: list[list[Transit]],
                 path: NDArray[np.float64], share: Callable[[int, int], tuple[int, float]], t_out: NDArray[np.float64],
                 t_ret: NDArray[np.float64], i_out: NDArray[np.int64], i_ret: NDArray[np.int64], cfg: Any) -> Sortie:
    s, e = int(vps[a]), int(vps[b])
    out = transits[L][a].points_m
    ret = transits[L][b].points_m[::-1].copy()
    items, secs = share(a, b)
    lengths = {"outbound": _length(out), "inspection": _length(path[s:e + 1]), "return": _length(ret)}
    lengths["total"] = lengths["outbound"] + lengths["inspection"] + lengths["return"]
    t = float(t_out[L, a] + secs + t_ret[L, b])
    return Sortie(path_start=s, path_end=e, outbound_m=out, return_m=ret,
                  outbound_route_points=transits[L][a].route_points, return_route_points=transits[L][b].route_points,
                  lengths_m=lengths, time_s=t, items=int(i_out[L, a] + items + i_ret[L, b]), photos=0,
                  battery_share=t / float(cfg.battery_time_s), launch=int(L))


def sortie_dicts(sorties: list[Sortie] | tuple[Sortie, ...]) -> list[dict[str, Any]]:
    """The ``sorties`` entries of a plan dict (local frame; the builder's input)."""
    return [{"path_start": s.path_start, "path_end": s.path_end, "outbound_local_m": s.outbound_m,
             "return_local_m": s.return_m, "launch": s.launch} for s in sorties]


def _default_measure(plan: Mapping[str, Any], frame: Any, cfg: Any, checker: Any | None
                     ) -> Callable[[list[Sortie]], list[tuple[int, float, int]]]:
    from exporters.build import build_missions
    from exporters.profiles import CMD
    from exporters.timing import estimated_flight_time_s

    def measure(sorties: list[Sortie]) -> list[tuple[int, float, int]]:
        trial = dict(plan)
        trial["sorties"] = sortie_dicts(sorties)
        missions = build_missions(trial, frame, _uncapped(cfg), checker=checker)
        return [(len(ms), estimated_flight_time_s(ms, cfg, frame=frame),
                 sum(1 for it in ms if it.command == CMD.IMAGE_START_CAPTURE)) for ms in missions]

    return measure


def _uncapped(cfg: Any) -> Any:
    """``cfg`` with the largest capacity, so an over-capacity trial build is measured rather than refused."""
    import dataclasses

    return dataclasses.replace(cfg, max_items=65534)


def _with_exact(s: Sortie, items: int, secs: float, cfg: Any, photos: int | None = None) -> Sortie:
    import dataclasses

    return dataclasses.replace(s, items=int(items), time_s=float(secs), battery_share=float(secs) / float(cfg.battery_time_s),
                               photos=int(photos) if photos is not None else s.photos)
