"""Incremental coverage equals recomputation; LP row-generation bound and its kinds; ILP size gate."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from conftest import random_rule_problem

from missionplan.optimise.solver import CoverTourConfig, solve_cover_tour
from missionplan.optimise.solver.bound import lower_bound
from missionplan.optimise.solver.cover import (
    _new_highs,
    build_cover_model,
    counting_bound,
    cover_model_size,
    covered_area_m2,
    greedy_cover,
    ilp_cover,
    lp_bound_rowgen,
    meets_target,
    prune_redundant,
    reachable_mask,
    undominated_candidates,
    view_counts,
)
from missionplan.optimise.solver.expand import expand_order
from missionplan.optimise.solver.incremental import IncrementalCoverage
from missionplan.optimise.solver.local_search import PathEvaluator, repair_order, visibility_matrix
from missionplan.optimise.solver.tour import DistanceOracle


def _full(problem, oracle, order):
    counts = view_counts(problem, expand_order(oracle, order)) if order else np.zeros(problem.n_faces, np.int32)
    return counts, covered_area_m2(problem, counts)


def _random_edit(rng, order, pool):
    o = list(order)
    kind = rng.integers(0, 6)
    m = len(o)
    if kind == 0 and m > 1:  # drop
        del o[int(rng.integers(m))]
    elif kind == 1:  # insert a new node
        o.insert(int(rng.integers(m + 1)), int(rng.choice(pool)))
    elif kind == 2 and m > 2:  # 2-opt reversal
        i, j = sorted(rng.choice(m, 2, replace=False))
        o[i : j + 1] = o[i : j + 1][::-1]
    elif kind == 3 and m > 3:  # or-opt: move a segment, maybe reversed
        L = int(rng.integers(1, 4))
        i = int(rng.integers(0, max(m - L, 1)))
        seg = o[i : i + L]
        del o[i : i + L]
        if rng.random() < 0.5:
            seg = seg[::-1]
        k = int(rng.integers(len(o) + 1))
        o[k:k] = seg
    elif kind == 4 and m > 0:  # move: replace a viewpoint
        o[int(rng.integers(m))] = int(rng.choice(pool))
    else:  # repeat a node (consecutive duplicate and far revisit)
        if m:
            k = int(rng.integers(m))
            o.insert(k, o[k])
            o.append(o[0])
    return o


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_incremental__equals_recomputation_on_random_edits(medium_problem, seed):
    p = medium_problem
    rng = np.random.default_rng(seed)
    o = DistanceOracle(p)
    cand = np.flatnonzero(reachable_mask(p))
    order = [int(v) for v in prune_redundant(p, greedy_cover(p, reachable_mask(p)))]
    st = IncrementalCoverage(p, o, order)
    for _ in range(150):
        trial = _random_edit(rng, st.order, cand)
        want_counts, want = _full(p, o, trial)
        assert st.covered_if(trial) == pytest.approx(want, rel=1e-12, abs=1e-12)
        assert st.feasible_if(trial) == (bool(trial) and meets_target(p, want))
        if rng.random() < 0.5:
            st.commit(trial)
            assert np.array_equal(st.counts, want_counts)
            assert st.covered_m2 == want  # bitwise: same counts, same sum
            assert np.array_equal(st.mult > 0, np.isin(np.arange(p.n_nodes), expand_order(o, trial)))
    # gain over incomplete faces == sparse product
    credit = np.where(st.counts < p.face_weight, p.face_area_m2 / p.face_weight, 0.0)
    assert np.allclose(st.incomplete_gain(), visibility_matrix(p) @ credit, rtol=1e-12, atol=1e-12)


def test_incremental__sync_and_empty_order(box_problem):
    p = box_problem
    o = DistanceOracle(p)
    st = IncrementalCoverage(p, o, [])
    assert st.covered_m2 == 0.0 and not st.feasible_if([])
    order = [int(v) for v in greedy_cover(p, reachable_mask(p))]
    assert st.covered_if(order) == pytest.approx(_full(p, o, order)[1])
    st.sync(order)
    assert st.order == order and st.covered_m2 == _full(p, o, order)[1]


def test_repair__with_state_matches_fresh(medium_problem):
    p = medium_problem
    o = DistanceOracle(p)
    ev = PathEvaluator(p, o, closed=True)
    g = [int(v) for v in prune_redundant(p, greedy_cover(p, reachable_mask(p)))]
    broken = g[: len(g) // 2]
    o.ensure(broken + [p.takeoff_node])
    st = IncrementalCoverage(p, o, g)
    a = repair_order(ev, broken, visibility_matrix(p), state=st)
    b = repair_order(ev, broken, visibility_matrix(p))
    assert a == b and ev.feasible(a)
    assert st.order == a


def test_oracle_rows__equal_dist_rows(box_problem):
    o = DistanceOracle(box_problem)
    src = [3, 0, 7, 3]
    cols = np.array([5, 1, 2, 9])
    got = o.rows(src, cols)
    want = np.stack([o.dist(v)[cols] for v in src])
    assert np.array_equal(got, want)
    for v in range(60):  # force the storage to grow; earlier rows stay right
        o.ensure([v])
    assert np.array_equal(o.rows(src, cols), want)


def _full_lp_value(p, cand):
    lp, _, _ = build_cover_model(p, cand, integral=False)
    h = _new_highs(None, 0)
    h.passModel(lp)
    h.run()
    return float(h.getInfo().objective_function_value)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_lp_rowgen__equals_full_lp(seed):
    p = random_rule_problem(seed, shape=(6, 6, 3), n_faces=60, p_see=0.06, weight2=0.2 if seed % 2 else 0.0,
                            target=0.8)
    cand = reachable_mask(p)
    r = lp_bound_rowgen(p, cand, max_rounds=1000, max_iterations=10**6, first_rows=5, batch_rows=7)
    assert r.optimal and r.rounds >= 1
    assert r.value == pytest.approx(_full_lp_value(p, cand), rel=1e-7, abs=1e-7)


def test_lp_rowgen__medium_equals_full_lp_and_bound_kind(medium_problem):
    p = medium_problem
    cand = reachable_mask(p)
    r = lp_bound_rowgen(p, cand, max_rounds=1000, max_iterations=10**6, first_rows=50, batch_rows=50)
    assert r.optimal and r.rounds > 1 and r.n_rows < r.n_faces_lp  # rows were really generated lazily
    assert r.value == pytest.approx(_full_lp_value(p, cand), rel=1e-7)
    b, _ = lower_bound(p, cand, None, lp_max_rounds=1000, lp_max_iterations=10**6)
    assert b.kind == "lp_bound" and b.k == math.ceil(r.value - 1e-6)


def test_undominated__same_ilp_optimum(medium_problem):
    # weight-2 faces exist: their viewers are never dropped; the ILP optimum is unchanged
    p = medium_problem
    cand = reachable_mask(p)
    red = undominated_candidates(p, cand)
    assert red.sum() < cand.sum() and not np.any(red & ~cand)
    assert achievable_equal(p, cand, red)
    full = ilp_cover(p, cand, None, max_nodes=100000)
    less = ilp_cover(p, red, None, max_nodes=100000)
    assert full.optimal and less.optimal and full.objective == less.objective


def achievable_equal(p, a, b):
    ca = view_counts(p, np.flatnonzero(a))
    cb = view_counts(p, np.flatnonzero(b))
    return covered_area_m2(p, ca) == covered_area_m2(p, cb)


def test_counting_bound__valid_and_weak(medium_problem):
    p = medium_problem
    cand = reachable_mask(p)
    exact = ilp_cover(p, cand, None, max_nodes=100000)
    c = counting_bound(p, cand)
    assert exact.optimal and 1 <= c <= exact.objective


def _jumping_clock(step_s: float = 3600.0):
    """A clock that jumps ``step_s`` forward at every read (an NTP step, a suspended laptop)."""
    ticks = itertools.count()
    return lambda: step_s * next(ticks)


def test_bound__kinds_when_limits_stop_the_row_generation(medium_problem):
    p = medium_problem
    cand = reachable_mask(p)
    exact = ilp_cover(p, cand, None, max_nodes=100000)
    full = lp_bound_rowgen(p, cand, max_rounds=1000, max_iterations=10**6, first_rows=20, batch_rows=1)
    assert full.optimal and full.stopped_by == "optimal" and not full.hit_time_limit
    # an opt-in wall-clock limit on a clock that jumps: no LP gets to run, the counting bound is left
    b, lp = lower_bound(p, cand, None, lp_max_rounds=1000, lp_max_iterations=10**6, lp_time_limit_s=1.0,
                        clock=_jumping_clock())
    assert lp is not None and lp.hit_time_limit and lp.stopped_by == "time" and lp.rounds == 0
    assert b.kind == "counting" and b.k == math.ceil(counting_bound(p, cand) - 1e-6)
    assert b.k <= exact.objective
    # work limits: a partial row generation is still a bound, and the same one every time
    for kw, reason in ((dict(max_rounds=1, max_iterations=10**6), "rounds"),
                       (dict(max_rounds=1000, max_iterations=full.iterations // 2), "iterations")):
        part = lp_bound_rowgen(p, cand, first_rows=20, batch_rows=1, **kw)
        again = lp_bound_rowgen(p, cand, first_rows=20, batch_rows=1, **kw)
        assert not part.optimal and part.stopped_by == reason and not part.hit_time_limit
        assert part.iterations <= kw["max_iterations"] and part.rounds <= kw["max_rounds"]
        assert part.value <= full.value + 1e-9
        assert (part.value, part.rounds, part.iterations, part.n_rows) == (
            again.value, again.rounds, again.iterations, again.n_rows)
    b, lp = lower_bound(p, cand, None, lp_max_rounds=10, lp_max_iterations=60)
    assert lp is not None and lp.stopped_by == "iterations"
    assert b.kind in ("lp_partial", "counting") and b.k <= exact.objective


def test_lp_rowgen__iteration_limit_keeps_a_bound_from_the_unfinished_solve(medium_problem):
    # one solve stopped by the iteration limit still gives the Lagrangian bound of its duals
    p = medium_problem
    cand = reachable_mask(p)
    one = lp_bound_rowgen(p, cand, max_rounds=1, max_iterations=10**6)
    assert one.rounds == 1 and one.iterations > 10
    cut = lp_bound_rowgen(p, cand, max_rounds=1, max_iterations=one.iterations // 2)
    assert cut.stopped_by == "iterations" and cut.iterations == one.iterations // 2
    assert cut.value <= one.value + 1e-9


def test_solve__ilp_gate_skips_large_model(medium_problem):
    p = medium_problem
    size = cover_model_size(p, reachable_mask(p))
    base = dict(tour_solution_limit=50, lns_iterations=10)
    gated = solve_cover_tour(p, CoverTourConfig(ilp_max_vars=size - 1, **base), np.random.default_rng(0))
    assert gated.lower_bound.kind == "lp_bound"
    run = solve_cover_tour(p, CoverTourConfig(ilp_max_vars=size, **base), np.random.default_rng(0))
    assert run.lower_bound.kind == "exact" and run.lower_bound.k >= gated.lower_bound.k
