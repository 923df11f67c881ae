import numpy as np
import pytest

from _ga_synthetic import grid_problem
from missionplan.errors import ConfigError, InfeasiblePlanError
from missionplan.optimise.ga import GAConfig, GeneticPlanner, is_continuous, path_coverage
from missionplan.optimise.graph import path_length_m

FAST = dict(population=30, generations=40, tournament=5)


def test_engine__deterministic_bit_for_bit(small_problem):
    cfg = GAConfig(**FAST)
    a = GeneticPlanner(cfg).run(small_problem, np.random.default_rng(7))
    b = GeneticPlanner(cfg).run(small_problem, np.random.default_rng(7))
    np.testing.assert_array_equal(a.best_path, b.best_path)
    assert a.best_length_m == b.best_length_m and a.best_fitness == b.best_fitness
    for k in a.history:
        np.testing.assert_array_equal(a.history[k], b.history[k])
    c = GeneticPlanner(cfg).run(small_problem, np.random.default_rng(8))
    assert not np.array_equal(c.history["mean_fitness"], a.history["mean_fitness"])


def test_engine__reaches_target_and_result_is_consistent(small_problem):
    cfg = GAConfig(population=40, generations=60, tournament=5)
    res = GeneticPlanner(cfg).run(small_problem, np.random.default_rng(1))
    assert res.best_coverage >= small_problem.coverage_target
    assert res.best_fitness == -res.best_length_m
    assert is_continuous(small_problem, res.best_path)
    assert res.best_coverage == pytest.approx(path_coverage(small_problem, res.best_path), rel=1e-12)
    assert res.best_length_m == pytest.approx(path_length_m(small_problem, res.best_path), rel=1e-12)
    assert res.generations_run == 60 and not res.interrupted
    for k in ("best_length_m", "best_coverage", "best_fitness", "mean_fitness"):
        assert res.history[k].shape == (61,)
    assert np.all(np.diff(res.history["best_fitness"]) >= 0)
    assert not res.best_path.flags.writeable


def test_engine__numpy_backend_runs_the_same_algorithm(small_problem):
    cfg = GAConfig(population=12, generations=3, tournament=3)
    a = GeneticPlanner(cfg, backend="numpy").run(small_problem, np.random.default_rng(3))
    b = GeneticPlanner(cfg, backend="numba").run(small_problem, np.random.default_rng(3))
    np.testing.assert_array_equal(a.best_path, b.best_path)
    np.testing.assert_allclose(a.history["mean_fitness"], b.history["mean_fitness"], rtol=1e-12)


def test_engine__callback_and_should_stop(small_problem):
    seen = []
    res = GeneticPlanner(GAConfig(**FAST)).run(
        small_problem, np.random.default_rng(0),
        callback=lambda g, length, cov: seen.append((g, length, cov)),
        should_stop=lambda: len(seen) >= 5,
    )
    assert res.interrupted and res.generations_run == 5
    assert [s[0] for s in seen] == [1, 2, 3, 4, 5]
    assert res.history["best_fitness"].shape == (6,)
    assert res.best_path.size > 0


def test_engine__rule_share_edges(small_problem):
    for share in (0.0, 1.0):
        cfg = GAConfig(population=10, generations=2, tournament=3, rule_based_share=share, initial_length=15)
        res = GeneticPlanner(cfg).run(small_problem, np.random.default_rng(0))
        assert is_continuous(small_problem, res.best_path)


def test_engine__alpha_too_small_refused(small_problem):
    with pytest.raises(ConfigError, match=r"optimizer\.ga\.alpha"):
        GeneticPlanner(GAConfig(**FAST, alpha=100.0)).run(small_problem, np.random.default_rng(0))


def test_engine__unreachable_target_refused():
    p = grid_problem(seed=5)
    from dataclasses import replace

    q = replace(p, coverage_target=1.0) if p.achievable_coverage() < 1.0 else None
    if q is None:  # every face reachable: make one face need 10 views
        w = p.face_weight.copy()
        w[0] = 10_000
        q = replace(p, face_weight=w, coverage_target=1.0)
    with pytest.raises(InfeasiblePlanError, match="achievable maximum"):
        GeneticPlanner(GAConfig(**FAST)).run(q, np.random.default_rng(0))


def test_engine__bad_arguments(small_problem):
    with pytest.raises(TypeError, match="GAConfig"):
        GeneticPlanner({"population": 10})
    with pytest.raises(TypeError, match="Generator"):
        GeneticPlanner(GAConfig(**FAST)).run(small_problem, 42)
