"""Crossover at neighbouring points of two parent paths.

A *neighbouring pair* ``(i, j)`` of parents A and B is one where ``A[i]`` and
``B[j]`` are equal or graph neighbours. The child walks A from its start; at
every pair not yet passed it switches to the other parent with chance GER
(each pair is looked at once), continues along that parent, may switch back
at a later pair, and ends with the parent it is on. Every junction is a
neighbouring pair, so the child is continuous. A junction node equal to the
last node emitted is not repeated; children longer than ``cap`` are cut.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .._kernels import ga as _k
from ..problem import CoverageProblem

__all__ = ["Crossover", "NeighbourPairCrossover", "crossover_pair"]

Backend = Literal["numba", "numpy"]


def crossover_pair(
    problem: CoverageProblem, a: NDArray[np.integer], b: NDArray[np.integer], u: NDArray[np.float64], ger: float,
    cap: int | None = None,
) -> tuple[NDArray[np.int32], list[tuple[int, int, int]]]:
    """One child of parents ``a`` and ``b`` (the pure reference operation).

    Parameters
    ----------
    a, b : (ka,), (kb,) int
        Continuous parent paths.
    u : (P,) float64
        One uniform per neighbouring pair in rank order (by i, then j); pair
        ``r`` can be a switch point when ``u[r] < ger``.
    ger : float
    cap : int, optional
        Maximum child length (default ``ka + kb``).

    Returns
    -------
    child : (k,) int32
    segments : list of (parent, start, stop)
        Slices of A (0) or B (1) whose concatenation, without repeated junction
        nodes, is the child.
    """
    a = np.asarray(a, np.int32)
    b = np.asarray(b, np.int32)
    cap = a.size + b.size if cap is None else int(cap)
    return _k.crossover_one_ref(a, b, np.asarray(u, np.float64), float(ger), cap,
                                problem.nbr_indptr, problem.nbr_indices)


class Crossover(ABC):
    """Base class: ``crossover(problem, X, lens, ia, ib, rng) -> (Y, lens_y)``, one child per pair."""

    def __call__(
        self, problem: CoverageProblem, X: NDArray[np.int32], lens: NDArray[np.int32],
        ia: NDArray[np.integer], ib: NDArray[np.integer], rng: np.random.Generator,
    ) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        """Children of parents ``X[ia[c]]`` and ``X[ib[c]]``.

        Parameters
        ----------
        X : (m, w) int32, padded population
        lens : (m,) int32
        ia, ib : (c,) int, parent row indices

        Returns
        -------
        Y : (c, w) int32, padded with -1
        lens_y : (c,) int32
        """
        X = np.ascontiguousarray(X, np.int32)
        lens = np.ascontiguousarray(lens, np.int32)
        ia = np.ascontiguousarray(ia, np.int64)
        ib = np.ascontiguousarray(ib, np.int64)
        if X.ndim != 2 or lens.shape != (X.shape[0],):
            raise ValueError(f"X must be (m, w) and lens (m,), got {X.shape} and {lens.shape}")
        if ia.shape != ib.shape or ia.ndim != 1:
            raise ValueError(f"ia and ib must be equal (c,) arrays, got {ia.shape} and {ib.shape}")
        m = X.shape[0]
        if ia.size and (min(ia.min(), ib.min()) < 0 or max(ia.max(), ib.max()) >= m):
            raise ValueError(f"parent indices must be in [0, {m})")
        return self._do(problem, X, lens, ia, ib, rng)

    @abstractmethod
    def _do(self, problem: CoverageProblem, X: NDArray[np.int32], lens: NDArray[np.int32],
            ia: NDArray[np.int64], ib: NDArray[np.int64], rng: np.random.Generator) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        """Return the padded children."""


class NeighbourPairCrossover(Crossover):
    """The paper's crossover (module docstring); ``ger`` is the chance per neighbouring pair.

    Parameters
    ----------
    ger : float in [0, 1]
    backend : {"numba", "numpy"}
    """

    def __init__(self, ger: float, backend: Backend = "numba") -> None:
        if not 0.0 <= ger <= 1.0:
            raise ValueError(f"ger must be in [0, 1], got {ger}")
        if backend not in ("numba", "numpy"):
            raise ValueError(f'backend must be "numba" or "numpy", got {backend!r}')
        self.ger = float(ger)
        self.backend = backend

    def _do(self, problem: CoverageProblem, X: NDArray[np.int32], lens: NDArray[np.int32],
            ia: NDArray[np.int64], ib: NDArray[np.int64], rng: np.random.Generator) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        ip, ix = problem.nbr_indptr, problem.nbr_indices
        if self.backend == "numba":
            counts, rows = _k.count_pairs(X, lens, ia, ib, ip, ix)
        else:
            counts, rows = _k.count_pairs_ref(X, lens, ia, ib, ip, ix)
        u_ptr = np.zeros(ia.size + 1, np.int64)
        np.cumsum(counts, out=u_ptr[1:])
        u = rng.random(int(u_ptr[-1]), dtype=np.float32)
        fn = _k.crossover_population if self.backend == "numba" else _k.crossover_population_ref
        return fn(X, lens, ia, ib, rows, u, u_ptr, self.ger, X.shape[1], ip, ix)
