"""The visibility stage's memory, forecast before the viewpoint grid is built.

:func:`missionplan.visibility.matrix.compute_visibility` estimates its matrix from a
sample of the free viewpoints and refuses a site that would not fit in
``visibility.memory_budget_mb`` before it builds the matrix. By then the grid
stage has run, and a fine grid costs the most there: at ``grid.interval_m = 0.1``
the built-in bridge's grid peaked at 7.2 GB and took 100 s before the visibility
stage said it would need 17 GB.

The same estimate can be made before the grid exists: the visible sight lines
grow with the number of free viewpoints, and the grid's own rules decide a sample
of its lattice (:func:`missionplan.space.grid.sample_free_points`) without
allocating it. :func:`refuse_unaffordable_visibility` forecasts the matrix from
that sample (rules 1 and 2 counted for every sampled point, occlusion cast for up
to :data:`FORECAST_RAYS` of their sight lines) and refuses, with the same budget
and message as the stage itself. A site whose matrix cannot reach the budget even
if every face were seen from every lattice point within the visible distance
(:func:`sight_lines_upper_bound`) is not sampled at all.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from missionplan.errors import ConfigError
from missionplan.structure.structure import Structure
from missionplan.visibility.matrix import (
    _MIN_CHUNK_PAIRS,
    _WORK_BYTES_PER_PAIR,
    RuleParams,
    VisibilityConfig,
    _Budget,
    _Candidates,
    _ExactCaster,
    memory_budget_bytes,
)

__all__ = ["FORECAST_RAYS", "sight_lines_upper_bound", "forecast_sight_lines", "refuse_unaffordable_visibility"]

#: most sight lines cast for the occlusion share of the forecast
FORECAST_RAYS = 100_000


def sight_lines_upper_bound(n_faces: int, n_points: int, interval_m: float, visible_distance_m: float) -> float:
    """Most visible pairs a lattice of ``n_points`` at ``interval_m`` can give ``n_faces`` faces.

    A face is seen only from lattice points within the visible distance of its centroid;
    each such point's cell (a cube of edge ``interval_m`` about it) lies inside the ball of
    radius ``visible_distance_m + interval_m * sqrt(3) / 2``, so there are at most that
    ball's volume over the cell's of them (and never more than ``n_points``).
    """
    h = float(interval_m)
    ball = 4.0 / 3.0 * math.pi * (float(visible_distance_m) + h * math.sqrt(3.0) / 2.0) ** 3 / h ** 3
    return float(n_faces) * min(float(n_points), ball)


def _caster_of(structure: Structure, lo_m: np.ndarray, hi_m: np.ndarray, distance_m: float) -> _ExactCaster:
    """The exact caster the stage builds (same bounds rule and cell size as compute_visibility)."""
    tris = np.ascontiguousarray(structure.all_triangles_m, np.float64)
    centroids = np.asarray(structure.face_centroid_m, np.float64)
    lo = np.minimum(lo_m, centroids.min(axis=0)) if centroids.size else lo_m
    hi = np.maximum(hi_m, centroids.max(axis=0)) if centroids.size else hi_m
    pad = 0.01 * max(float(np.max(hi - lo)), 1.0)
    area = np.asarray(structure.face_area_m2, np.float64)
    mean_area = float(area.mean()) if area.size else distance_m * distance_m
    cell = min(max(math.sqrt(8.0 * mean_area), distance_m / 8.0), distance_m)
    return _ExactCaster(tris, np.stack([lo - pad, hi + pad]), cell)


def forecast_sight_lines(structure: Structure, sample_points_m: np.ndarray, n_points: float, cfg: VisibilityConfig,
                         *, fov_half_vertical_deg: float = 0.0, caster: _ExactCaster | None = None) -> float:
    """Visible sight lines of ``n_points`` free viewpoints, forecast from a sample of them.

    Parameters
    ----------
    structure : Structure
    sample_points_m : (m, 3) float64
        Free viewpoints spread evenly over the grid, local frame, metres.
    n_points : float
        Free viewpoints the whole grid is expected to have.
    cfg : VisibilityConfig
        The visibility settings (gimbal limits folded in, as the stage gets them).
    fov_half_vertical_deg : float
        As for :func:`~missionplan.visibility.matrix.compute_visibility`.
    caster : optional
        The exact ray caster (built from the sample's bounds when not given).

    Returns
    -------
    float
        The mean candidate count (rules 1, 2 and the pitch filter) of the sample, times the
        share of a subsample's candidates that no face blocks (rule 3), times ``n_points``.
    """
    pts = np.ascontiguousarray(sample_points_m, np.float64).reshape(-1, 3)
    if pts.shape[0] == 0 or n_points <= 0 or len(structure.face_centroid_m) == 0:
        return 0.0
    rules = RuleParams.from_config(cfg, fov_half_vertical_deg, bool(structure.double_sided))
    centroids = np.ascontiguousarray(structure.face_centroid_m, np.float64)
    normals = np.ascontiguousarray(structure.face_normal, np.float64)
    cand = _Candidates(centroids, normals, rules)
    counts = cand.counts(pts)
    if counts.sum() == 0:
        return 0.0
    step = max(1, int(math.ceil(counts.sum() / FORECAST_RAYS)))
    rows = np.arange(0, pts.shape[0], step)
    lp, lf = cand.rows(pts[rows])
    if caster is None:
        caster = _caster_of(structure, pts.min(axis=0), pts.max(axis=0), rules.distance_m)
    open_share = 1.0 - float(caster.blocked(pts[rows], centroids, normals, lp, lf).mean()) if lf.size else 1.0
    return float(counts.mean()) * open_share * float(n_points)


def refuse_unaffordable_visibility(structure: Structure, cfg: VisibilityConfig, *, n_lattice_points: int,
                                   interval_m: float, sample: Callable[[], tuple[np.ndarray, float, int]],
                                   box_m: tuple[np.ndarray, np.ndarray], fov_half_vertical_deg: float = 0.0) -> None:
    """Refuse, before the grid is built, a site whose visibility matrix would not fit in its budget.

    Parameters
    ----------
    structure : Structure
    cfg : VisibilityConfig
        The visibility settings (gimbal limits folded in).
    n_lattice_points : int
        Lattice points the grid allocates (an upper bound of its free viewpoints).
    interval_m : float
        The grid's spacing, metres.
    sample : callable
        ``sample() -> (free sample points (m, 3), expected free viewpoints, points tested)``;
        called only when :func:`sight_lines_upper_bound` does not already show the site fits.
    box_m : ((3,), (3,)) float64
        The grid's box, metres (sizes the ray caster as the stage will).
    fov_half_vertical_deg : float

    Raises
    ------
    ConfigError
        The forecast matrix and the stage's ray-casting structures exceed
        ``visibility.memory_budget_mb``: the stage's own message, marked as a forecast.
    """
    f = len(structure.face_centroid_m)
    budget_bytes = memory_budget_bytes(cfg)
    work = 4 * _MIN_CHUNK_PAIRS * _WORK_BYTES_PER_PAIR
    bound = sight_lines_upper_bound(f, n_lattice_points, interval_m, cfg.visible_distance_m)
    if _Budget(budget=budget_bytes, fixed=200 * (n_lattice_points + f), auto=cfg.memory_budget_mb == 0).need(
            bound, work) <= budget_bytes:
        return
    points, n_free, n_tested = sample()
    caster = _caster_of(structure, np.asarray(box_m[0], float), np.asarray(box_m[1], float), cfg.visible_distance_m)
    lines = forecast_sight_lines(structure, points, n_free, cfg, fov_half_vertical_deg=fov_half_vertical_deg,
                                 caster=caster)
    budget = _Budget(budget=budget_bytes, fixed=int(caster.nbytes + 200 * (n_free + f)), auto=cfg.memory_budget_mb == 0)
    try:
        budget.refuse(lines, work, "a forecast of")
    except ConfigError as exc:
        raise ConfigError(f"{exc} (forecast at grid.interval_m = {interval_m:g} m from {n_tested:,} sampled grid "
                          f"points, {n_free:,.0f} viewpoints expected, before the grid is built)") from None
