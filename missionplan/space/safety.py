"""Exact safety checks of points, legs and whole polylines (used before export).

:class:`SafetyChecker` answers, in float64 and exactly (point-triangle and
segment-triangle distances over every target and obstacle triangle, exact
zone predicates), the questions the exporters must ask before they write a
mission: does any leg come closer than the safety distance to a mesh, enter
a no-fly zone, pass inside the structure or dip below the minimum height?
Exporters use it by duck typing (``segment_clearance_m``, ``segments_touch_structure``,
``segments_hit_zones``, ``points_in_zones``, ``safety_distance_m``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from missionplan._kernels import geometry as _geo
from missionplan.errors import PlannerError
from missionplan.space.spatial import SolidTester, SpatialHash, build_triangle_hash
from missionplan.structure.structure import Structure
from missionplan.space.zones import Zone, points_in_zones, segments_hit_zones, zones_distance_m

__all__ = ["SafetyChecker", "Violation"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class Violation:
    """One failed check of a polyline.

    Attributes
    ----------
    leg : int
        Leg index (leg ``i`` joins points ``i`` and ``i + 1``); for a point check,
        the leg that ends at the point (0 for the first point).
    kind : str
        'too_close', 'no_fly_zone', 'inside' or 'below_min_height'.
    value : float
        too_close: the leg's exact clearance (m); no_fly_zone: the index of the
        first zone hit; inside / below_min_height: the point's z (m).
    message : str
        Human-readable description.
    point : int
        Point index for point checks, -1 for leg checks.
    """

    leg: int
    kind: str
    value: float
    message: str
    point: int = -1


def _pts(x: object, name: str) -> NDArray[np.float64]:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 1 and a.size == 3:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3:
        raise PlannerError(f"{name} must be an (n, 3) array of metres, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise PlannerError(f"{name} contains NaN or infinite coordinates")
    return np.ascontiguousarray(a)


class SafetyChecker:
    """Exact clearance, zone and inside tests against one structure.

    Build with :meth:`from_structure`.
    """

    def __init__(self, tris_m: NDArray[np.float64], zones: Sequence[Zone], safety_distance_m: float,
                 solids: SolidTester, thash: SpatialHash) -> None:
        self._tris = np.ascontiguousarray(tris_m, np.float64)
        self._spheres = _geo.triangle_spheres(self._tris)
        self.zones = tuple(zones)
        self.safety_distance_m = float(safety_distance_m)
        self._solids = solids
        self._hash = thash

    @classmethod
    def from_structure(cls, structure: Structure, zones: Sequence[Zone], safety_distance_m: float) -> SafetyChecker:
        """Checker over every target and obstacle triangle of ``structure`` and the given zones."""
        if not (math.isfinite(safety_distance_m) and safety_distance_m >= 0):
            raise PlannerError(f"safety_distance_m must be finite and >= 0, got {safety_distance_m!r}")
        tris = np.ascontiguousarray(structure.all_triangles_m, np.float64)
        b = np.asarray(structure.target.bounds, np.float64)
        pad = 10.0 + safety_distance_m
        cell = max(1.0, 2.0 * safety_distance_m)
        thash = build_triangle_hash(tris, cell_m=cell, radius_m=float(safety_distance_m),
                                    bounds_m=np.stack([b[0] - pad, b[1] + pad]))
        meshes = [structure.target] + ([structure.obstacles] if structure.obstacles is not None else [])
        return cls(tris, zones, safety_distance_m, SolidTester(meshes), thash)

    def point_clearance_m(self, points_m: NDArray[np.float64], cap_m: float = math.inf) -> NDArray[np.float64]:
        """(n,) float64 exact distance of each point to the nearest triangle (values >= cap_m -> cap_m)."""
        p = _pts(points_m, "points_m")
        return _geo.points_mesh_distance(p, self._tris, self._spheres, *self._hash.kernel_args(), self._hash.radius_m, float(cap_m))

    def segment_clearance_m(self, a_m: NDArray[np.float64], b_m: NDArray[np.float64],
                            cap_m: float = math.inf) -> NDArray[np.float64]:
        """(n,) float64 exact distance of each segment a->b to the nearest triangle (>= cap_m -> cap_m).

        Long segments are split into pieces no longer than the hash cell, so the
        search stays local; the minimum over the pieces is the exact distance.
        """
        a = _pts(a_m, "a_m")
        b = _pts(b_m, "b_m")
        if a.shape != b.shape:
            raise PlannerError(f"a_m and b_m must have the same shape, got {a.shape} and {b.shape}")
        if a.shape[0] == 0:
            return np.zeros(0, np.float64)
        L = np.linalg.norm(b - a, axis=1)
        m = np.maximum(1, np.ceil(L / self._hash.cell_m)).astype(np.int64)
        seg = np.repeat(np.arange(a.shape[0]), m)
        first = np.cumsum(m) - m
        k = np.arange(seg.size) - np.repeat(first, m)
        t0 = (k / m[seg])[:, None]
        t1 = ((k + 1) / m[seg])[:, None]
        d = b - a
        pa = a[seg] + t0 * d[seg]
        pb = np.where(((k + 1) == m[seg])[:, None], b[seg], a[seg] + t1 * d[seg])
        dist = _geo.segments_mesh_distance(np.ascontiguousarray(pa), np.ascontiguousarray(pb), self._tris,
                                           self._spheres, *self._hash.kernel_args(), self._hash.radius_m, float(cap_m))
        return np.minimum.reduceat(dist, first)

    def segments_touch_structure(self, a_m: NDArray[np.float64], b_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(n,) bool: segment a->b touches or crosses a triangle, or lies inside a closed part.

        Independent of the safety distance (a second line of defence beside
        :meth:`segment_clearance_m`, with another algorithm): an exact float64
        segment-triangle test (Moller-Trumbore on a voxel walk, a touch of an
        edge or a vertex counts) over every target and obstacle triangle, and,
        for a segment that meets none, containment of its midpoint in a closed
        shell (a segment that crosses no triangle is wholly inside or outside).
        """
        a = _pts(a_m, "a_m")
        b = _pts(b_m, "b_m")
        if a.shape != b.shape:
            raise PlannerError(f"a_m and b_m must have the same shape, got {a.shape} and {b.shape}")
        if a.shape[0] == 0:
            return np.zeros(0, bool)
        skip = np.full(a.shape[0], -1, np.int64)
        hit = np.asarray(_geo.segments_blocked(a, b, skip, self._tris, *self._hash.kernel_args(), _geo.INTERSECT_EPS),
                         bool)
        rest = np.flatnonzero(~hit)
        if rest.size:
            hit[rest] = self._solids.contains(0.5 * (a[rest] + b[rest]))
        return hit

    def points_in_zones(self, points_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(n,) bool: inside (or on) any no-fly zone."""
        return points_in_zones(self.zones, _pts(points_m, "points_m"))

    def segments_hit_zones(self, a_m: NDArray[np.float64], b_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(n,) bool: segment a->b touches any no-fly zone."""
        return segments_hit_zones(self.zones, _pts(a_m, "a_m"), _pts(b_m, "b_m"))

    def zone_distance_m(self, points_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n,) float64 exact distance of each point to the nearest no-fly zone (inf without zones)."""
        return zones_distance_m(self.zones, _pts(points_m, "points_m"))

    def points_inside_structure(self, points_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(n,) bool: inside a closed part of the target or obstacles (see :class:`SolidTester`)."""
        return self._solids.contains(_pts(points_m, "points_m"))

    def check_polyline(self, points_m: NDArray[np.float64], min_z_m: float, *,
                       liftoff_m: float = 0.0) -> list[Violation]:
        """Every violation of a flown polyline.

        Parameters
        ----------
        points_m : (k, 3) float64
            Mission positions in flight order, local frame, metres.
        min_z_m : float
            Lowest allowed height, metres (ground + minimum flight height).
        liftoff_m : float
            When > 0, ``points_m[0]`` and ``points_m[-1]`` are the ground takeoff and
            landing points: they are exempt from the height check, and the first
            ``liftoff_m`` metres of the first leg and the last ``liftoff_m`` metres of
            the last leg are exempt from the clearance check (the vehicle stands on
            the ground there). Zones are checked on every leg in full.

        Returns
        -------
        list of Violation
            Empty when the polyline is safe. Ordered by leg, then kind.
        """
        p = _pts(points_m, "points_m")
        k = p.shape[0]
        out: list[Violation] = []
        if k == 0:
            return out
        s = self.safety_distance_m
        a = p[:-1].copy()
        b = p[1:].copy()
        if liftoff_m > 0 and k >= 2:
            for leg, end in ((0, "start"), (k - 2, "end")):
                d = b[leg] - a[leg]
                L = float(np.linalg.norm(d))
                if L <= liftoff_m:
                    a[leg] = b[leg] if end == "start" else a[leg]
                    b[leg] = a[leg] if end == "end" else b[leg]
                elif end == "start":
                    a[leg] = a[leg] + d * (liftoff_m / L)
                else:
                    b[leg] = b[leg] - d * (liftoff_m / L)
        if k >= 2:
            clr = self.segment_clearance_m(a, b, cap_m=s)
            bad = np.flatnonzero(clr < s)
            for i in bad:
                out.append(Violation(int(i), "too_close", float(clr[i]),
                                     f"leg {i} ({p[i].round(3).tolist()} -> {p[i + 1].round(3).tolist()}) comes "
                                     f"{clr[i]:.3f} m from the structure, below the safety distance {s} m"))
            for zi, z in enumerate(self.zones):
                hit = z.hit_by(p[:-1], p[1:])
                for i in np.flatnonzero(hit):
                    out.append(Violation(int(i), "no_fly_zone", float(zi),
                                         f"leg {i} ({p[i].round(3).tolist()} -> {p[i + 1].round(3).tolist()}) "
                                         f"enters no-fly zone {zi}"))
        inside = self._solids.contains(p)
        low = p[:, 2] < min_z_m
        if liftoff_m > 0 and k >= 2:
            low[0] = False
            low[-1] = False
        for i in np.flatnonzero(inside):
            out.append(Violation(max(int(i) - 1, 0), "inside", float(p[i, 2]),
                                 f"point {i} {p[i].round(3).tolist()} is inside the structure", point=int(i)))
        for i in np.flatnonzero(low):
            out.append(Violation(max(int(i) - 1, 0), "below_min_height", float(p[i, 2]),
                                 f"point {i} {p[i].round(3).tolist()} is at z = {p[i, 2]:.3f} m, below the "
                                 f"minimum height {min_z_m:.3f} m", point=int(i)))
        order = {"too_close": 0, "no_fly_zone": 1, "inside": 2, "below_min_height": 3}
        out.sort(key=lambda v: (v.leg, order[v.kind], v.point))
        if out:
            logger.warning("polyline check: %d violation(s), first: %s", len(out), out[0].message)
        return out
