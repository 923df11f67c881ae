import numpy as np
import pytest

from _ga_synthetic import random_continuous_paths
from missionplan._kernels import ga as K
from missionplan.optimise.ga import NeighbourPairCrossover, crossover_pair, is_continuous, pack_paths, unpack_paths


def _n_pairs(problem, a, b, max_offset=1.0):
    X, lens = pack_paths([np.asarray(a), np.asarray(b)])
    return int(K.count_pairs(X, lens, np.array([0]), np.array([1]), max_offset,
                             problem.nbr_indptr, problem.nbr_indices)[0])


def test_crossover__hand_example_one_switch(plane):
    # A = x=0 column [0, 1, 2], B = x=1 column [3, 4, 5]:
    # pairs in (i, j) order (0,0) (0,1) (1,0) (1,1) (1,2) (2,1) (2,2), ranks 0..6
    a, b = [0, 1, 2], [3, 4, 5]
    assert _n_pairs(plane, a, b) == 7
    # u1 = 1.5 / 7 picks rank 1 = (0, 1): child 1 = A[:1] + B[1:], child 2 = B[:2] + A[0:]
    c1, c2, cut = crossover_pair(plane, a, b, 0.0, 1.5 / 7, 0.5)
    assert cut == (0, 1)
    assert c1.tolist() == [0, 4, 5] and c2.tolist() == [3, 4, 0, 1, 2]
    # rank 5 = (2, 1): child 1 = [0, 1, 2, 4, 5], child 2 = [3, 4, 2]
    c1, c2, cut = crossover_pair(plane, a, b, 0.0, 5.5 / 7, 0.5)
    assert cut == (2, 1)
    assert c1.tolist() == [0, 1, 2, 4, 5] and c2.tolist() == [3, 4, 2]
    # the last uniform below 1 picks the last rank
    assert crossover_pair(plane, a, b, 0.0, np.nextafter(1.0, 0.0), 0.5)[2] == (2, 2)


def test_crossover__equal_junction_not_repeated(plane):
    # A = [0, 1, 2], B = [1, 4]: pairs (0,0) (0,1) (1,0) (1,1) (2,0) (2,1); rank 2 = (1, 0), A[1] == B[0] == 1
    c1, c2, cut = crossover_pair(plane, [0, 1, 2], [1, 4], 0.0, 2.5 / 6, 1.0)
    assert cut == (1, 0)
    assert c1.tolist() == [0, 1, 4] and c2.tolist() == [1, 2]


def test_crossover__no_pair_selected_copies_parents(plane):
    a, b = [0, 1, 2], [3, 4, 5]
    # P = 7 pairs at GER 0.1: a switch needs u0 < 1 - 0.9 ** 7 = 0.5217
    q = 1.0 - 0.9**7
    c1, c2, cut = crossover_pair(plane, a, b, q + 1e-9, 0.3, 0.1)
    assert cut == (-1, -1) and c1.tolist() == a and c2.tolist() == b
    assert crossover_pair(plane, a, b, q - 1e-9, 0.3, 0.1)[2] != (-1, -1)
    # GER 0: never; parents with no neighbouring pair: never, whatever the uniforms
    assert crossover_pair(plane, a, b, 0.0, 0.3, 0.0)[2] == (-1, -1)
    c1, c2, cut = crossover_pair(plane, [0, 1], [8, 7], 0.0, 0.5, 1.0)
    assert _n_pairs(plane, [0, 1], [8, 7]) == 0
    assert cut == (-1, -1) and c1.tolist() == [0, 1] and c2.tolist() == [8, 7]


def test_crossover__max_offset_limits_pairs(plane):
    # A = [0, 1, 2] (positions 0, 1/3, 2/3), B = [3, 4, 5]: with max_offset 0.1 only i == j pairs remain
    assert _n_pairs(plane, [0, 1, 2], [3, 4, 5], 0.1) == 3
    assert K.count_pairs_ref(*pack_paths([np.array([0, 1, 2]), np.array([3, 4, 5])]), np.array([0]), np.array([1]),
                             0.1, plane.nbr_indptr, plane.nbr_indices).tolist() == [3]
    for u1, ij in ((0.1, (0, 0)), (0.5, (1, 1)), (0.9, (2, 2))):
        assert crossover_pair(plane, [0, 1, 2], [3, 4, 5], 0.0, u1, 1.0, max_offset=0.1)[2] == ij


def test_crossover__cap_cuts_children(plane):
    c1, c2, _ = crossover_pair(plane, [0, 1, 2], [3, 4, 5], 0.0, 5.5 / 7, 0.5, cap=3)
    assert c1.tolist() == [0, 1, 2] and c2.tolist() == [3, 4, 2]


def test_crossover__selection_matches_per_pair_draws(plane):
    # The kernels' two-uniform draw equals "select each pair with chance GER, switch at a uniform
    # selected one" in distribution: compare the histogram of switch ranks with a literal simulation.
    a, b = [0, 1, 2], [3, 4, 5]
    pairs = K._pairs_ref(np.array(a), np.array(b), 1.0, plane.nbr_indptr, plane.nbr_indices)
    rng = np.random.default_rng(0)
    ger, n = 0.15, 10_000
    lit = np.zeros(len(pairs) + 1)
    for _ in range(n):
        sel = np.flatnonzero(rng.random(len(pairs)) < ger)
        lit[rng.choice(sel) if sel.size else -1] += 1
    ours = np.zeros(len(pairs) + 1)
    for u0, u1 in rng.random((n, 2)):
        ij = crossover_pair(plane, a, b, u0, u1, ger)[2]
        ours[pairs.index(ij) if ij != (-1, -1) else -1] += 1
    np.testing.assert_allclose(ours / n, lit / n, atol=0.02)
    assert ours[-1] / n == pytest.approx(0.85**7, abs=0.02)


def _check_children(problem, a, b, c1, c2, cut):
    a, b = np.asarray(a), np.asarray(b)
    i, j = cut
    if cut == (-1, -1):
        assert c1.tolist() == a.tolist() and c2.tolist() == b.tolist()
        return
    # the junction is a neighbouring or equal pair, and there is exactly one switch
    x, y = int(a[i]), int(b[j])
    assert x == y or y in problem.neighbours(x)
    tail_b = b[j + 1 :] if x == y else b[j:]
    tail_a = a[i + 1 :] if x == y else a[i:]
    assert c1.tolist() == a[: i + 1].tolist() + tail_b.tolist()
    assert c2.tolist() == b[: j + 1].tolist() + tail_a.tolist()


@pytest.mark.parametrize("seed", range(6))
def test_crossover__junctions_are_neighbouring_pairs(small_problem, seed):
    rng = np.random.default_rng(seed)
    for _ in range(15):
        a, b = random_continuous_paths(small_problem, rng, 2, 25)
        ger = float(rng.choice([0.01, 0.1, 1.0]))
        c1, c2, cut = crossover_pair(small_problem, a, b, rng.random(), rng.random(), ger,
                                     max_offset=float(rng.choice([0.1, 1.0])))
        assert is_continuous(small_problem, c1) and is_continuous(small_problem, c2)
        _check_children(small_problem, a, b, c1, c2, cut)


@pytest.mark.parametrize("seed", range(4))
def test_crossover__kernel_matches_reference(small_problem, seed):
    rng = np.random.default_rng(seed)
    paths = random_continuous_paths(small_problem, rng, 20, 30)
    paths.append(np.array([paths[0][0]], np.int32))  # a one-node parent
    X, lens = pack_paths(paths, width=40)
    ia = rng.integers(0, 21, 25)
    ib = rng.integers(0, 21, 25)
    ip, ix = small_problem.nbr_indptr, small_problem.nbr_indices
    for max_offset in (1.0, 0.1):
        np.testing.assert_array_equal(K.count_pairs(X, lens, ia, ib, max_offset, ip, ix),
                                      K.count_pairs_ref(X, lens, ia, ib, max_offset, ip, ix))
        u = rng.random((25, 2), dtype=np.float32 if seed % 2 else np.float64)
        ger = float(rng.choice([0.0, 0.02, 0.3]))
        cap = int(rng.choice([15, 40]))
        Ya, la, ca = K.crossover_population(X, lens, ia, ib, u, ger, max_offset, cap, ip, ix)
        Yb, lb, cb = K.crossover_population_ref(X, lens, ia, ib, u, ger, max_offset, cap, ip, ix)
        np.testing.assert_array_equal(Ya, Yb)
        np.testing.assert_array_equal(la, lb)
        np.testing.assert_array_equal(ca, cb)
        assert la.max() <= cap and la.min() >= 1


def test_crossover__kernel_empty_couples(small_problem):
    X, lens = pack_paths([np.array([0, 1], np.int32)])
    e = np.zeros(0, np.int64)
    Y, ly, cut = K.crossover_population(X, lens, e, e, np.zeros((0, 2)), 0.1, 1.0, 4,
                                        small_problem.nbr_indptr, small_problem.nbr_indices)
    assert Y.shape == (0, 4) and ly.shape == (0,) and cut.shape == (0, 2)


def test_crossover__operator_keeps_continuity(small_problem, rng):
    X, lens = pack_paths(random_continuous_paths(small_problem, rng, 30, 25), width=60)
    for max_offset in (1.0, 0.1):
        op = NeighbourPairCrossover(0.2, max_offset=max_offset)
        Z, lz = X, lens
        for _ in range(10):
            ia, ib = rng.integers(0, 30, 15), rng.integers(0, 30, 15)
            Z, lz = op(small_problem, Z, lz, ia, ib, rng)
            assert Z.shape == (30, 60)
            assert all(is_continuous(small_problem, p) for p in unpack_paths(Z, lz))


def test_crossover__ger_zero_copies_parents(small_problem, rng):
    X, lens = pack_paths(random_continuous_paths(small_problem, rng, 8, 20))
    ia, ib = np.arange(8), np.arange(8)[::-1].copy()
    Y, ly = NeighbourPairCrossover(0.0)(small_problem, X, lens, ia, ib, rng)
    np.testing.assert_array_equal(Y[:8], X)
    np.testing.assert_array_equal(Y[8:], X[::-1])


def test_crossover__bad_arguments(small_problem, rng):
    X, lens = pack_paths(random_continuous_paths(small_problem, rng, 3, 5))
    with pytest.raises(ValueError, match="parent indices"):
        NeighbourPairCrossover(0.1)(small_problem, X, lens, np.array([0]), np.array([3]), rng)
    with pytest.raises(ValueError, match="max_offset"):
        NeighbourPairCrossover(0.1, max_offset=0.0)
    with pytest.raises(ValueError, match="ger"):
        NeighbourPairCrossover(1.5)
