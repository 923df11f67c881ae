"""The typed, frozen result of a planning run: :class:`Plan` and its parts.

A :class:`Plan` is what :func:`missionplan.plan` returns and :func:`missionplan.load_plan`
reads back from an output folder. It holds the ordered inspection path, the
camera poses, the sorties with their transits, the coverage achieved, the
per-face counts, the geometry it was checked against (:class:`Scene`) and the
settings it was made with. Arrays are read-only NumPy arrays (local frame,
metres, z up; WGS84 degrees and AMSL metres where the name says so).

``plan.json`` (docs/outputs.md) is its serialisation: :meth:`Plan.to_dict` writes
it and :meth:`Plan.from_dict` reads it, so a plan saved and loaded again is the
same plan.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np
from numpy.typing import NDArray

from missionplan.arrays import readonly
from missionplan.errors import PlanFileError
from missionplan.planning.planfile import FORMAT, FORMAT_VERSION, clean_for_json

if TYPE_CHECKING:  # pragma: no cover
    from exporters import Mission
    from geo import LocalFrame

    from missionplan.site import SiteConfig

__all__ = ["Plan", "PlanPoses", "PlanSortie", "Lengths", "CoverageResult", "FaceCounts", "Scene", "PlanSummary",
           "FORMAT", "FORMAT_VERSION", "SCENE_KEYS"]

SCENE_KEYS = ("target_vertices_m", "target_faces", "obstacle_vertices_m", "obstacle_faces", "face_weight")


def _arr(x: Any, dtype: Any, shape_tail: tuple[int, ...] = (), name: str = "") -> NDArray[Any]:
    try:
        a = np.asarray(x if x is not None else [], dtype=dtype)
    except (TypeError, ValueError):
        raise PlanFileError(f"plan.json {name} is not a numeric array") from None
    if shape_tail:
        a = a.reshape((-1, *shape_tail)) if a.size or a.ndim > 1 else np.zeros((0, *shape_tail), dtype)
    return readonly(a)


def _f(x: Any, default: float = math.nan) -> float:
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) and x is not None else default


def _frozen_map(d: Mapping[str, Any] | None) -> Mapping[str, Any]:
    return MappingProxyType(dict(d or {}))


@dataclass(frozen=True, eq=False)
class Scene:
    """The geometry a plan was checked against (the ``scene.npz`` of an output folder).

    Attributes
    ----------
    target_vertices_m : (v, 3) float64
    target_faces : (f, 3) int32
    obstacle_vertices_m : (u, 3) float64
        Obstacles, the ground included; may be empty.
    obstacle_faces : (g, 3) int32
    face_weight : (f,) int32
        Distinct viewpoints each target face needs (2 in focus zones).
    """

    target_vertices_m: NDArray[np.float64]
    target_faces: NDArray[np.int32]
    obstacle_vertices_m: NDArray[np.float64]
    obstacle_faces: NDArray[np.int32]
    face_weight: NDArray[np.int32]

    def __post_init__(self) -> None:
        for name, dt, tail in (("target_vertices_m", np.float64, (3,)), ("target_faces", np.int32, (3,)),
                               ("obstacle_vertices_m", np.float64, (3,)), ("obstacle_faces", np.int32, (3,)),
                               ("face_weight", np.int32, ())):
            object.__setattr__(self, name, _arr(getattr(self, name), dt, tail, name))

    def arrays(self) -> dict[str, NDArray[Any]]:
        """The arrays by their ``scene.npz`` names."""
        return {k: getattr(self, k) for k in SCENE_KEYS}

    def digest(self) -> str:
        """SHA-256 of the arrays (names, dtypes, shapes, bytes), as ``plan.json`` records it."""
        h = hashlib.sha256()
        for k, a in self.arrays().items():
            a = np.ascontiguousarray(a)
            h.update(f"{k}:{a.dtype.str}:{a.shape};".encode())
            h.update(a.tobytes())
        return h.hexdigest()

    @classmethod
    def read(cls, path: Path | str) -> "Scene":
        """Read ``scene.npz``.

        Raises
        ------
        PlanFileError
            Missing, unreadable, or lacking one of the arrays.
        """
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                missing = [k for k in SCENE_KEYS if k not in z.files]
                if missing:
                    raise PlanFileError(f"{p} lacks the arrays {missing} (docs/outputs.md lists them)")
                return cls(**{k: np.array(z[k]) for k in SCENE_KEYS})
        except PlanFileError:
            raise
        except Exception as exc:  # zipfile / numpy format errors have no common base class
            raise PlanFileError(f"{p} is missing or not a readable .npz ({exc}); re-run `missionplan plan`") from None

    def structure(self):  # type: ignore[no-untyped-def]
        """The scene as a :class:`missionplan.structure.Structure` (for safety checks)."""
        import trimesh

        from missionplan.structure.structure import Structure

        target = trimesh.Trimesh(vertices=self.target_vertices_m, faces=self.target_faces, process=False)
        obst = (trimesh.Trimesh(vertices=self.obstacle_vertices_m, faces=self.obstacle_faces, process=False)
                if len(self.obstacle_faces) else None)
        return Structure(target=target, obstacles=obst, face_weight=np.asarray(self.face_weight))


@dataclass(frozen=True, eq=False)
class PlanPoses:
    """The camera poses, ordered along the path.

    Attributes
    ----------
    path_index : (p,) int32
        Path point of each pose.
    node : (p,) int32
        Viewpoint-space node of each pose.
    position_m, wgs84 : (p, 3) float64
        Camera position, local metres and WGS84 (lat, lon, alt AMSL).
    direction : (p, 3) float64
        Unit viewing direction, local frame (the direction that will fly).
    pitch_deg, yaw_local_deg, yaw_north_deg : (p,) float64
        Gimbal pitch (+ up), yaw counter-clockwise from local +x, compass yaw.
    sortie : (p,) int32
        The sortie (1-based) that takes each pose.
    faces_indptr : (p + 1,) int64, faces : (q,) int32
        CSR lists of the faces each pose sees.
    capture : (p,) object (str)
        ``"stop"``, or ``"fly_through"`` for a photo in motion (``mission.capture``).
    speed_m_s, position_error_m : (p,) float64
        For a pose flown through: its speed and the modelled bound of the photo's
        distance from the pose (NaN otherwise; :mod:`missionplan.planning.fly_through`).
    """

    path_index: NDArray[np.int32]
    node: NDArray[np.int32]
    position_m: NDArray[np.float64]
    wgs84: NDArray[np.float64]
    direction: NDArray[np.float64]
    pitch_deg: NDArray[np.float64]
    yaw_local_deg: NDArray[np.float64]
    yaw_north_deg: NDArray[np.float64]
    sortie: NDArray[np.int32]
    faces_indptr: NDArray[np.int64]
    faces: NDArray[np.int32]
    capture: tuple[str, ...] = ()
    speed_m_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    position_error_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        p = int(self.path_index.shape[0])
        if len(self.capture) != p:
            object.__setattr__(self, "capture", ("stop",) * p)
        for name in ("speed_m_s", "position_error_m"):
            if np.asarray(getattr(self, name)).shape != (p,):
                object.__setattr__(self, name, readonly(np.full(p, np.nan)))

    def __len__(self) -> int:
        return int(self.path_index.shape[0])

    def faces_of(self, k: int) -> NDArray[np.int32]:
        """Faces seen by pose ``k`` (read-only view, ascending)."""
        return self.faces[self.faces_indptr[k]:self.faces_indptr[k + 1]]

    @classmethod
    def from_rows(cls, rows: list[Mapping[str, Any]]) -> "PlanPoses":
        p = len(rows)
        try:
            lists = [np.asarray(r.get("faces") or [], np.int32).reshape(-1) for r in rows]
            indptr = np.zeros(p + 1, np.int64)
            if p:
                indptr[1:] = np.cumsum([len(a) for a in lists])
            return cls(
                path_index=_arr([r["path_index"] for r in rows], np.int32, (), "poses[].path_index"),
                node=_arr([r.get("node", -1) for r in rows], np.int32, (), "poses[].node"),
                position_m=_arr([r["local_m"] for r in rows], np.float64, (3,), "poses[].local_m"),
                wgs84=_arr([r.get("wgs84", [math.nan] * 3) for r in rows], np.float64, (3,), "poses[].wgs84"),
                direction=_arr([r["direction"] for r in rows], np.float64, (3,), "poses[].direction"),
                pitch_deg=_arr([_f(r.get("pitch_deg")) for r in rows], np.float64, (), "poses[].pitch_deg"),
                yaw_local_deg=_arr([_f(r.get("yaw_local_deg")) for r in rows], np.float64, (), "poses[].yaw_local_deg"),
                yaw_north_deg=_arr([_f(r.get("yaw_north_deg")) for r in rows], np.float64, (), "poses[].yaw_north_deg"),
                sortie=_arr([r.get("sortie", 0) for r in rows], np.int32, (), "poses[].sortie"),
                faces_indptr=readonly(indptr),
                faces=readonly(np.concatenate(lists) if p else np.zeros(0, np.int32)),
                capture=tuple(_capture(r.get("capture", "stop"), k) for k, r in enumerate(rows)),
                speed_m_s=_arr([_f(r.get("speed_m_s")) for r in rows], np.float64, (), "poses[].speed_m_s"),
                position_error_m=_arr([_f(r.get("position_error_m")) for r in rows], np.float64, (),
                                      "poses[].position_error_m"),
            )
        except (KeyError, TypeError) as exc:
            raise PlanFileError(f"plan.json poses are malformed: {exc!r}") from None

    def rows(self) -> list[dict[str, Any]]:
        """The ``poses`` list of plan.json."""
        return [{"path_index": int(self.path_index[k]), "node": int(self.node[k]),
                 "local_m": self.position_m[k].tolist(), "wgs84": self.wgs84[k].tolist(),
                 "direction": self.direction[k].tolist(), "pitch_deg": float(self.pitch_deg[k]),
                 "yaw_local_deg": float(self.yaw_local_deg[k]), "yaw_north_deg": float(self.yaw_north_deg[k]),
                 "faces": self.faces_of(k).tolist(), "sortie": int(self.sortie[k]), **self._motion(k)}
                for k in range(len(self))]

    def _motion(self, k: int) -> dict[str, Any]:
        """A pose flown through: its capture, speed and modelled error (nothing for a stop, as before)."""
        if self.capture[k] != "fly_through":
            return {}
        return {"capture": "fly_through", "speed_m_s": float(self.speed_m_s[k]),
                "position_error_m": float(self.position_error_m[k])}


def _capture(value: Any, k: int) -> str:
    if value not in ("stop", "fly_through"):
        raise PlanFileError(f"plan.json poses[{k}].capture = {value!r} is not 'stop' or 'fly_through'")
    return str(value)


@dataclass(frozen=True)
class Lengths:
    """Lengths of a plan, metres: the whole ordered path, what the sorties inspect and fly."""

    inspection: float
    inspected: float
    outbound: float
    return_: float
    total: float

    def to_dict(self) -> dict[str, float]:
        return {"inspection": self.inspection, "inspected": self.inspected, "outbound": self.outbound,
                "return": self.return_, "total": self.total}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Lengths":
        return cls(inspection=_f(d.get("inspection")), inspected=_f(d.get("inspected")),
                   outbound=_f(d.get("outbound")), return_=_f(d.get("return")), total=_f(d.get("total")))


@dataclass(frozen=True, eq=False)
class PlanSortie:
    """One sortie (a flight on one battery).

    Attributes
    ----------
    index, of : int
        1-based sortie number and the number of sorties.
    path_start, path_end : int
        Inclusive share of the path it inspects.
    outbound_m, return_m : (k, 3) float64
        Its transits (takeoff point, climb top, corners, viewpoint; and back).
    outbound_wgs84, return_wgs84 : (k, 3) float64
    outbound_route_points, return_route_points : int
        Graph route waypoints before shortcutting.
    lengths : Lengths
        ``inspection`` and ``inspected`` are its share; ``total`` what it flies.
    time_s, battery_share : float
        Estimated flight time and its share of one battery.
    items, photos : int
        Mission items (home excluded) and photos.
    launch : int
        Launch point it takes off from and lands at (index into ``Plan.launch_points_m``; 0 = the takeoff).
    """

    index: int
    of: int
    path_start: int
    path_end: int
    outbound_m: NDArray[np.float64]
    return_m: NDArray[np.float64]
    outbound_wgs84: NDArray[np.float64]
    return_wgs84: NDArray[np.float64]
    outbound_route_points: int
    return_route_points: int
    lengths: Lengths
    time_s: float
    battery_share: float
    items: int
    photos: int
    launch: int = 0

    @property
    def takeoff_m(self) -> NDArray[np.float64]:
        """(3,) Its takeoff and landing ground point, local metres (the first outbound point)."""
        return self.outbound_m[0]

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], k: int) -> "PlanSortie":
        try:
            L = d.get("lengths_m") or {}
            lengths = Lengths(inspection=_f(L.get("inspection")), inspected=_f(L.get("inspection")),
                              outbound=_f(L.get("outbound")), return_=_f(L.get("return")), total=_f(L.get("total")))
            return cls(index=int(d.get("index", k + 1)), of=int(d.get("of", 0)), path_start=int(d["path_start"]),
                       path_end=int(d["path_end"]),
                       outbound_m=_arr(d["outbound_local_m"], np.float64, (3,), f"sorties[{k}].outbound_local_m"),
                       return_m=_arr(d["return_local_m"], np.float64, (3,), f"sorties[{k}].return_local_m"),
                       outbound_wgs84=_arr(d.get("outbound_wgs84"), np.float64, (3,), f"sorties[{k}].outbound_wgs84"),
                       return_wgs84=_arr(d.get("return_wgs84"), np.float64, (3,), f"sorties[{k}].return_wgs84"),
                       outbound_route_points=int(d.get("outbound_route_points", 0)),
                       return_route_points=int(d.get("return_route_points", 0)),
                       lengths=lengths, time_s=_f(d.get("time_s")), battery_share=_f(d.get("battery_share")),
                       items=int(d.get("items", -1)), photos=int(d.get("photos", -1)),
                       launch=int(d.get("launch", 0)))
        except (KeyError, TypeError, ValueError) as exc:
            raise PlanFileError(f"plan.json sorties[{k}] is malformed: {exc!r}") from None

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "of": self.of, "path_start": self.path_start, "path_end": self.path_end,
                "outbound_local_m": self.outbound_m.tolist(), "return_local_m": self.return_m.tolist(),
                "outbound_wgs84": self.outbound_wgs84.tolist(), "return_wgs84": self.return_wgs84.tolist(),
                "outbound_route_points": self.outbound_route_points, "return_route_points": self.return_route_points,
                "outbound_waypoints": int(len(self.outbound_m) - 2), "return_waypoints": int(len(self.return_m) - 2),
                "lengths_m": {"outbound": self.lengths.outbound, "inspection": self.lengths.inspection,
                              "return": self.lengths.return_, "total": self.lengths.total},
                "time_s": self.time_s, "battery_share": self.battery_share, "items": self.items,
                "photos": self.photos, "launch": self.launch, "takeoff_local_m": self.outbound_m[0].tolist()}


@dataclass(frozen=True)
class CoverageResult:
    """Coverage of a plan (shares of the TOTAL target area unless said otherwise)."""

    target: float
    target_mode: str
    target_absolute: float
    achieved: float
    achieved_by_poses: float
    achievable: float
    total_area_m2: float
    never_visible_area_m2: float
    unreachable_area_m2_by_reason: Mapping[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"target": self.target, "target_mode": self.target_mode, "target_absolute": self.target_absolute,
                "achieved": self.achieved, "achieved_by_poses": self.achieved_by_poses,
                "achievable": self.achievable, "total_area_m2": self.total_area_m2,
                "never_visible_area_m2": self.never_visible_area_m2,
                "unreachable_area_m2_by_reason": dict(self.unreachable_area_m2_by_reason)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "CoverageResult":
        return cls(target=_f(d.get("target")), target_mode=str(d.get("target_mode", "absolute")),
                   target_absolute=_f(d.get("target_absolute")), achieved=_f(d.get("achieved")),
                   achieved_by_poses=_f(d.get("achieved_by_poses")), achievable=_f(d.get("achievable")),
                   total_area_m2=_f(d.get("total_area_m2")), never_visible_area_m2=_f(d.get("never_visible_area_m2")),
                   unreachable_area_m2_by_reason=_frozen_map(d.get("unreachable_area_m2_by_reason")))


@dataclass(frozen=True, eq=False)
class FaceCounts:
    """Per target face (aligned with ``Scene.target_faces``).

    Attributes
    ----------
    area_m2 : (f,) float64
    weight : (f,) int32
    view_count : (f,) int32
        Distinct path points that see each face.
    pose_count : (f,) int32
        Distinct path nodes whose poses see each face.
    never_visible : (k,) int32
        Faces no free viewpoint sees.
    """

    area_m2: NDArray[np.float64]
    weight: NDArray[np.int32]
    view_count: NDArray[np.int32]
    pose_count: NDArray[np.int32]
    never_visible: NDArray[np.int32]

    @property
    def count(self) -> int:
        return int(self.area_m2.shape[0])

    def to_dict(self) -> dict[str, Any]:
        return {"count": self.count, "area_m2": self.area_m2.tolist(), "weight": self.weight.tolist(),
                "view_count": self.view_count.tolist(), "pose_count": self.pose_count.tolist(),
                "never_visible": self.never_visible.tolist()}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "FaceCounts":
        return cls(area_m2=_arr(d.get("area_m2"), np.float64, (), "faces.area_m2"),
                   weight=_arr(d.get("weight"), np.int32, (), "faces.weight"),
                   view_count=_arr(d.get("view_count"), np.int32, (), "faces.view_count"),
                   pose_count=_arr(d.get("pose_count"), np.int32, (), "faces.pose_count"),
                   never_visible=_arr(d.get("never_visible"), np.int32, (), "faces.never_visible"))


@dataclass(frozen=True)
class PlanSummary:
    """The headline figures of a plan."""

    n_viewpoints: int
    n_path_points: int
    n_poses: int
    n_sorties: int
    estimated_flight_time_s: float
    mission_items: int
    battery_time_s: float
    battery_reserve: float
    sortie_time_limit_s: float
    sortie_item_limit: int
    min_rtl_alt_m: float = math.nan
    notes: tuple[str, ...] = ()
    relocations: int = 0
    fly_through: Mapping[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "n_viewpoints": self.n_viewpoints, "n_path_points": self.n_path_points, "n_poses": self.n_poses,
            "n_sorties": self.n_sorties, "estimated_flight_time_s": self.estimated_flight_time_s,
            "mission_items": self.mission_items, "battery_time_s": self.battery_time_s,
            "battery_reserve": self.battery_reserve, "sortie_time_limit_s": self.sortie_time_limit_s,
            "sortie_item_limit": self.sortie_item_limit, "relocations": self.relocations, "notes": list(self.notes)}
        if math.isfinite(self.min_rtl_alt_m):
            out["min_rtl_alt_m"] = self.min_rtl_alt_m
        if self.fly_through is not None:
            out["fly_through"] = dict(self.fly_through)
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "PlanSummary":
        return cls(n_viewpoints=int(d.get("n_viewpoints", 0)), n_path_points=int(d.get("n_path_points", 0)),
                   n_poses=int(d.get("n_poses", 0)), n_sorties=int(d.get("n_sorties", 0)),
                   estimated_flight_time_s=_f(d.get("estimated_flight_time_s")),
                   mission_items=int(d.get("mission_items", 0)), battery_time_s=_f(d.get("battery_time_s")),
                   battery_reserve=_f(d.get("battery_reserve")), sortie_time_limit_s=_f(d.get("sortie_time_limit_s")),
                   sortie_item_limit=int(d.get("sortie_item_limit", 0)), min_rtl_alt_m=_f(d.get("min_rtl_alt_m")),
                   notes=tuple(str(n) for n in d.get("notes") or ()), relocations=int(d.get("relocations", 0)),
                   fly_through=dict(d["fly_through"]) if isinstance(d.get("fly_through"), Mapping) else None)


@dataclass(frozen=True, eq=False)
class Plan:
    """A whole planning result (see the module notes). Build with :func:`missionplan.plan`; read with
    :func:`missionplan.load_plan`.

    Attributes
    ----------
    site : SiteConfig
        The settings it was made with (resolved).
    scene : Scene
        The geometry it was checked against.
    path_nodes : (n,) int32
    path_m, path_wgs84 : (n, 3) float64
        The ordered inspection path (all sorties' shares and the links between them).
    takeoff_m, takeoff_wgs84 : (3,) float64
    sorties : tuple of PlanSortie
    poses : PlanPoses
    lengths : Lengths
    coverage : CoverageResult
    faces : FaceCounts
    summary : PlanSummary
    method : str
        ``"cover_tour"``, ``"ga"`` (or ``"plain_greedy"`` for `check`'s prediction).
    seed : int
    interrupted : bool
        The optimiser was stopped early (Ctrl-C).
    complete : bool
        Coverage (by path points and by poses) reaches the target.
    incomplete_reason : str or None
    history : Mapping[str, tuple]
        Optimiser history columns (per generation / per step).
    optimiser : Mapping[str, Any]
        Optimiser facts (determinism, limits hit, bound...).
    timings_s : Mapping[str, float]
        Wall time per stage.
    package_version : str
    site_file : str or None
    """

    site: "SiteConfig"
    scene: Scene
    path_nodes: NDArray[np.int32]
    path_m: NDArray[np.float64]
    path_wgs84: NDArray[np.float64]
    takeoff_m: NDArray[np.float64]
    takeoff_wgs84: NDArray[np.float64]
    sorties: tuple[PlanSortie, ...]
    poses: PlanPoses
    lengths: Lengths
    coverage: CoverageResult
    faces: FaceCounts
    summary: PlanSummary
    method: str
    seed: int
    interrupted: bool
    complete: bool
    incomplete_reason: str | None
    history: Mapping[str, tuple[Any, ...]]
    optimiser: Mapping[str, Any]
    timings_s: Mapping[str, float]
    package_version: str
    site_file: str | None
    #: (k, 3) every launch point, the takeoff first (None: the takeoff alone)
    launch_points_m: NDArray[np.float64] | None = None

    @property
    def launches_m(self) -> NDArray[np.float64]:
        """(k, 3) launch points, local metres: ``[[takeoff]]``'s points, or the takeoff alone."""
        if self.launch_points_m is None or len(self.launch_points_m) == 0:
            return self.takeoff_m[None, :]
        return self.launch_points_m

    # ------------------------------------------------------------------ geo
    @property
    def frame(self) -> "LocalFrame":
        """The georeferenced local frame of the plan's site."""
        from geo import GeoAnchor, LocalFrame

        g = self.site.geo
        return LocalFrame.from_anchor(GeoAnchor(lat_deg=g.lat_deg, lon_deg=g.lon_deg, alt_amsl_m=g.alt_amsl_m,
                                                heading_deg=g.heading_deg))

    # ------------------------------------------------------------------ plan.json
    def to_dict(self) -> dict[str, Any]:
        """The plan.json dict (docs/outputs.md)."""
        s = self.site
        anchor = self.frame.anchor
        settings = s.to_dict()
        d = {
            "format": FORMAT, "format_version": FORMAT_VERSION, "package_version": self.package_version,
            "site_name": s.name, "site_file": self.site_file, "interrupted": self.interrupted,
            "complete": self.complete, "incomplete_reason": self.incomplete_reason,
            "scene_sha256": self.scene.digest(), "seed": self.seed, "method": self.method, "settings": settings,
            "anchor": {"lat_deg": anchor.lat_deg, "lon_deg": anchor.lon_deg, "alt_amsl_m": anchor.alt_amsl_m,
                       "heading_deg": anchor.heading_deg},
            "takeoff": {"local_m": self.takeoff_m.tolist(), "lat_deg": float(self.takeoff_wgs84[0]),
                        "lon_deg": float(self.takeoff_wgs84[1]), "alt_amsl_m": float(self.takeoff_wgs84[2])},
            "launch_points": [{"local_m": p.tolist(), "wgs84": w.tolist()}
                              for p, w in zip(self.launches_m, self.frame.to_wgs84(self.launches_m))],
            "no_fly_zones": settings["no_fly_zones"],
            "path": {"nodes": self.path_nodes.tolist(), "local_m": self.path_m.tolist(),
                     "wgs84": self.path_wgs84.tolist()},
            "sorties": [so.to_dict() for so in self.sorties],
            "poses": self.poses.rows(),
            "lengths_m": self.lengths.to_dict(),
            "coverage": self.coverage.to_dict(),
            "faces": self.faces.to_dict(),
            "history": {k: list(v) for k, v in self.history.items()},
            "optimiser": dict(self.optimiser),
            "timings_s": dict(self.timings_s),
            "summary": self.summary.to_dict(),
        }
        return clean_for_json(d)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], scene: Scene, *, base_dir: Path | None = None) -> "Plan":
        """Build from a plan.json dict and its scene, checked against the dict's ``scene_sha256``.

        Raises
        ------
        PlanFileError
            Wrong format or version, missing parts, settings this version refuses, a scene that is not
            the plan's, or no ``scene_sha256`` to tell (a missing digest counts as a mismatch).
        """
        from missionplan.site import SiteConfig

        if d.get("format") != FORMAT:
            raise PlanFileError(f"not a missionplan plan.json (no \"format\": \"{FORMAT}\")")
        if d.get("format_version") != FORMAT_VERSION:
            raise PlanFileError(f"plan.json has format_version {d.get('format_version')!r}; this version reads "
                                f"{FORMAT_VERSION}: re-run `missionplan plan` with this version")
        for key in ("path", "poses", "sorties", "takeoff", "anchor", "settings", "faces", "coverage"):
            if key not in d:
                raise PlanFileError(f"plan.json lacks the required part \"{key}\"; it may have been edited by hand")
        # A plan.json without its digest cannot be checked against its scene.npz, so it is refused like one
        # whose digest differs: otherwise deleting the key would switch the check off (issue 16, item 6).
        digest = d.get("scene_sha256")
        if not isinstance(digest, str) or not digest:
            raise PlanFileError(f"plan.json has no scene digest (\"scene_sha256\": {digest!r}), so its scene.npz "
                                "cannot be checked against the plan: it may have been edited by hand; re-run "
                                "`missionplan plan`")
        if digest != scene.digest():
            raise PlanFileError("scene.npz is not the scene plan.json was planned and checked against (its digest "
                                "differs): the folder mixes two plans; re-run `missionplan plan`")
        site_file = d.get("site_file")
        base = base_dir if base_dir is not None else (Path(site_file).parent if site_file else Path.cwd())
        try:
            site = SiteConfig.from_dict(d["settings"], base_dir=base, source_path=Path(site_file) if site_file else None)
        except PlanFileError:
            raise
        except Exception as exc:
            raise PlanFileError(f"the settings stored in plan.json are not valid for this version: {exc}") from None
        path = d["path"]
        take = d["takeoff"]
        f = len(scene.target_faces)
        fd = dict(d["faces"])
        if fd.get("pose_count") is None:       # derivable: the poses' face lists
            rows = d.get("poses") or []
            fd["pose_count"] = np.bincount(np.concatenate([np.asarray(r.get("faces") or [], np.int64) for r in rows])
                                           if rows else np.zeros(0, np.int64), minlength=f).tolist()
        if fd.get("area_m2") is None:
            tri = scene.target_vertices_m[scene.target_faces]
            fd["area_m2"] = (0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)).tolist()
        if fd.get("weight") is None:
            fd["weight"] = scene.face_weight.tolist()
        if fd.get("count", f) != f:
            raise PlanFileError(f"plan.json faces.count is {fd.get('count')} but scene.npz has {f} target faces: "
                                "plan.json and scene.npz come from different runs")
        for key in ("area_m2", "weight", "view_count", "pose_count"):
            if key not in fd or len(fd[key]) != f:
                raise PlanFileError(f"plan.json faces.{key} has {len(fd.get(key) or [])} entries for {f} faces: "
                                    "plan.json and scene.npz come from different runs")
        faces = FaceCounts.from_dict(fd)
        if faces.never_visible.size and (faces.never_visible.min() < 0 or faces.never_visible.max() >= f):
            raise PlanFileError("plan.json faces.never_visible holds face ids outside the mesh")
        n = len(path.get("local_m") or [])
        sorties = tuple(PlanSortie.from_dict(so, k) for k, so in enumerate(d["sorties"]))
        for so in sorties:
            if not 0 <= so.path_start <= so.path_end < max(n, 1):
                raise PlanFileError(f"plan.json sortie {so.index} covers path points {so.path_start}..{so.path_end} "
                                    f"outside the path (0..{n - 1})")
        poses = PlanPoses.from_rows(list(d["poses"]))
        if len(poses) and (poses.path_index.min() < 0 or poses.path_index.max() >= n):
            raise PlanFileError("plan.json poses[].path_index points outside path.local_m")
        if poses.faces.size and (poses.faces.min() < 0 or poses.faces.max() >= faces.count):
            raise PlanFileError("plan.json poses[].faces hold face ids outside the mesh")
        return cls(
            site=site, scene=scene,
            path_nodes=_arr(path.get("nodes"), np.int32, (), "path.nodes"),
            path_m=_arr(path.get("local_m"), np.float64, (3,), "path.local_m"),
            path_wgs84=_arr(path.get("wgs84"), np.float64, (3,), "path.wgs84"),
            takeoff_m=_arr(take.get("local_m"), np.float64, (), "takeoff.local_m"),
            takeoff_wgs84=_arr([take.get("lat_deg"), take.get("lon_deg"), take.get("alt_amsl_m")], np.float64, (),
                               "takeoff"),
            sorties=sorties, poses=poses, lengths=Lengths.from_dict(d.get("lengths_m") or {}),
            coverage=CoverageResult.from_dict(d["coverage"]), faces=faces,
            summary=PlanSummary.from_dict(d.get("summary") or {}),
            method=str(d.get("method", "?")), seed=int(d.get("seed", 0)), interrupted=bool(d.get("interrupted")),
            complete=bool(d.get("complete", True)), incomplete_reason=d.get("incomplete_reason"),
            history=_frozen_map({k: tuple(v) for k, v in (d.get("history") or {}).items()}),
            optimiser=_frozen_map(d.get("optimiser")), timings_s=_frozen_map(d.get("timings_s")),
            package_version=str(d.get("package_version", "?")), site_file=site_file,
            launch_points_m=(_arr([lp.get("local_m") for lp in d["launch_points"]], np.float64, (3,), "launch_points")
                             if d.get("launch_points") else None))

    # ------------------------------------------------------------------ missions
    def mission_input(self) -> dict[str, Any]:
        """What :func:`exporters.build_missions` reads (takeoff, path, poses, sorties; plan.json's schema)."""
        return {"takeoff": {"local_m": self.takeoff_m.tolist()}, "path": {"local_m": self.path_m.tolist()},
                "poses": self.poses.rows(), "sorties": [so.to_dict() for so in self.sorties],
                "launch_points": [{"local_m": p.tolist()} for p in self.launches_m]}

    def missions(self, firmware: str | None = None) -> list["Mission"]:
        """One validated :class:`exporters.Mission` per sortie.

        Parameters
        ----------
        firmware : {'ardupilot', 'px4'}, optional
            Another firmware than the plan's ``mission.firmware``.

        Raises
        ------
        exporters.ExportError, exporters.MissionValidationError
            A sortie over the firmware's capacity, or a mission that fails validation (against this plan's
            scene, at no less than the 0.5 m safety floor).
        """
        from missionplan.planning.outputs import checked_missions

        return checked_missions(self, firmware=firmware)[0]

    def save(self, folder: str | Path, *, missions: bool = False, pictures: Any = None,
             formats: tuple[str, ...] | None = None) -> list[Path]:
        """Write the plan into an output folder: plan.json and scene.npz, and optionally the mission files
        (one per sortie and format, validated first) and the pictures. The folder is built beside itself
        and swapped in whole (the user's own files in it are kept); a refused mission writes nothing.

        Parameters
        ----------
        folder : path
        missions : bool
            Also the mission files of ``formats``.
        pictures : callable(folder) -> list of Path, optional
            Draws into the new folder, e.g. :func:`missionplan.report.write_all` (report.html and the PNGs).
        formats : tuple of {'plan', 'waypoints'}, optional
            Mission file formats; default the site's ``output.formats``.

        Returns
        -------
        list of Path
            The planner's files in the folder.
        """
        from missionplan.planning.outputs import save_plan

        return save_plan(self, folder, missions=missions, pictures=pictures, formats=formats)
