"""No-fly zones: rotated boxes and vertical polygonal prisms, with exact tests.

Zones are closed sets: a point on the boundary is inside, a segment that
touches a zone hits it. All tests are exact geometric predicates in float64
(slab clipping for boxes; z clipping, then 2-D point-in-polygon and
segment-edge crossing for prisms), not samples.

Site-file tables (``[[no_fly_zones]]``)::

    {type = "box", center_m = [x, y, z], size_m = [sx, sy, sz], yaw_deg = 0.0}
    {type = "prism", polygon_m = [[x, y], ...], z_min_m = 0.0, z_max_m = 30.0}

``yaw_deg`` rotates the box about the vertical through its centre,
counter-clockwise seen from above (local frame, +x towards +y).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Union

import numpy as np
from numpy.typing import NDArray

from missionplan.errors import ConfigError
from missionplan.arrays import readonly

__all__ = [
    "BoxZone",
    "PrismZone",
    "Zone",
    "zone_from_dict",
    "zone_to_dict",
    "points_in_zones",
    "segments_hit_zones",
    "zones_distance_m",
]


def _vec(value: Any, n: int, key: str) -> NDArray[np.float64]:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{key} must be {n} numbers, got {value!r}") from exc
    if a.shape != (n,):
        raise ConfigError(f"{key} must be {n} numbers, got {value!r}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{key} must be finite, got {value!r}")
    return a


def _num(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ConfigError(f"{key} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"{key} must be finite, got {value!r}")
    return v


@dataclass(frozen=True, eq=False)
class BoxZone:
    """Box of size ``size_m`` centred at ``center_m``, rotated ``yaw_deg`` about z.

    Attributes
    ----------
    center_m : (3,) float64
        Centre, local frame, metres.
    size_m : (3,) float64
        Full edge lengths along the box's own x, y and z axes, metres (> 0).
    yaw_deg : float
        Rotation about the vertical axis, degrees, counter-clockwise from +x.
    """

    center_m: NDArray[np.float64]
    size_m: NDArray[np.float64]
    yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        c = _vec(self.center_m, 3, "center_m")
        s = _vec(self.size_m, 3, "size_m")
        if np.any(s <= 0):
            raise ConfigError(f"size_m must be > 0 on every axis, got {s.tolist()}")
        object.__setattr__(self, "center_m", readonly(c))
        object.__setattr__(self, "size_m", readonly(s))
        object.__setattr__(self, "yaw_deg", _num(self.yaw_deg, "yaw_deg"))

    def _to_local(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        yaw = math.radians(self.yaw_deg)
        c, s = math.cos(yaw), math.sin(yaw)
        d = p - self.center_m
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1)

    def contains(self, points_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(n,) bool, closed box. ``points_m (n, 3) float64``."""
        loc = self._to_local(points_m)
        return np.all(np.abs(loc) <= 0.5 * self.size_m, axis=1)

    def hit_by(self, a_m: NDArray[np.float64], b_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(n,) bool: segment a->b meets the closed box (slab test in the box frame)."""
        la = self._to_local(a_m)
        d = self._to_local(b_m) - la
        h = 0.5 * self.size_m
        t0 = np.zeros(la.shape[0])
        t1 = np.ones(la.shape[0])
        ok = np.ones(la.shape[0], bool)
        for ax in range(3):
            dd = d[:, ax]
            oo = la[:, ax]
            flat = dd == 0.0
            ok &= ~flat | (np.abs(oo) <= h[ax])
            with np.errstate(divide="ignore", invalid="ignore"):
                ta = (-h[ax] - oo) / dd
                tb = (h[ax] - oo) / dd
            lo = np.where(flat, -np.inf, np.minimum(ta, tb))
            hi = np.where(flat, np.inf, np.maximum(ta, tb))
            t0 = np.maximum(t0, lo)
            t1 = np.minimum(t1, hi)
        return ok & (t0 <= t1)

    def distance_m(self, points_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n,) float64 exact Euclidean distance of each point to the closed box (0 inside or on it)."""
        loc = self._to_local(points_m)
        return np.linalg.norm(np.maximum(np.abs(loc) - 0.5 * self.size_m, 0.0), axis=1)


def _orient(ax: Any, ay: Any, bx: Any, by: Any, cx: Any, cy: Any) -> Any:
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


def _segments_cross_2d(p: NDArray[np.float64], q: NDArray[np.float64],
                       a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Closed 2-D segment intersection, broadcasting over leading axes (last axis = xy)."""
    o1 = _orient(p[..., 0], p[..., 1], q[..., 0], q[..., 1], a[..., 0], a[..., 1])
    o2 = _orient(p[..., 0], p[..., 1], q[..., 0], q[..., 1], b[..., 0], b[..., 1])
    o3 = _orient(a[..., 0], a[..., 1], b[..., 0], b[..., 1], p[..., 0], p[..., 1])
    o4 = _orient(a[..., 0], a[..., 1], b[..., 0], b[..., 1], q[..., 0], q[..., 1])
    general = (np.sign(o1) * np.sign(o2) <= 0) & (np.sign(o3) * np.sign(o4) <= 0)
    # all four points on one line: overlap of the bounding boxes decides. A zero-length p -> q (a hold at a
    # waypoint) has o1 = o2 = 0 against every edge, so the edge's own test (o3, o4) must also be 0: with only
    # o1 = o2 = 0, a point anywhere in an edge's bounding box counted as touching the prism
    col = (o1 == 0) & (o2 == 0) & (o3 == 0) & (o4 == 0)
    ov = ((np.maximum(np.minimum(p[..., 0], q[..., 0]), np.minimum(a[..., 0], b[..., 0]))
           <= np.minimum(np.maximum(p[..., 0], q[..., 0]), np.maximum(a[..., 0], b[..., 0])))
          & (np.maximum(np.minimum(p[..., 1], q[..., 1]), np.minimum(a[..., 1], b[..., 1]))
             <= np.minimum(np.maximum(p[..., 1], q[..., 1]), np.maximum(a[..., 1], b[..., 1]))))
    return np.where(col, ov, general)


def _polygon_contains(poly: NDArray[np.float64], xy: NDArray[np.float64]) -> NDArray[np.bool_]:
    """(n,) bool: closed point-in-polygon (crossing number, boundary points inside)."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    x = xy[:, None, 0]
    y = xy[:, None, 1]
    ax, ay, bx, by = a[None, :, 0], a[None, :, 1], b[None, :, 0], b[None, :, 1]
    straddle = (ay > y) != (by > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = ax + (y - ay) * (bx - ax) / (by - ay)
    crossing = straddle & (x < xc)
    odd = (np.count_nonzero(crossing, axis=1) % 2) == 1
    on = ((_orient(ax, ay, bx, by, x, y) == 0)
          & (np.minimum(ax, bx) <= x) & (x <= np.maximum(ax, bx))
          & (np.minimum(ay, by) <= y) & (y <= np.maximum(ay, by)))
    return odd | np.any(on, axis=1)


@dataclass(frozen=True, eq=False)
class PrismZone:
    """Vertical prism: a simple polygon (either winding) extruded from ``z_min_m`` to ``z_max_m``.

    Attributes
    ----------
    polygon_m : (k, 2) float64
        Polygon vertices (x, y), local frame, metres; k >= 3, not self-intersecting,
        not closed explicitly (the last vertex joins the first).
    z_min_m, z_max_m : float
        Vertical extent, metres (z_min_m < z_max_m).
    """

    polygon_m: NDArray[np.float64]
    z_min_m: float
    z_max_m: float

    def __post_init__(self) -> None:
        try:
            poly = np.asarray(self.polygon_m, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"polygon_m must be a list of [x, y] pairs, got {self.polygon_m!r}") from exc
        if poly.ndim != 2 or poly.shape[1] != 2:
            raise ConfigError(f"polygon_m must be a list of [x, y] pairs, got shape {poly.shape}")
        if poly.shape[0] >= 2 and np.array_equal(poly[0], poly[-1]):
            poly = poly[:-1]
        if poly.shape[0] < 3:
            raise ConfigError(f"polygon_m needs at least 3 distinct vertices, got {poly.shape[0]}")
        if not np.all(np.isfinite(poly)):
            raise ConfigError("polygon_m must be finite")
        zmin = _num(self.z_min_m, "z_min_m")
        zmax = _num(self.z_max_m, "z_max_m")
        if not zmin < zmax:
            raise ConfigError(f"z_min_m ({zmin}) must be below z_max_m ({zmax})")
        k = poly.shape[0]
        a = poly
        b = np.roll(poly, -1, axis=0)
        for i in range(k):
            for j in range(i + 1, k):
                if j == i + 1 or (i == 0 and j == k - 1):
                    continue  # adjacent edges share a vertex
                if bool(_segments_cross_2d(a[i], b[i], a[j], b[j])):
                    raise ConfigError(f"polygon_m is self-intersecting (edges {i} and {j} cross)")
        for i in range(k):  # adjacent edges folding back onto each other
            j = (i + 1) % k
            if _orient(*a[i], *b[i], *b[j]) == 0 and np.dot(b[i] - a[i], b[j] - b[i]) < 0:
                raise ConfigError(f"polygon_m is self-intersecting (edges {i} and {j} overlap)")
        area2 = float(np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1]))
        if area2 == 0.0:
            raise ConfigError("polygon_m has zero area")
        object.__setattr__(self, "polygon_m", readonly(poly))
        object.__setattr__(self, "z_min_m", zmin)
        object.__setattr__(self, "z_max_m", zmax)

    def contains(self, points_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(n,) bool, closed prism. ``points_m (n, 3) float64``."""
        z = points_m[:, 2]
        inz = (z >= self.z_min_m) & (z <= self.z_max_m)
        out = np.zeros(points_m.shape[0], bool)
        if inz.any():
            out[inz] = _polygon_contains(self.polygon_m, points_m[inz, :2])
        return out

    def hit_by(self, a_m: NDArray[np.float64], b_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(n,) bool: segment a->b meets the closed prism (z clip, then 2-D test)."""
        n = a_m.shape[0]
        dz = b_m[:, 2] - a_m[:, 2]
        az = a_m[:, 2]
        flat = dz == 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (self.z_min_m - az) / dz
            tb = (self.z_max_m - az) / dz
        t0 = np.where(flat, 0.0, np.maximum(0.0, np.minimum(ta, tb)))
        t1 = np.where(flat, 1.0, np.minimum(1.0, np.maximum(ta, tb)))
        ok = np.where(flat, (az >= self.z_min_m) & (az <= self.z_max_m), t0 <= t1)
        out = np.zeros(n, bool)
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            return out
        d = b_m[idx, :2] - a_m[idx, :2]
        p = a_m[idx, :2] + t0[idx, None] * d
        q = a_m[idx, :2] + t1[idx, None] * d
        # endpoints of the clipped piece at the clip heights are exact for the
        # z test; the 2-D part decides
        hit = _polygon_contains(self.polygon_m, p) | _polygon_contains(self.polygon_m, q)
        rest = np.flatnonzero(~hit)
        if rest.size:
            ea = self.polygon_m[None, :, :]
            eb = np.roll(self.polygon_m, -1, axis=0)[None, :, :]
            cr = _segments_cross_2d(p[rest, None, :], q[rest, None, :], ea, eb)
            hit[rest] = np.any(cr, axis=1)
        out[idx] = hit
        return out

    def distance_m(self, points_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n,) float64 exact Euclidean distance of each point to the closed prism (0 inside or on it).

        The prism is the product of its polygon and ``[z_min_m, z_max_m]``, so the distance is
        ``hypot(d_xy, d_z)``: ``d_xy`` the 2-D distance to the polygon (0 inside it, else to the
        nearest edge), ``d_z`` the distance to the height interval.
        """
        p = np.asarray(points_m, dtype=np.float64)
        xy = p[:, :2]
        a = self.polygon_m[None, :, :]
        ab = np.roll(self.polygon_m, -1, axis=0)[None, :, :] - a
        t = np.clip(np.sum((xy[:, None, :] - a) * ab, axis=2) / np.sum(ab * ab, axis=2), 0.0, 1.0)
        d_edge = np.min(np.linalg.norm(xy[:, None, :] - (a + t[..., None] * ab), axis=2), axis=1)
        d_xy = np.where(_polygon_contains(self.polygon_m, xy), 0.0, d_edge)
        d_z = np.maximum(np.maximum(self.z_min_m - p[:, 2], p[:, 2] - self.z_max_m), 0.0)
        return np.hypot(d_xy, d_z)


Zone = Union[BoxZone, PrismZone]

_BOX_KEYS = {"type", "center_m", "size_m", "yaw_deg"}
_PRISM_KEYS = {"type", "polygon_m", "z_min_m", "z_max_m"}


def zone_from_dict(d: dict[str, Any], key: str) -> Zone:
    """Build a zone from a site-file table.

    Parameters
    ----------
    d : dict
        ``{"type": "box", "center_m": [..], "size_m": [..], "yaw_deg": ..}`` or
        ``{"type": "prism", "polygon_m": [[x, y], ..], "z_min_m": .., "z_max_m": ..}``.
    key : str
        Where the table sits in the site file (e.g. ``"no_fly_zones[0]"``); error
        messages name ``key.field``.

    Raises
    ------
    ConfigError
        Unknown type or key, missing field, non-finite value, non-positive size,
        fewer than 3 polygon vertices, self-intersecting polygon, z_min_m >= z_max_m.
    """
    if not isinstance(d, dict):
        raise ConfigError(f"{key} must be a table, got {type(d).__name__}")
    kind = d.get("type")
    if not isinstance(kind, str) or kind.lower() not in ("box", "prism"):
        raise ConfigError(f"{key}.type must be 'box' or 'prism', got {kind!r}")
    kind = kind.lower()
    allowed = _BOX_KEYS if kind == "box" else _PRISM_KEYS
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise ConfigError(f"{key}: unknown key(s) {unknown} for a {kind} zone; allowed: {sorted(allowed)}")
    required = allowed - {"type", "yaw_deg"}
    for name in sorted(required):
        if name not in d:
            raise ConfigError(f"{key}.{name} is missing (a {kind} zone needs {sorted(required)})")
    if kind == "box":
        center = _vec(d["center_m"], 3, f"{key}.center_m")
        size = _vec(d["size_m"], 3, f"{key}.size_m")
        if np.any(size <= 0):
            raise ConfigError(f"{key}.size_m must be > 0 on every axis, got {size.tolist()}")
        yaw = _num(d.get("yaw_deg", 0.0), f"{key}.yaw_deg")
        return BoxZone(center_m=center, size_m=size, yaw_deg=yaw)
    try:
        return PrismZone(polygon_m=d["polygon_m"], z_min_m=_num(d["z_min_m"], f"{key}.z_min_m"),
                         z_max_m=_num(d["z_max_m"], f"{key}.z_max_m"))
    except ConfigError as exc:
        msg = str(exc)
        field = "polygon_m" if msg.startswith("polygon_m") else ("z_min_m" if msg.startswith("z_min_m") else None)
        if field is not None:
            raise ConfigError(f"{key}.{msg}") from exc
        raise


def zone_to_dict(zone: Zone) -> dict[str, Any]:
    """The site-file / plan.json table of a zone (inverse of :func:`zone_from_dict`)."""
    if isinstance(zone, BoxZone):
        return {"type": "box", "center_m": zone.center_m.tolist(), "size_m": zone.size_m.tolist(),
                "yaw_deg": float(zone.yaw_deg)}
    if isinstance(zone, PrismZone):
        return {"type": "prism", "polygon_m": zone.polygon_m.tolist(), "z_min_m": float(zone.z_min_m),
                "z_max_m": float(zone.z_max_m)}
    raise TypeError(f"not a zone: {type(zone).__name__}")


def _as_points(x: Any, name: str) -> NDArray[np.float64]:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 1 and a.size == 3:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must be (n, 3), got {a.shape}")
    return a


def points_in_zones(zones: Sequence[Zone], points_m: NDArray[np.float64]) -> NDArray[np.bool_]:
    """(n,) bool: point inside (or on) any zone. ``points_m (n, 3) float64``, metres."""
    p = _as_points(points_m, "points_m")
    out = np.zeros(p.shape[0], bool)
    for z in zones:
        if p.shape[0]:
            out |= z.contains(p)
    return out


def zones_distance_m(zones: Sequence[Zone], points_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n,) float64: exact distance of each point to the nearest zone (inf without zones, 0 inside one)."""
    p = _as_points(points_m, "points_m")
    out = np.full(p.shape[0], np.inf)
    for z in zones:
        if p.shape[0]:
            out = np.minimum(out, z.distance_m(p))
    return out


def segments_hit_zones(zones: Sequence[Zone], a_m: NDArray[np.float64], b_m: NDArray[np.float64]) -> NDArray[np.bool_]:
    """(n,) bool: segment a->b meets (touches) any zone. ``a_m, b_m (n, 3) float64``, metres."""
    a = _as_points(a_m, "a_m")
    b = _as_points(b_m, "b_m")
    if a.shape != b.shape:
        raise ValueError(f"a_m and b_m must have the same shape, got {a.shape} and {b.shape}")
    out = np.zeros(a.shape[0], bool)
    for z in zones:
        if a.shape[0]:
            todo = np.flatnonzero(~out)
            if todo.size == 0:
                break
            out[todo] = z.hit_by(a[todo], b[todo])
    return out
