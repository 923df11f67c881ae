"""Load real (messy) meshes, or the built-in bridge, into a :class:`~missionplan.structure.Structure`.

The site file's ``[model]`` table (:class:`ModelConfig`) says how to turn a
mesh file into the local frame (metres, right-handed, z up) and how to clean
it; ``[[obstacles]]`` (:class:`ObstacleConfig`) adds meshes the drone must
avoid but need not photograph; ``[[focus_zones]]`` (:class:`FocusZone`)
raises the number of distinct views required of faces inside a box.

Order of operations for a mesh file
-----------------------------------
1. read with trimesh (OBJ, STL ASCII/binary, PLY, OFF, GLB/GLTF; scenes are
   flattened with their node transforms), no processing; a leading UTF-8
   byte-order mark of a text file is skipped;
2. check: at least one face, every vertex finite;
3. scale by ``units`` then ``scale``; if ``up_axis = "y"`` rotate +90 deg
   about x (+y becomes +z); rotate ``rotate_z_deg`` about z; translate by
   ``translate_m``;
4. check the largest extent against 0.5 m and ``max_extent_m``, and that the
   model lies within :data:`MAX_ORIGIN_OFFSET_M` (10 km) of the local origin
   (a UTM export does not: the message gives the ``translate_m`` that moves it);
5. merge coincident vertices; drop degenerate and duplicate faces;
6. with ``orient_normals`` other than ``"none"``: make the winding of every
   closed shell consistent (:func:`orient_closed_shells`); drop hidden closed
   shells (cavities and enclosed shells); flip closed shells that are inside
   out and enclosed by nothing (outward). Open parts keep the file's winding:
   only the viewpoints can tell their outside (the visibility stage reports
   faces seen only from their back, or re-orients them with
   ``orient_normals = "viewpoints"``);
7. with ``remesh_max_edge_m > 0``: ``remesh = "uniform"`` re-triangulates
   each planar facet with near-uniform triangles of that edge
   (:func:`missionplan.structure.remesh.remesh_uniform`; conforming, same area);
   ``remesh = "split"`` bisects longest edges until none exceeds it
   (:func:`refine_to_edge_length`; keeps slivers, leaves T-junctions);
8. with ``ground = true``: drop the downward faces lying on the ground plane
   (they touch the ground obstacle and no drone can see them), warn about
   faces below it, add the ground rectangle to the obstacles.
"""

from __future__ import annotations

import io
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import trimesh
from numpy.typing import NDArray

from missionplan.structure.bridge import BridgeParams, build_reference_bridge, make_ground_plane
from missionplan.errors import ConfigError, MeshError
from missionplan.structure.remesh import remesh_uniform
from missionplan.structure.structure import Structure

__all__ = [
    "ModelConfig",
    "ObstacleConfig",
    "FocusZone",
    "ShellDrop",
    "LoadReport",
    "load_structure",
    "load_mesh",
    "refine_to_edge_length",
    "orient_closed_shells",
    "face_weights",
    "UNIT_TO_M",
    "MAX_ORIGIN_OFFSET_M",
]

log = logging.getLogger(__name__)

Units = Literal["m", "cm", "mm", "in", "ft"]
UpAxis = Literal["z", "y"]
Remesh = Literal["uniform", "split"]
_REMESH = ("uniform", "split")
OrientNormals = Literal["outward", "viewpoints", "none"]
_ORIENT = ("outward", "viewpoints", "none")

#: metres per file unit
UNIT_TO_M: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "ft": 0.3048}
_UNIT_NAMES = {"m": "metres", "cm": "centimetres", "mm": "millimetres", "in": "inches", "ft": "feet"}
_FORMATS = ("obj", "stl", "ply", "off", "glb", "gltf")
_MIN_EXTENT_M = 0.5
_GROUND_MARGIN_M = 10.0
_GROUND_TOL_M = 1e-3
_MAX_REFINED_FACES = 3_000_000
#: the UTF-8 byte-order mark Windows editors write first; trimesh's OBJ reader takes it for part of the
#: first line (the first vertex vanished, then "IndexError: index 4337 is out of bounds"), its GLTF reader
#: refuses the JSON
_BOM = b"\xef\xbb\xbf"
_TEXT_FORMATS = ("obj", "off", "ply", "gltf", "stl")   # PLY: its header; STL: the ASCII kind
#: Farthest a model may reach from the local origin horizontally, metres. The local frame is the tangent
#: plane at the anchor (geo.lat_deg / lon_deg): 10 km away it lies 7.8 m above the Earth's surface and its
#: vertical leans 0.09 deg from the true one, so a climb or a landing flown there is no longer the one
#: planned. A model that far out is in map coordinates (a UTM or state-plane export: 1e5 m and more).
MAX_ORIGIN_OFFSET_M = 10_000.0


def _is_number(x: object) -> bool:
    return isinstance(x, (int, float, np.number)) and not isinstance(x, bool) and math.isfinite(float(x))


def _check_common(table: str, obj: object) -> None:
    """Checks shared by ModelConfig and ObstacleConfig (normalises in place)."""
    src = getattr(obj, "source")
    if not isinstance(src, str) or not src.strip():
        raise ConfigError(f"{table}.source must be 'builtin' or a mesh file path, got {src!r}")
    units = getattr(obj, "units")
    if not isinstance(units, str) or units.lower() not in UNIT_TO_M:
        raise ConfigError(f"{table}.units = {units!r} is not allowed; use one of {', '.join(UNIT_TO_M)}")
    object.__setattr__(obj, "units", units.lower())
    scale = getattr(obj, "scale")
    if not _is_number(scale) or not 1e-9 <= scale <= 1e9:
        raise ConfigError(f"{table}.scale = {scale!r} is out of range; allowed a number in [1e-9, 1e9]")
    object.__setattr__(obj, "scale", float(scale))
    up = getattr(obj, "up_axis")
    if not isinstance(up, str) or up.lower() not in ("z", "y"):
        raise ConfigError(f"{table}.up_axis = {up!r} is not allowed; use 'z' or 'y'")
    object.__setattr__(obj, "up_axis", up.lower())
    rot = getattr(obj, "rotate_z_deg")
    if not _is_number(rot) or not -360.0 <= rot <= 360.0:
        raise ConfigError(f"{table}.rotate_z_deg = {rot!r} is out of range; allowed [-360, 360] degrees")
    object.__setattr__(obj, "rotate_z_deg", float(rot))
    t = getattr(obj, "translate_m")
    if isinstance(t, (str, bytes)) or not hasattr(t, "__len__") or len(t) != 3 or not all(_is_number(v) for v in t):
        raise ConfigError(f"{table}.translate_m = {t!r} must be three finite numbers [x, y, z] in metres")
    object.__setattr__(obj, "translate_m", tuple(float(v) for v in t))
    r = getattr(obj, "remesh_max_edge_m")
    if not _is_number(r) or not (r == 0 or 0.01 <= r <= 1000.0):
        raise ConfigError(f"{table}.remesh_max_edge_m = {r!r} is out of range; allowed 0 (keep) or [0.01, 1000] m")
    object.__setattr__(obj, "remesh_max_edge_m", float(r))


@dataclass(frozen=True, kw_only=True, slots=True)
class ObstacleConfig:
    """One ``[[obstacles]]`` entry: a mesh to keep clear of, never photographed.

    Attributes
    ----------
    source : str
        Mesh file path, relative to the site file's folder.
    units, scale, up_axis, rotate_z_deg, translate_m, remesh_max_edge_m
        As in :class:`ModelConfig`; an obstacle is always refined by
        longest-edge bisection (``remesh = "split"``): its faces are no
        coverage units, only their edge length matters to the clearance tests.
    """

    source: str
    units: Units = "m"
    scale: float = 1.0
    up_axis: UpAxis = "z"
    rotate_z_deg: float = 0.0
    translate_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    remesh_max_edge_m: float = 0.0

    def __post_init__(self) -> None:
        _check_common("obstacles", self)
        if self.source.strip().lower() == "builtin":
            raise ConfigError("obstacles.source = 'builtin' is not allowed; an obstacle must be a mesh file")


@dataclass(frozen=True, kw_only=True, slots=True)
class FocusZone:
    """One ``[[focus_zones]]`` entry: faces whose centroid lies in the box need ``weight`` distinct views.

    Attributes
    ----------
    min_m, max_m : tuple of 3 float
        Opposite corners of the axis-aligned box, local frame, metres.
    weight : int
        Required distinct viewpoints (overlapping zones take the maximum).
    """

    min_m: tuple[float, float, float]
    max_m: tuple[float, float, float]
    weight: int = 2

    def __post_init__(self) -> None:
        for key in ("min_m", "max_m"):
            v = getattr(self, key)
            if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 3 or not all(_is_number(x) for x in v):
                raise ConfigError(f"focus_zones.{key} = {v!r} must be three finite numbers [x, y, z] in metres")
            object.__setattr__(self, key, tuple(float(x) for x in v))
        if not all(a < b for a, b in zip(self.min_m, self.max_m)):
            raise ConfigError(
                f"focus_zones.min_m = {list(self.min_m)} must be below focus_zones.max_m = {list(self.max_m)} on every axis"
            )
        w = self.weight
        if isinstance(w, bool) or not isinstance(w, (int, np.integer)) or not 1 <= w <= 100:
            raise ConfigError(f"focus_zones.weight = {w!r} is out of range; allowed an integer in [1, 100]")
        object.__setattr__(self, "weight", int(w))


@dataclass(frozen=True, kw_only=True, slots=True)
class ModelConfig:
    """The ``[model]`` table: which structure to inspect and how to clean it.

    Attributes
    ----------
    source : str
        ``"builtin"`` (the reference bridge of :mod:`missionplan.structure.bridge`) or a
        mesh file path relative to the site file's folder.
    units : {'m', 'cm', 'mm', 'in', 'ft'}
        Length unit of the file's coordinates.
    scale : float
        Extra multiplier applied after ``units``.
    up_axis : {'z', 'y'}
        The file's up axis; Y-up files are rotated +90 deg about x so +y becomes +z.
    rotate_z_deg : float
        Rotation about +z (counter-clockwise seen from above) after the axis fix,
        e.g. 90 to put a bridge spanning y onto x.
    translate_m : tuple of 3 float
        Shift applied last, metres (e.g. lift piers standing below z = 0).
    remesh_max_edge_m : float
        0 keeps the triangles; otherwise the target edge length of
        ``remesh``, metres, [0.01, 1000].
    remesh : {'uniform', 'split'}
        How ``remesh_max_edge_m > 0`` remeshes the target (ignored at 0):

        - ``"uniform"`` (default): coplanar edge-connected faces are grouped
          into planar facets and each is re-triangulated with near-equilateral
          triangles (lattice step 0.9 ``remesh_max_edge_m``: faces of about
          0.35 ``remesh_max_edge_m**2``, 0.126 m2 at 0.6 m, 0.15 m2 at 0.65 m).
          Area and winding are kept, shared edges are sampled once (watertight
          stays watertight). A few edges near facet boundaries end up to ~5%
          longer; the thin strips of faceted cylinders get triangles up to
          ``4 * remesh_max_edge_m`` long (of about the same area) instead of
          thousands of slivers. For CAD exports (long fan slivers).
        - ``"split"``: longest-edge bisection until no edge is longer
          (:func:`refine_to_edge_length`): exact edge bound, but slivers stay
          slivers and their count multiplies (the 130 m box-girder bridge: 1.24M
          faces at 0.6 m against ~85k uniform), and T-junctions are left.
    drop_degenerate, drop_duplicates : bool
        Drop zero-area faces; drop repeated faces (same three vertices, either winding).
    drop_hidden_shells : bool
        Drop closed shells enclosed in another closed shell (hollow cells, whose
        signed volume is negative, and inner solids); closed shells that are
        inside out and enclosed by nothing are flipped instead.
    double_sided : bool
        Faces are visible from both sides (meshes with inconsistent winding).
    orient_normals : {'outward', 'viewpoints', 'none'}
        How face normals (winding) are decided:

        - ``"outward"`` (default): closed shells get a consistent winding
          pointing outward (reliable: a closed shell has an inside); open
          parts keep the file's winding, and faces that the free viewpoints
          see only from their back are *reported* by ``check`` and ``plan``
          with their area. The default does not re-orient open faces because
          the back of an open sheet may be another physical surface (the far
          side of a plate) than the one the model means; the report names the
          setting that does.
        - ``"viewpoints"``: as ``"outward"``, and faces seen only from their
          back are re-oriented toward the viewpoints (for open meshes exported
          with flipped normals).
        - ``"none"``: keep the file's winding everywhere (still reported).
    ground : bool
        Add a ground-plane obstacle at ``ground_z_m``.
    ground_z_m : float
        Ground height in the local frame.
    segments : int
        Segments along x for the GA's rule-based initialisation (mesh files;
        the built-in bridge uses its spans).
    max_extent_m : float
        Largest credible extent; a bigger model is refused as a units mistake.
    bridge : BridgeParams
        Dimensions of the built-in bridge (``[model.bridge]``); a table is accepted.
    """

    source: str = "builtin"
    units: Units = "m"
    scale: float = 1.0
    up_axis: UpAxis = "z"
    rotate_z_deg: float = 0.0
    translate_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    remesh_max_edge_m: float = 0.0
    remesh: Remesh = "uniform"
    drop_degenerate: bool = True
    drop_duplicates: bool = True
    drop_hidden_shells: bool = True
    double_sided: bool = False
    orient_normals: OrientNormals = "outward"
    ground: bool = True
    ground_z_m: float = 0.0
    segments: int = 3
    max_extent_m: float = 2000.0
    bridge: BridgeParams = field(default_factory=BridgeParams)

    def __post_init__(self) -> None:
        _check_common("model", self)
        r = self.remesh
        if not isinstance(r, str) or r.strip().lower() not in _REMESH:
            raise ConfigError(f"model.remesh = {r!r} is not allowed; use one of {', '.join(repr(x) for x in _REMESH)}")
        object.__setattr__(self, "remesh", r.strip().lower())
        o = self.orient_normals
        if not isinstance(o, str) or o.strip().lower() not in _ORIENT:
            raise ConfigError(f"model.orient_normals = {o!r} is not allowed; use one of "
                              f"{', '.join(repr(x) for x in _ORIENT)}")
        object.__setattr__(self, "orient_normals", o.strip().lower())
        for key in ("drop_degenerate", "drop_duplicates", "drop_hidden_shells", "double_sided", "ground"):
            if not isinstance(getattr(self, key), (bool, np.bool_)):
                raise ConfigError(f"model.{key} must be true or false, got {getattr(self, key)!r}")
            object.__setattr__(self, key, bool(getattr(self, key)))
        if not _is_number(self.ground_z_m) or abs(self.ground_z_m) > 1e5:
            raise ConfigError(f"model.ground_z_m = {self.ground_z_m!r} is out of range; allowed [-1e5, 1e5] m")
        object.__setattr__(self, "ground_z_m", float(self.ground_z_m))
        s = self.segments
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or not 1 <= s <= 100:
            raise ConfigError(f"model.segments = {s!r} is out of range; allowed an integer in [1, 100]")
        if not _is_number(self.max_extent_m) or not 1.0 <= self.max_extent_m <= 1e5:
            raise ConfigError(f"model.max_extent_m = {self.max_extent_m!r} is out of range; allowed [1, 1e5] m")
        object.__setattr__(self, "max_extent_m", float(self.max_extent_m))
        b = self.bridge
        if isinstance(b, Mapping):
            names = set(BridgeParams.__dataclass_fields__)
            bad = sorted(set(b) - names)
            if bad:
                raise ConfigError(f"unknown key 'model.bridge.{bad[0]}'; valid keys: {', '.join(sorted(names))}")
            b = BridgeParams(**dict(b))
            object.__setattr__(self, "bridge", b)
        if not isinstance(b, BridgeParams):
            raise ConfigError(f"model.bridge must be a table of bridge dimensions, got {b!r}")
        if self.is_builtin:
            for key, default in (("units", "m"), ("scale", 1.0), ("up_axis", "z"), ("rotate_z_deg", 0.0),
                                 ("remesh_max_edge_m", 0.0)):
                if getattr(self, key) != default:
                    raise ConfigError(
                        f"model.{key} = {getattr(self, key)!r} applies to mesh files only; the built-in bridge is "
                        f"sized by [model.bridge] (and oriented on the globe by geo.heading_deg)"
                    )

    @property
    def is_builtin(self) -> bool:
        """True when the source is the built-in reference bridge."""
        return self.source.strip().lower() == "builtin"


@dataclass(frozen=True, slots=True)
class ShellDrop:
    """A closed shell removed (or flipped) by the hidden-shell pass."""

    faces: int
    area_m2: float
    volume_m3: float
    action: str  # "dropped: cavity", "dropped: enclosed", "flipped: inside out"


@dataclass(frozen=True, slots=True)
class LoadReport:
    """What loading changed (plain values, JSON-ready).

    Attributes
    ----------
    source : str
        ``"builtin"`` or the resolved file path.
    faces_in, faces_out : int
        Target faces as read and as returned.
    degenerate_dropped, duplicate_dropped : int
        Faces removed by those passes.
    shells : tuple of ShellDrop
        Closed shells dropped or flipped.
    ground_contact_dropped : int
        Downward faces lying on the ground plane, removed.
    ground_contact_area_m2 : float
        Their area.
    faces_below_ground : int
        Target faces with a vertex below ``ground_z_m`` (a warning was logged).
    scale_applied : float
        Metres per file unit times ``scale``.
    bounds_m : tuple of two 3-tuples
        Target bounding box after loading.
    extents_m : tuple of 3 float
        Its size.
    area_m2 : float
        Target area.
    face_area_min_m2, face_area_median_m2, face_area_max_m2 : float
        Face area statistics of the target.
    obstacle_faces : int
        Faces of all obstacles (with the ground).
    winding_fixed_faces : int
        Faces of closed shells re-wound to agree with their shell (``orient_normals``).
    """

    source: str
    faces_in: int
    faces_out: int
    degenerate_dropped: int = 0
    duplicate_dropped: int = 0
    shells: tuple[ShellDrop, ...] = ()
    ground_contact_dropped: int = 0
    ground_contact_area_m2: float = 0.0
    faces_below_ground: int = 0
    scale_applied: float = 1.0
    bounds_m: tuple[tuple[float, float, float], tuple[float, float, float]] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    extents_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    area_m2: float = 0.0
    face_area_min_m2: float = 0.0
    face_area_median_m2: float = 0.0
    face_area_max_m2: float = 0.0
    obstacle_faces: int = 0
    winding_fixed_faces: int = 0


# ---------------------------------------------------------------------------------------------
# reading


def _read_raw(path: Path, what: str) -> trimesh.Trimesh:
    """Read a mesh file with no processing; one MeshError naming the file on any failure."""
    if not path.exists():
        raise MeshError(f"{what} file {path} does not exist (paths are relative to the site file's folder)")
    if not path.is_file():
        raise MeshError(f"{what} file {path} is not a file")
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in _FORMATS:
        raise MeshError(
            f"{what} file {path}: unsupported format {path.suffix or '(no suffix)'!r}; use one of "
            + ", ".join("." + f for f in _FORMATS)
        )
    try:
        text = _without_bom(path, fmt)
        if text is None:
            loaded = trimesh.load(str(path), file_type=fmt, process=False)
        else:  # the same file after its byte-order mark (materials and buffers still found beside it)
            loaded = trimesh.load(text, file_type=fmt, process=False,
                                  resolver=trimesh.resolvers.FilePathResolver(str(path)))
    except Exception as exc:  # trimesh raises many types for corrupt files
        raise MeshError(f"{what} file {path} cannot be read as {fmt.upper()}: {type(exc).__name__}: {exc}") from exc
    if isinstance(loaded, trimesh.Scene):
        meshes = [g for g in loaded.geometry.values() if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        if not meshes:
            raise MeshError(f"{what} file {path} contains no triangle faces (empty scene or only points/lines)")
        try:
            loaded = loaded.to_mesh()
        except Exception as exc:
            raise MeshError(f"{what} file {path}: cannot flatten the scene: {type(exc).__name__}: {exc}") from exc
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshError(f"{what} file {path} contains no triangle faces (found a {type(loaded).__name__})")
    if len(loaded.faces) == 0:
        raise MeshError(f"{what} file {path} contains no faces (empty mesh)")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        raise MeshError(
            f"{what} file {path} has {int(bad.sum())} vertices with NaN or infinite coordinates "
            f"(first at vertex {int(np.flatnonzero(bad)[0])}); repair the file"
        )
    faces = np.asarray(loaded.faces, dtype=np.int64)
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError(f"{what} file {path} has faces that refer to missing vertices")
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)


def _without_bom(path: Path, fmt: str) -> io.BytesIO | None:
    """The bytes of a text mesh file after a leading UTF-8 byte-order mark; None when it has none."""
    if fmt not in _TEXT_FORMATS:
        return None
    with open(path, "rb") as fh:
        if fh.read(len(_BOM)) != _BOM:
            return None
    data = path.read_bytes()
    if fmt == "stl" and len(data) >= 84 and 84 + 50 * int.from_bytes(data[80:84], "little") == len(data):
        return None   # a binary STL whose free-form 80-byte header happens to start with those bytes
    return io.BytesIO(data[len(_BOM):])


def _check_origin_offset(bounds_m: NDArray[np.float64], source: str, table: str,
                         translate_m: Sequence[float]) -> None:
    """Refuse a model reaching farther than :data:`MAX_ORIGIN_OFFSET_M` from the local origin (map coordinates)."""
    b = np.asarray(bounds_m, np.float64)
    corners_xy = np.array([[x, y] for x in b[:, 0] for y in b[:, 1]])
    reach = float(np.max(np.hypot(corners_xy[:, 0], corners_xy[:, 1])))
    if reach <= MAX_ORIGIN_OFFSET_M:
        return
    centre = 0.5 * (b[0] + b[1])
    t = np.asarray(translate_m, np.float64)
    fix = [float(t[0] - round(float(centre[0]))), float(t[1] - round(float(centre[1]))), float(t[2])]
    raise MeshError(
        f"{source} lies {reach:,.0f} m from the local origin (its centre at x = {centre[0]:,.1f}, "
        f"y = {centre[1]:,.1f} m; at most {MAX_ORIGIN_OFFSET_M:,.0f} m allowed): its coordinates look like a map "
        f"projection (UTM, a state plane), not a local frame. Move it to the origin with {table}.translate_m = "
        f"[{fix[0]:.1f}, {fix[1]:.1f}, {fix[2]:g}] and set geo.lat_deg / geo.lon_deg to the place that lands on "
        f"the origin (the model's point x = {round(float(centre[0])):,}, y = {round(float(centre[1])):,} m)")


def _transform_matrix(scale: float, up_axis: str, rotate_z_deg: float, translate_m: Sequence[float]) -> NDArray[np.float64]:
    """(4, 4) float64: scale, then Y-up fix, then rotation about z, then translation."""
    m = np.diag([scale, scale, scale, 1.0])
    if up_axis == "y":
        m = trimesh.transformations.rotation_matrix(math.pi / 2.0, [1.0, 0.0, 0.0]) @ m
    if rotate_z_deg:
        m = trimesh.transformations.rotation_matrix(math.radians(rotate_z_deg), [0.0, 0.0, 1.0]) @ m
    m = trimesh.transformations.translation_matrix(translate_m) @ m
    return m


def _check_extent(mesh: trimesh.Trimesh, path: Path, what: str, table: str, units: str, scale: float,
                  max_extent_m: float) -> None:
    """Refuse a model whose size is absurd for its declared units, suggesting the likely unit."""
    ext = float(mesh.extents.max())
    if _MIN_EXTENT_M <= ext <= max_extent_m:
        return
    raw = ext / (UNIT_TO_M[units] * scale)
    plausible = {u: raw * f * scale for u, f in UNIT_TO_M.items()
                 if u != units and _MIN_EXTENT_M <= raw * f * scale <= max_extent_m}
    here = f'largest extent {ext:.6g} m with {table}.units = "{units}"' + (f" and scale = {scale:g}" if scale != 1 else "")
    if plausible:
        best = min(plausible, key=lambda u: abs(math.log(plausible[u] / 20.0)))
        hint = f'if the file is in {_UNIT_NAMES[best]} set units = "{best}" (largest extent {plausible[best]:.4g} m)'
    else:
        hint = "check units and scale"
    if ext > max_extent_m:
        raise MeshError(f"{what} file {path}: {here} exceeds max_extent_m = {max_extent_m:g}; {hint}")
    raise MeshError(f"{what} file {path}: {here} is too small for a structure (< {_MIN_EXTENT_M} m); {hint}")


def load_mesh(path: Path, *, units: str = "m", scale: float = 1.0, up_axis: str = "z", rotate_z_deg: float = 0.0,
              translate_m: Sequence[float] = (0.0, 0.0, 0.0), max_extent_m: float = 2000.0,
              what: str = "model", table: str = "model") -> trimesh.Trimesh:
    """Read a mesh file and bring it into the local frame (steps 1-4 of the module docstring).

    Parameters
    ----------
    path : Path
        The file (OBJ, STL, PLY, OFF, GLB, GLTF).
    units, scale, up_axis, rotate_z_deg, translate_m, max_extent_m
        As in :class:`ModelConfig`.
    what, table : str
        Words used in error messages ("model"/"obstacle", "model"/"obstacles").

    Returns
    -------
    trimesh.Trimesh
        Vertices (n, 3) float64 in metres, faces as read (not merged).

    Raises
    ------
    MeshError
        Missing, unreadable or unsupported file; no faces; NaN/inf vertices;
        absurd size for the declared units; farther than :data:`MAX_ORIGIN_OFFSET_M`
        from the local origin (map coordinates: the message gives the ``translate_m`` to use).
        A leading UTF-8 byte-order mark of a text format is skipped.
    """
    mesh = _read_raw(Path(path), what)
    s = UNIT_TO_M[units] * scale
    mesh.apply_transform(_transform_matrix(s, up_axis, rotate_z_deg, translate_m))
    _check_extent(mesh, Path(path), what, table, units, scale, max_extent_m)
    _check_origin_offset(mesh.bounds, f"{what} file {path}", table, translate_m)
    return mesh


# ---------------------------------------------------------------------------------------------
# cleaning


def _clean(mesh: trimesh.Trimesh, drop_degenerate: bool, drop_duplicates: bool) -> tuple[trimesh.Trimesh, int, int]:
    """Merge coincident vertices, drop degenerate and duplicate faces. Returns (mesh, n_degenerate, n_duplicate)."""
    mesh = mesh.copy()
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    n_deg = n_dup = 0
    if drop_degenerate:
        f = mesh.faces
        repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
        area = mesh.area_faces
        ext = float(mesh.extents.max()) if len(mesh.vertices) else 1.0
        keep = ~repeated & (area > (1e-9 * ext) ** 2)
        n_deg = int((~keep).sum())
        if n_deg:
            mesh.update_faces(keep)
    if drop_duplicates and len(mesh.faces):
        _, first = np.unique(np.sort(mesh.faces, axis=1), axis=0, return_index=True)
        keep = np.zeros(len(mesh.faces), dtype=bool)
        keep[first] = True
        n_dup = int((~keep).sum())
        if n_dup:
            mesh.update_faces(keep)
    mesh.remove_unreferenced_vertices()
    return mesh, n_deg, n_dup


def _winding_number(points: NDArray[np.float64], triangles: NDArray[np.float64], chunk: int = 200_000) -> NDArray[np.float64]:
    """Generalised winding number of a triangle soup at points (1 inside a closed outward shell, 0 outside).

    Parameters
    ----------
    points : (m, 3) float64
    triangles : (t, 3, 3) float64

    Returns
    -------
    (m,) float64
    """
    out = np.zeros(len(points))
    per = max(1, chunk // max(1, len(triangles)))
    for s in range(0, len(points), per):
        p = points[s:s + per, None, None, :]
        d = triangles[None, :, :, :] - p  # (m, t, 3, 3)
        a, b, c = d[..., 0, :], d[..., 1, :], d[..., 2, :]
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        det = np.einsum("mti,mti->mt", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("mti,mti->mt", a, b) * lc + np.einsum("mti,mti->mt", a, c) * lb
               + np.einsum("mti,mti->mt", b, c) * la)
        out[s:s + per] = (2.0 * np.arctan2(det, den)).sum(axis=1) / (4.0 * math.pi)
    return out


def orient_closed_shells(faces: NDArray[np.int64], vertices: NDArray[np.float64], outward: bool
                         ) -> tuple[NDArray[np.int64], int]:
    """Give every closed, orientable shell a consistent winding (and, with ``outward``, a positive volume).

    A shell is a set of faces connected through shared edges; it is closed
    when each of its edges is shared by exactly two of its faces. Such a
    shell is re-wound by a breadth-first walk from its first face: a
    neighbour whose shared edge runs the same way is flipped. A shell that
    cannot be wound consistently (non-orientable) and open parts are left
    as they are.

    Parameters
    ----------
    faces : (f, 3) int64
    vertices : (v, 3) float64
        Metres.
    outward : bool
        Also flip a closed shell whose signed volume is negative.

    Returns
    -------
    faces : (f, 3) int64
        Same faces and order, some reversed.
    n_changed : int
        Faces reversed.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    faces = np.asarray(faces, dtype=np.int64)
    nf = faces.shape[0]
    if nf == 0:
        return faces, 0
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    undirected = np.sort(directed, axis=1)
    nv = int(faces.max()) + 1
    key = undirected[:, 0] * nv + undirected[:, 1]
    order = np.argsort(key, kind="stable")
    ks = key[order]
    uniq, start, count = np.unique(ks, return_index=True, return_counts=True)
    # pairs of faces sharing an edge used exactly twice
    two = start[count == 2]
    e1, e2 = order[two], order[two + 1]
    f1, f2 = e1 // 3, e2 // 3
    same_dir = directed[e1, 0] == directed[e2, 0]  # both faces run the edge the same way: inconsistent
    # faces with an edge used once or more than twice belong to no closed shell
    open_face = np.zeros(nf, bool)
    bad = start[count != 2]
    for s_, c_ in zip(bad.tolist(), count[count != 2].tolist()):
        open_face[order[s_:s_ + c_] // 3] = True
    graph = coo_matrix((np.ones(f1.size), (f1, f2)), shape=(nf, nf)).tocsr()
    ncomp, label = connected_components(graph, directed=False)
    comp_open = np.bincount(label, weights=open_face, minlength=ncomp) > 0
    comp_mixed = np.bincount(label[f1], weights=same_dir, minlength=ncomp) > 0
    flip = np.zeros(nf, bool)
    first = np.full(ncomp, nf, np.int64)
    np.minimum.at(first, label, np.arange(nf))
    for k in np.flatnonzero(~comp_open & comp_mixed).tolist():
        sel = np.flatnonzero(label[f1] == k)
        parity = {}
        for a, b, sd in zip(f1[sel].tolist(), f2[sel].tolist(), same_dir[sel].tolist()):
            parity[(a, b)] = sd
            parity[(b, a)] = sd
        order_k, pred = breadth_first_order(graph, int(first[k]), directed=False, return_predecessors=True)
        fk = np.zeros(nf, bool)
        for node in order_k[1:].tolist():
            prev = int(pred[node])
            fk[node] = fk[prev] ^ parity[(prev, node)]
        if np.any((fk[f1[sel]] ^ fk[f2[sel]]) != same_dir[sel]):
            continue  # non-orientable: leave it
        flip |= fk
    if outward:
        tri = vertices[faces]
        vol_face = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
        vol = np.bincount(label, weights=np.where(flip, -vol_face, vol_face), minlength=ncomp)
        inside_out = ~comp_open & (vol < 0)
        # a mixed shell left alone (non-orientable) has no meaningful volume sign
        inside_out &= ~comp_mixed | np.bincount(label, weights=flip, minlength=ncomp).astype(bool)
        flip ^= inside_out[label]
    changed = int(flip.sum())
    out = faces.copy()
    out[flip] = out[flip][:, ::-1]
    return out, changed


def _hidden_shells(mesh: trimesh.Trimesh, flip_inside_out: bool = True) -> tuple[trimesh.Trimesh, list[ShellDrop]]:
    """Drop closed shells enclosed by another closed shell; flip inside-out closed shells enclosed by nothing."""
    faces = mesh.faces
    nf = len(faces)
    labels = trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=nf)
    ncomp = int(labels.max()) + 1 if nf else 0
    if ncomp == 0:
        return mesh, []
    # closed and consistently wound: every directed edge has exactly one reverse twin and no repeat
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    nv = len(mesh.vertices)
    key = directed[:, 0] * nv + directed[:, 1]
    rkey = directed[:, 1] * nv + directed[:, 0]
    uniq, counts = np.unique(key, return_counts=True)
    cnt = counts[np.searchsorted(uniq, key)]
    pos = np.searchsorted(uniq, rkey)
    pos = np.clip(pos, 0, len(uniq) - 1)
    rcnt = np.where(uniq[pos] == rkey, counts[pos], 0)
    bad_edge = (cnt != 1) | (rcnt != 1)
    edge_label = np.repeat(labels, 3)
    closed = np.bincount(edge_label[bad_edge], minlength=ncomp) == 0
    tri = mesh.triangles
    vol_face = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    volume = np.bincount(labels, weights=vol_face, minlength=ncomp)
    area = np.bincount(labels, weights=mesh.area_faces, minlength=ncomp)
    nface = np.bincount(labels, minlength=ncomp)
    comp_faces = [np.flatnonzero(labels == k) for k in range(ncomp)] if closed.any() else []
    containers = [k for k in range(ncomp) if closed[k] and volume[k] > 0]
    drops: list[ShellDrop] = []
    keep = np.ones(nf, dtype=bool)
    flip = np.zeros(nf, dtype=bool)
    for k in np.flatnonzero(closed):
        fk = comp_faces[k]
        vk = np.unique(faces[fk])
        lo, hi = mesh.vertices[vk].min(axis=0), mesh.vertices[vk].max(axis=0)
        sample = mesh.vertices[vk[np.linspace(0, len(vk) - 1, min(len(vk), 32)).astype(np.int64)]]
        enclosed = False
        for c in containers:
            if c == k or abs(volume[c]) <= abs(volume[k]):
                continue
            fc = comp_faces[c]
            vc = mesh.vertices[np.unique(faces[fc])]
            if np.any(lo < vc.min(axis=0)) or np.any(hi > vc.max(axis=0)):
                continue
            if np.all(_winding_number(sample, tri[fc]) > 0.5):
                enclosed = True
                break
        if enclosed:
            keep[fk] = False
            action = "dropped: cavity" if volume[k] < 0 else "dropped: enclosed"
        elif volume[k] < 0 and flip_inside_out:
            flip[fk] = True
            action = "flipped: inside out"
        else:
            continue
        drops.append(ShellDrop(faces=int(nface[k]), area_m2=float(area[k]), volume_m3=float(volume[k]), action=action))
        log.info("closed shell of %d faces, %.1f m2, volume %.3g m3: %s", nface[k], area[k], volume[k], action)
    if not drops:
        return mesh, drops
    new_faces = faces.copy()
    new_faces[flip] = new_faces[flip][:, ::-1]
    out = trimesh.Trimesh(vertices=mesh.vertices, faces=new_faces[keep], process=False)
    out.remove_unreferenced_vertices()
    return out, drops


def refine_to_edge_length(vertices: NDArray[np.float64], faces: NDArray[np.int64], max_edge_m: float,
                          max_faces: int = _MAX_REFINED_FACES) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Bisect each face across its longest edge until no edge is longer than ``max_edge_m``.

    Face-local longest-edge bisection: a sliver of length L is cut into about
    ``2 L / max_edge_m`` pieces along its length (``trimesh.remesh.subdivide_to_size``
    cuts every face into 4, giving ``(L / max_edge_m)**2`` ever thinner slivers).
    Midpoints of a shared edge are bit-identical and are merged, so where both
    faces along an edge split it the mesh stays connected; where only one does
    (its neighbour was already short enough) a T-junction is left. The surface
    and the winding are unchanged; a watertight input is generally NOT
    watertight afterwards (a conforming version cascaded to ~10x more faces on
    the CAD bridges, so it was not kept). Slivers stay slivers: this bounds edge
    length, it does not improve triangle shape.

    Parameters
    ----------
    vertices : (n, 3) float64
        Metres.
    faces : (f, 3) int64
    max_edge_m : float
        Longest edge allowed, > 0.
    max_faces : int
        Refuse (MeshError) before the face count would exceed this.

    Returns
    -------
    vertices : (n', 3) float64
    faces : (f', 3) int64
        Same winding as the input faces.
    """
    if not max_edge_m > 0:
        raise ValueError(f"max_edge_m must be > 0, got {max_edge_m!r}")
    v = np.asarray(vertices, dtype=np.float64)
    done = [np.zeros((0, 3), dtype=np.int64)]
    todo = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    n_done = 0
    new_v = [v]
    n_v = len(v)
    allv = v
    for _ in range(200):
        if len(todo) == 0:
            break
        tri = allv[todo]
        length = np.linalg.norm(tri[:, [1, 2, 0]] - tri, axis=2)  # edge k = (k, k+1)
        k = np.argmax(length, axis=1)
        long = length[np.arange(len(todo)), k] > max_edge_m
        done.append(todo[~long])
        n_done += int((~long).sum())
        todo, k = todo[long], k[long]
        if n_done + 2 * len(todo) > max_faces:
            raise MeshError(
                f"remeshing to remesh_max_edge_m = {max_edge_m:g} m would exceed {max_faces} faces; "
                "use a larger remesh_max_edge_m"
            )
        if len(todo) == 0:
            break
        r = (np.arange(3)[None, :] + k[:, None]) % 3
        a, b, c = (todo[np.arange(len(todo)), r[:, i]] for i in range(3))
        mid = 0.5 * (allv[a] + allv[b])
        m_id = n_v + np.arange(len(todo))
        n_v += len(todo)
        new_v.append(mid)
        allv = np.concatenate([allv, mid])
        todo = np.concatenate([np.column_stack([a, m_id, c]), np.column_stack([m_id, b, c])])
    done.append(todo)
    f = np.concatenate(done)
    # merge the bit-identical midpoints of shared edges
    uniq, inverse = np.unique(allv, axis=0, return_inverse=True)
    return uniq, inverse.reshape(-1)[f].astype(np.int64)


def face_weights(centroids_m: NDArray[np.float64], zones: Sequence[FocusZone]) -> NDArray[np.int32]:
    """Required distinct views per face: the largest weight of the zones containing its centroid, else 1.

    Parameters
    ----------
    centroids_m : (f, 3) float64
    zones : sequence of FocusZone

    Returns
    -------
    (f,) int32
    """
    c = np.asarray(centroids_m, dtype=np.float64).reshape(-1, 3)
    w = np.ones(len(c), dtype=np.int32)
    for z in zones:
        inside = np.all((c >= np.asarray(z.min_m)) & (c <= np.asarray(z.max_m)), axis=1)
        w[inside] = np.maximum(w[inside], z.weight)
    return w


# ---------------------------------------------------------------------------------------------
# the public loader


def _resolve(source: str, base_dir: Path) -> Path:
    p = Path(source).expanduser()
    return p if p.is_absolute() else Path(base_dir) / p


def load_structure(model: ModelConfig, obstacles: Sequence[ObstacleConfig] = (),
                   focus_zones: Sequence[FocusZone] = (), base_dir: Path = Path("."), *,
                   progress: Callable[[str, float], None] | None = None) -> tuple[Structure, LoadReport]:
    """Load the structure to inspect, clean it and attach obstacles and face weights.

    Parameters
    ----------
    model : ModelConfig
        The ``[model]`` table.
    obstacles : sequence of ObstacleConfig
        The ``[[obstacles]]`` entries.
    focus_zones : sequence of FocusZone
        The ``[[focus_zones]]`` entries.
    base_dir : Path
        Folder that relative ``source`` paths are resolved against (the site file's folder).
    progress : callable(stage: str, fraction: float), optional
        ``"load"`` after each step of a mesh file (read, cleaned, re-wound,
        hidden shells dropped); ``"load.remesh"`` after each facet remeshed.
        (Reading the file is one trimesh call: 12 s for a 750k-face OBJ.)

    Returns
    -------
    structure : Structure
        Target mesh (metres, z up), obstacles (the given meshes plus the
        ground rectangle when ``model.ground``), face weights, segment edges.
    report : LoadReport
        What was changed.

    Raises
    ------
    MeshError
        One clear message naming the file for any unusable model or obstacle.
    """
    base_dir = Path(base_dir)
    shells: list[ShellDrop] = []
    n_deg = n_dup = 0
    n_wound = 0

    def step(stage: str, fraction: float) -> None:
        if progress is not None:
            progress(stage, fraction)

    if model.is_builtin:
        bridge = build_reference_bridge(model.bridge)
        target = bridge.target.copy()
        t = np.asarray(model.translate_m)
        if np.any(t):
            target.apply_translation(t)
        _check_origin_offset(target.bounds, "the built-in bridge", "model", model.translate_m)
        segment_edges = np.asarray(bridge.span_edges_x_m) + t[0]
        source = "builtin"
        name = "reference bridge"
        faces_in = len(target.faces)
        scale_applied = 1.0
    else:
        path = _resolve(model.source, base_dir)
        source = str(path)
        name = path.stem
        raw = load_mesh(path, units=model.units, scale=model.scale, up_axis=model.up_axis,
                        rotate_z_deg=model.rotate_z_deg, translate_m=model.translate_m,
                        max_extent_m=model.max_extent_m)
        faces_in = len(raw.faces)
        scale_applied = UNIT_TO_M[model.units] * model.scale
        step("load", 0.4)
        target, n_deg, n_dup = _clean(raw, model.drop_degenerate, model.drop_duplicates)
        if len(target.faces) == 0:
            raise MeshError(f"model file {path}: no faces left after dropping degenerate and duplicate faces")
        step("load", 0.6)
        if model.orient_normals != "none":
            wound, n_wound = orient_closed_shells(target.faces, target.vertices, outward=not model.drop_hidden_shells)
            if n_wound:
                log.info("re-wound %d faces of closed shells to a consistent%s winding", n_wound,
                         "" if model.drop_hidden_shells else " outward")
                target = trimesh.Trimesh(vertices=target.vertices, faces=wound, process=False)
        step("load", 0.7)
        if model.drop_hidden_shells:
            target, shells = _hidden_shells(target, flip_inside_out=model.orient_normals != "none")
        step("load", 0.9)
        if model.remesh_max_edge_m > 0 and model.remesh == "uniform":
            rm = remesh_uniform(target.vertices, target.faces, model.remesh_max_edge_m,
                                progress=None if progress is None else (lambda f: step("load.remesh", f)))
            target = trimesh.Trimesh(vertices=np.array(rm.vertices), faces=np.array(rm.faces), process=False)
        elif model.remesh_max_edge_m > 0:
            v, f = refine_to_edge_length(target.vertices, target.faces, model.remesh_max_edge_m)
            target = trimesh.Trimesh(vertices=v, faces=f, process=False)
        lo, hi = target.bounds[:, 0]
        segment_edges = np.linspace(lo, hi, model.segments + 1)

    n_contact = 0
    contact_area = 0.0
    z = model.ground_z_m
    if model.ground:
        vz = target.vertices[target.faces][:, :, 2]
        on_ground = np.all(np.abs(vz - z) <= _GROUND_TOL_M, axis=1) & (target.face_normals[:, 2] < -0.99)
        n_contact = int(on_ground.sum())
        if n_contact:
            contact_area = float(target.area_faces[on_ground].sum())
            if n_contact == len(target.faces):
                raise MeshError(f"model {source}: every face lies flat on the ground plane z = {z:g} m")
            target = trimesh.Trimesh(vertices=target.vertices, faces=target.faces[~on_ground], process=False)
            target.remove_unreferenced_vertices()
            log.info("dropped %d downward faces (%.2f m2) lying on the ground z = %g m", n_contact, contact_area, z)
    below = target.vertices[target.faces][:, :, 2].min(axis=1) < z - _GROUND_TOL_M
    n_below = int(below.sum())
    if n_below:
        log.warning(
            "model %s: %d of %d faces reach below the ground z = %g m (lowest z = %.3f m); the ground plane cuts "
            "the structure: raise it with model.translate_m = [0, 0, %.3f] or lower model.ground_z_m",
            source, n_below, len(target.faces), z, target.bounds[0, 2], z - target.bounds[0, 2],
        )

    obstacle_meshes = []
    for i, ob in enumerate(obstacles):
        opath = _resolve(ob.source, base_dir)
        m = load_mesh(opath, units=ob.units, scale=ob.scale, up_axis=ob.up_axis, rotate_z_deg=ob.rotate_z_deg,
                      translate_m=ob.translate_m, max_extent_m=model.max_extent_m, what=f"obstacles[{i}]",
                      table="obstacles")
        m, _, _ = _clean(m, True, True)
        if ob.remesh_max_edge_m > 0:
            v, f = refine_to_edge_length(m.vertices, m.faces, ob.remesh_max_edge_m)
            m = trimesh.Trimesh(vertices=v, faces=f, process=False)
        obstacle_meshes.append(m)
    if model.ground:
        all_bounds = np.vstack([target.bounds] + [m.bounds for m in obstacle_meshes])
        bounds = np.array([all_bounds.min(axis=0), all_bounds.max(axis=0)])
        obstacle_meshes.append(make_ground_plane(bounds, z, _GROUND_MARGIN_M))
    obstacles_mesh = trimesh.util.concatenate(obstacle_meshes) if obstacle_meshes else None

    weights = face_weights(target.triangles_center, focus_zones)
    structure = Structure(
        target=target, obstacles=obstacles_mesh, face_weight=weights, double_sided=model.double_sided,
        ground_z_m=z, segment_edges_m=np.asarray(segment_edges, dtype=np.float64), name=name,
    )
    area = target.area_faces
    b = target.bounds
    report = LoadReport(
        source=source, faces_in=int(faces_in), faces_out=int(len(target.faces)), degenerate_dropped=n_deg,
        duplicate_dropped=n_dup, shells=tuple(shells), ground_contact_dropped=n_contact,
        ground_contact_area_m2=contact_area, faces_below_ground=n_below, scale_applied=float(scale_applied),
        bounds_m=(tuple(float(x) for x in b[0]), tuple(float(x) for x in b[1])),  # type: ignore[arg-type]
        extents_m=tuple(float(x) for x in b[1] - b[0]),  # type: ignore[arg-type]
        area_m2=float(area.sum()), face_area_min_m2=float(area.min()), face_area_median_m2=float(np.median(area)),
        face_area_max_m2=float(area.max()),
        obstacle_faces=int(len(obstacles_mesh.faces)) if obstacles_mesh is not None else 0,
        winding_fixed_faces=int(n_wound),
    )
    log.info("loaded %s: %d -> %d faces, %.1f m2, extents %s m", source, faces_in, report.faces_out,
             report.area_m2, np.round(b[1] - b[0], 3).tolist())
    return structure, report
