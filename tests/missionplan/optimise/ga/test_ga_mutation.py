import numpy as np
import pytest

from _ga_synthetic import grid_graph, random_continuous_paths, tiny_problem
from missionplan._kernels import ga as K
from missionplan.optimise.ga import ChangeAddDeleteMutation, is_continuous, mutate_path, pack_paths, unpack_paths
from missionplan.optimise.ga.mutation import MutationTables
from missionplan.visibility.problem import CoverageProblem

C1, C2 = 1 / 3, 2 / 3
SKIP, CHANGE, ADD, DELETE = (0.9, 0.0, 0.0), (0.0, 0.1, 0.0), (0.0, 0.5, 0.0), (0.0, 0.9, 0.0)


def _args(problem, target_share=None, hops=2):
    """Graph, hop table, face words, visibility and target area arguments of :func:`K.mutate_population`."""
    share = problem.coverage_target if target_share is None else target_share
    t = MutationTables.from_problem(problem, hops)
    return (problem.nbr_indptr, problem.nbr_indices, t.hop_indptr, t.hop_nodes, t.hop_parent, t.blk_indptr,
            t.blk_word, t.blk_mask, problem.vis_indptr, problem.vis_faces, problem.face_area_m2, problem.face_weight,
            share * problem.total_area_m2)


def _u(*rows, pick=None):
    u = np.array(rows, np.float64)
    if pick is not None:
        u[:, 2] = pick
    return u


def test_mutation__change_hand_example(plane):
    # 1 between 0 and 2: common neighbours of 0 and 2 are {1, 4}; 1 excluded -> 4
    assert mutate_path(plane, [0, 1, 2], _u(SKIP, CHANGE, SKIP), 0.5, C1, C2, 10).tolist() == [0, 4, 2]
    # 4 between 0 and 8: common neighbours {4} only -> no candidate, kept
    assert mutate_path(plane, [0, 4, 8], _u(SKIP, CHANGE, SKIP), 0.5, C1, C2, 10).tolist() == [0, 4, 8]
    # first point: any neighbour of the next one (N(1) = 0, 2, 3, 4, 5 without 0), pick 0.0 -> 2
    assert mutate_path(plane, [0, 1], _u(CHANGE, SKIP), 0.5, C1, C2, 10).tolist() == [2, 1]


def test_mutation__add_hand_example(plane):
    # common neighbours of 0 and 1: {3, 4}
    assert mutate_path(plane, [0, 1], _u(ADD, SKIP, pick=0.0), 0.5, C1, C2, 10).tolist() == [0, 3, 1]
    assert mutate_path(plane, [0, 1], _u(ADD, SKIP, pick=0.99), 0.5, C1, C2, 10).tolist() == [0, 4, 1]
    # at the end: any neighbour of the last node (N(8) = 4, 5, 7)
    assert mutate_path(plane, [4, 8], _u(SKIP, ADD, pick=0.99), 0.5, C1, C2, 10).tolist() == [4, 8, 7]


def test_mutation__add_detour_when_no_common_neighbour():
    p = tiny_problem()  # a line 0 - 1 - 2
    assert mutate_path(p, [0, 1], _u(ADD, SKIP), 0.5, C1, C2, 10).tolist() == [0, 1, 0, 1]


def test_mutation__delete_hand_example(plane):
    assert mutate_path(plane, [0, 1, 2], _u(SKIP, DELETE, SKIP), 0.5, C1, C2, 10).tolist() == [0, 1, 2]
    assert mutate_path(plane, [0, 1, 4], _u(SKIP, DELETE, SKIP), 0.5, C1, C2, 10).tolist() == [0, 4]
    assert mutate_path(plane, [0, 1, 4], _u(SKIP, SKIP, DELETE), 0.5, C1, C2, 10).tolist() == [0, 1]
    # never empties the path
    assert mutate_path(plane, [4], _u(DELETE), 0.5, C1, C2, 10).tolist() == [4]


def test_mutation__cap_respected(plane):
    u = _u(ADD, ADD, ADD, ADD)
    assert mutate_path(plane, [0, 1, 2, 5], u, 0.5, C1, C2, 5).size == 5


@pytest.mark.parametrize("seed", range(5))
def test_mutation__kernel_matches_reference_and_keeps_continuity(small_problem, seed):
    rng = np.random.default_rng(seed)
    paths = random_continuous_paths(small_problem, rng, 40, 30)
    X, lens = pack_paths(paths, width=45)
    u = rng.random((len(paths), 30, 3), dtype=np.float32 if seed % 2 else np.float64)
    ger = float(rng.choice([0.1, 0.5, 1.0]))
    # seeds cycle through plain adds (hops 0), directed ones, and a target no path reaches
    args = _args(small_problem, target_share=(0.9, 1.0, 0.5, 1.0, 0.9)[seed], hops=(0, 1, 2, 3, 2)[seed])
    Ya, la = K.mutate_population(X, lens, u, ger, C1, C2, 45, *args)
    Yb, lb = K.mutate_population_ref(X, lens, u, ger, C1, C2, 45, *args)
    np.testing.assert_array_equal(Ya, Yb)
    np.testing.assert_array_equal(la, lb)
    assert la.min() >= 1 and la.max() <= 45
    for path in unpack_paths(Ya, la):
        assert is_continuous(small_problem, path)
    assert (Ya[np.arange(45)[None, :] >= la[:, None]] == -1).all()


def test_mutation__operator_repeated_keeps_continuity(small_problem, rng):
    X, lens = pack_paths(random_continuous_paths(small_problem, rng, 30, 20), width=60)
    op = ChangeAddDeleteMutation(0.3, (1.0, 2.0, 1.0))
    for _ in range(30):
        X, lens = op(small_problem, X, lens, rng)
        assert all(is_continuous(small_problem, p) for p in unpack_paths(X, lens))
    assert lens.max() <= 60


def test_mutation__ger_zero_is_identity(small_problem, rng):
    X, lens = pack_paths(random_continuous_paths(small_problem, rng, 10, 20), width=20)
    Y, ly = ChangeAddDeleteMutation(0.0)(small_problem, X, lens, rng)
    np.testing.assert_array_equal(Y, X)
    np.testing.assert_array_equal(ly, lens)


def test_mutation__bad_arguments(small_problem):
    with pytest.raises(ValueError, match="ger"):
        ChangeAddDeleteMutation(1.5)
    with pytest.raises(ValueError, match="weights"):
        ChangeAddDeleteMutation(0.1, (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="length"):
        ChangeAddDeleteMutation(0.1)(small_problem, np.zeros((1, 3), np.int32), np.array([4], np.int32),
                                     np.random.default_rng(0))


def _plane_seeing(viewers, target=0.5):
    """The 3 x 3 plane with one face (area 1) seen from the nodes in ``viewers`` only."""
    pts, indptr, indices, _ = grid_graph((3, 3, 1))
    n = len(pts)
    counts = np.array([1 if v in viewers else 0 for v in range(n)])
    vis_indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return CoverageProblem(
        points_m=pts, nbr_indptr=indptr, nbr_indices=indices, vis_indptr=vis_indptr,
        vis_faces=np.zeros(int(counts.sum()), np.int32), face_area_m2=np.ones(1), face_weight=np.ones(1, np.int32),
        face_centroid_m=np.zeros((1, 3)), face_normal=np.tile([0.0, 0, 1], (1, 1)), takeoff_node=0,
        coverage_target=target, segment_edges_m=np.array([0.0, 2.0]), top_z_m=0.0,
    )


def test_mutation__directed_add_makes_excursion_to_uncovered_face():
    p = _plane_seeing({8})
    # BFS from 0: hop 1 {1, 3, 4}, hop 2 {2, 5, 6, 7, 8}; 8 (reached via 4) sees the uncovered face
    assert mutate_path(p, [0, 1], _u(ADD, SKIP, pick=0.0), 0.5, C1, C2, 10, hops=2).tolist() == [0, 4, 8, 4, 0, 1]
    # out of reach with one hop: the plain add (common neighbours of 0 and 1 are {3, 4})
    assert mutate_path(p, [0, 1], _u(ADD, SKIP, pick=0.0), 0.5, C1, C2, 10, hops=1).tolist() == [0, 3, 1]
    # no room for the 4 extra nodes under the cap: the plain add
    assert mutate_path(p, [0, 1], _u(ADD, SKIP, pick=0.0), 0.5, C1, C2, 4, hops=2).tolist() == [0, 3, 1]
    # the first excursion covers the face, so a second add at the next point is a plain one
    assert mutate_path(p, [0, 1], _u(ADD, ADD, pick=0.99), 0.5, C1, C2, 10, hops=2).tolist() == [0, 4, 8, 4, 0, 1, 5]


def test_mutation__directed_add_only_below_target():
    p = _plane_seeing({8})
    # the path already sees the face (coverage 1 >= 0.5): the paper's random add
    assert mutate_path(p, [7, 8], _u(ADD, SKIP, pick=0.0), 0.5, C1, C2, 10, hops=2).tolist() == [7, 4, 8]


def test_mutation__directed_change_takes_gaining_neighbour():
    # 4 between 3 and 5: candidates {1, 7}; random pick 0.0 would take 1, but 7 sees the uncovered face
    p = _plane_seeing({7})
    assert mutate_path(p, [3, 4, 5], _u(SKIP, CHANGE, SKIP, pick=0.0), 0.5, C1, C2, 10).tolist() == [3, 7, 5]
    # when the replaced node is the face's only viewer the net gain is 0: random choice again
    p = _plane_seeing({4, 7}, target=1.0)
    assert mutate_path(p, [3, 4, 5], _u(SKIP, CHANGE, SKIP, pick=0.0), 0.5, C1, C2, 10).tolist() == [3, 1, 5]


@pytest.mark.parametrize("hops", [1, 2, 3])
def test_mutation__directed_adds_keep_continuity_and_never_lose_coverage(small_problem, hops):
    from missionplan.optimise.ga import path_coverage

    rng = np.random.default_rng(hops)
    paths = random_continuous_paths(small_problem, rng, 30, 8)
    X, lens = pack_paths(paths, width=200)
    u = rng.random((30, 8, 3))
    u[:, :, 1] = 0.5  # adds only: they never remove a node
    Y, ly = K.mutate_population(X, lens, u, 0.5, C1, C2, 200, *_args(small_problem, target_share=1.0, hops=hops))
    gained = 0
    for before, after in zip(paths, unpack_paths(Y, ly)):
        assert is_continuous(small_problem, after)
        assert path_coverage(small_problem, after) >= path_coverage(small_problem, before) - 1e-12
        gained += path_coverage(small_problem, after) > path_coverage(small_problem, before)
    assert gained >= 20  # short random paths on this grid: most excursions find new faces


def test_mutation__bad_hops():
    with pytest.raises(ValueError, match="hops"):
        ChangeAddDeleteMutation(0.1, hops=-1)
