import numpy as np
import pytest

from _ga_synthetic import grid_graph, random_continuous_paths
from missionplan._kernels import ga as K
from missionplan.ga import NeighbourPairCrossover, crossover_pair, is_continuous, pack_paths, unpack_paths
from missionplan.problem import CoverageProblem


@pytest.fixture(scope="module")
def plane():
    """3 x 3 grid, 8-connected; node id = 3 * x + y."""
    pts, indptr, indices, _ = grid_graph((3, 3, 1))
    n = len(pts)
    return CoverageProblem(
        points_m=pts, nbr_indptr=indptr, nbr_indices=indices, vis_indptr=np.zeros(n + 1, np.int64),
        vis_faces=np.zeros(0, np.int32), face_area_m2=np.ones(1), face_weight=np.ones(1, np.int32),
        face_centroid_m=np.zeros((1, 3)), face_normal=np.tile([0.0, 0, 1], (1, 1)), takeoff_node=0,
        coverage_target=0.5, segment_edges_m=np.array([0.0, 2.0]), top_z_m=0.0,
    )


def _fire(n, ranks):
    u = np.ones(n)
    u[list(ranks)] = 0.0
    return u


def test_crossover__hand_example_one_switch(plane):
    # A = x=0 column, B = x=1 column: pairs (0,0) (0,1) (1,0) (1,1) (1,2) (2,1) (2,2), ranks 0..6
    a, b = np.array([0, 1, 2]), np.array([3, 4, 5])
    assert K.count_pairs(*pack_paths([a, b]), np.array([0]), np.array([1]), plane.nbr_indptr, plane.nbr_indices)[0][0] == 7
    child, seg = crossover_pair(plane, a, b, _fire(7, []), 0.5)
    assert child.tolist() == [0, 1, 2] and seg == [(0, 0, 3)]
    child, seg = crossover_pair(plane, a, b, _fire(7, [1]), 0.5)
    assert child.tolist() == [0, 4, 5] and seg == [(0, 0, 1), (1, 1, 3)]


def test_crossover__hand_example_switch_back(plane):
    a, b = np.array([0, 1, 2]), np.array([3, 4, 5])
    child, seg = crossover_pair(plane, a, b, _fire(7, [1, 6]), 0.5)
    assert child.tolist() == [0, 4, 5, 2]
    assert seg == [(0, 0, 1), (1, 1, 3), (0, 2, 3)]


def test_crossover__equal_junction_not_repeated(plane):
    # pairs of A = [0, 1, 2], B = [1, 4]: (0,0) (0,1) (1,0) (1,1) (2,0) (2,1); rank 2 = (1, 0) where A[1] == B[0]
    child, seg = crossover_pair(plane, [0, 1, 2], [1, 4], _fire(6, [2]), 0.5)
    assert child.tolist() == [0, 1, 4]
    assert seg == [(0, 0, 2), (1, 0, 2)]


def test_crossover__no_pairs_gives_first_parent(plane):
    child, seg = crossover_pair(plane, [0, 1, 2], [6, 7, 8], np.zeros(0), 1.0)
    assert child.tolist() == [0, 1, 2]


def _check_segments(problem, a, b, child, seg):
    parents = (np.asarray(a), np.asarray(b))
    rebuilt: list[int] = []
    for k, (who, s, e) in enumerate(seg):
        part = parents[who][s:e].tolist()
        if k > 0:
            prev_who, _, prev_e = seg[k - 1]
            x, y = int(parents[prev_who][prev_e - 1]), int(parents[who][s])
            # every junction is a neighbouring pair of the two parents
            assert prev_who != who
            assert x == y or y in problem.neighbours(x)
            if part and rebuilt and part[0] == rebuilt[-1]:
                part = part[1:]
        rebuilt.extend(part)
    assert rebuilt[: len(child)] == child.tolist()
    # a parent is never re-entered before the point where it was left
    last_end = {0: 0, 1: 0}
    for who, s, e in seg:
        assert s >= last_end[who]
        last_end[who] = e


@pytest.mark.parametrize("seed", range(6))
def test_crossover__junctions_are_neighbouring_pairs(small_problem, seed):
    rng = np.random.default_rng(seed)
    for _ in range(15):
        a, b = random_continuous_paths(small_problem, rng, 2, 25)
        n_pairs = K.count_pairs(*pack_paths([a, b]), np.array([0]), np.array([1]),
                                small_problem.nbr_indptr, small_problem.nbr_indices)[0][0]
        u = rng.random(n_pairs)
        child, seg = crossover_pair(small_problem, a, b, u, float(rng.choice([0.1, 0.5, 1.0])))
        assert is_continuous(small_problem, child)
        _check_segments(small_problem, a, b, child, seg)


@pytest.mark.parametrize("seed", range(4))
def test_crossover__kernel_matches_reference(small_problem, seed):
    rng = np.random.default_rng(seed)
    paths = random_continuous_paths(small_problem, rng, 20, 30)
    X, lens = pack_paths(paths, width=40)
    ia = rng.integers(0, 20, 25)
    ib = rng.integers(0, 20, 25)
    ip, ix = small_problem.nbr_indptr, small_problem.nbr_indices
    ca, rows = K.count_pairs(X, lens, ia, ib, ip, ix)
    cb, rows_b = K.count_pairs_ref(X, lens, ia, ib, ip, ix)
    np.testing.assert_array_equal(ca, cb)
    np.testing.assert_array_equal(rows, rows_b)
    u_ptr = np.concatenate([[0], np.cumsum(ca)])
    u = rng.random(u_ptr[-1], dtype=np.float32 if seed % 2 else np.float64)
    cap = int(rng.choice([15, 40]))
    Ya, la = K.crossover_population(X, lens, ia, ib, rows, u, u_ptr, 0.3, cap, ip, ix)
    Yb, lb = K.crossover_population_ref(X, lens, ia, ib, rows, u, u_ptr, 0.3, cap, ip, ix)
    np.testing.assert_array_equal(Ya, Yb)
    np.testing.assert_array_equal(la, lb)
    assert la.max() <= cap and la.min() >= 1


def test_crossover__operator_keeps_continuity(small_problem, rng):
    X, lens = pack_paths(random_continuous_paths(small_problem, rng, 30, 25), width=60)
    op = NeighbourPairCrossover(0.2)
    for _ in range(10):
        ia, ib = rng.integers(0, 30, 30), rng.integers(0, 30, 30)
        X, lens = op(small_problem, X, lens, ia, ib, rng)
        assert all(is_continuous(small_problem, p) for p in unpack_paths(X, lens))


def test_crossover__ger_zero_copies_first_parent(small_problem, rng):
    X, lens = pack_paths(random_continuous_paths(small_problem, rng, 8, 20))
    ia, ib = np.arange(8), np.arange(8)[::-1].copy()
    Y, ly = NeighbourPairCrossover(0.0)(small_problem, X, lens, ia, ib, rng)
    np.testing.assert_array_equal(Y, X)


def test_crossover__bad_parent_index(small_problem, rng):
    X, lens = pack_paths(random_continuous_paths(small_problem, rng, 3, 5))
    with pytest.raises(ValueError, match="parent indices"):
        NeighbourPairCrossover(0.1)(small_problem, X, lens, np.array([0]), np.array([3]), rng)
