import numpy as np
import pytest

from _ga_synthetic import grid_problem
from missionplan._kernels import ga as K
from missionplan.optimise.ga import RandomWalkSampling, RuleBasedSampling, is_continuous, unpack_paths
from missionplan.optimise.ga.sampling import rule_based_waypoints, segment_pools


def test_random_walks__kernel_matches_reference(small_problem, rng):
    starts = rng.integers(0, small_problem.n_nodes, 30).astype(np.int32)
    u = rng.random((30, 25))
    a = K.random_walks(starts, u, small_problem.nbr_indptr, small_problem.nbr_indices)
    b = K.random_walks_ref(starts, u, small_problem.nbr_indptr, small_problem.nbr_indices)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_random_walks__isolated_node_stops():
    from missionplan.visibility.problem import CoverageProblem

    p = CoverageProblem(
        points_m=np.zeros((2, 3)), nbr_indptr=np.zeros(3, np.int64), nbr_indices=np.zeros(0, np.int32),
        vis_indptr=np.zeros(3, np.int64), vis_faces=np.zeros(0, np.int32), face_area_m2=np.ones(1),
        face_weight=np.ones(1, np.int32), face_centroid_m=np.zeros((1, 3)), face_normal=np.zeros((1, 3)),
        takeoff_node=0, coverage_target=0.5, segment_edges_m=np.array([0.0, 1.0]), top_z_m=0.0,
    )
    for fn in (K.random_walks, K.random_walks_ref):
        X, lens = fn(np.array([1], np.int32), np.zeros((1, 5)), p.nbr_indptr, p.nbr_indices)
        assert lens.tolist() == [1] and X[0].tolist() == [1, -1, -1, -1, -1]


@pytest.mark.parametrize("start", ["random", "takeoff"])
def test_random_walk_sampling__continuous_and_sized(small_problem, rng, start):
    X, lens = RandomWalkSampling(50, 20, start)(small_problem, 12, rng)
    assert X.shape == (12, 50) and (lens == 20).all()
    paths = unpack_paths(X, lens)
    assert all(is_continuous(small_problem, p) for p in paths)
    if start == "takeoff":
        assert all(p[0] == small_problem.takeoff_node for p in paths)


def test_rule_based__loops_per_segment(rng):
    p = grid_problem(shape=(9, 5, 5), n_removed=6, seed=3, spans=3)
    comp = np.arange(p.n_nodes)
    pools = segment_pools(p, comp)
    assert len(pools) == 3
    # first and last segments run on past the structure's ends: every node above the top is in a pool
    x = p.points_m[:, 0]
    above_all = np.sort(np.concatenate([a for a, _, _ in pools]))
    assert np.array_equal(above_all, comp[p.points_m[comp, 2] > p.top_z_m])
    for above, below, _ in pools:
        assert (p.points_m[below, 2] <= p.top_z_m).all() and below.size >= 2
    for _ in range(10):
        wps = rule_based_waypoints(p, pools, rng)
        assert wps.size == 15
        for k, (above, below, _) in enumerate(pools):
            loop = wps[5 * k : 5 * k + 5]
            assert loop[0] == loop[4]  # closed loop
            four = loop[:4]
            assert np.isin(four, np.concatenate([above, below])).all()
            assert (p.points_m[four, 2] > p.top_z_m).sum() == 2
    del x


def test_rule_based_sampling__continuous_paths_through_waypoints(small_problem, rng):
    X, lens = RuleBasedSampling(400)(small_problem, 6, rng)
    for path in unpack_paths(X, lens):
        assert is_continuous(small_problem, path)
        assert path.size > 12


def test_rule_based_sampling__cut_at_width(small_problem, rng, caplog):
    X, lens = RuleBasedSampling(5)(small_problem, 3, rng)
    assert (lens == 5).all()
    assert "cut" in caplog.text


def test_sampling__zero_individuals(small_problem, rng):
    X, lens = RuleBasedSampling(10)(small_problem, 0, rng)
    assert X.shape == (0, 10) and lens.shape == (0,)


def test_under_structure__footprint_hand_example():
    from missionplan.optimise.ga.sampling import under_structure
    from missionplan.visibility.problem import CoverageProblem

    # one face centroid at (0, 0, 3); nodes below it, beside it (2 m off), above it, and 1 m off but low
    pts = np.array([[0.0, 0, 1], [2.0, 0, 1], [0.0, 0, 4], [1.0, 0, 2]])
    p = CoverageProblem(
        points_m=pts, nbr_indptr=np.zeros(5, np.int64), nbr_indices=np.zeros(0, np.int32),
        vis_indptr=np.zeros(5, np.int64), vis_faces=np.zeros(0, np.int32), face_area_m2=np.ones(1),
        face_weight=np.ones(1, np.int32), face_centroid_m=np.array([[0.0, 0, 3]]), face_normal=np.zeros((1, 3)),
        takeoff_node=0, coverage_target=0.5, segment_edges_m=np.array([0.0, 1.0]), top_z_m=3.0,
    )
    assert under_structure(p, np.arange(4)).tolist() == [True, False, False, True]
    assert under_structure(p, np.arange(4), reach_m=0.5).tolist() == [True, False, False, False]
    assert under_structure(p, np.zeros(0, np.int64)).shape == (0,)


def test_rule_based__low_points_under_the_structure(rng):
    from missionplan.optimise.ga.sampling import under_structure

    p = grid_problem(shape=(9, 5, 5), n_removed=6, seed=3, spans=3)
    pools = segment_pools(p, np.arange(p.n_nodes))
    for _, below, _ in pools:
        if np.count_nonzero(under_structure(p, below)) >= 2:
            assert under_structure(p, below).all()
