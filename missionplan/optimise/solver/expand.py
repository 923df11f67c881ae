"""Expand an order of viewpoints into a continuous grid path.

Consecutive viewpoints are joined by shortest safe graph paths, so in the
result consecutive node ids are graph neighbours (the path contract of
:mod:`missionplan.visibility.problem`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from missionplan.optimise.solver.tour import DistanceOracle

__all__ = ["expand_order", "path_length_m", "is_continuous"]


def expand_order(oracle: DistanceOracle, nodes: NDArray[np.integer] | list[int]) -> NDArray[np.int32]:
    """Join consecutive nodes of ``nodes`` by shortest safe graph paths.

    Parameters
    ----------
    oracle : DistanceOracle
    nodes : (m,) int
        Node ids in visiting order (viewpoints; the caller decides whether the
        takeoff node is included).

    Returns
    -------
    (k,) int32
        The continuous path, starting at ``nodes[0]`` and ending at
        ``nodes[-1]``; empty for empty input. Repeated consecutive nodes are
        collapsed.
    """
    nodes = [int(v) for v in np.asarray(nodes, dtype=np.int64).ravel()]
    if not nodes:
        return np.zeros(0, dtype=np.int32)
    oracle.ensure(nodes[:-1])
    parts = [np.array([nodes[0]], dtype=np.int32)]
    for u, v in zip(nodes[:-1], nodes[1:]):
        if u != v:
            parts.append(oracle.shortest_path(u, v)[1:])
    return np.concatenate(parts).astype(np.int32)


def path_length_m(points_m: NDArray[np.float64], path: NDArray[np.integer]) -> float:
    """Sum of the Euclidean steps (metres) along ``path`` (node ids into ``points_m``)."""
    path = np.asarray(path, dtype=np.int64)
    if path.size < 2:
        return 0.0
    d = np.diff(points_m[path], axis=0)
    return float(np.sqrt(np.einsum("ij,ij->i", d, d)).sum())


def is_continuous(nbr_indptr: NDArray[np.int64], nbr_indices: NDArray[np.int32], path: NDArray[np.integer]) -> bool:
    """True when consecutive entries of ``path`` are equal or graph neighbours."""
    path = np.asarray(path, dtype=np.int64)
    for a, b in zip(path[:-1], path[1:]):
        if a == b:
            continue
        row = nbr_indices[nbr_indptr[a] : nbr_indptr[a + 1]]
        k = np.searchsorted(row, b)
        if k >= row.size or row[k] != b:
            return False
    return True
