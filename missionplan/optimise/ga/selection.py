"""Parent selection: tournaments on fitness (larger is better)."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
from numpy.typing import NDArray

__all__ = ["Selection", "TournamentSelection", "tournament_winners"]


def tournament_winners(fitness: NDArray[np.float64], entrants: NDArray[np.int64]) -> NDArray[np.int64]:
    """Winner of each tournament: the entrant with the largest fitness.

    Parameters
    ----------
    fitness : (m,) float64
    entrants : (t, size) int64
        Row ``r`` lists the individuals of tournament ``r``.

    Returns
    -------
    (t,) int64
        Ties go to the entrant listed first.
    """
    if entrants.shape[0] == 0:
        return np.zeros(0, np.int64)
    best = np.argmax(fitness[entrants], axis=1)
    return entrants[np.arange(entrants.shape[0]), best].astype(np.int64)


class Selection(ABC):
    """Base class: ``selection(fitness, n_select, rng) -> (n_select,) int64`` indices."""

    def __call__(self, fitness: NDArray[np.float64], n_select: int, rng: np.random.Generator) -> NDArray[np.int64]:
        f = np.asarray(fitness, np.float64)
        if f.ndim != 1 or f.size == 0:
            raise ValueError(f"fitness must be a non-empty (m,) array, got shape {f.shape}")
        if np.isnan(f).any():
            raise ValueError("fitness contains NaN")
        if n_select < 0:
            raise ValueError(f"n_select must be >= 0, got {n_select}")
        out = self._do(f, int(n_select), rng)
        return np.asarray(out, np.int64)

    @abstractmethod
    def _do(self, fitness: NDArray[np.float64], n_select: int, rng: np.random.Generator) -> NDArray[np.int64]:
        """Return ``n_select`` indices into ``fitness``."""


class TournamentSelection(Selection):
    """Tournaments of ``size`` entrants drawn uniformly with replacement.

    Parameters
    ----------
    size : int
        Entrants per tournament (>= 1; the paper's baseline is 25).
    """

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError(f"tournament size must be >= 1, got {size}")
        self.size = int(size)

    def _do(self, fitness: NDArray[np.float64], n_select: int, rng: np.random.Generator) -> NDArray[np.int64]:
        entrants = rng.integers(0, fitness.size, size=(n_select, self.size))
        return tournament_winners(fitness, entrants)
