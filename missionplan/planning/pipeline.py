"""The one-call pipeline: site -> structure -> viewpoint space -> visibility -> path -> poses.

Application layer (with :mod:`missionplan.site` and :mod:`missionplan.cli`).
:func:`prepare` runs the geometry stages and returns the
:class:`~missionplan.visibility.problem.CoverageProblem` every optimiser solves;
:func:`check_report` summarises it; :func:`optimise` runs the chosen
optimiser and the greedy poses; :mod:`missionplan.planning.planfile` turns the result
into plan.json.
"""

from __future__ import annotations

import dataclasses
import logging
import resource
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from missionplan.visibility.camera import half_vertical_fov_deg
from missionplan.errors import ConfigError, InfeasiblePlanError
from missionplan.space.grid import ViewpointSpace, build_viewpoint_space
from missionplan.structure.model import LoadReport, load_structure
from missionplan.visibility.problem import CoverageProblem
from missionplan.site import SiteConfig
from missionplan.structure.structure import Structure
from missionplan.visibility.matrix import Visibility, compute_visibility

__all__ = ["Prepared", "StageClock", "prepare", "check_report", "default_takeoff_m", "absolute_target",
           "visibility_config", "prepare_structure_only",
           "warm_stage_kernels", "COMPILE_STAGE", "gimbal_limited", "refuse_unaffordable_grid"]

log = logging.getLogger(__name__)

Progress = Callable[[str, float], None]


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


@dataclass
class StageClock:
    """Wall time and peak resident memory after each stage."""

    seconds: dict[str, float] = field(default_factory=dict)
    peak_rss_mb: dict[str, float] = field(default_factory=dict)
    _t0: float = field(default_factory=time.perf_counter)

    def stage(self, name: str) -> "_Stage":
        return _Stage(self, name)

    @property
    def total_s(self) -> float:
        return float(sum(self.seconds.values()))


class _Stage:
    def __init__(self, clock: StageClock, name: str) -> None:
        self.clock, self.name = clock, name

    def __enter__(self) -> "_Stage":
        self.t = time.perf_counter()
        log.info("stage %s ...", self.name)
        return self

    def __exit__(self, *exc: object) -> None:
        dt = time.perf_counter() - self.t
        self.clock.seconds[self.name] = self.clock.seconds.get(self.name, 0.0) + dt
        self.clock.peak_rss_mb[self.name] = _peak_rss_mb()
        if exc[0] is None:
            log.info("stage %s done in %.2f s", self.name, dt)


@dataclass(frozen=True, eq=False)
class Prepared:
    """Everything the geometry stages produced for one site."""

    site: SiteConfig
    structure: Structure
    load_report: LoadReport
    space: ViewpointSpace
    visibility: Visibility
    problem: CoverageProblem
    takeoff_m: np.ndarray
    clock: StageClock
    #: the absolute target the site asks for, when the optimiser plans to less (see :func:`prepare`)
    requested_target: float | None = None
    #: why the plan is planned below the requested target (None: it is not)
    shortfall_reason: str | None = None


def default_takeoff_m(structure: Structure) -> np.ndarray:
    """The default takeoff point: on the ground 6 m before the structure's start, centred across it."""
    lo, hi = structure.target.bounds
    return np.array([lo[0] - 6.0, 0.5 * (lo[1] + hi[1]), structure.ground_z_m])


def absolute_target(site: SiteConfig, achievable: float) -> float:
    """The absolute covered share the optimiser must reach (relative targets scale the achievable share)."""
    if site.coverage.mode == "relative":
        return float(site.coverage.target * achievable)
    return float(site.coverage.target)


def visibility_config(site: SiteConfig):  # type: ignore[no-untyped-def]
    """The visibility settings with the camera's gimbal limits folded in."""
    vis = site.visibility
    names = {f.name for f in dataclasses.fields(vis)}
    if {"pitch_min_deg", "pitch_max_deg"} <= names:
        vis = dataclasses.replace(vis, pitch_min_deg=site.camera.pitch_min_deg, pitch_max_deg=site.camera.pitch_max_deg)
    return vis


#: The progress stage of :func:`warm_stage_kernels` (only seen on a cold numba cache).
COMPILE_STAGE = "compiling numba kernels"


def warm_stage_kernels(stages: list[str], progress: Progress | None = None) -> None:
    """Compile (first run after install) or load the numba kernels of ``stages`` before they run.

    On a warm cache this only loads them (milliseconds) and reports nothing. On a cold one it
    logs the first-run notice and reports ``progress(COMPILE_STAGE, fraction)``, so that
    the first run shows what it is doing instead of seeming to hang.
    """
    from missionplan._kernels.compile import warm_kernels

    def tick(_label: str, fraction: float) -> None:
        if progress is not None:
            progress(COMPILE_STAGE, fraction)

    report = warm_kernels(stages, progress=tick, notice=log.info)
    if report.cold:
        log.info("compiled %d numba kernels in %.1f s (cached for later runs)", len(report.compiled), report.seconds)


def _start(progress: Progress | None, stage: str) -> None:
    if progress is not None:
        progress(stage, 0.0)


def prepare(site: SiteConfig, progress: Progress | None = None, *, refuse_unreachable: bool = False) -> Prepared:
    """Run loading, viewpoint space and visibility for ``site``.

    Parameters
    ----------
    site : SiteConfig
        The validated job.
    progress : callable(stage, fraction), optional
        Called as long stages advance.
    refuse_unreachable : bool
        Raise :class:`InfeasiblePlanError` when the coverage target exceeds the
        achievable share (``plan`` does, before optimising; ``check`` only reports).
        When the camera's gimbal pitch range is what limits the achievable share
        (a range narrower than [-90, 90]), the problem is set to the achievable
        share instead and :attr:`Prepared.shortfall_reason` says so: the plan is
        then written as incomplete (exit 3), which is what a gimbal that cannot
        look up at a deck gives.
    """
    clock = StageClock()
    warm_stage_kernels(["grid", "visibility", "safety"]
                       + (["visibility-exact"] if site.visibility.backend == "exact" else []), progress)
    # a line as the load and the grid start, before their first step (reading a big mesh file is one long call)
    _start(progress, "load")
    with clock.stage("load"):
        structure, load_report = load_structure(site.model, site.obstacles, site.focus_zones, site.base_dir,
                                                progress=progress)
    if progress is not None:
        progress("load", 1.0)
    if site.more_takeoffs and not site.takeoff.position_m:
        raise ConfigError("takeoff[0].position_m: with several launch points each needs its position [x, y, z] in "
                          "metres (the default takeoff is for a single [takeoff] only)")
    takeoff = np.asarray(site.takeoff.position_m, float) if site.takeoff.position_m else default_takeoff_m(structure)
    _start(progress, "grid.forecast")
    with clock.stage("grid"):
        refuse_unaffordable_grid(site, structure)       # 6.5 s at 735k faces
        if progress is not None:
            progress("grid.forecast", 1.0)
        _start(progress, "grid.clearance")
        space = build_viewpoint_space(
            structure, site.grid, site.no_fly_zones, takeoff, site.visibility.visible_distance_m, progress=progress,
            more_takeoffs_m=[np.asarray(t.position_m, float) for t in site.more_takeoffs],
        )
    with clock.stage("visibility"):
        vis = compute_visibility(
            structure, space, visibility_config(site), site.no_fly_zones, progress=progress,
            fov_half_vertical_deg=half_vertical_fov_deg(site.camera),
            reorient_back_faces=site.model.orient_normals == "viewpoints",
        )
    if vis.reoriented_faces.size:
        # the matrix already holds these faces' back views: flip them so that normals agree with it
        structure = structure.with_flipped_faces(vis.reoriented_faces)
    achievable = float(vis.achievable_coverage)
    target = absolute_target(site, achievable)
    requested, shortfall = None, None
    if refuse_unreachable and target > achievable + 1e-12 and gimbal_limited(site.camera):
        # the gimbal's range is the user's hardware, not a typo: plan what it can photograph and
        # say what it cannot (an incomplete plan, exit 3) rather than refusing the site
        cam = site.camera
        requested, shortfall = target, (
            f"the gimbal pitch range [{cam.pitch_min_deg:g}, {cam.pitch_max_deg:g}] deg (camera.pitch_min_deg / "
            f"camera.pitch_max_deg) lets the camera see at most {achievable * 100:.2f} % of the target area; "
            f"the plan covers what it can")
        log.warning("%s", shortfall)
        target = achievable
    elif refuse_unreachable and target > achievable + 1e-12:
        raise InfeasiblePlanError(
            f"coverage.target = {site.coverage.target:.4f} cannot be reached: at most {achievable:.4f} of the "
            f"target area ({achievable * 100:.2f}%) is visible from the free viewpoints. Lower coverage.target, "
            f"use coverage.mode = \"relative\" (a share of what can be seen), or see `missionplan check` for why "
            f"faces are unreachable."
        )
    problem = CoverageProblem(
        points_m=space.points_m,
        nbr_indptr=space.indptr,
        nbr_indices=space.indices,
        vis_indptr=vis.indptr,
        vis_faces=vis.faces,
        face_area_m2=structure.face_area_m2,
        face_weight=structure.face_weight,
        face_centroid_m=structure.face_centroid_m,
        face_normal=structure.face_normal,
        takeoff_node=int(space.takeoff_node),
        coverage_target=min(max(target, 1e-9), 1.0),
        segment_edges_m=structure.segment_edges_m,
        top_z_m=structure.top_z_m,
    )
    return Prepared(site, structure, load_report, space, vis, problem, takeoff, clock, requested, shortfall)


def refuse_unaffordable_grid(site: SiteConfig, structure: Structure) -> None:
    """Refuse, before the viewpoint grid is allocated, a grid that the run could not carry.

    Two estimates, each against its stage's budget: the grid's own working memory
    (:func:`missionplan.space.grid.refuse_oversized_grid`, ``grid.memory_budget_mb``) and the
    visibility matrix its viewpoints would need, forecast from a sample of the lattice
    (:func:`missionplan.visibility.forecast.refuse_unaffordable_visibility`,
    ``visibility.memory_budget_mb``), so that a grid too fine for the visibility stage is
    refused before the grid stage has spent its memory and time.

    Raises
    ------
    GridError
        The grid alone is too big (points or memory).
    ConfigError
        The visibility matrix of this grid would not fit (the stage's message, as a forecast).
    """
    from missionplan.space.grid import grid_lattice, refuse_oversized_grid, sample_free_points
    from missionplan.visibility.forecast import refuse_unaffordable_visibility

    vd = site.visibility.visible_distance_m
    lat = grid_lattice(structure, site.grid, vd)
    refuse_oversized_grid(lat, site.grid)
    if lat.n_alloc == 0:
        return                          # the grid build says why (no layer above the minimum height)

    def sample() -> tuple[np.ndarray, float, int]:
        s = sample_free_points(structure, site.grid, site.no_fly_zones, vd)
        return s.points_m, s.n_free_estimate, s.n_sampled

    low = lat.origin_m + np.array([0.0, 0.0, lat.k_first * lat.interval_m])
    refuse_unaffordable_visibility(structure, visibility_config(site), n_lattice_points=lat.n_alloc,
                                   interval_m=lat.interval_m, sample=sample, box_m=(low, lat.top_m),
                                   fov_half_vertical_deg=half_vertical_fov_deg(site.camera))


def gimbal_limited(camera) -> bool:  # type: ignore[no-untyped-def]
    """True when the camera's gimbal pitch range is narrower than [-90, 90] deg."""
    return bool(camera.pitch_min_deg > -90.0 or camera.pitch_max_deg < 90.0)


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x


def check_report(prep: Prepared) -> dict[str, Any]:
    """The `missionplan check` figures, as plain values (printed as a table and written as JSON)."""
    s, sp, v = prep.structure, prep.space, prep.visibility
    total = s.total_area_m2
    by_reason = {k: float(a) for k, a in v.unreachable_area_m2_by_reason.items()}
    never = float(s.face_area_m2[v.view_count == 0].sum())
    achievable = float(v.achievable_coverage)
    target = absolute_target(prep.site, achievable)
    return {
        "site_name": prep.site.name,
        "faces": s.n_faces,
        "area_m2": total,
        "obstacle_faces": int(len(s.obstacles.faces)) if s.obstacles is not None else 0,
        "grid_points": int(sp.stats.n_grid),
        "free_viewpoints": int(sp.points_m.shape[0]),
        "edges": int(sp.indices.shape[0] // 2),
        "visible_pairs": int(v.faces.shape[0]),
        "achievable_coverage": achievable,
        "coverage_target": prep.site.coverage.target,
        "coverage_mode": prep.site.coverage.mode,
        "coverage_target_absolute": target,
        "target_reachable": bool(target <= achievable + 1e-12),
        "never_visible_area_m2": never,
        "never_visible_faces": int((v.view_count == 0).sum()),
        "unreachable_area_m2_by_reason": by_reason,
        "grid_stats": _plain(sp.stats.to_dict()),
        "visibility_stats": _plain(dict(v.stats)),
        "visibility_backend": v.backend,
        "back_side_faces": int(v.back_side_faces.size),
        "back_side_area_m2": float(v.back_side_area_m2),
        "achievable_if_reoriented": float(v.achievable_if_reoriented),
        "reoriented_faces": int(v.reoriented_faces.size),
        "reoriented_area_m2": float(v.reoriented_area_m2),
        "orient_normals": prep.site.model.orient_normals,
        "load": dataclasses.asdict(prep.load_report) if dataclasses.is_dataclass(prep.load_report) else dict(prep.load_report),
        "takeoff_m": [float(x) for x in prep.takeoff_m],
        "seconds": dict(prep.clock.seconds),
        "peak_rss_mb": dict(prep.clock.peak_rss_mb),
    }


def prepare_structure_only(site: SiteConfig) -> Structure:
    """Load the site's structure alone (for validating missions against it)."""
    structure, _ = load_structure(site.model, site.obstacles, site.focus_zones, site.base_dir)
    return structure
