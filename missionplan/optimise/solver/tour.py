"""Shortest safe distances between viewpoints and the tour through them.

* :func:`edge_graph` - the safe 26-neighbour graph as a scipy CSR matrix of
  Euclidean edge lengths (metres).
* :class:`DistanceOracle` - single-source Dijkstra rows (distances and
  predecessors) from any node, computed with
  :func:`scipy.sparse.csgraph.dijkstra` on demand and cached.
* :func:`solve_tsp` - the order of the viewpoints: OR-Tools routing with
  guided local search. Closed: start and end at the takeoff node. Open: a
  zero-cost dummy depot, so both ends of the path are free.
* :func:`nearest_neighbour_order`, :func:`two_opt` - the plain baseline.

Reproducibility: OR-Tools' routing search is single-threaded and stops on
its ``solution_limit`` (a work limit), so the same matrix gives the same tour
on any machine. Two clocks inside OR-Tools are set so that they cannot
decide: the overall ``time_limit`` is left unset unless the caller opts into
one (a solve it stops is reported, ``hit_time_limit``), and the per-neighbour
``lns_time_limit`` (100 ms by default, which a loaded machine can hit) is set
to :data:`LNS_TIME_LIMIT_S`.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse import csgraph

from missionplan.errors import PlannerError
from missionplan.visibility.problem import CoverageProblem

__all__ = [
    "DistanceOracle",
    "TspResult",
    "edge_graph",
    "nearest_neighbour_order",
    "solve_tsp",
    "tour_cost",
    "two_opt",
]

logger = logging.getLogger(__name__)

#: OR-Tools works on integer arc costs: metres are scaled to this unit.
COST_SCALE_PER_M = 1000.0

#: OR-Tools' time limit per large-neighbourhood sub-search (default 0.1 s): a
#: day, so that it never stops one (completing a neighbour of a plain TSP
#: takes microseconds; the limit would only ever fire on a stalled process).
LNS_TIME_LIMIT_S = 86400


def edge_graph(problem: CoverageProblem) -> sp.csr_matrix:
    """(n, n) float64 CSR matrix of Euclidean edge lengths (metres) of the safe graph."""
    n = problem.n_nodes
    rows = np.repeat(np.arange(n), np.diff(problem.nbr_indptr))
    d = problem.points_m[problem.nbr_indices] - problem.points_m[rows]
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    return sp.csr_matrix((length, problem.nbr_indices, problem.nbr_indptr), shape=(n, n))


class DistanceOracle:
    """Shortest safe graph distances and paths from selected source nodes.

    Parameters
    ----------
    problem : CoverageProblem
    graph : scipy.sparse.csr_matrix, optional
        The output of :func:`edge_graph` (built when omitted).

    Notes
    -----
    ``dist(u)`` is the (n,) float64 row of metres from ``u`` to every node
    (inf when unreachable), ``pred(u)`` the (n,) int32 Dijkstra predecessor
    row (-9999 at the source and unreachable nodes). Rows are computed once
    per source and cached. scipy's Dijkstra is deterministic, so the same
    problem gives the same shortest paths, ties included.
    """

    def __init__(self, problem: CoverageProblem, graph: sp.csr_matrix | None = None) -> None:
        self.problem = problem
        self.graph = edge_graph(problem) if graph is None else graph
        self._dist: dict[int, NDArray[np.float64]] = {}
        self._pred: dict[int, NDArray[np.int32]] = {}
        self._segments: dict[tuple[int, int], NDArray[np.int32]] = {}
        # all cached distance rows, stacked (row r = source self._sources[r]), for fast gathers
        self._mat = np.zeros((0, problem.n_nodes))
        self._row_of: dict[int, int] = {}

    def ensure(self, nodes: NDArray[np.integer] | list[int]) -> None:
        """Compute (in one batched Dijkstra call) the rows of the nodes not cached yet."""
        if isinstance(nodes, list):
            todo = sorted({int(v) for v in nodes} - self._dist.keys())
        else:
            todo = sorted({int(v) for v in np.asarray(nodes, dtype=np.int64).ravel()} - self._dist.keys())
        if not todo:
            return
        dist, pred = csgraph.dijkstra(self.graph, directed=True, indices=todo, return_predecessors=True)
        used = len(self._row_of)
        if used + len(todo) > self._mat.shape[0]:
            cap = max(2 * self._mat.shape[0], used + len(todo), 64)
            grown = np.empty((cap, self.problem.n_nodes))
            grown[:used] = self._mat[:used]
            self._mat = grown
            for v, r in self._row_of.items():  # re-point the cached rows (frees the old block)
                self._dist[v] = grown[r]
        self._mat[used : used + len(todo)] = dist
        for k, v in enumerate(todo):
            self._row_of[v] = used + k
            self._dist[v] = self._mat[used + k]
            self._pred[v] = pred[k].astype(np.int32)

    def dist(self, u: int) -> NDArray[np.float64]:
        """(n,) float64 shortest distances (m) from node ``u``."""
        row = self._dist.get(u)
        if row is None:
            self.ensure([u])
            row = self._dist[int(u)]
        return row

    def pred(self, u: int) -> NDArray[np.int32]:
        """(n,) int32 Dijkstra predecessors from node ``u``."""
        row = self._pred.get(u)
        if row is None:
            self.ensure([u])
            row = self._pred[int(u)]
        return row

    def rows(self, sources: NDArray[np.integer] | list[int], columns: NDArray[np.integer]) -> NDArray[np.float64]:
        """(s, c) float64 distances (m) from each of ``sources`` to each of ``columns``."""
        cols = np.asarray(columns, dtype=np.int64)
        src = [int(v) for v in np.asarray(sources, dtype=np.int64).ravel()]
        self.ensure(src)
        if not src:
            return np.zeros((0, cols.size))
        idx = np.fromiter((self._row_of[v] for v in src), dtype=np.int64, count=len(src))
        return self._mat[np.ix_(idx, cols)]

    def matrix(self, nodes: NDArray[np.integer] | list[int]) -> NDArray[np.float64]:
        """(m, m) float64 distances between ``nodes`` (symmetrised: the graph is undirected)."""
        nodes = np.asarray(nodes, dtype=np.int64)
        d = self.rows(nodes, nodes) if nodes.size else np.zeros((0, 0))
        return np.minimum(d, d.T)

    def has(self, u: int) -> bool:
        """True when the rows of ``u`` are cached."""
        return int(u) in self._dist

    def shortest_path(self, u: int, v: int) -> NDArray[np.int32]:
        """Node ids of a shortest safe path from ``u`` to ``v``, both ends included.

        The path between an unordered pair is computed once and then reused
        (reversed when asked the other way round), so every expansion of the
        same pair gives the same nodes, whichever Dijkstra rows exist. It is
        traced from the predecessors of ``u`` if cached, else of ``v`` if
        cached, else Dijkstra is run from ``u``.

        Returns
        -------
        (k,) int32
            Read-only.

        Raises
        ------
        PlannerError
            When ``v`` is not reachable from ``u``.
        """
        u, v = int(u), int(v)
        if u == v:
            return np.array([u], dtype=np.int32)
        key = (u, v) if u < v else (v, u)
        seg = self._segments.get(key)
        if seg is None:
            src, dst = (v, u) if (u not in self._pred and v in self._pred) else (u, v)
            pred = self.pred(src)
            out = [dst]
            x = dst
            while x != src:
                x = int(pred[x])
                if x < 0:
                    raise PlannerError(f"node {dst} is not reachable from node {src} over safe graph edges")
                out.append(x)
            path = np.asarray(out[::-1], dtype=np.int32)
            seg = path if src == key[0] else path[::-1].copy()
            seg.setflags(write=False)
            self._segments[key] = seg
        return seg if u == key[0] else seg[::-1]


def tour_cost(dist: NDArray[np.float64], seq: NDArray[np.integer]) -> float:
    """Sum of ``dist[seq[k], seq[k+1]]`` (metres)."""
    seq = np.asarray(seq, dtype=np.int64)
    return float(dist[seq[:-1], seq[1:]].sum()) if seq.size > 1 else 0.0


@dataclass(frozen=True, slots=True)
class TspResult:
    """Outcome of :func:`solve_tsp`.

    Attributes
    ----------
    order : (m,) int64
        Visiting order of the indices ``1..m`` of the distance matrix (index
        0 is the depot and is not included).
    cost_m : float
        Cost of the sequence depot -> order -> depot (closed) or of the open
        path through ``order`` (open), metres.
    hit_time_limit : bool
        True when the opt-in wall-clock limit, not the solution limit, ended the search.
    time_s : float
        Duration by the caller's clock (seconds; for reports only).
    n_solutions : int
        Solutions the search visited (at most the solution limit).
    """

    order: NDArray[np.int64]
    cost_m: float
    hit_time_limit: bool
    time_s: float
    n_solutions: int = 0


def _sequence(order: NDArray[np.int64], closed: bool) -> NDArray[np.int64]:
    return np.concatenate(([0], order, [0])) if closed else order


def _open_dist(dist: NDArray[np.float64]) -> NDArray[np.float64]:
    """Depot row/column zeroed: the depot becomes a free start and end."""
    d = dist.copy()
    d[0, :] = 0.0
    d[:, 0] = 0.0
    return d


def solve_tsp(
    dist: NDArray[np.float64],
    *,
    closed: bool,
    solution_limit: int,
    time_limit_s: float | None = None,
    initial_order: NDArray[np.integer] | None = None,
    clock: Callable[[], float] = time.monotonic,
) -> TspResult:
    """Order the viewpoints with OR-Tools routing (guided local search).

    Parameters
    ----------
    dist : (m + 1, m + 1) float64
        Shortest graph distances, metres; index 0 is the takeoff node,
        indices 1..m the viewpoints.
    closed : bool
        True: the tour starts and ends at index 0 (takeoff). False: index 0's
        arcs cost nothing, so the result is the shortest open path through
        the viewpoints with free ends.
    solution_limit : int
        Work limit: number of solutions the search may visit.
    time_limit_s : float or None
        Opt-in wall-clock limit (seconds, OR-Tools' own clock); None for none.
    initial_order : (m,) int, optional
        An order of 1..m to start from (else the path-cheapest-arc construction).
    clock : callable() -> float
        Measures ``time_s`` (seconds); never decides anything.

    Returns
    -------
    TspResult
    """
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    t0 = clock()
    m1 = dist.shape[0]
    d = dist if closed else _open_dist(dist)
    if m1 <= 3:
        order = np.arange(1, m1, dtype=np.int64)
        if m1 == 3 and not closed:
            order = np.array([1, 2], dtype=np.int64)
        return TspResult(order, tour_cost(d, _sequence(order, True)), False, clock() - t0)
    if not np.all(np.isfinite(d)):
        raise PlannerError("some viewpoints are not connected to each other by safe graph edges")
    cost = np.rint(d * COST_SCALE_PER_M).astype(np.int64)
    manager = pywrapcp.RoutingIndexManager(int(m1), 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    # a transit matrix is evaluated in C++ (a Python callback is ~20x slower)
    cb = routing.RegisterTransitMatrix(cost.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(cb)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    if time_limit_s is not None:
        params.time_limit.FromMilliseconds(max(1, int(time_limit_s * 1000)))
    params.lns_time_limit.FromSeconds(LNS_TIME_LIMIT_S)
    params.solution_limit = int(solution_limit)
    params.log_search = False
    if initial_order is not None:
        routing.CloseModelWithParameters(params)
        init = routing.ReadAssignmentFromRoutes([[int(v) for v in initial_order]], True)
        sol = routing.SolveFromAssignmentWithParameters(init, params)
    else:
        sol = routing.SolveWithParameters(params)
    if sol is None:
        raise PlannerError("OR-Tools found no tour (status %d)" % routing.status())
    order = []
    idx = routing.Start(0)
    idx = sol.Value(routing.NextVar(idx))
    while not routing.IsEnd(idx):
        order.append(manager.IndexToNode(idx))
        idx = sol.Value(routing.NextVar(idx))
    order_a = np.asarray(order, dtype=np.int64)
    dt = clock() - t0
    n_sol = int(routing.solver().Solutions())
    # guided local search runs until a limit stops it: short of the solution limit, the clock did
    hit = time_limit_s is not None and n_sol < solution_limit and routing.solver().WallTime() >= 900.0 * time_limit_s
    c = tour_cost(d, _sequence(order_a, True))
    logger.info("TSP over %d viewpoints: %.2f m, %d solutions, %.2f s%s", m1 - 1, c, n_sol, dt,
                " (time limit)" if hit else "")
    return TspResult(order_a, c, bool(hit), dt, n_sol)


def nearest_neighbour_order(dist: NDArray[np.float64], *, closed: bool) -> NDArray[np.int64]:
    """Nearest-neighbour order of indices 1..m starting next to index 0 (closed) or at the
    viewpoint nearest to index 0 (open). Ties go to the lowest index.

    Returns
    -------
    (m,) int64
    """
    m1 = dist.shape[0]
    left = np.ones(m1, dtype=bool)
    left[0] = False
    cur = 0
    order = []
    for _ in range(m1 - 1):
        row = np.where(left, dist[cur], np.inf)
        nxt = int(np.argmin(row))
        order.append(nxt)
        left[nxt] = False
        cur = nxt
    return np.asarray(order, dtype=np.int64)


def two_opt(dist: NDArray[np.float64], order: NDArray[np.integer], *, closed: bool, max_passes: int = 100) -> NDArray[np.int64]:
    """First-improvement-per-row 2-opt on the sequence depot -> order -> depot.

    For an open path the depot's arcs cost nothing (free ends). Deterministic.

    Returns
    -------
    (m,) int64
        The improved order.
    """
    d = dist if closed else _open_dist(dist)
    seq = np.concatenate(([0], np.asarray(order, dtype=np.int64), [0]))
    n = seq.size
    for _ in range(max_passes):
        improved = False
        for i in range(1, n - 2):
            a, b = seq[i - 1], seq[i]
            js = np.arange(i + 1, n - 1)
            c, e = seq[js], seq[js + 1]
            delta = d[a, c] + d[b, e] - d[a, b] - d[c, e]
            k = int(np.argmin(delta))
            if delta[k] < -1e-9:
                j = int(js[k])
                seq[i : j + 1] = seq[i : j + 1][::-1].copy()
                improved = True
        if not improved:
            break
    return seq[1:-1].copy()
