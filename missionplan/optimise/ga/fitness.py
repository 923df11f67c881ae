"""Coverage (Eq. 2), path length and fitness (Eq. 1) of paths and populations.

* coverage: face ``j`` is covered when at least ``face_weight[j]`` DISTINCT
  path nodes see it (a node visited twice counts once); coverage = covered
  area / total target area.
* fitness = ``-alpha / coverage`` while coverage < target (coverage floored at
  1e-12 so an empty coverage gives a finite number), else ``-path_length_m``.

Two backends with identical results: ``"numba"`` (parallel over individuals,
each individual's sums sequential so results are independent of the thread
count) and ``"numpy"`` (the reference).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

from missionplan._kernels import ga as _k
from missionplan.visibility.problem import CoverageProblem

__all__ = ["Backend", "path_coverage", "fitness_value", "evaluate", "face_view_counts"]

Backend = Literal["numba", "numpy"]
_BACKENDS = {"numba": _k.evaluate_population, "numpy": _k.evaluate_population_ref}


def face_view_counts(problem: CoverageProblem, path: NDArray[np.integer]) -> NDArray[np.int64]:
    """Number of distinct nodes of ``path`` that see each face, (f,) int64."""
    nodes = np.unique(np.asarray(path, np.int64))
    if nodes.size == 0:
        return np.zeros(problem.n_faces, np.int64)
    faces = np.concatenate([problem.visible_faces(int(v)) for v in nodes])
    return np.bincount(faces, minlength=problem.n_faces).astype(np.int64)


def path_coverage(problem: CoverageProblem, path: NDArray[np.integer]) -> float:
    """Covered share of the total target area for one path (Eq. 2)."""
    if problem.total_area_m2 <= 0:
        return 0.0
    ok = face_view_counts(problem, path) >= problem.face_weight
    return float(problem.face_area_m2[ok].sum() / problem.total_area_m2)


def fitness_value(coverage: float, length_m: float, target: float, alpha: float) -> float:
    """Eq. 1: ``-alpha / coverage`` below ``target``, else ``-length_m``."""
    return -length_m if coverage >= target else -alpha / max(coverage, 1e-12)


def evaluate(
    problem: CoverageProblem,
    X: NDArray[np.int32],
    lens: NDArray[np.int32],
    alpha: float,
    backend: Backend = "numba",
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Coverage, length and fitness of every row of a padded population.

    Parameters
    ----------
    problem : CoverageProblem
    X : (m, w) int32
        Padded paths.
    lens : (m,) int32
        Used lengths, each >= 1.
    alpha : float
        Penalty constant of Eq. 1.
    backend : {"numba", "numpy"}

    Returns
    -------
    coverage : (m,) float64, share of total area
    length_m : (m,) float64, metres
    fitness : (m,) float64
    """
    if backend not in _BACKENDS:
        raise ValueError(f"backend must be one of {sorted(_BACKENDS)}, got {backend!r}")
    X = np.ascontiguousarray(X, np.int32)
    lens = np.ascontiguousarray(lens, np.int32)
    if X.ndim != 2 or lens.shape != (X.shape[0],):
        raise ValueError(f"X must be (m, w) and lens (m,), got {X.shape} and {lens.shape}")
    if lens.size and (lens.min() < 1 or lens.max() > X.shape[1]):
        raise ValueError("every path length must be in [1, row width]")
    return _BACKENDS[backend](
        X, lens, problem.points_m, problem.vis_indptr, problem.vis_faces, problem.face_area_m2,
        problem.face_weight, float(problem.total_area_m2), float(problem.coverage_target), float(alpha),
    )
