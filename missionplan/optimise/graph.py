"""Shortest safe paths on the viewpoint graph of a :class:`~missionplan.visibility.problem.CoverageProblem`.

Edges are the graph's safe 26-neighbour edges, weighted by their Euclidean
length in metres. Two engines answer the same question:

* :func:`shortest_path_nodes` / :func:`shortest_paths_from`: Dijkstra from
  :mod:`scipy.sparse.csgraph` (one search answers many targets);
* :func:`shortest_path_nodes_astar`: A* with the Euclidean heuristic in a
  numba kernel, much faster for single point-to-point queries (the GA's
  rule-based initialisation asks thousands of them).

Both return exact shortest paths; when several paths tie, they may return
different ones of the same length. An unreachable target gives an empty
int32 array (never None).
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from missionplan._kernels import ga as _k
from missionplan.visibility.problem import CoverageProblem

__all__ = [
    "edge_lengths_m",
    "graph_matrix",
    "path_length_m",
    "shortest_path_nodes",
    "shortest_paths_from",
    "shortest_path_nodes_astar",
    "component_of",
]

log = logging.getLogger(__name__)


def _check_node(problem: CoverageProblem, node: int, name: str) -> int:
    node_i = int(node)
    if node_i != node or not 0 <= node_i < problem.n_nodes:
        raise ValueError(f"{name} = {node!r} is not a node id in [0, {problem.n_nodes})")
    return node_i


def edge_lengths_m(problem: CoverageProblem) -> NDArray[np.float64]:
    """Euclidean length of every CSR edge.

    Returns
    -------
    (e,) float64, metres, aligned with ``problem.nbr_indices``.
    """
    rows = np.repeat(np.arange(problem.n_nodes), np.diff(problem.nbr_indptr))
    d = problem.points_m[problem.nbr_indices] - problem.points_m[rows]
    return np.sqrt((d * d).sum(axis=1))


def graph_matrix(problem: CoverageProblem) -> csr_matrix:
    """The graph as a (n, n) scipy CSR matrix of edge lengths in metres."""
    n = problem.n_nodes
    return csr_matrix(
        (edge_lengths_m(problem), problem.nbr_indices, problem.nbr_indptr), shape=(n, n)
    )


def path_length_m(problem: CoverageProblem, path: NDArray[np.integer]) -> float:
    """Sum of the Euclidean steps of ``path`` (k,) int, metres (0 for k < 2)."""
    p = np.asarray(path, np.int64)
    if p.size < 2:
        return 0.0
    d = np.diff(problem.points_m[p], axis=0)
    return float(np.sqrt((d * d).sum(axis=1)).sum())


def _reconstruct(pred: NDArray[np.int32], src: int, dst: int) -> NDArray[np.int32]:
    if dst != src and pred[dst] < 0:
        return np.zeros(0, np.int32)
    out = [dst]
    while out[-1] != src:
        out.append(int(pred[out[-1]]))
    return np.asarray(out[::-1], np.int32)


def shortest_paths_from(
    problem: CoverageProblem, src: int, dsts: NDArray[np.integer]
) -> tuple[list[NDArray[np.int32]], NDArray[np.float64]]:
    """Shortest paths from ``src`` to each of ``dsts`` with one Dijkstra search.

    Parameters
    ----------
    problem : CoverageProblem
    src : int
        Start node.
    dsts : (t,) int
        Target nodes.

    Returns
    -------
    paths : list of t (k_i,) int32
        Node ids from ``src`` to ``dsts[i]`` inclusive; empty when unreachable.
    distances_m : (t,) float64
        Path lengths in metres (inf when unreachable).
    """
    src = _check_node(problem, src, "src")
    targets = np.atleast_1d(np.asarray(dsts, np.int64))
    for t in targets:
        _check_node(problem, int(t), "dst")
    dist, pred = dijkstra(graph_matrix(problem), directed=True, indices=src, return_predecessors=True)
    pred = np.asarray(pred, np.int32)
    paths = [_reconstruct(pred, src, int(t)) for t in targets]
    return paths, np.asarray(dist[targets], np.float64)


def shortest_path_nodes(problem: CoverageProblem, src: int, dst: int) -> NDArray[np.int32]:
    """Shortest safe path from ``src`` to ``dst`` (scipy Dijkstra).

    Returns
    -------
    (k,) int32
        Node ids, ``src`` first and ``dst`` last; ``[src]`` when equal; empty when unreachable.
    """
    paths, _ = shortest_paths_from(problem, src, np.array([dst]))
    return paths[0]


def shortest_path_nodes_astar(problem: CoverageProblem, src: int, dst: int) -> NDArray[np.int32]:
    """Same as :func:`shortest_path_nodes`, by A* in a numba kernel (fast point-to-point)."""
    src = _check_node(problem, src, "src")
    dst = _check_node(problem, dst, "dst")
    return _k.astar_path(src, dst, problem.points_m, problem.nbr_indptr, problem.nbr_indices)


def component_of(problem: CoverageProblem, node: int) -> NDArray[np.int64]:
    """Ids of the nodes connected to ``node`` (its connected component), ascending (c,) int64."""
    node = _check_node(problem, node, "node")
    _, labels = connected_components(graph_matrix(problem), directed=False)
    return np.flatnonzero(labels == labels[node])
