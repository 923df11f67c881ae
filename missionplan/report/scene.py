"""Read an output folder (``plan.json`` + ``scene.npz``, see docs/outputs.md) for the report.

:func:`load_output` checks the folder against the contract and returns a frozen
:class:`OutputFolder` of read-only arrays; the pure functions below derive what
the pictures show (distance along the path, coverage along the path, each
viewpoint's own and exclusive coverage, the estimated flight time). Nothing
here draws; :mod:`missionplan.report.plots` and :mod:`missionplan.report.html` do.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from missionplan.arrays import readonly
from missionplan.errors import PlanFileError
from missionplan.planning.planfile import FORMAT as PLAN_FORMAT
from missionplan.planning.planfile import FORMAT_VERSION as PLAN_FORMAT_VERSION

__all__ = [
    "OutputFolder",
    "SortieLegs",
    "FlightTime",
    "load_output",
    "path_distance_m",
    "cumulative_coverage",
    "viewpoint_coverage",
    "estimated_flight_time",
    "PLAN_FORMAT",
    "PLAN_FORMAT_VERSION",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class SortieLegs:
    """One sortie of a plan as the report draws it (local frame, metres).

    Attributes
    ----------
    index : int
        1-based sortie number.
    path_start, path_end : int
        Inclusive range of ``OutputFolder.path_m`` the sortie inspects.
    outbound_m, return_m : (k, 3) float64
        Transits from the takeoff point to ``path_m[path_start]`` and from
        ``path_m[path_end]`` back.
    time_s, battery_share : float
        Estimated flight time and its share of one battery (NaN when absent).
    items, photos : int
        Mission items and photos (-1 when absent).
    length_m : float
        Flown length, transits included.
    """

    index: int
    path_start: int
    path_end: int
    outbound_m: NDArray[np.float64]
    return_m: NDArray[np.float64]
    time_s: float
    battery_share: float
    items: int
    photos: int
    length_m: float


@dataclass(frozen=True, eq=False)
class OutputFolder:
    """One planner output folder, checked and as read-only arrays (local frame, metres, z up).

    Attributes
    ----------
    out_dir : Path
        The folder read.
    plan : dict
        ``plan.json`` as parsed (treat as read-only).
    target_vertices_m : (v, 3) float64
    target_faces : (f, 3) int32
    obstacle_vertices_m : (u, 3) float64
        Obstacles, ground included; may be empty.
    obstacle_faces : (g, 3) int32
    face_weight : (f,) int32
        Distinct path points required per face (2 in focused zones).
    face_area_m2 : (f,) float64
    view_count : (f,) int64
        Distinct path points that see each face.
    pose_count : (f,) int64
        Poses that see each face.
    never_visible : (k,) int64
        Faces no free grid point sees.
    path_m : (n, 3) float64
        Inspection path points in order.
    sorties : tuple of SortieLegs
        The flights, in order (their shares of the path and their transits).
    takeoff_m : (3,) float64
    pose_path_index : (p,) int64
        Index into ``path_m`` of each pose (poses ordered along the path).
    pose_position_m : (p, 3) float64
    pose_direction : (p, 3) float64
        Unit camera direction, local frame.
    pose_pitch_deg : (p,) float64
        Gimbal pitch, + up.
    pose_yaw_north_deg : (p,) float64
        Compass yaw, clockwise from north.
    pose_yaw_local_deg : (p,) float64
        atan2(dy, dx) in the local frame.
    pose_face_indptr : (p + 1,) int64
        CSR row pointers: faces seen by pose ``q`` are
        ``pose_face_indices[pose_face_indptr[q]:pose_face_indptr[q + 1]]``.
    pose_face_indices : (nnz,) int64
    """

    out_dir: Path
    plan: dict[str, Any]
    target_vertices_m: NDArray[np.float64]
    target_faces: NDArray[np.int32]
    obstacle_vertices_m: NDArray[np.float64]
    obstacle_faces: NDArray[np.int32]
    face_weight: NDArray[np.int32]
    face_area_m2: NDArray[np.float64]
    view_count: NDArray[np.int64]
    pose_count: NDArray[np.int64]
    never_visible: NDArray[np.int64]
    path_m: NDArray[np.float64]
    sorties: tuple[SortieLegs, ...]
    takeoff_m: NDArray[np.float64]
    pose_path_index: NDArray[np.int64]
    pose_position_m: NDArray[np.float64]
    pose_direction: NDArray[np.float64]
    pose_pitch_deg: NDArray[np.float64]
    pose_yaw_north_deg: NDArray[np.float64]
    pose_yaw_local_deg: NDArray[np.float64]
    pose_face_indptr: NDArray[np.int64]
    pose_face_indices: NDArray[np.int64]

    @property
    def n_faces(self) -> int:
        """Number of target faces."""
        return int(len(self.target_faces))

    @property
    def n_poses(self) -> int:
        """Number of camera poses."""
        return int(len(self.pose_path_index))

    @property
    def site_name(self) -> str:
        """The site's human-readable name (``plan.json`` ``site_name``)."""
        return str(self.plan.get("site_name") or "unnamed site")

    def history(self) -> dict[str, NDArray[np.float64]]:
        """Optimiser history as float64 arrays (``None`` entries become NaN); empty arrays when absent."""
        return history_arrays(self.plan.get("history") or {})


def history_arrays(history: dict[str, Any]) -> dict[str, NDArray[np.float64]]:
    """Turn a ``plan.json`` ``history`` table into equal-length float64 arrays.

    Parameters
    ----------
    history : dict
        ``{"generation": [...], "best_length_m": [...], "best_coverage": [...], "best_fitness": [...]}``;
        missing keys give NaN columns, ``None`` entries give NaN.

    Returns
    -------
    dict of str to (g,) float64
        The same keys; all of the length of ``generation``. ``generation`` defaults
        to ``0..g-1`` when only the other columns are present.

    Raises
    ------
    PlanFileError
        When the columns have different lengths.
    """
    keys = ("generation", "best_length_m", "best_coverage", "best_fitness")
    cols = {k: _float_array(history.get(k), f"history.{k}") for k in keys if history.get(k) is not None}
    lengths = {len(v) for v in cols.values()}
    if len(lengths) > 1:
        raise PlanFileError(
            f"plan.json history columns have different lengths {sorted(lengths)}; "
            "every column must have one entry per generation"
        )
    g = lengths.pop() if lengths else 0
    if "generation" not in cols:
        cols["generation"] = np.arange(g, dtype=np.float64)
    for k in keys:
        cols.setdefault(k, np.full(g, np.nan))
    return cols


def _float_array(values: Any, name: str) -> NDArray[np.float64]:
    try:
        return np.asarray([math.nan if v is None else float(v) for v in values], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PlanFileError(f"plan.json {name} must be a list of numbers: {exc}") from exc


def load_output(out_dir: Path | str) -> OutputFolder:
    """Read a planner output folder through :func:`missionplan.planning.load_plan` (the one reader).

    Parameters
    ----------
    out_dir : Path or str
        Folder written by ``missionplan plan ... --out DIR``.

    Returns
    -------
    OutputFolder
        Read-only arrays of the scene, path, sorties, poses and per-face counts.

    Raises
    ------
    PlanFileError
        A file is missing or unreadable, ``plan.json`` is of another format version or
        misses parts, or scene.npz is not the plan's.
    """
    from missionplan.planning.outputs import load_plan

    out = Path(out_dir)
    result = load_plan(out)
    sc, fc, ps = result.scene, result.faces, result.poses
    sorties = tuple(SortieLegs(index=so.index, path_start=so.path_start, path_end=so.path_end,
                               outbound_m=so.outbound_m, return_m=so.return_m, time_s=so.time_s,
                               battery_share=so.battery_share, items=so.items, photos=so.photos,
                               length_m=so.lengths.total) for so in result.sorties)
    return OutputFolder(
        out_dir=out,
        plan=result.to_dict(),
        target_vertices_m=sc.target_vertices_m,
        target_faces=sc.target_faces,
        obstacle_vertices_m=sc.obstacle_vertices_m,
        obstacle_faces=sc.obstacle_faces,
        face_weight=sc.face_weight,
        face_area_m2=fc.area_m2,
        view_count=readonly(fc.view_count.astype(np.int64)),
        pose_count=readonly(fc.pose_count.astype(np.int64)),
        never_visible=readonly(fc.never_visible.astype(np.int64)),
        path_m=result.path_m,
        sorties=sorties,
        takeoff_m=result.takeoff_m,
        pose_path_index=readonly(ps.path_index.astype(np.int64)),
        pose_position_m=ps.position_m,
        pose_direction=ps.direction,
        pose_pitch_deg=ps.pitch_deg,
        pose_yaw_north_deg=ps.yaw_north_deg,
        pose_yaw_local_deg=ps.yaw_local_deg,
        pose_face_indptr=ps.faces_indptr,
        pose_face_indices=readonly(ps.faces.astype(np.int64)),
    )


def path_distance_m(points_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance flown from the first point to each point of a polyline.

    Parameters
    ----------
    points_m : (n, 3) float64
        Polyline vertices, metres.

    Returns
    -------
    (n,) float64
        Cumulative Euclidean length, metres; ``0`` at the first point; empty for empty input.
    """
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return np.zeros(0)
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def cumulative_coverage(folder: OutputFolder) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Coverage reached by the poses taken so far, against distance flown along the path (Fig. 11a).

    A face counts as covered once poses at ``face_weight[j]`` DISTINCT path points
    have seen it (Eq. 2 applied to the poses); coverage divides by the total target area.

    Returns
    -------
    distance_m : (p + 1,) float64
        Distance along the inspection path at the start (0) and at each pose, metres.
    coverage : (p + 1,) float64
        Covered share of the total target area after each pose, in [0, 1].
    """
    f = folder.n_faces
    total = float(folder.face_area_m2.sum())
    dist = path_distance_m(folder.path_m)
    seen_by = np.zeros(f, dtype=np.int64)  # distinct path points seen from so far
    last_point = np.full(f, -1, dtype=np.int64)
    covered = np.zeros(f, dtype=bool)
    area_cov = 0.0
    out_d = [0.0]
    out_c = [0.0]
    for q in range(folder.n_poses):
        k = int(folder.pose_path_index[q])
        js = folder.pose_face_indices[folder.pose_face_indptr[q] : folder.pose_face_indptr[q + 1]]
        js = js[last_point[js] != k]
        last_point[js] = k
        seen_by[js] += 1
        newly = js[(~covered[js]) & (seen_by[js] >= folder.face_weight[js])]
        covered[newly] = True
        area_cov += float(folder.face_area_m2[newly].sum())
        out_d.append(float(dist[k]) if len(dist) else 0.0)
        out_c.append(area_cov / total if total > 0 else 0.0)
    return np.asarray(out_d), np.asarray(out_c)


def viewpoint_coverage(
    folder: OutputFolder,
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Each photographing viewpoint's own and exclusive coverage (Fig. 11b).

    A viewpoint here is a path point with at least one pose; what it sees is the
    union of its poses' faces.

    Returns
    -------
    path_index : (m,) int64
        The viewpoints' indices into the path, in path order.
    own : (m,) float64
        Area its poses see / total target area, in [0, 1].
    exclusive : (m,) float64
        Area that only its poses (no other viewpoint's) see / total target area.
    """
    total = float(folder.face_area_m2.sum())
    if folder.n_poses == 0 or total <= 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)
    counts = np.diff(folder.pose_face_indptr)
    pose_of = np.repeat(np.arange(folder.n_poses), counts)
    vp_of_pose = folder.pose_path_index
    vps, vp_idx = np.unique(vp_of_pose, return_inverse=True)
    # distinct (viewpoint, face) pairs
    pairs = np.unique(np.stack([vp_idx[pose_of], folder.pose_face_indices], axis=1), axis=0)
    area = folder.face_area_m2[pairs[:, 1]]
    own = np.bincount(pairs[:, 0], weights=area, minlength=len(vps)) / total
    n_vp_per_face = np.bincount(pairs[:, 1], minlength=folder.n_faces)
    excl_mask = n_vp_per_face[pairs[:, 1]] == 1
    exclusive = np.bincount(pairs[excl_mask, 0], weights=area[excl_mask], minlength=len(vps)) / total
    return vps.astype(np.int64), own, exclusive


@dataclass(frozen=True)
class FlightTime:
    """Estimated mission flight time and where it came from.

    Attributes
    ----------
    seconds : float or None
        Estimate, seconds; None when it cannot be estimated.
    source : str
        Human-readable provenance ("from plan.json summary", or the formula used).
    """

    seconds: float | None
    source: str


def estimated_flight_time(plan: dict[str, Any]) -> FlightTime:
    """Flight time: ``summary.estimated_flight_time_s`` if present, else computed from lengths and speeds.

    The fallback (``settings.mission`` of exporters' MissionConfig) is
    ``lengths_m.inspection / hover_speed_m_s + (outbound + return) / cruise_speed_m_s``
    (``lengths_m.total / cruise_speed_m_s`` when there is no ``hover_speed_m_s``), plus a
    hold per pose: ``hold_s`` when set, else ``0.5 + settle_s + 1`` s (the exporter's own
    sizing without the heading-change term, so a slight underestimate).
    """
    summary = plan.get("summary") or {}
    t = summary.get("estimated_flight_time_s")
    if _is_number(t) and math.isfinite(t):
        return FlightTime(float(t), "from plan.json summary.estimated_flight_time_s")
    mission = (plan.get("settings") or {}).get("mission") or {}
    cruise = mission.get("cruise_speed_m_s")
    hover = mission.get("hover_speed_m_s")
    lengths = plan.get("lengths_m") or {}
    total = lengths.get("total")
    if not (_is_number(cruise) and cruise > 0 and _is_number(total)):
        return FlightTime(None, "unknown: plan.json has no summary.estimated_flight_time_s and no "
                                "lengths_m.total with settings.mission.cruise_speed_m_s")
    parts = []
    insp = lengths.get("inspection")
    if _is_number(hover) and hover > 0 and _is_number(insp):
        seconds = float(insp) / float(hover) + (float(total) - float(insp)) / float(cruise)
        parts.append("inspection / hover_speed_m_s + transit / cruise_speed_m_s")
    else:
        seconds = float(total) / float(cruise)
        parts.append("lengths_m.total / cruise_speed_m_s")
    n_poses = len(plan.get("poses") or [])
    hold = mission.get("hold_s")
    settle = mission.get("settle_s")
    if _is_number(hold) and hold >= 0:
        seconds += n_poses * float(hold)
        parts.append(f"{n_poses} poses x hold_s")
    elif _is_number(settle) and settle >= 0:
        seconds += n_poses * (1.5 + float(settle))
        parts.append(f"{n_poses} poses x (1.5 s + settle_s), turns not counted")
    else:
        parts.append("no hold time in settings.mission")
    return FlightTime(seconds, "computed: " + " + ".join(parts))


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)
