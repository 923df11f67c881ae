"""The incremental mutation: hop tables, face words, per-path bookkeeping and the fused mutate-evaluate kernel."""

import numpy as np
import pytest

from _ga_synthetic import grid_graph, random_continuous_paths
from missionplan._kernels import ga as K
from missionplan.optimise.ga import ChangeAddDeleteMutation, GAConfig, GeneticPlanner, evaluate, pack_paths
from missionplan.optimise.ga.mutation import MutationTables, OutRows, Parents, PathCover, face_words, hop_neighbourhoods
from missionplan.visibility.problem import CoverageProblem

C1, C2 = 1 / 3, 2 / 3


def _plane(viewers_of_face=None, area=None, target=0.5):
    """3 x 3 grid, 8-connected (node id = 3 * x + y); face j seen from the nodes ``viewers_of_face[j]``."""
    pts, indptr, indices, _ = grid_graph((3, 3, 1))
    n = len(pts)
    viewers_of_face = viewers_of_face or [[v] for v in range(n)]
    rows = [sorted(j for j, vs in enumerate(viewers_of_face) if v in vs) for v in range(n)]
    vis_indptr = np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(np.int64)
    vis_faces = np.array([j for r in rows for j in r], np.int32)
    f = len(viewers_of_face)
    return CoverageProblem(
        points_m=pts, nbr_indptr=indptr, nbr_indices=indices, vis_indptr=vis_indptr, vis_faces=vis_faces,
        face_area_m2=np.ones(f) if area is None else np.asarray(area, float), face_weight=np.ones(f, np.int32),
        face_centroid_m=np.zeros((f, 3)), face_normal=np.tile([0.0, 0, 1], (f, 1)), takeoff_node=0,
        coverage_target=target, segment_edges_m=np.array([0.0, 2.0]), top_z_m=0.0,
    )


# ----------------------------------------------------------------------------- hop table


def test_hop_table__hand_example():
    p = _plane()
    indptr, nodes, parent = K.hop_table(p.nbr_indptr, p.nbr_indices, 2)
    row = slice(indptr[0], indptr[1])
    # from 0: hop 1 = 1, 3, 4; hop 2 via 1 = 2, 5; via 3 = 6, 7; via 4 = 8
    assert nodes[row].tolist() == [1, 3, 4, 2, 5, 6, 7, 8]
    assert parent[row].tolist() == [-1, -1, -1, 0, 0, 1, 1, 2]
    one = K.hop_table(p.nbr_indptr, p.nbr_indices, 1)
    assert one[1][one[0][0] : one[0][1]].tolist() == [1, 3, 4]
    zero = K.hop_table(p.nbr_indptr, p.nbr_indices, 0)
    assert zero[1].size == 0 and zero[0].tolist() == [0] * 10


@pytest.mark.parametrize("hops", [0, 1, 2, 3])
def test_hop_table__kernel_matches_reference(small_problem, hops):
    a = K.hop_table(small_problem.nbr_indptr, small_problem.nbr_indices, hops)
    b = K.hop_table_ref(small_problem.nbr_indptr, small_problem.nbr_indices, hops)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    # every entry's parent is a neighbour (or the row's own node), so routes are continuous
    indptr, nodes, parent = a
    for v in range(small_problem.n_nodes):
        for e in range(indptr[v], indptr[v + 1]):
            up = v if parent[e] < 0 else nodes[indptr[v] + parent[e]]
            assert nodes[e] in small_problem.neighbours(int(up))


def test_hop_neighbourhoods__bad_hops(small_problem):
    with pytest.raises(ValueError, match="hops"):
        hop_neighbourhoods(small_problem, -1)


# ----------------------------------------------------------------------------- face words


def test_face_words__masks_are_the_visibility_rows(small_problem):
    indptr, word, mask = face_words(small_problem)
    for v in range(small_problem.n_nodes):
        faces = [64 * int(w) + b for w, m in zip(word[indptr[v] : indptr[v + 1]], mask[indptr[v] : indptr[v + 1]])
                 for b in range(64) if int(m) >> b & 1]
        assert faces == small_problem.visible_faces(v).tolist()
        assert np.all(np.diff(word[indptr[v] : indptr[v + 1]]) > 0)


def test_face_words__unsorted_rows_refused():
    p = _plane([[0], [0], [0]])
    vf = np.array(p.vis_faces)
    bad = CoverageProblem(**{**{k: getattr(p, k) for k in (
        "points_m", "nbr_indptr", "nbr_indices", "face_area_m2", "face_weight", "face_centroid_m", "face_normal",
        "takeoff_node", "coverage_target", "segment_edges_m", "top_z_m")},
        "vis_indptr": np.array([0, 2] + [2] * 8, np.int64), "vis_faces": np.array([2, 1], np.int32)})
    assert vf.size == 3
    with pytest.raises(ValueError, match="ascending"):
        face_words(bad)


def test_debruijn_table_is_a_permutation():
    assert sorted(K._DEBRUIJN.tolist()) == list(range(64))
    for b in range(64):
        assert K._DEBRUIJN[(((1 << b) * int(K._DEBRUIJN_MAGIC)) & (2**64 - 1)) >> 58] == b


def test_mutation_tables__fixed_point(small_problem):
    t = MutationTables.from_problem(small_problem, 2)
    total_units = int(t.area_fix.sum())
    assert 2**59 <= total_units <= 2**60 + small_problem.n_faces
    np.testing.assert_allclose(t.area_fix * t.fix_to_m2, small_problem.face_area_m2, rtol=1e-15, atol=t.fix_to_m2)
    assert t.fix_to_m2 < t.eps_m2 / 100


# ----------------------------------------------------------------------------- bookkeeping


@pytest.mark.parametrize("dtype", [np.int16, np.int32])
def test_cover_states__kernel_matches_reference(small_problem, rng, dtype):
    t = MutationTables.from_problem(small_problem, 2)
    X, lens = pack_paths(random_continuous_paths(small_problem, rng, 25, 30))
    args = (X, lens, small_problem.vis_indptr, small_problem.vis_faces, small_problem.face_weight, t.area_fix,
            np.zeros(0, dtype))
    a, b = K.cover_states(*args), K.cover_states_ref(*args)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert a[0].dtype == dtype
    # the deficits are the weights minus the distinct viewers (Eq. 2), the bits the faces still short of views
    from missionplan.optimise.ga.fitness import face_view_counts

    for r in range(3):
        np.testing.assert_array_equal(a[0][r], small_problem.face_weight - face_view_counts(small_problem, X[r, : lens[r]]))
        bits = [(int(a[1][r, f >> 6]) >> (f & 63)) & 1 for f in range(small_problem.n_faces)]
        assert bits == (a[0][r] > 0).astype(int).tolist()


def _fused_case(problem, seed, hops, target_share, m_par=30, float32=True):
    """Parents with their bookkeeping, children by crossover, uniforms, and the kernel arguments."""
    rng = np.random.default_rng(seed)
    t = MutationTables.from_problem(problem, hops)
    Xp, lp = pack_paths(random_continuous_paths(problem, rng, m_par, 25), width=60)
    pc = PathCover.of_paths(problem, t, Xp, lp)
    ia, ib = rng.integers(0, m_par, 12), rng.integers(0, m_par, 12)
    Yc, lc, _ = K.crossover_population(Xp, lp, ia, ib, rng.random((12, 2)), 0.3, 1.0, 60, problem.nbr_indptr,
                                       problem.nbr_indices)
    parents = np.concatenate([np.stack([ia, ib], 1), np.stack([ib, ia], 1)]).astype(np.int64)
    u = rng.random((24, int(lc.max()), 3), dtype=np.float32 if float32 else np.float64)
    target_area = target_share * problem.total_area_m2
    kin = (Yc, lc, parents, Xp, lp, pc.need, pc.unc, pc.covered_fix, u, 0.3, C1, C2, problem.nbr_indptr,
           problem.nbr_indices, t.hop_indptr, t.hop_nodes, t.hop_parent, t.blk_indptr, t.blk_word, t.blk_mask,
           problem.vis_indptr, problem.vis_faces, problem.face_area_m2, problem.face_weight, t.area_fix, t.fix_to_m2,
           t.eps_m2, target_area, problem.points_m, problem.total_area_m2, problem.coverage_target, 1e6)
    return t, kin


def _outputs(problem, M, w, rows):
    oc = PathCover.empty(problem, M, w)
    oc.need[:] = 7
    oc.unc[:] = 7
    oc.covered_fix[:] = 7
    return (np.full((M, w), 9, np.int32), np.full(M, 9, np.int32), oc.need, oc.unc, oc.covered_fix,
            np.asarray(rows, np.int64))


def _same(ra, rb, out_a, out_b):
    """Kernel and twin agree: integer outputs bit for bit, float sums (the twin's are NumPy's pairwise) to 1e-12."""
    for x, y in zip(ra[:3], rb[:3]):
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=0)
    for x, y in zip(out_a[:5], out_b[:5]):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("seed,hops,share", [(0, 2, 0.9), (1, 0, 1.0), (2, 3, 0.5), (3, 1, 0.95), (4, 2, 0.2)])
def test_mutate_evaluate__kernel_matches_twin_and_the_separate_kernels(small_problem, seed, hops, share):
    t, kin = _fused_case(small_problem, seed, hops, share, float32=bool(seed % 2))
    M, w = 40, 60
    rows = np.random.default_rng(seed).permutation(M)[:24]
    out_a, out_b = _outputs(small_problem, M, w, rows), _outputs(small_problem, M, w, rows)
    ra = K.mutate_evaluate_population(*kin, *out_a)
    rb = K.mutate_evaluate_population_ref(*kin, *out_b)
    _same(ra, rb, out_a, out_b)
    assert ra[3] == 0  # every child started from a parent's counts
    # untouched rows stay as they were; written rows are -1 padded
    others = np.setdiff1d(np.arange(M), rows)
    assert (out_a[0][others] == 9).all() and (out_a[2][others] == 7).all()
    Y, ly = out_a[0][rows], out_a[1][rows]
    assert (Y[np.arange(w)[None, :] >= ly[:, None]] == -1).all()
    # the same as the from-scratch kernels one after the other
    Yc, lc, u = kin[0], kin[1], kin[8]
    Ys, ls = K.mutate_population(Yc, lc, u, 0.3, C1, C2, w, *kin[12:20], small_problem.vis_indptr,
                                 small_problem.vis_faces, small_problem.face_area_m2, small_problem.face_weight,
                                 kin[27])
    np.testing.assert_array_equal(Ys, Y)
    np.testing.assert_array_equal(ls, ly)
    cov, length, fit = K.evaluate_population(Ys, ls, small_problem.points_m, small_problem.vis_indptr,
                                             small_problem.vis_faces, small_problem.face_area_m2,
                                             small_problem.face_weight, small_problem.total_area_m2,
                                             small_problem.coverage_target, 1e6)
    for x, y in zip((cov, length, fit), ra[:3]):
        np.testing.assert_array_equal(x, y)
    need, unc, cfix = K.cover_states(Ys, ls, small_problem.vis_indptr, small_problem.vis_faces,
                                     small_problem.face_weight, t.area_fix, np.zeros(0, out_a[2].dtype))
    np.testing.assert_array_equal(need, out_a[2][rows])
    np.testing.assert_array_equal(unc, out_a[3][rows])
    np.testing.assert_array_equal(cfix, out_a[4][rows])


def test_mutate_evaluate__no_parent_counts_from_scratch(small_problem):
    t, kin = _fused_case(small_problem, 5, 2, 0.9)
    kin = (kin[0], kin[1], np.full_like(kin[2], -1)) + kin[3:]
    out_a, out_b = _outputs(small_problem, 24, 60, np.arange(24)), _outputs(small_problem, 24, 60, np.arange(24))
    ra = K.mutate_evaluate_population(*kin, *out_a)
    rb = K.mutate_evaluate_population_ref(*kin, *out_b)
    assert ra[3] == 24
    _same(ra, rb, out_a, out_b)


def test_mutate_evaluate__decision_at_the_target_is_taken_on_the_float_sum():
    # 9 faces of 1 m2, face v seen from node v only: a path's covered area is its number of distinct
    # nodes, and a target of exactly 3 m2 makes "below the target" depend on the float sum itself
    p = _plane(target=3 / 9)
    t = MutationTables.from_problem(p, 2)
    Xp, lp = pack_paths([np.array([0, 1, 2]), np.array([0, 1, 2, 5])], width=20)
    pc = PathCover.of_paths(p, t, Xp, lp)
    X, lens = pack_paths([np.array([0, 1, 2]), np.array([0, 1, 2, 5])], width=20)
    u = np.zeros((2, 4, 3))
    u[:, :, 0] = 0.9  # no mutation except ...
    u[0, 1] = (0.0, 0.5, 0.0)  # an add at point 1 of path 0: at 3 m2 = target, not directed: the plain add
    u[1, 3] = (0.0, 0.9, 0.0)  # a delete at the end of path 1
    kin = (X, lens, np.array([[0, 1], [1, 0]], np.int64), Xp, lp, pc.need, pc.unc, pc.covered_fix, u, 0.5, C1, C2,
           p.nbr_indptr, p.nbr_indices, t.hop_indptr, t.hop_nodes, t.hop_parent, t.blk_indptr, t.blk_word,
           t.blk_mask, p.vis_indptr, p.vis_faces, p.face_area_m2, p.face_weight, t.area_fix, t.fix_to_m2, t.eps_m2,
           3.0, p.points_m, p.total_area_m2, p.coverage_target, 1e6)
    out_a, out_b = _outputs(p, 2, 20, [0, 1]), _outputs(p, 2, 20, [0, 1])
    ra = K.mutate_evaluate_population(*kin, *out_a)
    rb = K.mutate_evaluate_population_ref(*kin, *out_b)
    assert ra[3] == 1  # path 0's decision was redone from scratch; path 1 (4 m2) was clear of the target
    _same(ra, rb, out_a, out_b)
    # plain add between 1 and 2: common neighbours {4, 5}, pick 0.0 -> 4
    assert out_a[0][0, : out_a[1][0]].tolist() == [0, 1, 4, 2]
    assert out_a[0][1, : out_a[1][1]].tolist() == [0, 1, 2]


# ----------------------------------------------------------------------------- operator and engine


def test_mutate_and_evaluate__bit_for_bit_the_operator_then_evaluate(small_problem):
    rng = np.random.default_rng(3)
    X, lens = pack_paths(random_continuous_paths(small_problem, rng, 20, 30), width=50)
    for backend in ("numba", "numpy"):
        op = ChangeAddDeleteMutation(0.2, backend=backend)
        Y, ly = op(small_problem, X, lens, np.random.default_rng(11))
        cov, length, fit = evaluate(small_problem, Y, ly, 1e6, backend)
        c2, l2, f2, out = op.mutate_and_evaluate(small_problem, X, lens, np.random.default_rng(11), 1e6)
        np.testing.assert_array_equal(out.X, Y)
        np.testing.assert_array_equal(out.lens, ly)
        for x, y in zip((cov, length, fit), (c2, l2, f2)):
            np.testing.assert_array_equal(x, y)
        ref = op.cover(small_problem, Y, ly)
        np.testing.assert_array_equal(out.cover.need, ref.need)
        # from a parent population: the same again
        pc = op.cover(small_problem, X, lens)
        c3, l3, f3, out3 = op.mutate_and_evaluate(
            small_problem, X, lens, np.random.default_rng(11), 1e6,
            parents=Parents(X, lens, pc, np.stack([np.arange(20), np.roll(np.arange(20), 1)], 1)))
        np.testing.assert_array_equal(out3.X, Y)
        for x, y in zip((cov, length, fit), (c3, l3, f3)):
            np.testing.assert_array_equal(x, y)


def test_mutate_and_evaluate__bad_arguments(small_problem, rng):
    X, lens = pack_paths(random_continuous_paths(small_problem, rng, 4, 10), width=20)
    op = ChangeAddDeleteMutation(0.2)
    with pytest.raises(ValueError, match="parents.rows"):
        op.mutate_and_evaluate(small_problem, X, lens, rng, 1e6,
                               parents=Parents(X, lens, op.cover(small_problem, X, lens), np.zeros((3, 2), np.int64)))
    with pytest.raises(ValueError, match="out.rows"):
        op.mutate_and_evaluate(small_problem, X, lens, rng, 1e6,
                               out=OutRows(X.copy(), lens.copy(), op.cover(small_problem, X, lens), np.arange(3)))


def test_engine__incremental_bookkeeping_equals_a_recount(small_problem):
    cfg = GAConfig(population=30, generations=1, tournament=5)
    planner = GeneticPlanner(cfg)
    state = planner.setup(small_problem, np.random.default_rng(2))
    for _ in range(15):
        planner.tell(state, planner.ask(state))
    ref = planner.mutation.cover(small_problem, state.X, state.lens)
    np.testing.assert_array_equal(state.cover.need, ref.need)
    np.testing.assert_array_equal(state.cover.unc, ref.unc)
    np.testing.assert_array_equal(state.cover.covered_fix, ref.covered_fix)
    cov, length, fit = evaluate(small_problem, state.X, state.lens, cfg.alpha)
    np.testing.assert_array_equal(cov, state.coverage)
    np.testing.assert_array_equal(fit, state.fitness)


def test_engine__threads_do_not_change_the_result(small_problem):
    cfg = GAConfig(population=30, generations=20, tournament=5)
    a = GeneticPlanner(cfg, threads=1).run(small_problem, np.random.default_rng(4))
    b = GeneticPlanner(cfg, threads=None).run(small_problem, np.random.default_rng(4))
    np.testing.assert_array_equal(a.best_path, b.best_path)
    for k in a.history:
        np.testing.assert_array_equal(a.history[k], b.history[k])


@pytest.mark.parametrize("threads", [0, -1, 1.5, True, "2"])
def test_engine__bad_threads(threads):
    with pytest.raises(ValueError, match="threads"):
        GeneticPlanner(GAConfig(population=10, generations=1, tournament=2), threads=threads)
