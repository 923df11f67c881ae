import itertools

import numpy as np
import pytest

from missionplan._kernels import ga as K
from missionplan.optimise.graph import (component_of, graph_matrix, path_length_m, shortest_path_nodes,
                               shortest_path_nodes_astar, shortest_paths_from)
from missionplan.visibility.problem import CoverageProblem


def _grid(shape, removed=()):
    idx = [g for g in itertools.product(*[range(s) for s in shape]) if g not in set(removed)]
    lookup = {g: k for k, g in enumerate(idx)}
    rows = []
    for g in idx:
        nb = [lookup[q] for off in itertools.product((-1, 0, 1), repeat=3) if any(off)
              for q in [tuple(np.add(g, off))] if q in lookup]
        rows.append(sorted(nb))
    n = len(idx)
    indptr = np.concatenate([[0], np.cumsum([len(r) for r in rows])])
    return CoverageProblem(
        points_m=np.array(idx, float), nbr_indptr=indptr, nbr_indices=np.array([k for r in rows for k in r], np.int32),
        vis_indptr=np.zeros(n + 1, np.int64), vis_faces=np.zeros(0, np.int32), face_area_m2=np.ones(1),
        face_weight=np.ones(1, np.int32), face_centroid_m=np.zeros((1, 3)), face_normal=np.zeros((1, 3)),
        takeoff_node=0, coverage_target=0.5, segment_edges_m=np.array([0.0, 1.0]), top_z_m=0.0,
    ), lookup


def test_shortest_path__hand_example_straight_and_diagonal():
    p, at = _grid((4, 4, 1))
    path = shortest_path_nodes(p, at[(0, 0, 0)], at[(3, 3, 0)])
    assert path.tolist() == [at[(0, 0, 0)], at[(1, 1, 0)], at[(2, 2, 0)], at[(3, 3, 0)]]
    assert path_length_m(p, path) == pytest.approx(3 * np.sqrt(2))
    assert shortest_path_nodes(p, 5, 5).tolist() == [5]
    assert shortest_path_nodes_astar(p, 5, 5).tolist() == [5]
    assert K.astar_path_ref(5, 5, p.points_m, p.nbr_indptr, p.nbr_indices).tolist() == [5]


def test_shortest_path__around_a_wall():
    # wall at x = 1 for y = 0..2 in a 3 x 4 plane: must go round through y = 3
    p, at = _grid((3, 4, 1), removed=[(1, 0, 0), (1, 1, 0), (1, 2, 0)])
    path = shortest_path_nodes(p, at[(0, 0, 0)], at[(2, 0, 0)])
    assert at[(1, 3, 0)] in path.tolist()
    assert path_length_m(p, path) == pytest.approx(4 + 2 * np.sqrt(2))  # up 2, over 2 diagonals, down 2


def test_shortest_path__unreachable_gives_empty():
    p, at = _grid((3, 1, 1), removed=[(1, 0, 0)])
    ref = lambda q, a, b: K.astar_path_ref(a, b, q.points_m, q.nbr_indptr, q.nbr_indices)  # noqa: E731
    for fn in (shortest_path_nodes, shortest_path_nodes_astar, ref):
        out = fn(p, at[(0, 0, 0)], at[(2, 0, 0)])
        assert out.dtype == np.int32 and out.size == 0
    paths, dist = shortest_paths_from(p, at[(0, 0, 0)], np.array([at[(2, 0, 0)], at[(0, 0, 0)]]))
    assert paths[0].size == 0 and np.isinf(dist[0]) and paths[1].tolist() == [at[(0, 0, 0)]]
    assert component_of(p, at[(0, 0, 0)]).tolist() == [at[(0, 0, 0)]]


@pytest.mark.parametrize("seed", range(3))
def test_shortest_path__astar_matches_dijkstra_and_reference(seed):
    rng = np.random.default_rng(seed)
    all_idx = list(itertools.product(range(6), range(5), range(4)))
    removed = [all_idx[i] for i in rng.choice(len(all_idx), 25, replace=False)]
    p, _ = _grid((6, 5, 4), removed)
    src = int(rng.integers(p.n_nodes))
    dsts = rng.integers(0, p.n_nodes, 15)
    paths, dist = shortest_paths_from(p, src, dsts)
    for d, path, dd in zip(dsts, paths, dist):
        a = shortest_path_nodes_astar(p, src, int(d))
        r = K.astar_path_ref(src, int(d), p.points_m, p.nbr_indptr, p.nbr_indices)
        if np.isinf(dd):
            assert a.size == 0 and r.size == 0 and path.size == 0
            continue
        for q in (a, r, path):
            assert q[0] == src and q[-1] == d
            steps = zip(q[:-1], q[1:])
            assert all(y in p.neighbours(int(x)) for x, y in steps)
            assert path_length_m(p, q) == pytest.approx(dd, rel=1e-12)


def test_graph_matrix__edge_lengths():
    p, at = _grid((2, 2, 2))
    m = graph_matrix(p)
    assert m[at[(0, 0, 0)], at[(1, 1, 1)]] == pytest.approx(np.sqrt(3))
    assert m[at[(0, 0, 0)], at[(0, 0, 1)]] == pytest.approx(1.0)


def test_shortest_path__bad_node():
    p, _ = _grid((2, 2, 1))
    with pytest.raises(ValueError, match="not a node id"):
        shortest_path_nodes(p, 0, 99)
