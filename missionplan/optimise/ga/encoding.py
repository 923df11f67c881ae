"""Encoding of the GA: a path is an int32 array of node ids; a population is padded.

A path is continuous when consecutive entries are equal or graph neighbours.
A population of ``m`` paths is stored as ``X`` (m, w) int32 padded with -1
after each row's used length ``lens`` (m,) int32, so numba kernels read it
without Python objects.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from missionplan.visibility.problem import CoverageProblem

__all__ = ["PAD", "pack_paths", "unpack_paths", "is_continuous", "first_break"]

PAD = -1


def pack_paths(paths: Sequence[NDArray[np.integer]], width: int | None = None) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
    """Pack paths into a padded population.

    Parameters
    ----------
    paths : sequence of (k_i,) int
    width : int, optional
        Row width; default the longest path. Longer paths raise ValueError.

    Returns
    -------
    X : (m, w) int32, padded with -1
    lens : (m,) int32
    """
    lens = np.array([len(p) for p in paths], np.int32)
    w = int(lens.max(initial=0)) if width is None else int(width)
    if lens.size and lens.max() > w:
        raise ValueError(f"a path has {int(lens.max())} nodes, more than the row width {w}")
    X = np.full((len(paths), w), PAD, np.int32)
    for r, p in enumerate(paths):
        X[r, : lens[r]] = p
    return X, lens


def unpack_paths(X: NDArray[np.int32], lens: NDArray[np.int32]) -> list[NDArray[np.int32]]:
    """Rows of a padded population as a list of (k_i,) int32 copies."""
    return [np.array(X[r, : lens[r]], np.int32) for r in range(X.shape[0])]


def first_break(problem: CoverageProblem, path: NDArray[np.integer]) -> int:
    """Index ``i`` of the first step ``path[i] -> path[i + 1]`` that is not an edge or a stay; -1 if none."""
    p = np.asarray(path, np.int64)
    if p.size and (p.min() < 0 or p.max() >= problem.n_nodes):
        bad = int(np.flatnonzero((p < 0) | (p >= problem.n_nodes))[0])
        return max(bad - 1, 0)
    for i in range(p.size - 1):
        a, b = p[i], p[i + 1]
        if a != b and b not in problem.neighbours(int(a)):
            return i
    return -1


def is_continuous(problem: CoverageProblem, path: NDArray[np.integer]) -> bool:
    """True when every step of ``path`` is a graph edge or a stay (and every id is a node)."""
    return first_break(problem, path) < 0
