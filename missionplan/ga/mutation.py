"""Mutations that keep a path continuous: change, add, delete.

The path is rewritten left to right; point ``i`` mutates with chance GER, the
kind drawn by the configured weights. Neighbours are judged against the path
as already rewritten on the left (``prev``) and the original on the right (``next``):

* change: replace ``path[i]`` by a node adjacent to both ``prev`` and ``next``
  (to the one that exists at an end); kept when there is none;
* add: after ``path[i]``, insert a node adjacent to both ``path[i]`` and
  ``next`` (any neighbour at the end); when there is none, a detour
  ``x, path[i]`` through a neighbour ``x``;
* delete: drop ``path[i]`` when ``prev`` and ``next`` are equal or neighbours
  (always at an end), never emptying the path.

Which node change and add take is left open by the paper; decided here
(DESIGN.md leaves it open, the paper's Fig. of the operators only requires the
path to stay continuous). While the path being mutated covers less than the
target, both aim at the faces it leaves uncovered (its view counts are kept up
to date as it is rewritten):

* change takes the common neighbour with the largest positive net gain
  (uncovered area it sees minus the area only the replaced node saw), else a
  random one as above;
* add makes a short excursion ``path[i], r1, .., x, .., r1, path[i]`` to the
  node ``x`` within ``hops`` graph hops that sees the largest still-uncovered
  area, along a fewest-hop route (ties: first in breadth-first order); when
  no node within reach sees anything new, the plain add above.

Why: on the built-in bridge a random 1-m insertion almost never reaches an
uncovered face (they sit under the deck between girders, at pier columns and
abutment walls, metres from the path), and (with the earlier multi-switch
crossover) every evolved child first lost coverage in the crossover; random
change/add never won that back, and the run stalled at 0.86 coverage. With
the one-point crossover a child still loses coverage where its two halves
miss parts of the structure, and the directed add wins it back. The excursion is still a continuous-path add, and at or
above the target both operators are the paper's random ones, so the length
minimisation (Eq. 1 above target) is not pushed by coverage greed. The spur
of an excursion is later shortened by delete wherever it is not needed.

Paths never grow beyond ``cap`` nodes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .._kernels import ga as _k
from ..problem import CoverageProblem

__all__ = ["Mutation", "ChangeAddDeleteMutation", "mutate_path"]

Backend = Literal["numba", "numpy"]


def mutate_path(
    problem: CoverageProblem, path: NDArray[np.integer], u: NDArray[np.float64], ger: float,
    c_change: float, c_add: float, cap: int, hops: int = 2,
) -> NDArray[np.int32]:
    """Mutate one path (the pure reference operation).

    Parameters
    ----------
    path : (k,) int
        Continuous path, k >= 1.
    u : (k, 3) float64
        Per point: ``u[i, 0] < ger`` mutates it; ``u[i, 1]`` picks the kind
        (change below ``c_change``, add below ``c_add``, delete above);
        ``u[i, 2]`` picks among the candidate nodes (ascending id order).
    ger, c_change, c_add : float
    cap : int
        Maximum length.
    hops : int
        Reach of the directed add (graph hops; 0 = plain adds only).

    Returns
    -------
    (k',) int32
    """
    return _k.mutate_one_ref(np.asarray(path, np.int32), np.asarray(u, np.float64), float(ger),
                             float(c_change), float(c_add), int(cap), problem.nbr_indptr, problem.nbr_indices,
                             *_coverage_args(problem), int(hops))


def _coverage_args(problem: CoverageProblem) -> tuple:
    """Visibility arrays and the target area (m2) the directed mutations read."""
    return (problem.vis_indptr, problem.vis_faces, problem.face_area_m2, problem.face_weight,
            float(problem.coverage_target) * float(problem.total_area_m2))


class Mutation(ABC):
    """Base class: ``mutation(problem, X, lens, rng) -> (Y, lens_y)`` of the same width."""

    def __call__(self, problem: CoverageProblem, X: NDArray[np.int32], lens: NDArray[np.int32],
                 rng: np.random.Generator) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        """Mutate every row.

        Parameters
        ----------
        X : (m, w) int32, padded population
        lens : (m,) int32, each in [1, w]

        Returns
        -------
        Y : (m, w) int32
        lens_y : (m,) int32
        """
        X = np.ascontiguousarray(X, np.int32)
        lens = np.ascontiguousarray(lens, np.int32)
        if X.ndim != 2 or lens.shape != (X.shape[0],):
            raise ValueError(f"X must be (m, w) and lens (m,), got {X.shape} and {lens.shape}")
        if lens.size and (lens.min() < 1 or lens.max() > X.shape[1]):
            raise ValueError("every path length must be in [1, row width]")
        return self._do(problem, X, lens, rng)

    @abstractmethod
    def _do(self, problem: CoverageProblem, X: NDArray[np.int32], lens: NDArray[np.int32],
            rng: np.random.Generator) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        """Return the mutated padded population."""


class ChangeAddDeleteMutation(Mutation):
    """The paper's three mutations (module docstring).

    Parameters
    ----------
    ger : float in [0, 1]
        Chance per point.
    weights : (3,) float
        Relative weights of change, add, delete (>= 0, positive sum).
    backend : {"numba", "numpy"}
    hops : int
        Reach of the directed add in graph hops (0 = the plain add only).
        Default 2 (about 2-3.5 m at a 1 m grid): one hop rarely sees new
        faces, three cost about twice the time of two per add for little more
        coverage per generation on the built-in bridge.
    """

    def __init__(self, ger: float, weights: tuple[float, float, float] = (1.0, 1.0, 1.0),
                 backend: Backend = "numba", hops: int = 2) -> None:
        w = np.asarray(weights, np.float64)
        if not 0.0 <= ger <= 1.0:
            raise ValueError(f"ger must be in [0, 1], got {ger}")
        if w.shape != (3,) or (w < 0).any() or w.sum() <= 0:
            raise ValueError(f"weights must be 3 numbers >= 0 with a positive sum, got {weights}")
        if backend not in ("numba", "numpy"):
            raise ValueError(f'backend must be "numba" or "numpy", got {backend!r}')
        if int(hops) != hops or hops < 0:
            raise ValueError(f"hops must be an integer >= 0, got {hops}")
        self.hops = int(hops)
        self.ger = float(ger)
        self.c_change = float(w[0] / w.sum())
        self.c_add = float((w[0] + w[1]) / w.sum())
        self.backend = backend

    def _do(self, problem: CoverageProblem, X: NDArray[np.int32], lens: NDArray[np.int32],
            rng: np.random.Generator) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        k = int(lens.max(initial=1))
        u = rng.random((X.shape[0], k, 3), dtype=np.float32)
        fn = _k.mutate_population if self.backend == "numba" else _k.mutate_population_ref
        return fn(X, lens, u, self.ger, self.c_change, self.c_add, X.shape[1],
                  problem.nbr_indptr, problem.nbr_indices, *_coverage_args(problem), self.hops)
