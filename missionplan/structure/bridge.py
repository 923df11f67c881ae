"""The built-in reference bridge: a parametric three-span skewed girder bridge.

The bridge follows the one in the paper (Zhao, Lu, Alipour): 25.3 m long in
three spans, 15 deg skew, two lanes, a slab deck on girders, two pier bents
(a cap beam on columns) and two abutments, about 4 m clearance above the
ground. Every size is a field of :class:`BridgeParams`.

Frame and placement
-------------------
Metres, right-handed, z up, the ground at z = 0. The main axis is +x and the
deck centreline is the line y = 0: along that line the deck runs from x = 0
to x = ``sum(span_lengths_m)`` (25.3 m), so the structure is *not* centred at
the origin. Pier bents, abutments and the deck ends are skewed in plan: they
lie on the lines ``x = x_c + y * tan(skew_deg)``, so the bounding box in x
is wider than the span by ``deck_width_m * tan(skew_deg)``.

How the surface is built (no boolean engine needed)
---------------------------------------------------
``trimesh.boolean.union`` needs ``manifold3d``, which is not installed here,
so the union is built exactly in a sheared frame instead. With
``u = x - y * tan(skew)``, ``v = y``, every part of the bridge (deck slab,
girders, pier caps, columns, abutments) is an axis-aligned box in (u, v, z).
The box corners define a rectilinear lattice, refined so that no lattice
step is longer than ``face_size_m``; a lattice cell is solid when it lies in
any box. The outer surface is exactly the set of cell faces between a solid
and an empty cell: one closed 2-manifold shell, with no faces inside parts
and no coplanar overlaps, built from lattice squares that are each split in
two triangles. Shared lattice points are shared vertices, so the shell is
watertight by construction. The shear ``x = u + v tan(skew)`` has
determinant 1: it keeps volumes and the orientation of the normals.
Triangles are about ``face_size_m**2 / 2`` (0.18 m2 at the default
0.6 m; lattice steps shorter than ``face_size_m`` give smaller ones).
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, fields
from typing import Any
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import NDArray

from missionplan.io import write_atomic
from missionplan.errors import ConfigError, MeshError
from missionplan.arrays import readonly

__all__ = [
    "BridgeParams",
    "BridgeMeshes",
    "build_reference_bridge",
    "make_ground_plane",
    "save_mesh",
]

log = logging.getLogger(__name__)

_SAVE_FORMATS = ("obj", "stl", "ply", "off", "glb")


def _check_range(key: str, value: float, lo: float, hi: float, *, integer: bool = False) -> None:
    """Raise ConfigError naming ``model.bridge.<key>`` unless lo <= value <= hi."""
    kind = "an integer" if integer else "a number"
    ok_type = isinstance(value, (int, np.integer)) if integer else isinstance(value, (int, float, np.number))
    if isinstance(value, bool) or not ok_type:
        raise ConfigError(f"model.bridge.{key} must be {kind} in [{lo}, {hi}], got {value!r}")
    if not (math.isfinite(float(value)) and lo <= value <= hi):
        raise ConfigError(f"model.bridge.{key} = {value!r} is out of range; allowed [{lo}, {hi}]")


@dataclass(frozen=True, kw_only=True, slots=True)
class BridgeParams:
    """Dimensions of the built-in reference bridge (TOML ``[model.bridge]``), metres and degrees.

    Attributes
    ----------
    span_lengths_m : tuple of float
        Span lengths along the centreline, pier centre to pier centre (the
        end spans from the deck ends). Default 8.0 + 9.3 + 8.0 = 25.3 m.
    skew_deg : float
        Plan angle between the pier bents / abutments and the y axis.
    deck_width_m : float
        Out-to-out deck width (two lanes with shoulders, ~9 m).
    slab_thickness_m : float
        Deck slab thickness.
    girder_count : int
        Number of longitudinal girders under the slab.
    girder_width_m, girder_depth_m : float
        Girder web width and depth below the slab.
    girder_edge_m : float
        Distance from a deck edge to the centre of the outer girder (overhang).
    clearance_m : float
        Height of the girder soffits above the ground (z = 0).
    cap_width_m, cap_depth_m, cap_length_m : float
        Pier cap beam size: along the span (u), vertical, along the skewed bent.
    column_count : int
        Columns per pier bent.
    column_width_m : float
        Side of the (skewed-square) columns.
    column_spacing_m : float
        Centre-to-centre column spacing along the bent.
    abutment_width_m : float
        Abutment thickness along the span; the abutments stand under the deck ends.
    face_size_m : float
        Largest lattice step of the remeshed surface; triangles are about
        ``face_size_m**2 / 2``.
    ground_margin_m : float
        How far the ground rectangle reaches beyond the bridge's bounding box.
    """

    span_lengths_m: tuple[float, ...] = (8.0, 9.3, 8.0)
    skew_deg: float = 15.0
    deck_width_m: float = 9.0
    slab_thickness_m: float = 0.3
    girder_count: int = 4
    girder_width_m: float = 0.5
    girder_depth_m: float = 0.8
    girder_edge_m: float = 0.9
    clearance_m: float = 4.0
    cap_width_m: float = 1.4
    cap_depth_m: float = 0.9
    cap_length_m: float = 8.4
    column_count: int = 3
    column_width_m: float = 0.8
    column_spacing_m: float = 2.4
    abutment_width_m: float = 1.0
    face_size_m: float = 0.6
    ground_margin_m: float = 10.0

    def __post_init__(self) -> None:
        spans = self.span_lengths_m
        if isinstance(spans, (str, bytes)) or not hasattr(spans, "__len__"):
            raise ConfigError(f"model.bridge.span_lengths_m must be a list of 1 to 10 lengths, got {spans!r}")
        if not 1 <= len(spans) <= 10:
            raise ConfigError(f"model.bridge.span_lengths_m must have 1 to 10 spans, got {len(spans)}")
        for s in spans:
            _check_range("span_lengths_m", s, 2.0, 200.0)
        object.__setattr__(self, "span_lengths_m", tuple(float(s) for s in spans))
        _check_range("skew_deg", self.skew_deg, -45.0, 45.0)
        _check_range("deck_width_m", self.deck_width_m, 2.0, 60.0)
        _check_range("slab_thickness_m", self.slab_thickness_m, 0.05, 3.0)
        _check_range("girder_count", self.girder_count, 1, 30, integer=True)
        _check_range("girder_width_m", self.girder_width_m, 0.05, 5.0)
        _check_range("girder_depth_m", self.girder_depth_m, 0.05, 10.0)
        _check_range("girder_edge_m", self.girder_edge_m, 0.0, 30.0)
        _check_range("clearance_m", self.clearance_m, 0.5, 100.0)
        _check_range("cap_width_m", self.cap_width_m, 0.1, 20.0)
        _check_range("cap_depth_m", self.cap_depth_m, 0.05, 20.0)
        _check_range("cap_length_m", self.cap_length_m, 0.1, 60.0)
        _check_range("column_count", self.column_count, 1, 20, integer=True)
        _check_range("column_width_m", self.column_width_m, 0.05, 20.0)
        _check_range("column_spacing_m", self.column_spacing_m, 0.0, 60.0)
        _check_range("abutment_width_m", self.abutment_width_m, 0.1, 20.0)
        _check_range("face_size_m", self.face_size_m, 0.05, 10.0)
        _check_range("ground_margin_m", self.ground_margin_m, 0.0, 1000.0)
        self._check_fit()

    def _check_fit(self) -> None:
        """Cross-field checks: every part fits where it must."""
        half_w = self.deck_width_m / 2.0
        if self.girder_count > 1 and self.girder_edge_m + self.girder_width_m / 2.0 > half_w:
            raise ConfigError(
                f"model.bridge.girder_edge_m = {self.girder_edge_m} puts the outer girders outside the "
                f"deck (deck_width_m = {self.deck_width_m}); allowed [0, {half_w - self.girder_width_m / 2.0:g}]"
            )
        if self.girder_width_m > self.deck_width_m:
            raise ConfigError(
                f"model.bridge.girder_width_m = {self.girder_width_m} is wider than the deck ({self.deck_width_m} m)"
            )
        if self.girder_count > 1:
            spacing = (self.deck_width_m - 2.0 * self.girder_edge_m) / (self.girder_count - 1)
            if spacing <= self.girder_width_m:
                raise ConfigError(
                    f"model.bridge.girder_count = {self.girder_count} girders of girder_width_m = "
                    f"{self.girder_width_m} overlap (centre spacing {spacing:.3g} m); use fewer or narrower girders"
                )
        if self.cap_depth_m >= self.clearance_m:
            raise ConfigError(
                f"model.bridge.cap_depth_m = {self.cap_depth_m} must be less than clearance_m = {self.clearance_m}"
            )
        if self.column_width_m > self.cap_width_m:
            raise ConfigError(
                f"model.bridge.column_width_m = {self.column_width_m} is wider than cap_width_m = {self.cap_width_m}"
            )
        row = (self.column_count - 1) * self.column_spacing_m + self.column_width_m
        if row > self.cap_length_m:
            raise ConfigError(
                f"model.bridge.column_spacing_m = {self.column_spacing_m}: {self.column_count} columns span "
                f"{row:g} m, longer than cap_length_m = {self.cap_length_m}"
            )
        if self.column_count > 1 and self.column_spacing_m <= self.column_width_m:
            raise ConfigError(
                f"model.bridge.column_spacing_m = {self.column_spacing_m} must exceed column_width_m = "
                f"{self.column_width_m} (columns would merge)"
            )
        edges = np.concatenate([[0.0], np.cumsum(self.span_lengths_m)])
        # abutments at both ends, caps at the interior edges: none may touch another
        lo = [0.0] + [e - self.cap_width_m / 2.0 for e in edges[1:-1]] + [edges[-1] - self.abutment_width_m]
        hi = [self.abutment_width_m] + [e + self.cap_width_m / 2.0 for e in edges[1:-1]] + [edges[-1]]
        for k in range(len(lo) - 1):
            if hi[k] >= lo[k + 1]:
                raise ConfigError(
                    f"model.bridge.span_lengths_m = {list(self.span_lengths_m)}: span {k + 1} is too short for "
                    f"the abutments (abutment_width_m = {self.abutment_width_m}) and pier caps "
                    f"(cap_width_m = {self.cap_width_m})"
                )

    @property
    def length_m(self) -> float:
        """Deck length along the centreline."""
        return float(sum(self.span_lengths_m))


@dataclass(frozen=True, slots=True, eq=False)
class BridgeMeshes:
    """The built-in bridge as meshes.

    Attributes
    ----------
    target : trimesh.Trimesh
        One closed, outward-wound shell (the surface to inspect), metres.
    ground : trimesh.Trimesh
        Flat rectangle at z = 0 reaching ``ground_margin_m`` beyond the
        bridge's bounding box (an obstacle, never a target).
    span_edges_x_m : (s + 1,) float64
        x of the deck ends and the pier centrelines along y = 0 (4 values
        for three spans), read-only.
    """

    target: trimesh.Trimesh
    ground: trimesh.Trimesh
    span_edges_x_m: NDArray[np.float64]


def make_ground_plane(bounds_m: NDArray[np.float64], ground_z_m: float, margin_m: float) -> trimesh.Trimesh:
    """Flat ground rectangle around a bounding box.

    Parameters
    ----------
    bounds_m : (2, 3) float64
        [min, max] corners of the structure's bounding box, metres.
    ground_z_m : float
        Height of the ground plane.
    margin_m : float
        How far the rectangle reaches beyond the box in x and y.

    Returns
    -------
    trimesh.Trimesh
        Two triangles facing +z.
    """
    b = np.asarray(bounds_m, dtype=np.float64)
    x0, y0 = b[0, :2] - margin_m
    x1, y1 = b[1, :2] + margin_m
    z = float(ground_z_m)
    vertices = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)


def _bridge_boxes(p: BridgeParams) -> tuple[list[tuple[float, float, float, float, float, float]], NDArray[np.float64]]:
    """Parts of the bridge as boxes (u0, u1, v0, v1, z0, z1) in the sheared frame; and the span edges in u."""
    edges = np.concatenate([[0.0], np.cumsum(p.span_lengths_m)])
    length = float(edges[-1])
    half_w = p.deck_width_m / 2.0
    z_soffit = p.clearance_m
    z_slab = z_soffit + p.girder_depth_m
    z_top = z_slab + p.slab_thickness_m
    boxes = [(0.0, length, -half_w, half_w, z_slab, z_top)]  # deck slab
    if p.girder_count == 1:
        centres = np.array([0.0])
    else:
        centres = np.linspace(-half_w + p.girder_edge_m, half_w - p.girder_edge_m, p.girder_count)
    for c in centres:
        boxes.append((0.0, length, c - p.girder_width_m / 2, c + p.girder_width_m / 2, z_soffit, z_slab))
    z_cap = z_soffit - p.cap_depth_m
    col_v = (np.arange(p.column_count) - (p.column_count - 1) / 2.0) * p.column_spacing_m
    for e in edges[1:-1]:
        boxes.append((e - p.cap_width_m / 2, e + p.cap_width_m / 2, -p.cap_length_m / 2, p.cap_length_m / 2, z_cap, z_soffit))
        for c in col_v:
            h = p.column_width_m / 2
            boxes.append((e - h, e + h, c - h, c + h, 0.0, z_cap))
    boxes.append((0.0, p.abutment_width_m, -half_w, half_w, 0.0, z_soffit))
    boxes.append((length - p.abutment_width_m, length, -half_w, half_w, 0.0, z_soffit))
    return [tuple(float(t) for t in b) for b in boxes], edges


def _refined_axis(coords: NDArray[np.float64], step_m: float, stretch: float) -> NDArray[np.float64]:
    """Sorted lattice coordinates: ``coords`` plus equal subdivisions no longer than ``step_m``.

    ``stretch`` is the true length of one coordinate unit (1 / cos(skew) for v).
    """
    c = np.unique(np.round(np.asarray(coords, dtype=np.float64), 9))
    pieces = [c[:1]]
    for a, b in zip(c[:-1], c[1:]):
        n = max(1, math.ceil((b - a) * stretch / step_m - 1e-9))
        pieces.append(np.linspace(a, b, n + 1)[1:])
    return np.concatenate(pieces)


def _lattice_surface(
    occ: NDArray[np.bool_], axes: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Outward-wound boundary triangles of the solid cells of a rectilinear lattice.

    Parameters
    ----------
    occ : (nu, nv, nz) bool
        Solid cells.
    axes : three (n_a + 1,) float64
        Lattice coordinates along each axis.

    Returns
    -------
    vertices : (n, 3) float64
        Lattice points used by the surface, in (u, v, z).
    faces : (f, 3) int64
        Two triangles per boundary cell face, counter-clockwise seen from outside.
    """
    dims = np.array([len(a) for a in axes])  # lattice points per axis
    tris = []
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3
        pad = [(0, 0)] * 3
        pad[a] = (1, 1)
        p = np.pad(occ, pad)
        lo = np.take(p, np.arange(0, p.shape[a] - 1), axis=a)
        hi = np.take(p, np.arange(1, p.shape[a]), axis=a)
        for sign, mask in ((1, lo & ~hi), (-1, ~lo & hi)):
            idx = np.argwhere(mask)  # (m, 3): plane index on axis a, cell indices on b and c
            if len(idx) == 0:
                continue
            eb = np.zeros(3, dtype=np.int64)
            eb[b] = 1
            ec = np.zeros(3, dtype=np.int64)
            ec[c] = 1
            corners = np.stack([idx, idx + eb, idx + eb + ec, idx + ec], axis=1)  # (m, 4, 3)
            keys = (corners[..., 0] * dims[1] + corners[..., 1]) * dims[2] + corners[..., 2]
            if sign > 0:
                t = np.concatenate([keys[:, [0, 1, 2]], keys[:, [0, 2, 3]]])
            else:
                t = np.concatenate([keys[:, [0, 2, 1]], keys[:, [0, 3, 2]]])
            tris.append(t)
    keys = np.concatenate(tris)
    uniq, inverse = np.unique(keys.ravel(), return_inverse=True)
    iz = uniq % dims[2]
    iv = (uniq // dims[2]) % dims[1]
    iu = uniq // (dims[2] * dims[1])
    vertices = np.column_stack([axes[0][iu], axes[1][iv], axes[2][iz]])
    return vertices, inverse.reshape(-1, 3).astype(np.int64)


def build_reference_bridge(params: BridgeParams = BridgeParams()) -> BridgeMeshes:
    """Build the built-in reference bridge and its ground plane.

    Parameters
    ----------
    params : BridgeParams
        Dimensions (frozen, so the default instance is safe to share).

    Returns
    -------
    BridgeMeshes
        ``target``: one watertight outward-wound shell in metres (deck
        centreline on y = 0 from x = 0 to x = ``params.length_m``, ground at
        z = 0); ``ground``: the ground rectangle; ``span_edges_x_m``: (s + 1,)
        deck ends and pier centrelines along y = 0.

    Raises
    ------
    ConfigError
        If the parameters do not give one closed shell (parts that only
        touch along an edge, or disconnected parts).
    """
    boxes, edges_u = _bridge_boxes(params)
    tan_skew = math.tan(math.radians(params.skew_deg))
    stretch_v = math.sqrt(1.0 + tan_skew**2)
    bx = np.array(boxes)
    axes = (
        _refined_axis(bx[:, 0:2].ravel(), params.face_size_m, 1.0),
        _refined_axis(bx[:, 2:4].ravel(), params.face_size_m, stretch_v),
        _refined_axis(bx[:, 4:6].ravel(), params.face_size_m, 1.0),
    )
    centres = [0.5 * (a[1:] + a[:-1]) for a in axes]
    occ = np.zeros((len(centres[0]), len(centres[1]), len(centres[2])), dtype=bool)
    for u0, u1, v0, v1, z0, z1 in boxes:
        mu = (centres[0] > u0) & (centres[0] < u1)
        mv = (centres[1] > v0) & (centres[1] < v1)
        mz = (centres[2] > z0) & (centres[2] < z1)
        occ |= mu[:, None, None] & mv[None, :, None] & mz[None, None, :]
    uvz, faces = _lattice_surface(occ, axes)
    xyz = np.column_stack([uvz[:, 0] + uvz[:, 1] * tan_skew, uvz[:, 1], uvz[:, 2]])
    target = trimesh.Trimesh(vertices=xyz, faces=faces, process=False)
    if not (target.is_watertight and target.is_winding_consistent and target.body_count == 1 and target.volume > 0):
        raise ConfigError(
            "model.bridge: these parameters do not give one closed shell (parts touch only along an edge or "
            f"are disconnected: watertight={target.is_watertight}, bodies={target.body_count}); "
            "change the part sizes so that parts overlap or share faces"
        )
    ground = make_ground_plane(target.bounds, 0.0, params.ground_margin_m)
    area = target.area_faces
    log.info(
        "reference bridge: %d faces, %.1f m2, face area min/median/max %.3f/%.3f/%.3f m2, volume %.1f m3",
        len(faces), area.sum(), area.min(), np.median(area), area.max(), target.volume,
    )
    return BridgeMeshes(target=target, ground=ground, span_edges_x_m=readonly(edges_u.astype(np.float64)))


def save_mesh(mesh: trimesh.Trimesh, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Write a mesh atomically (temporary file in the same folder, then ``os.replace``).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The mesh to write.
    path : path-like
        Destination; the suffix picks the format (obj, stl, ply, off, glb).
    overwrite : bool
        Replace an existing file. False (default) refuses to.

    Returns
    -------
    Path
        The written path.

    Raises
    ------
    MeshError
        If the file exists and ``overwrite`` is False, the format is not
        supported, or the write fails (no partial file is left).
    """
    dest = Path(path)
    fmt = dest.suffix.lower().lstrip(".")
    if fmt not in _SAVE_FORMATS:
        raise MeshError(f"cannot save mesh to {dest}: format {fmt!r} is not one of {', '.join(_SAVE_FORMATS)}")
    if dest.exists() and not overwrite:
        raise MeshError(f"cannot save mesh to {dest}: the file exists (pass overwrite=True to replace it)")
    if not dest.parent.is_dir():
        raise MeshError(f"cannot save mesh to {dest}: folder {dest.parent} does not exist")
    def write(fh: Any) -> None:
        data = mesh.export(file_type=fmt)
        fh.write(data.encode("utf-8") if isinstance(data, str) else data)

    try:
        write_atomic(dest, write, binary=True)
    except Exception as exc:
        raise MeshError(f"cannot save mesh to {dest}: {type(exc).__name__}: {exc}") from exc
    return dest


def _param_names() -> tuple[str, ...]:
    """Names of the BridgeParams fields (the allowed ``[model.bridge]`` keys)."""
    return tuple(f.name for f in fields(BridgeParams))
