"""The plan depends on the problem, the settings and the seed only: never on the clock.

The solver's clock is injected (``solve_cover_tour(..., clock=...)``); these tests give it
clocks that run 50 times fast or jump an hour at every read, and also put those clocks in
place of ``time.monotonic`` / ``time.perf_counter`` / ``time.time`` for the whole solve, so a
clock read that bypasses the injection would be caught as well. With the default settings
(work limits only) every clock must give the same plan, bit for bit; an opt-in wall-clock
limit must be honoured on the injected clock and flag the result.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest
import scipy.sparse as sp
from test_engine import assert_continuous, coverage_by_sets

from missionplan.errors import ConfigError
from missionplan.visibility.problem import CoverageProblem
from missionplan.optimise.solver import CoverTourConfig, CoverTourResult, solve_cover_tour
from missionplan.optimise.solver import local_search as ls_mod
from missionplan.optimise.solver.cover import _new_highs, lagrangian_bound, lp_bound_rowgen, reachable_mask
from missionplan.optimise.solver.local_search import SearchLimits
from missionplan.optimise.solver.tour import DistanceOracle, solve_tsp

Clock = Callable[[], float]


def fast_clock(speed: float = 50.0) -> Clock:
    """A clock that runs ``speed`` times faster than the real one."""
    real = time.monotonic
    start = real()
    return lambda: start + speed * (real() - start)


def jumping_clock(step_s: float = 3600.0) -> Clock:
    """A clock that jumps ``step_s`` forward at every read (NTP steps, a suspended machine)."""
    ticks = itertools.count()
    return lambda: step_s * next(ticks)


@contextmanager
def process_clocks(clock: Clock | None) -> Iterator[None]:
    """Replace the time module's clocks by ``clock`` for the duration (None: leave them)."""
    if clock is None:
        yield
        return
    names = ("monotonic", "perf_counter", "time")
    saved = {n: getattr(time, n) for n in names}
    try:
        for n in names:
            setattr(time, n, clock)
        yield
    finally:
        for n, f in saved.items():
            setattr(time, n, f)


def run(problem: CoverageProblem, cfg: CoverTourConfig, *, clock: Clock | None = None, seed: int = 7,
        should_stop: Callable[[], bool] | None = None) -> tuple[CoverTourResult, list[tuple[str, float, float]]]:
    """Solve with ``clock`` injected and installed as the process's clocks; also return the progress calls."""
    calls: list[tuple[str, float, float]] = []
    kw: dict[str, Any] = {} if clock is None else {"clock": clock}
    with process_clocks(clock):
        res = solve_cover_tour(problem, cfg, np.random.default_rng(seed), callback=lambda *a: calls.append(a),
                               should_stop=should_stop, **kw)
    return res, calls


def outcome(res: CoverTourResult) -> dict[str, Any]:
    """Everything a plan is made of (timings excluded: they are measurements, not results)."""
    return {
        "path": res.path.tolist(), "viewpoints": res.viewpoints.tolist(), "tour_order": res.tour_order.tolist(),
        "inspection_length_m": res.inspection_length_m, "tour_length_m": res.tour_length_m,
        "coverage": res.coverage, "view_count": res.view_count.tolist(), "lower_bound": res.lower_bound,
        "history": res.history, "deterministic": res.deterministic, "interrupted": res.interrupted,
        "limits_hit": res.limits_hit, "move_evaluations": res.move_evaluations,
    }


def assert_valid(problem: CoverageProblem, res: CoverTourResult) -> None:
    assert coverage_by_sets(problem, res.path) >= problem.coverage_target - 1e-9
    assert_continuous(problem, res.path)


# ----------------------------------------------------------------------------- the promise


@pytest.fixture(scope="module")
def reference(medium_problem: CoverageProblem) -> tuple[CoverTourResult, list[tuple[str, float, float]]]:
    """The default-settings solve on the real clock."""
    return run(medium_problem, CoverTourConfig())


@pytest.mark.parametrize("make_clock", [fast_clock, jumping_clock], ids=["50x-fast", "jumps-1h-per-read"])
def test_solve__default_plan_is_the_same_on_any_clock(medium_problem, reference, make_clock):
    ref, ref_calls = reference
    assert ref.deterministic and not ref.interrupted
    clock = make_clock()
    res, calls = run(medium_problem, CoverTourConfig(), clock=clock)
    assert outcome(res) == outcome(ref)
    assert calls == ref_calls  # progress is measured in work done, not time
    assert res.timings_s["total"] > 0  # the injected clock is the one the solver read
    if make_clock is jumping_clock:
        assert res.timings_s["total"] >= 3600.0


def test_solve__opt_in_time_limit_is_read_on_the_injected_clock_and_flagged(medium_problem, reference):
    ref, _ = reference
    # a generous budget on the real clock does not fire: the plan is the work-limited one
    calm, _ = run(medium_problem, CoverTourConfig(time_limit_s=3600.0))
    assert outcome(calm) == outcome(ref)
    # the same budget on a clock that jumps an hour per read fires at once: still a valid plan, flagged
    cut, _ = run(medium_problem, CoverTourConfig(time_limit_s=3600.0), clock=jumping_clock())
    assert not cut.deterministic and "time_limit_s" in cut.limits_hit
    assert not cut.interrupted
    assert_valid(medium_problem, cut)


@pytest.mark.parametrize("key", ["lp_time_limit_s", "time_limit_s"])
def test_solve__a_clock_cut_bound_is_flagged_even_when_the_path_is_unchanged(medium_problem, key):
    # no ILP: the bound comes from the LP row generation, which the jumping clock stops before its first solve
    base = dict(ilp=False, local_search_rounds=0, lns_iterations=0)
    free, _ = run(medium_problem, CoverTourConfig(**base))
    cut, _ = run(medium_problem, CoverTourConfig(**base, **{key: 1.0}), clock=jumping_clock())
    assert free.deterministic and free.lower_bound.kind == "lp_bound"
    assert not cut.deterministic and key in cut.limits_hit
    assert cut.lower_bound.kind == "counting" and cut.lower_bound.k <= free.lower_bound.k
    if key == "lp_time_limit_s":  # the bound never steers the path
        assert cut.path.tolist() == free.path.tolist()


def test_solve__ctrl_c_still_stops_a_solve_without_clock_limits(medium_problem):
    pressed = {"now": False}

    def callback(stage: str, fraction: float, best_m: float) -> None:
        if stage == "local_search":
            pressed["now"] = True

    res = solve_cover_tour(medium_problem, CoverTourConfig(), np.random.default_rng(7), callback=callback,
                           should_stop=lambda: pressed["now"], clock=jumping_clock())
    assert pressed["now"] and res.interrupted
    assert res.deterministic  # an interruption is reported as such, not as a clock limit
    assert_valid(medium_problem, res)


def test_lp_rowgen__ctrl_c_interrupts_between_and_inside_solves(medium_problem):
    p = medium_problem
    cand = reachable_mask(p)
    full = lp_bound_rowgen(p, cand, max_rounds=1000, max_iterations=10**6, first_rows=20, batch_rows=1)
    polls = itertools.count(1)
    cut = lp_bound_rowgen(p, cand, max_rounds=1000, max_iterations=10**6, first_rows=20, batch_rows=1,
                          should_stop=lambda: next(polls) > 3)
    assert full.optimal and full.rounds > 3
    assert cut.stopped_by == "interrupt" and not cut.optimal and cut.rounds < full.rounds
    assert cut.value <= full.value + 1e-9


def test_solve__move_evaluation_budget_is_a_deterministic_stop(medium_problem, reference):
    ref, _ = reference
    cfg = CoverTourConfig(local_search_max_evaluations=40)
    a, _ = run(medium_problem, cfg)
    b, _ = run(medium_problem, cfg, clock=jumping_clock())
    assert ref.move_evaluations > 40  # the budget really cuts the search short
    assert outcome(a) == outcome(b)
    assert a.deterministic and a.limits_hit == ("local_search_max_evaluations",)
    assert a.move_evaluations <= 40
    assert a.tour_length_m <= a.history[0][1] + 1e-9  # never worse than the first tour
    assert_valid(medium_problem, a)


# ----------------------------------------------------------------------------- the parts


def test_search_limits__budget_deadline_and_interrupt():
    lim = SearchLimits(3)
    for _ in range(3):
        lim.spend()
    with pytest.raises(ls_mod._Stop):
        lim.spend()
    assert lim.stopped_by == "evaluations" and lim.evaluations == 3
    with pytest.raises(ls_mod._Stop):  # once fired, every later poll stops at once
        lim.poll()
    ticks = iter([0.0, 5.0, 10.0])
    lim = SearchLimits(deadline=10.0, clock=lambda: next(ticks))
    lim.poll()
    lim.spend()
    with pytest.raises(ls_mod._Stop):
        lim.poll()
    assert lim.stopped_by == "time"
    lim = SearchLimits(clock=lambda: pytest.fail("the clock must not be read without a deadline"),
                       should_stop=lambda: True)
    with pytest.raises(ls_mod._Stop):
        lim.poll()
    assert lim.stopped_by == "interrupt"
    with pytest.raises(ValueError, match="deadline needs the clock"):
        SearchLimits(deadline=1.0)


def test_tsp__no_time_limit_by_default_and_the_clock_only_measures():
    rng = np.random.default_rng(4)
    pts = rng.random((40, 3)) * 20.0
    dm = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    a = solve_tsp(dm, closed=True, solution_limit=30)
    b = solve_tsp(dm, closed=True, solution_limit=30, clock=jumping_clock())
    assert not a.hit_time_limit and not b.hit_time_limit
    assert a.n_solutions == 30  # the solution limit, a count, ended the search
    assert np.array_equal(a.order, b.order) and a.cost_m == b.cost_m
    assert b.time_s >= 3600.0


def test_tsp__deterministic_on_a_graph_problem(box_problem):
    o = DistanceOracle(box_problem)
    nodes = np.arange(0, box_problem.n_nodes, 4)
    dm = o.matrix(nodes)
    runs = [solve_tsp(dm, closed=False, solution_limit=50, clock=c) for c in (time.monotonic, fast_clock())]
    assert np.array_equal(runs[0].order, runs[1].order)


def test_lagrangian_bound__hand_worked():
    # min x1 + x2  s.t.  x1 + x2 >= 1,  0 <= x <= 1: optimum 1
    a = sp.csr_matrix(np.array([[1.0, 1.0]]))
    args = (np.array([1.0, 1.0]), np.ones(2), np.array([1.0]), np.array([math.inf]), a)
    assert lagrangian_bound(*args, np.array([1.0])) == pytest.approx(1.0)  # the optimal dual: tight
    assert lagrangian_bound(*args, np.array([0.5])) == pytest.approx(0.5)  # 0.5 + 2 * min(0, 0.5)
    assert lagrangian_bound(*args, np.array([2.0])) == pytest.approx(0.0)  # 2 + 2 * min(0, -1)
    assert lagrangian_bound(*args, np.array([-3.0])) == pytest.approx(0.0)  # wrong sign: clipped to 0
    # min -x  s.t.  x <= 0.5 (a <= row), 0 <= x <= 1: optimum -0.5 at y = -1
    a = sp.csr_matrix(np.array([[1.0]]))
    args = (np.array([-1.0]), np.ones(1), np.array([-math.inf]), np.array([0.5]), a)
    assert lagrangian_bound(*args, np.array([-1.0])) == pytest.approx(-0.5)
    assert lagrangian_bound(*args, np.array([0.0])) == pytest.approx(-1.0)
    assert lagrangian_bound(*args, np.array([4.0])) == pytest.approx(-1.0)  # wrong sign: clipped


@pytest.mark.parametrize("seed", range(4))
def test_lagrangian_bound__below_the_lp_optimum_for_any_multipliers(seed):
    import highspy

    rng = np.random.default_rng(seed)
    m, n = 12, 20
    a = sp.random(m, n, density=0.3, random_state=rng, format="csr")
    a.data[:] = rng.uniform(0.2, 2.0, a.nnz)
    cost = rng.uniform(0.5, 2.0, n)
    lo = np.where(rng.random(m) < 0.7, rng.uniform(0.0, 1.0, m), -math.inf)
    up = np.where(np.isfinite(lo), math.inf, rng.uniform(0.5, 3.0, m))
    h = _new_highs(None, 0)
    h.addVars(n, np.zeros(n), np.ones(n))
    h.changeColsCost(n, np.arange(n, dtype=np.int32), cost)
    for r in range(m):
        row = a.getrow(r)
        h.addRow(lo[r] if np.isfinite(lo[r]) else -highspy.kHighsInf,
                 up[r] if np.isfinite(up[r]) else highspy.kHighsInf,
                 row.nnz, row.indices.astype(np.int32), row.data)
    h.run()
    assert h.getModelStatus() == highspy.HighsModelStatus.kOptimal
    opt = float(h.getInfo().objective_function_value)
    duals = np.asarray(h.getSolution().row_dual)
    assert lagrangian_bound(cost, np.ones(n), lo, up, a, duals) == pytest.approx(opt, abs=1e-7)
    for _ in range(50):
        y = rng.normal(0.0, 2.0, m)
        assert lagrangian_bound(cost, np.ones(n), lo, up, a, y) <= opt + 1e-9


# ----------------------------------------------------------------------------- settings


def test_config__wall_clock_limits_are_off_by_default():
    cfg = CoverTourConfig()
    assert cfg.wall_clock_limits() == {}
    assert (cfg.time_limit_s, cfg.ilp_time_limit_s, cfg.lp_time_limit_s, cfg.tour_time_limit_s) == (None,) * 4
    on = CoverTourConfig.from_dict({"time_limit_s": 30, "tour_time_limit_s": 2.5})
    assert on.wall_clock_limits() == {"time_limit_s": 30.0, "tour_time_limit_s": 2.5}
    assert CoverTourConfig.from_dict(on.to_dict()) == on


@pytest.mark.parametrize("key", ["time_limit_s", "ilp_time_limit_s", "lp_time_limit_s", "tour_time_limit_s"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, True, "5"])
def test_config__wall_clock_limit_values_are_checked(key, bad):
    with pytest.raises(ConfigError, match=rf"optimizer\.cover_tour\.{key}.*unset"):
        CoverTourConfig(**{key: bad})


@pytest.mark.parametrize("key", ["lp_max_rounds", "lp_max_iterations", "local_search_max_evaluations"])
def test_config__work_limits_are_positive_integers(key):
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ConfigError, match=rf"optimizer\.cover_tour\.{key}"):
            CoverTourConfig(**{key: bad})
