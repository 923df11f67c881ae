import numpy as np
import pytest

from _ga_synthetic import random_continuous_paths, tiny_problem
from missionplan._kernels import ga as K
from missionplan.optimise.ga import evaluate, fitness_value, pack_paths, path_coverage


def test_fitness__hand_example_distinct_nodes():
    p = tiny_problem(target=0.5)
    # [0, 1, 0]: distinct {0, 1}: face counts 1, 2, 1, 0 -> faces 0, 1, 2 covered: (1 + 2 + 3) / 10
    assert path_coverage(p, [0, 1, 0]) == pytest.approx(0.6)
    # [0, 0]: node 0 once: face 1 (weight 2) has 1 view -> only face 0
    assert path_coverage(p, [0, 0]) == pytest.approx(0.1)
    # [1, 2]: face 1 has 1 view (weight 2), face 2 one, face 3 one (weight 2) -> only face 2
    assert path_coverage(p, [1, 2]) == pytest.approx(0.3)
    X, lens = pack_paths([np.array([0, 1, 0]), np.array([0, 0]), np.array([1, 2]), np.array([2])])
    for backend in ("numba", "numpy"):
        cov, length, fit = evaluate(p, X, lens, alpha=1e6, backend=backend)
        np.testing.assert_allclose(cov, [0.6, 0.1, 0.3, 0.0])
        np.testing.assert_allclose(length, [2.0, 0.0, 1.0, 0.0])
        np.testing.assert_allclose(fit, [-2.0, -1e6 / 0.1, -1e6 / 0.3, -1e6 / 1e-12])


def test_fitness__eq1_switches_at_target():
    assert fitness_value(0.95, 120.0, 0.95, 1e6) == -120.0
    assert fitness_value(0.5, 120.0, 0.95, 1e6) == pytest.approx(-2e6)
    assert fitness_value(0.0, 0.0, 0.95, 1e6) == pytest.approx(-1e18)


def test_fitness__kernel_matches_reference(small_problem, rng):
    paths = random_continuous_paths(small_problem, rng, 60, 40)
    X, lens = pack_paths(paths, width=50)
    a = evaluate(small_problem, X, lens, 1e6, "numba")
    b = evaluate(small_problem, X, lens, 1e6, "numpy")
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=0)
    for r, path in enumerate(paths):
        assert a[0][r] == pytest.approx(path_coverage(small_problem, path), rel=1e-12)


def test_fitness__kernel_empty_population(small_problem):
    X = np.zeros((0, 5), np.int32)
    lens = np.zeros(0, np.int32)
    cov, length, fit = evaluate(small_problem, X, lens, 1e6)
    assert cov.shape == length.shape == fit.shape == (0,)


def test_fitness__bad_lengths_refused(small_problem):
    with pytest.raises(ValueError, match="length"):
        evaluate(small_problem, np.zeros((2, 3), np.int32), np.array([0, 2], np.int32), 1e6)
    with pytest.raises(ValueError, match="backend"):
        evaluate(small_problem, np.zeros((1, 3), np.int32), np.array([1], np.int32), 1e6, backend="gpu")


def test_fitness__reference_twin_direct(small_problem, rng):
    paths = random_continuous_paths(small_problem, rng, 10, 5)
    X, lens = pack_paths(paths)
    args = (X, lens, small_problem.points_m, small_problem.vis_indptr, small_problem.vis_faces,
            small_problem.face_area_m2, small_problem.face_weight, small_problem.total_area_m2, 0.3, 10.0)
    for x, y in zip(K.evaluate_population(*args), K.evaluate_population_ref(*args)):
        np.testing.assert_allclose(x, y, rtol=1e-12)
