"""Termination criteria that report progress in [0, 1] (pymoo habit).

A criterion reads the engine's :class:`GAState`-like object (anything with
``generation``, an int, and ``best_fitness_history``, a sequence of floats)
and answers ``progress(state)``; it has terminated when progress reaches 1.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

__all__ = ["Termination", "MaxGenerations", "StopFlag", "NoImprovement", "AnyOf", "AllOf"]


class Termination(ABC):
    """Base class: ``progress(state) -> float`` in [0, 1]; done at 1."""

    def progress(self, state: Any) -> float:
        """Progress towards stopping, clipped to [0, 1]."""
        return min(max(float(self._progress(state)), 0.0), 1.0)

    def has_terminated(self, state: Any) -> bool:
        """True when :meth:`progress` is 1."""
        return self.progress(state) >= 1.0

    @abstractmethod
    def _progress(self, state: Any) -> float:
        """Unclipped progress."""


class MaxGenerations(Termination):
    """Stop after ``n_generations`` generations (``state.generation`` counts the ones done)."""

    def __init__(self, n_generations: int) -> None:
        if n_generations < 1:
            raise ValueError(f"n_generations must be >= 1, got {n_generations}")
        self.n_generations = int(n_generations)

    def _progress(self, state: Any) -> float:
        return state.generation / self.n_generations


class StopFlag(Termination):
    """Stop as soon as ``should_stop()`` returns True (Ctrl-C handling of the caller)."""

    def __init__(self, should_stop: Callable[[], bool]) -> None:
        self.should_stop = should_stop

    def _progress(self, state: Any) -> float:
        return 1.0 if self.should_stop() else 0.0


class NoImprovement(Termination):
    """Stop when the best fitness has not improved for ``n_generations`` generations."""

    def __init__(self, n_generations: int) -> None:
        if n_generations < 1:
            raise ValueError(f"n_generations must be >= 1, got {n_generations}")
        self.n_generations = int(n_generations)

    def _progress(self, state: Any) -> float:
        hist = list(state.best_fitness_history)
        if not hist:
            return 0.0
        best = max(hist)
        first_best = hist.index(best)
        return (len(hist) - 1 - first_best) / self.n_generations


class AnyOf(Termination):
    """Stop when any criterion stops; progress is the largest."""

    def __init__(self, *criteria: Termination) -> None:
        if not criteria:
            raise ValueError("AnyOf needs at least one criterion")
        self.criteria = criteria

    def _progress(self, state: Any) -> float:
        return max(c.progress(state) for c in self.criteria)


class AllOf(Termination):
    """Stop when every criterion stops; progress is the smallest."""

    def __init__(self, *criteria: Termination) -> None:
        if not criteria:
            raise ValueError("AllOf needs at least one criterion")
        self.criteria = criteria

    def _progress(self, state: Any) -> float:
        return min(c.progress(state) for c in self.criteria)
