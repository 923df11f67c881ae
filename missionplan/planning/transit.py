"""Transits: the shortest safe way from the takeoff point to a viewpoint (and back), in few straight legs.

A transit is flown between the takeoff point and the first (or from the last)
viewpoint of a sortie. It is built in three steps:

1. **Climb.** The vehicle climbs vertically at the takeoff point to the
   transit height (``transit_height_m`` above the takeoff point, default 5 m:
   clear of people and vegetation). The climb is checked exactly above the
   lift-off part the viewpoint space already checked; when the structure is in
   the way it stops at the highest safe height (a warning says so), and when it
   would enter a no-fly zone the transit height is refused (a clear error).
2. **Route.** A Dijkstra search on the safe 26-neighbour graph from the node
   the climb top reaches, with each edge's length weighted by
   ``1 + LOW_FLIGHT_PENALTY * depth / transit height`` where ``depth`` is how
   far the edge's lower end lies below the transit height: the route keeps the
   transit height where the structure allows and descends near its end.
3. **Shortcuts.** The graph route (a staircase of 1-interval steps) is pulled
   into straight legs: from each kept point the farthest later route point
   whose straight leg is safe (exact segment-triangle clearance of at least the
   safety distance plus the rounding margin, no no-fly zone) and that does not
   fly lower than the route between them (below the transit height) is kept
   next. The search gallops (1, 2, 4, ... points ahead, then bisects), so each
   kept leg costs a logarithmic number of exact checks; every kept leg has been
   checked exactly.

The return transit is the outbound one reversed (the graph and every check are
symmetric). Transits are flown with a stop at every corner (see
:mod:`exporters.build`), so ArduCopter never cuts a corner towards the structure.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from missionplan.errors import ConfigError
from missionplan.space.grid import PLANNING_MARGIN_M, ViewpointSpace
from missionplan.visibility.problem import CoverageProblem
from missionplan.space.zones import Zone, segments_hit_zones

__all__ = ["Transit", "TransitPlanner", "LOW_FLIGHT_PENALTY", "transit_height_note"]

log = logging.getLogger(__name__)

#: Extra cost per metre flown below the transit height, per transit height of depth.
LOW_FLIGHT_PENALTY = 3.0
#: Height tolerance of the "no lower than the route" rule, metres.
_Z_TOL_M = 1e-6


@dataclass(frozen=True, slots=True)
class Transit:
    """One outbound transit (reverse it for the return).

    Attributes
    ----------
    points_m : (k, 3) float64
        Takeoff ground point, climb top, then the kept corners, ending at the
        viewpoint; local metres.
    route_points : int
        Waypoints the graph route had before shortcutting (climb top and
        viewpoint included).
    length_m : float
        Length of ``points_m`` (climb included), metres.
    """

    points_m: NDArray[np.float64]
    route_points: int
    length_m: float

    @property
    def waypoints(self) -> int:
        """Waypoints after the climb top (corners and the viewpoint)."""
        return int(len(self.points_m) - 2)


def _polyline_length(p: NDArray[np.float64]) -> float:
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


class TransitPlanner:
    """Transits from one takeoff point to any node of a viewpoint space.

    Parameters
    ----------
    problem : CoverageProblem
        Graph and node positions.
    space : ViewpointSpace
        For the checked lift-off climb and the first node of the launch point
        ``launch`` (:meth:`ViewpointSpace.launch_points`; 0, the takeoff, by default).
    checker : missionplan.space.safety.SafetyChecker
        Exact clearance and zone tests; its ``safety_distance_m`` is the user's.
    takeoff_m : (3,) float64
        Takeoff ground point, local metres (the launch point's).
    transit_height_m : float
        Wanted transit height above the takeoff point, metres (>= 0).

    Raises
    ------
    ConfigError
        The climb to the transit height enters a no-fly zone.

    Other Parameters
    ----------------
    launch : int
        Which launch point of ``space`` this planner flies from.
    """

    def __init__(self, problem: CoverageProblem, space: ViewpointSpace, checker, takeoff_m: NDArray[np.float64],  # type: ignore[no-untyped-def]
                 transit_height_m: float, *, zones: Sequence[Zone] = (), launch: int = 0) -> None:
        self.problem = problem
        self.checker = checker
        self.zones = tuple(zones) if zones else tuple(getattr(checker, "zones", ()))
        self.takeoff = np.asarray(takeoff_m, np.float64).reshape(3)
        self.clearance_m = float(checker.safety_distance_m) + PLANNING_MARGIN_M
        self.transit_height_m = float(transit_height_m)
        self._launch = space.launch_points()[launch]
        climb = np.asarray(self._launch.climb_m, np.float64)
        self._lift_top = climb[1] if len(climb) > 1 else climb[0]
        self.z_transit = float(self.takeoff[2] + self.transit_height_m)
        self.climb_top, self.entry_node = self._climb(space)
        self._pts = problem.points_m
        self._dist, self._pred = self._route_tree()
        self._cache: dict[int, Transit] = {}

    # ------------------------------------------------------------------ climb
    def _leg_ok(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.bool_]:
        a = np.atleast_2d(a)
        b = np.atleast_2d(b)
        if a.shape[0] == 1 and b.shape[0] > 1:
            a = np.repeat(a, b.shape[0], axis=0)
        clr = np.asarray(self.checker.segment_clearance_m(a, b, cap_m=self.clearance_m))
        ok = clr >= self.clearance_m
        if self.zones:
            ok &= ~segments_hit_zones(self.zones, a, b)
        return ok

    def _climb(self, space: ViewpointSpace) -> tuple[NDArray[np.float64], int]:
        base = self._lift_top
        top = np.array([self.takeoff[0], self.takeoff[1], max(self.z_transit, float(base[2]))])
        if top[2] > base[2] + 1e-9:
            if self.zones and bool(segments_hit_zones(self.zones, base[None], top[None])[0]):
                raise ConfigError(
                    f"mission.transit_height_m = {self.transit_height_m:g}: the vertical climb at the takeoff point "
                    f"to z = {top[2]:.2f} m enters a no-fly zone; lower mission.transit_height_m or move the "
                    "takeoff point")
            if not bool(self._leg_ok(base, top)[0]):
                lo, hi = float(base[2]), float(top[2])
                for _ in range(40):
                    mid = 0.5 * (lo + hi)
                    if bool(self._leg_ok(base, np.array([top[0], top[1], mid]))[0]):
                        lo = mid
                    else:
                        hi = mid
                log.warning("the structure is above the takeoff point: the climb stops at %.2f m above it "
                            "instead of mission.transit_height_m = %g m", lo - self.takeoff[2], self.transit_height_m)
                top = np.array([top[0], top[1], lo])
        pts = self.problem.points_m
        order = np.argsort(np.linalg.norm(pts - top, axis=1), kind="stable")
        for s in range(0, min(order.size, 64 * 64), 64):
            cand = order[s:s + 64]
            ok = self._leg_ok(top, pts[cand])
            if ok.any():
                return top, int(cand[int(np.argmax(ok))])
        # nothing reachable from the raised climb top: fall back to the checked lift-off climb
        log.warning("no viewpoint is reachable in a straight safe leg from the climb top at %.2f m; transits start "
                    "from the lowest grid layer", top[2] - self.takeoff[2])
        return self._lift_top.copy(), int(self._launch.node)

    # ------------------------------------------------------------------ route
    def _route_tree(self) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
        pb = self.problem
        n = pb.n_nodes
        rows = np.repeat(np.arange(n), np.diff(pb.nbr_indptr))
        cols = pb.nbr_indices
        d = pb.points_m[cols] - pb.points_m[rows]
        length = np.sqrt((d * d).sum(axis=1))
        z_low = np.minimum(pb.points_m[rows, 2], pb.points_m[cols, 2])
        depth = np.maximum(0.0, self.z_transit - z_low)
        scale = max(self.transit_height_m, 1.0)
        w = length * (1.0 + LOW_FLIGHT_PENALTY * depth / scale)
        g = csr_matrix((w, cols, pb.nbr_indptr), shape=(n, n))
        dist, pred = dijkstra(g, directed=True, indices=self.entry_node, return_predecessors=True)
        return np.asarray(dist), np.asarray(pred, np.int32)

    def route_nodes(self, node: int) -> NDArray[np.int32]:
        """Graph nodes of the route from the entry node to ``node`` (inclusive); empty when unreachable."""
        node = int(node)
        if node != self.entry_node and self._pred[node] < 0:
            return np.zeros(0, np.int32)
        out = [node]
        while out[-1] != self.entry_node:
            out.append(int(self._pred[out[-1]]))
        return np.asarray(out[::-1], np.int32)

    # --------------------------------------------------------------- shortcut
    def _height_ok(self, q: NDArray[np.float64], cum: NDArray[np.float64], i: int, js: NDArray[np.int64]) -> NDArray[np.bool_]:
        """The straight leg q[i] -> q[j] is nowhere lower than the route (where the route is below z_transit)."""
        out = np.ones(js.size, bool)
        for t, j in enumerate(js):
            if j <= i + 1:
                continue
            span = cum[j] - cum[i]
            if span <= 0:
                continue
            frac = (cum[i + 1:j] - cum[i]) / span
            z_leg = q[i, 2] + frac * (q[j, 2] - q[i, 2])
            floor = np.minimum(q[i + 1:j, 2], self.z_transit)
            out[t] = bool(np.all(z_leg >= floor - _Z_TOL_M))
        return out

    def _valid(self, q: NDArray[np.float64], cum: NDArray[np.float64], i: int, js: NDArray[np.int64]) -> NDArray[np.bool_]:
        ok = self._height_ok(q, cum, i, js)
        idx = np.flatnonzero(ok)
        if idx.size:
            ok[idx] = self._leg_ok(q[i], q[js[idx]])
        return ok

    def shortcut(self, route_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pull a safe route (k, 3) into fewer straight legs (every kept leg checked exactly)."""
        q = np.asarray(route_m, np.float64)
        k = len(q)
        if k <= 2:
            return q.copy()
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
        kept = [0]
        i = 0
        while i < k - 1:
            last = k - 1
            if bool(self._valid(q, cum, i, np.array([last]))[0]):
                kept.append(last)
                break
            good, step = i + 1, 1
            bad = last
            while True:                             # gallop
                j = i + 2 * step
                if j >= last:
                    break
                if bool(self._valid(q, cum, i, np.array([j]))[0]):
                    good, step = j, step * 2
                else:
                    bad = j
                    break
            lo, hi = good, bad                      # bisect between a kept and a refused leg
            while hi - lo > 1:
                mid = (lo + hi) // 2
                if bool(self._valid(q, cum, i, np.array([mid]))[0]):
                    lo = mid
                else:
                    hi = mid
            kept.append(lo)
            i = lo
        return q[kept]

    def transit_to(self, node: int) -> Transit:
        """The outbound transit from the takeoff point to ``node`` (cached).

        Raises
        ------
        ValueError
            ``node`` cannot be reached from the climb top.
        """
        node = int(node)
        hit = self._cache.get(node)
        if hit is not None:
            return hit
        nodes = self.route_nodes(node)
        if nodes.size == 0:
            raise ValueError(f"node {node} cannot be reached from the climb top")
        route = np.concatenate([self.climb_top[None], self._pts[nodes]], axis=0)
        if np.linalg.norm(route[0] - route[1]) < 1e-9:
            route = route[1:]
        pulled = self.shortcut(route)
        pts = np.concatenate([self.takeoff[None], pulled], axis=0)
        if np.linalg.norm(pts[1] - pts[0]) < 1e-9:      # takeoff point is the climb top (cannot happen on ground)
            pts = pts[1:]
        tr = Transit(points_m=pts, route_points=int(len(route)), length_m=_polyline_length(pts))
        self._cache[node] = tr
        return tr

    def return_from(self, node: int) -> NDArray[np.float64]:
        """Points of the return transit from ``node`` to the takeoff ground point (the outbound reversed)."""
        return self.transit_to(node).points_m[::-1].copy()

    @property
    def climb_height_m(self) -> float:
        """Height of the climb top above the takeoff point, metres."""
        return float(self.climb_top[2] - self.takeoff[2])


def transit_height_note(planner: TransitPlanner) -> str | None:
    """A one-line note when the climb could not reach the wanted transit height, else None."""
    if planner.climb_top[2] + 1e-6 < planner.z_transit:
        return (f"transits climb to {planner.climb_height_m:.1f} m above the takeoff point, below "
                f"mission.transit_height_m = {planner.transit_height_m:g} m (the structure is in the way)")
    return None
