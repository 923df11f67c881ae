"""Cover-and-tour solver: choose viewpoints (cover), order them (tour), polish the path.

Pipeline of :func:`solve_cover_tour`:

1. candidates = nodes reachable from the takeoff node; a target above their
   achievable coverage raises :class:`~missionplan.errors.InfeasiblePlanError`
   (with the achievable value) before anything else;
2. greedy covers (one plain, ``seed_covers`` randomised by ``rng``), each pruned;
3. the HiGHS cover ILP warm-started from the plain greedy (``ilp = true`` and
   at most ``ilp_max_vars`` binary variables);
4. the lower bound k* (exact / best_bound / lp_bound, see :mod:`.bound`),
   computed once;
5. every cover is toured cheaply (nearest neighbour + 2-opt on shortest graph
   distances) and the shortest is ordered by OR-Tools guided local search;
6. local search on the expanded path (drop / move / 2-opt / Or-opt), then one
   more OR-Tools solve on the reduced set (repaired if its new connectors lose
   coverage) and, if it helped, local search again;
7. ruin-and-recreate (remove a few viewpoints, re-insert greedily by credit
   per detour metre, drop, 2-opt), then local search again if it helped.

What ``inspection_length_m`` measures: the sum of the Euclidean steps of
``path``, the continuous inspection path from the first to the last viewpoint
(the paper's path length). Transit legs between the takeoff node and the ends
of the path are NOT included; ``transit_out_m`` / ``transit_return_m`` give
their shortest safe graph lengths (the climb from the ground point is the
caller's), and ``tour_length_m`` is what was minimised: inspection plus both
transit legs for a closed tour, the inspection alone for an open one.

Reproducibility: each step stops on a work limit (ILP node limit, LP rounds
and simplex iterations, routing solution limit, local-search rounds and move
evaluations, ruin-and-recreate iterations, convergence), so with the default
settings the result depends only on the problem, the settings and the seed,
never on the machine's speed or load. Wall-clock limits are opt-in settings
(unset by default); every time the solver reads comes from the injected
``clock``, and when an opt-in limit stops, cuts or skips a step the result
says ``deterministic=False`` and names it in ``limits_hit``. An ILP incumbent
cut by a wall-clock limit is used only for the bound, never for the plan.
``should_stop`` (Ctrl-C) is the user's explicit interruption, reported as
``interrupted``, not as a clock.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from types import MappingProxyType
from typing import Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from missionplan.arrays import readonly
from missionplan.visibility.problem import CoverageProblem
from missionplan.optimise.solver.bound import LowerBound, lower_bound
from missionplan.optimise.solver.config import CoverTourConfig
from missionplan.optimise.solver.cover import (
    IlpCoverResult,
    check_feasible,
    cover_model_size,
    covered_area_m2,
    greedy_cover,
    ilp_cover,
    prune_redundant,
    reachable_mask,
    view_counts,
)
from missionplan.optimise.solver.expand import expand_order, path_length_m
from missionplan.optimise.solver.local_search import (
    PathEvaluator,
    SearchLimits,
    improve_order,
    repair_order,
    ruin_and_recreate,
    visibility_matrix,
)
from missionplan.optimise.solver.tour import DistanceOracle, TspResult, nearest_neighbour_order, solve_tsp, tour_cost, two_opt

__all__ = ["CoverTourResult", "ProgressCallback", "plain_greedy_tour", "solve_cover_tour"]

logger = logging.getLogger(__name__)

#: callback(stage, fraction in [0, 1], best objective so far in metres or inf)
ProgressCallback = Callable[[str, float, float], None]

_RANDOM_GREEDY_NOISE = 0.3


@dataclass(frozen=True, slots=True)
class CoverTourResult:
    """A solved inspection path.

    Attributes
    ----------
    path : (k,) int32
        Continuous inspection path (node ids; consecutive entries are graph
        neighbours) from the first to the last viewpoint. Read-only.
    viewpoints : (m,) int32
        The chosen viewpoints in visiting order (all on ``path``). Read-only.
    tour_order : (m + 2,) or (m,) int32
        Closed tour: ``[takeoff_node, *viewpoints, takeoff_node]``; open path:
        ``viewpoints``. Read-only.
    n_viewpoints : int
        ``m``.
    inspection_length_m : float
        Sum of the Euclidean steps along ``path`` (metres); transit excluded.
    transit_out_m, transit_return_m : float
        Shortest safe graph lengths takeoff node -> ``path[0]`` and
        ``path[-1]`` -> takeoff node (metres).
    tour_length_m : float
        The minimised objective: ``inspection + transit_out + transit_return``
        when ``closed_tour``, else ``inspection_length_m``.
    coverage : float
        Covered share of the total area by the DISTINCT nodes of ``path``.
    view_count : (f,) int32
        Distinct path nodes that see each face. Read-only.
    lower_bound : LowerBound
        Set-cover bound k* on the number of distinct path nodes and its kind.
    length_lower_bound_m : float
        ``(k* - 1) * shortest edge``: no open inspection path meeting the target is shorter.
    closed_tour : bool
    timings_s : mapping str -> float
        Seconds per step by the solve's clock ("cover", "ilp", "bound",
        "tour", "local_search", "total"); for reports only, they decide nothing.
    history : tuple of (str, float)
        (step, objective in metres) after every improving step, in order.
    deterministic : bool
        False when an opt-in wall-clock limit stopped, cut or skipped some
        step: the result then depends on the machine's speed and load. True
        otherwise (work limits are deterministic).
    interrupted : bool
        True when ``should_stop`` ended the solve early (the result is still valid).
    method : str
        "cover_tour" or "plain_greedy".
    limits_hit : tuple of str
        Settings whose limit ended a step, in order: work limits
        (``ilp_max_nodes``, ``lp_max_rounds``, ``lp_max_iterations``,
        ``local_search_max_evaluations``) and opt-in wall-clock limits
        (``time_limit_s``, ``ilp_time_limit_s``, ``lp_time_limit_s``,
        ``tour_time_limit_s``). Empty when every step converged or ended on
        its ordinary count (rounds, iterations, routing solutions).
    move_evaluations : int
        Work spent by the path improvement (see ``local_search_max_evaluations``).
    """

    path: NDArray[np.int32]
    viewpoints: NDArray[np.int32]
    tour_order: NDArray[np.int32]
    n_viewpoints: int
    inspection_length_m: float
    transit_out_m: float
    transit_return_m: float
    tour_length_m: float
    coverage: float
    view_count: NDArray[np.int32]
    lower_bound: LowerBound
    length_lower_bound_m: float
    closed_tour: bool
    timings_s: Mapping[str, float]
    history: tuple[tuple[str, float], ...]
    deterministic: bool
    interrupted: bool
    method: str
    limits_hit: tuple[str, ...] = ()
    move_evaluations: int = 0


def _min_edge_m(problem: CoverageProblem) -> float:
    if problem.nbr_indices.size == 0:
        return 0.0
    rows = np.repeat(np.arange(problem.n_nodes), np.diff(problem.nbr_indptr))
    d = problem.points_m[problem.nbr_indices] - problem.points_m[rows]
    return float(np.sqrt(np.einsum("ij,ij->i", d, d)).min())


def _quick_order(oracle: DistanceOracle, takeoff: int, cover: NDArray[np.integer], closed: bool) -> tuple[list[int], float]:
    """Nearest neighbour + 2-opt order of ``cover`` and its objective."""
    nodes = np.concatenate(([takeoff], np.asarray(cover, dtype=np.int64)))
    dm = oracle.matrix(nodes)
    o = two_opt(dm, nearest_neighbour_order(dm, closed=closed), closed=closed)
    seq = np.concatenate(([0], o, [0])) if closed else o
    return [int(nodes[k]) for k in o], tour_cost(dm, seq)


def _finish(
    problem: CoverageProblem,
    oracle: DistanceOracle,
    order: list[int],
    *,
    closed: bool,
    bound: LowerBound,
    timings: dict[str, float],
    history: list[tuple[str, float]],
    deterministic: bool,
    interrupted: bool,
    method: str,
    limits_hit: tuple[str, ...] = (),
    evaluations: int = 0,
) -> CoverTourResult:
    path = expand_order(oracle, order)
    counts = view_counts(problem, path)
    cov = covered_area_m2(problem, counts) / problem.total_area_m2
    t = int(problem.takeoff_node)
    out_m = float(oracle.dist(t)[path[0]])
    ret_m = float(oracle.dist(t)[path[-1]])
    insp = path_length_m(problem.points_m, path)
    vp = np.asarray(order, dtype=np.int32)
    tour = np.concatenate(([t], vp, [t])).astype(np.int32) if closed else vp.copy()
    return CoverTourResult(
        path=readonly(path),
        viewpoints=readonly(vp),
        tour_order=readonly(tour),
        n_viewpoints=int(vp.size),
        inspection_length_m=insp,
        transit_out_m=out_m,
        transit_return_m=ret_m,
        tour_length_m=insp + out_m + ret_m if closed else insp,
        coverage=float(cov),
        view_count=readonly(counts.astype(np.int32)),
        lower_bound=bound,
        length_lower_bound_m=max(bound.k - 1, 0) * _min_edge_m(problem),
        closed_tour=closed,
        timings_s=MappingProxyType(dict(timings)),
        history=tuple(history),
        deterministic=deterministic,
        interrupted=interrupted,
        method=method,
        limits_hit=limits_hit,
        move_evaluations=int(evaluations),
    )


class _WallClockBudget:
    """The opt-in budget ``time_limit_s`` of a whole solve, read through the injected clock.

    With ``limit_s`` None the clock is never read here and every method
    answers "no limit".
    """

    def __init__(self, clock: Callable[[], float], limit_s: float | None) -> None:
        self.clock = clock
        self.deadline: float | None = None if limit_s is None else clock() + float(limit_s)

    def left_s(self) -> float | None:
        """Seconds left (>= 0), None without a budget."""
        return None if self.deadline is None else max(self.deadline - self.clock(), 0.0)

    def exhausted(self, margin_s: float = 0.05) -> bool:
        """True when a budget is set and at most ``margin_s`` of it is left."""
        left = self.left_s()
        return left is not None and left <= margin_s

    def step_limit_s(self, own_key: str, own_limit_s: float | None, share: float) -> tuple[float | None, str]:
        """A step's wall-clock limit: its own limit or ``share`` of what is left, whichever is smaller.

        Parameters
        ----------
        own_key : str
            The step's own setting ("ilp_time_limit_s", ...).
        own_limit_s : float or None
            Its value (None: unset).
        share : float
            Share of the budget left that the step may use.

        Returns
        -------
        limit_s : float or None
            None when neither is set (the step runs on work limits alone).
        key : str
            The setting that gives the limit: ``own_key`` or "time_limit_s".
        """
        left = self.left_s()
        shared = None if left is None else share * left
        if own_limit_s is None or (shared is not None and shared < own_limit_s):
            return shared, "time_limit_s"
        return float(own_limit_s), own_key


def solve_cover_tour(
    problem: CoverageProblem,
    cfg: CoverTourConfig,
    rng: np.random.Generator,
    callback: ProgressCallback | None = None,
    should_stop: Callable[[], bool] | None = None,
    *,
    clock: Callable[[], float] = time.monotonic,
) -> CoverTourResult:
    """Plan an inspection path by cover, tour and local search (see the module docstring).

    Parameters
    ----------
    problem : CoverageProblem
    cfg : CoverTourConfig
    rng : numpy.random.Generator
        Drives the randomised greedy covers, the HiGHS seed and the
        ruin-and-recreate; the same problem, config and generator state give
        the same result.
    callback : callable(stage, fraction, best_length_m), optional
        Progress: stage name, overall fraction in [0, 1] (non-decreasing,
        measured in work done, not time), best objective so far (metres; inf
        before the first tour).
    should_stop : callable() -> bool, optional
        The user's interruption (Ctrl-C), polled between and inside steps;
        True ends the solve early with the best valid plan so far
        (``interrupted=True``). Not a clock: it works with or without
        wall-clock limits.
    clock : callable() -> float, optional
        Seconds on any monotonic scale (default :func:`time.monotonic`). Every
        time this solver reads (``timings_s``, the opt-in wall-clock limits of
        ``cfg``) comes from it; with the default settings it decides nothing.
        HiGHS and OR-Tools enforce an opt-in step limit on their own clocks.

    Returns
    -------
    CoverTourResult

    Raises
    ------
    InfeasiblePlanError
        When the coverage target exceeds what nodes reachable from the
        takeoff node can achieve (the message gives the achievable value).
    """
    t0 = clock()
    budget = _WallClockBudget(clock, cfg.time_limit_s)
    closed = cfg.closed_tour
    timings: dict[str, float] = {}
    history: list[tuple[str, float]] = []
    work_hit: list[str] = []  # work limits that ended a step (deterministic)
    clock_hit: list[str] = []  # opt-in wall-clock limits that ended, cut or skipped a step
    best_len = math.inf
    done = 0.0
    if cfg.wall_clock_limits():
        logger.info("cover-tour: opt-in wall-clock limits %s (a plan they cut is flagged non-deterministic)",
                    cfg.wall_clock_limits())

    def report(stage: str, frac: float) -> None:
        nonlocal done
        done = max(done, min(max(frac, 0.0), 1.0))
        if callback is not None:
            callback(stage, float(done), float(best_len))

    def stop() -> bool:
        return should_stop is not None and bool(should_stop())

    def out_of_time() -> bool:
        if budget.exhausted():
            clock_hit.append("time_limit_s")
            return True
        return False

    # 1-2. feasibility and greedy covers
    t = clock()
    cand = reachable_mask(problem)
    achievable = check_feasible(problem, cand)
    logger.info("cover-tour: %d reachable nodes, achievable coverage %.4f", int(cand.sum()), achievable)
    covers: list[tuple[str, NDArray[np.int32]]] = [("greedy", prune_redundant(problem, greedy_cover(problem, cand)))]
    report("cover", 0.02)
    for s in range(cfg.seed_covers):
        if stop():
            break
        g = greedy_cover(problem, cand, rng=rng, noise=_RANDOM_GREEDY_NOISE)
        covers.append((f"greedy_random_{s}", prune_redundant(problem, g)))
    timings["cover"] = clock() - t
    report("cover", 0.05)

    # 3. integer program
    ilp_res: IlpCoverResult | None = None
    ilp_seed = int(rng.integers(0, 2**31 - 1))
    t = clock()
    n_ilp_vars = cover_model_size(problem, cand) if cfg.ilp else 0
    if cfg.ilp and n_ilp_vars > cfg.ilp_max_vars:
        logger.info(
            "cover ILP skipped: %d binary variables > ilp_max_vars = %d (the LP row generation gives the bound)",
            n_ilp_vars, cfg.ilp_max_vars,
        )
    elif cfg.ilp and not stop():
        limit, limit_key = budget.step_limit_s("ilp_time_limit_s", cfg.ilp_time_limit_s, 0.4)
        if limit is not None and limit <= 0.05:
            clock_hit.append(limit_key)
            logger.info("cover ILP skipped: the wall-clock budget is spent")
        else:
            ilp_res = ilp_cover(
                problem, cand, covers[0][1], max_nodes=cfg.ilp_max_nodes, time_limit_s=limit, seed=ilp_seed,
                clock=clock, should_stop=should_stop,
            )
            if ilp_res.hit_time_limit:
                clock_hit.append(limit_key)
            if ilp_res.hit_node_limit:
                work_hit.append("ilp_max_nodes")
            if ilp_res.chosen is not None:
                if ilp_res.hit_time_limit:
                    logger.info(
                        "cover ILP stopped by its wall-clock limit: its incumbent (%d viewpoints) is used for the "
                        "bound only, to keep the plan independent of the machine",
                        ilp_res.chosen.size,
                    )
                else:
                    covers.append(("ilp", prune_redundant(problem, ilp_res.chosen)))
    timings["ilp"] = clock() - t
    report("ilp", 0.3)

    # 4. bound
    t = clock()
    if stop():
        bound = LowerBound(k=1, kind="none", value=1.0)
    else:
        lp_limit, lp_limit_key = budget.step_limit_s("lp_time_limit_s", cfg.lp_time_limit_s, 0.5)
        bound, lp = lower_bound(
            problem, cand, ilp_res, lp_max_rounds=cfg.lp_max_rounds, lp_max_iterations=cfg.lp_max_iterations,
            lp_time_limit_s=None if lp_limit is None else max(lp_limit, 0.05), clock=clock, should_stop=should_stop,
        )
        if lp is not None:
            if lp.hit_time_limit:
                clock_hit.append(lp_limit_key)
            elif lp.stopped_by == "rounds":
                work_hit.append("lp_max_rounds")
            elif lp.stopped_by == "iterations":
                work_hit.append("lp_max_iterations")
    timings["bound"] = clock() - t
    logger.info("cover-tour: lower bound k* = %d (%s)", bound.k, bound.kind)
    report("bound", 0.35)

    # 5. tours
    t = clock()
    oracle = DistanceOracle(problem)
    takeoff = int(problem.takeoff_node)
    oracle.ensure(np.concatenate([[takeoff]] + [c for _, c in covers]))
    quick = []
    for name, c in covers:
        order, val = _quick_order(oracle, takeoff, c, closed)
        quick.append((val, len(order), name, order))
        logger.info("cover %s: %d viewpoints, quick tour %.2f m", name, len(order), val)
    quick.sort(key=lambda q: (q[0], q[1], q[2]))
    best_len, _, best_name, best_order = quick[0]
    history.append((f"tour:{best_name}:2-opt", best_len))

    def routing(order: list[int], initial: bool) -> tuple[NDArray[np.int64], TspResult]:
        nodes = np.asarray([takeoff] + order, dtype=np.int64)
        tl, tl_key = budget.step_limit_s("tour_time_limit_s", cfg.tour_time_limit_s, 0.3)
        res = solve_tsp(
            oracle.matrix(nodes), closed=closed, solution_limit=cfg.tour_solution_limit, time_limit_s=tl,
            initial_order=np.arange(1, nodes.size) if initial else None, clock=clock,
        )
        if res.hit_time_limit:
            clock_hit.append(tl_key)
        return nodes, res

    if not stop() and len(best_order) > 2 and not out_of_time():
        nodes, tsp = routing(best_order, initial=False)
        if tsp.cost_m < best_len - 1e-7:
            best_order = [int(nodes[k]) for k in tsp.order]
            best_len = tsp.cost_m
            history.append((f"tour:{best_name}:or-tools", best_len))
    timings["tour"] = clock() - t
    report("tour", 0.45)

    # 6. local search (+ one more routing solve on the reduced set)
    t = clock()
    limits = SearchLimits(
        cfg.local_search_max_evaluations, deadline=budget.deadline, clock=clock, should_stop=should_stop
    )

    def on_pass(name: str, val: float) -> None:
        nonlocal best_len
        best_len = val
        history.append((f"local_search:{name}", val))
        report("local_search", done)

    def may_search() -> bool:
        return limits.stopped_by is None and not stop() and not out_of_time()

    for attempt in range(2):
        if cfg.local_search_rounds == 0 or not may_search():
            break
        ls = improve_order(
            problem, oracle, np.asarray(best_order), closed=closed, max_rounds=cfg.local_search_rounds,
            move_candidates=cfg.move_candidates, limits=limits, on_pass=on_pass,
        )
        if ls.objective_m < best_len + 1e-9:
            best_order, best_len = [int(v) for v in ls.order], ls.objective_m
        report("local_search", 0.55 if attempt == 0 else 0.6)
        if attempt == 1 or len(best_order) <= 2 or not may_search():
            break
        nodes, tsp = routing(best_order, initial=True)
        trial: list[int] | None = [int(nodes[k]) for k in tsp.order]
        ev = PathEvaluator(problem, oracle, closed=closed)
        if not ev.feasible(trial):
            # the new order has other connectors: put back viewpoints until the target holds
            trial = repair_order(ev, trial, visibility_matrix(problem))
        if trial is not None and ev.objective(trial) < best_len - 1e-7:
            best_order, best_len = trial, ev.objective(trial)
            history.append(("retour:or-tools+repair", best_len))
            report("local_search", 0.58)
        else:
            break
    if cfg.lns_iterations > 0 and best_order and may_search():
        lns = ruin_and_recreate(
            problem, oracle, np.asarray(best_order), rng, closed=closed, iterations=cfg.lns_iterations,
            max_remove=cfg.lns_max_remove, limits=limits, on_pass=on_pass,
            on_iteration=lambda i: report("local_search", 0.6 + 0.35 * i / cfg.lns_iterations),
        )
        if lns.objective_m < best_len + 1e-9:
            best_order, best_len = [int(v) for v in lns.order], lns.objective_m
        if lns.history and cfg.local_search_rounds > 0 and may_search():
            ls = improve_order(
                problem, oracle, np.asarray(best_order), closed=closed, max_rounds=cfg.local_search_rounds,
                move_candidates=cfg.move_candidates, limits=limits, on_pass=on_pass,
            )
            if ls.objective_m < best_len + 1e-9:
                best_order, best_len = [int(v) for v in ls.order], ls.objective_m
    if limits.stopped_by == "evaluations":
        work_hit.append("local_search_max_evaluations")
    elif limits.stopped_by == "time":
        clock_hit.append("time_limit_s")
    timings["local_search"] = clock() - t

    interrupted = stop() or limits.stopped_by == "interrupt"
    timings["total"] = clock() - t0
    hit = tuple(dict.fromkeys(work_hit + clock_hit))
    if clock_hit:
        logger.warning(
            "cover-tour: wall-clock limit(s) %s stopped a step: this plan depends on the machine's speed and load "
            "(deterministic = false); unset them to plan on work limits alone", ", ".join(dict.fromkeys(clock_hit)),
        )
    if work_hit:
        logger.info("cover-tour: work limit(s) reached: %s (deterministic)", ", ".join(dict.fromkeys(work_hit)))
    res = _finish(
        problem, oracle, best_order, closed=closed, bound=bound, timings=timings, history=history,
        deterministic=not clock_hit, interrupted=interrupted, method="cover_tour", limits_hit=hit,
        evaluations=limits.evaluations,
    )
    report("done", 1.0)
    logger.info(
        "cover-tour: %d viewpoints (k* = %d, %s), inspection %.2f m, tour %.2f m, coverage %.4f, "
        "%d move evaluations, %.1f s",
        res.n_viewpoints, bound.k, bound.kind, res.inspection_length_m, res.tour_length_m, res.coverage,
        limits.evaluations, timings["total"],
    )
    return res


def plain_greedy_tour(
    problem: CoverageProblem,
    rng: np.random.Generator,
    *,
    closed_tour: bool = True,
    clock: Callable[[], float] = time.monotonic,
) -> CoverTourResult:
    """Baseline: greedy cover + nearest neighbour + 2-opt, no ILP, no local search.

    Parameters
    ----------
    problem : CoverageProblem
    rng : numpy.random.Generator
        Breaks ties in the greedy cover.
    closed_tour : bool
        As :attr:`CoverTourConfig.closed_tour`.
    clock : callable() -> float, optional
        Measures ``timings_s`` (seconds); decides nothing (no limit here is a clock).

    Returns
    -------
    CoverTourResult
        ``lower_bound`` is the trivial ``LowerBound(1, "none", 1.0)``.

    Raises
    ------
    InfeasiblePlanError
        When the target cannot be reached.
    """
    t0 = clock()
    cand = reachable_mask(problem)
    cover = greedy_cover(problem, cand, rng=rng)
    t1 = clock()
    oracle = DistanceOracle(problem)
    takeoff = int(problem.takeoff_node)
    oracle.ensure(np.concatenate(([takeoff], cover)))
    order, val = _quick_order(oracle, takeoff, cover, closed_tour)
    t2 = clock()
    timings = {"cover": t1 - t0, "tour": t2 - t1, "total": t2 - t0}
    return _finish(
        problem, oracle, order, closed=closed_tour, bound=LowerBound(k=1, kind="none", value=1.0),
        timings=timings, history=[("tour:greedy:2-opt", val)], deterministic=True, interrupted=False,
        method="plain_greedy",
    )
