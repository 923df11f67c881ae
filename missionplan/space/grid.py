"""Viewpoint space: the free grid points and their safe 26-neighbour graph.

DESIGN.md, "Grid" and "Graph", decided as follows:

* Lattice: points ``origin_m + ijk * interval_m`` with ``origin_m`` the
  target's bounding-box minimum minus the margin (the visible distance by
  default), filling the box grown by the margin. Layers below
  ``structure.ground_z_m + min_height_m`` are counted (``below_min_height``)
  but never allocated.
* A point is free when its exact distance to every target and obstacle
  triangle is at least ``safety_distance_m`` plus :data:`PLANNING_MARGIN_M`
  (``too_close`` otherwise), it is
  inside no closed mesh (``inside``, see :class:`missionplan.space.spatial.SolidTester`)
  and in no no-fly zone (``no_fly``). Rejections are counted in that order.
* Edges join free points that differ by at most one interval on each axis
  and whose straight segment keeps the safety distance (exact
  segment-triangle distance) and meets no no-fly zone. The exact test is
  skipped where both endpoint clearances are at least safety + half the
  edge length: distance to a set is 1-Lipschitz, so every point of the
  segment is then at least the safety distance away.
* Takeoff: the vehicle climbs vertically from the ground point ``takeoff_m``
  to the lowest grid layer at least the lift-off (safety distance plus margin)
  above it, then flies straight to the
  nearest free node whose leg is safe. Both legs are checked exactly
  (safety distance, no-fly zones). The first ``safety_distance_m`` of the
  climb is lift-off from the ground it stands on and is exempt from the
  clearance check (not from the zone check); the rest of the climb is
  checked. The space is then restricted to the connected component of that
  node (``unreachable`` counts the rest) and renumbered.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components

from missionplan._kernels import geometry as _geo
from missionplan.errors import ConfigError, GridError
from missionplan.arrays import readonly
from missionplan.space.spatial import SolidTester, build_triangle_hash
from missionplan.structure.structure import Structure
from missionplan.space.zones import Zone, points_in_zones, segments_hit_zones

__all__ = ["GridConfig", "GridStats", "Launch", "ViewpointSpace", "build_viewpoint_space", "NEIGHBOUR_OFFSETS",
           "PLANNING_MARGIN_M", "SAFETY_FLOOR_M", "Lattice", "LatticeSample", "grid_lattice", "refuse_oversized_grid",
           "memory_budget_bytes", "sample_free_points", "GRID_BYTES_PER_POINT"]

logger = logging.getLogger(__name__)

#: The 13 "forward" offsets of the 26-neighbourhood (the other 13 are their negatives).
NEIGHBOUR_OFFSETS = np.array(
    [(di, dj, dk) for di in (-1, 0, 1) for dj in (-1, 0, 1) for dk in (-1, 0, 1)
     if (di, dj, dk) > (0, 0, 0)], dtype=np.int64)

Progress = Callable[[str, float], None]

#: Extra clearance (m) every viewpoint, edge and climb keeps beyond ``grid.safety_distance_m``.
#: Missions store positions as int32 1e-7 deg and ArduPilot truncates altitudes to whole
#: centimetres, so a stored position can lie up to ``exporters.ROUNDING_MARGIN_M`` (2.5 cm,
#: derived there) from the planned one. Planning with a larger margin lets the exporter check
#: the positions as they will be stored against the plain safety distance, with no tolerance
#: (exporters.validate); a test keeps this at least ``exporters.ROUNDING_MARGIN_M``.
PLANNING_MARGIN_M = 0.03

#: Smallest ``grid.safety_distance_m`` accepted, metres. The distance is measured from the vehicle's
#: centre: a small 250-350 mm inspection quadcopter already reaches 0.2-0.25 m to its propeller tips,
#: ArduCopter was up to 0.17 m from its waypoint at photo time in SITL without wind or GNSS noise (more
#: in the field, and more between waypoints), and the paper plans with 0.5 m. Below 0.5 m a plan leaves
#: no room for either, so it is refused rather than flown.
SAFETY_FLOOR_M = 0.5


@dataclass(frozen=True, kw_only=True, slots=True)
class GridConfig:
    """Settings of the viewpoint space (site-file table ``[grid]``).

    Attributes
    ----------
    interval_m : float
        Grid spacing, metres (0, 100].
    safety_distance_m : float
        Minimum distance of every viewpoint and edge to any mesh, metres
        [:data:`SAFETY_FLOOR_M` = 0.5, 100].
    min_height_m : float
        Minimum flight height above ``structure.ground_z_m``, metres [0, 1000].
    margin_m : float or None
        Growth of the target's bounding box, metres [0, 1000]; None = the visible distance.
    max_points : int
        Refuse grids with more points than this (before allocating), [1, 2e9].
    memory_budget_mb : float
        Most working memory the grid build may take, MiB, [0, 1e8]; 0 (default) means
        half of this machine's physical memory. A grid whose estimate
        (:data:`GRID_BYTES_PER_POINT` per lattice point) is larger is refused before
        anything is allocated, with the estimate.
    """

    interval_m: float = 1.0
    safety_distance_m: float = 0.5
    min_height_m: float = 1.0
    margin_m: float | None = None
    max_points: int = 20_000_000
    memory_budget_mb: float = 0.0

    def __post_init__(self) -> None:
        def chk(name: str, v: object, lo: float, hi: float, lo_open: bool) -> None:
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))
            if ok:
                fv = float(v)  # type: ignore[arg-type]
                ok = (fv > lo if lo_open else fv >= lo) and fv <= hi
            if not ok:
                br = "(" if lo_open else "["
                raise ConfigError(f"grid.{name} = {v!r} is out of range; allowed {br}{lo}, {hi}]")

        chk("interval_m", self.interval_m, 0.0, 100.0, True)
        chk("safety_distance_m", self.safety_distance_m, 0.0, 100.0, False)
        if float(self.safety_distance_m) < SAFETY_FLOOR_M:
            raise ConfigError(
                f"grid.safety_distance_m = {self.safety_distance_m!r} is below the floor of {SAFETY_FLOOR_M} m: the "
                f"distance is measured from the vehicle's centre, and propellers (0.2-0.25 m on a small quadcopter) "
                f"plus the position error of the autopilot need at least that (the paper uses 0.5 m); set it to "
                f"{SAFETY_FLOOR_M} or more")
        chk("min_height_m", self.min_height_m, 0.0, 1000.0, False)
        if self.margin_m is not None:
            chk("margin_m", self.margin_m, 0.0, 1000.0, False)
        if isinstance(self.max_points, bool) or not isinstance(self.max_points, int) or not 1 <= self.max_points <= 2_000_000_000:
            raise ConfigError(f"grid.max_points = {self.max_points!r} is out of range; allowed integers [1, 2000000000]")
        chk("memory_budget_mb", self.memory_budget_mb, 0.0, 1e8, False)


@dataclass(frozen=True, kw_only=True, slots=True)
class GridStats:
    """Counts of the viewpoint-space build.

    ``n_grid`` = every lattice point of the grown box (below the minimum height
    too) = ``below_min_height + too_close + inside + no_fly + unreachable + n_free``.
    """

    n_grid: int
    n_free_before_reachability: int
    n_free: int
    n_edges: int
    rejected_too_close: int
    rejected_inside: int
    rejected_no_fly: int
    rejected_below_min_height: int
    rejected_unreachable: int
    n_exact_edge_tests: int
    seconds: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, object]:
        """Plain dict (for plan.json / logs)."""
        return {k: getattr(self, k) for k in self.__slots__}  # type: ignore[attr-defined]


@dataclass(frozen=True, eq=False)
class Launch:
    """One launch point: where a sortie takes off and lands, and its checked climb into the graph.

    Attributes
    ----------
    takeoff_m : (3,) float64
        The ground point, local metres.
    climb_m : (k, 3) float64
        Checked polyline: takeoff point, top of the vertical climb, ``node``'s point (repeats dropped).
    node : int
        Node reached first after the climb.
    """

    takeoff_m: NDArray[np.float64]
    climb_m: NDArray[np.float64]
    node: int


@dataclass(frozen=True, eq=False)
class ViewpointSpace:
    """Free viewpoints, their safe graph and the takeoff climb (read-only arrays).

    Attributes
    ----------
    points_m : (n, 3) float64
        Free, reachable viewpoints, local frame, metres (``origin_m + ijk * interval_m``).
    ijk : (n, 3) int32
        Lattice indices of the points.
    indptr : (n + 1,) int64
        CSR row pointers of the graph.
    indices : (2e,) int32
        Neighbour ids, sorted per row, symmetric, no self loops.
    takeoff_node : int
        Node reached first after the climb.
    climb_m : (k, 3) float64
        Checked polyline from the takeoff ground point to ``points_m[takeoff_node]``
        (takeoff point, top of the vertical climb, node; repeated points dropped).
    interval_m : float
        Grid spacing, metres.
    origin_m : (3,) float64
        Lattice origin (ijk = 0), metres.
    safety_distance_m : float
        The user's safety distance, metres (every clearance test kept it plus
        :data:`PLANNING_MARGIN_M`).
    min_z_m : float
        Lowest allowed viewpoint height (ground + minimum height), metres.
    clearance_m : (n,) float64
        Exact distance of each point to the meshes, capped at ``clearance_cap_m``.
    clearance_cap_m : float
        safety + margin + interval * sqrt(3) / 2.
    nofly_points_m : (m, 3) float64
        Grid points rejected only because they lie in a no-fly zone (clear of the
        meshes, outside them, above the minimum height); for visibility's reasons.
    stats : GridStats
        Counts and timings.
    launches : tuple of Launch
        Every launch point, the takeoff first (``launches[0]`` is ``climb_m`` /
        ``takeoff_node``); one entry per ``[[takeoff]]`` point.
    """

    points_m: NDArray[np.float64]
    ijk: NDArray[np.int32]
    indptr: NDArray[np.int64]
    indices: NDArray[np.int32]
    takeoff_node: int
    climb_m: NDArray[np.float64]
    interval_m: float
    origin_m: NDArray[np.float64]
    safety_distance_m: float
    min_z_m: float
    clearance_m: NDArray[np.float64]
    clearance_cap_m: float
    nofly_points_m: NDArray[np.float64]
    stats: GridStats
    launches: tuple["Launch", ...] = ()

    def launch_points(self) -> tuple["Launch", ...]:
        """:attr:`launches`, or the takeoff alone for a space built without them."""
        if self.launches:
            return self.launches
        climb = np.asarray(self.climb_m, np.float64)
        return (Launch(takeoff_m=climb[0], climb_m=climb, node=int(self.takeoff_node)),)

    @property
    def n_nodes(self) -> int:
        """Number of free viewpoints."""
        return int(self.points_m.shape[0])

    @property
    def n_edges(self) -> int:
        """Number of undirected edges."""
        return int(self.indices.shape[0] // 2)

    def neighbours(self, i: int) -> NDArray[np.int32]:
        """Neighbour ids of node ``i`` (read-only view)."""
        return self.indices[self.indptr[i]:self.indptr[i + 1]]

    def edges(self) -> NDArray[np.int32]:
        """(e, 2) int32 undirected edges (u < v)."""
        rows = np.repeat(np.arange(self.n_nodes, dtype=np.int32), np.diff(self.indptr))
        keep = rows < self.indices
        return np.stack([rows[keep], self.indices[keep]], axis=1)


#: Peak working memory of :func:`build_viewpoint_space` per lattice point above the minimum
#: height, bytes: the lattice, clearances and masks (about 60 B), and the graph (about 12.5
#: undirected edges per free point: the per-offset pairs, the COO triplets, the CSR matrix and its
#: reachable sub-graph). Measured on the built-in bridge (the stage's peak RSS minus the resident
#: size before it, kernels compiled; tests/missionplan/space/test_grid.py): 1,025 B/point at
#: interval 0.3 m (250k points), 1,061 B/point at 0.2 m (835k points), 1,077 B per added point
#: between them; rounded up.
GRID_BYTES_PER_POINT = 1_300


def _physical_memory_bytes() -> int:
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        return 0


def memory_budget_bytes(cfg: GridConfig) -> int:
    """The grid build's memory budget in bytes: ``memory_budget_mb`` MiB, or half the physical memory when 0
    (as :func:`missionplan.visibility.matrix.memory_budget_bytes` for its stage)."""
    if cfg.memory_budget_mb > 0:
        return int(cfg.memory_budget_mb * 2 ** 20)
    phys = _physical_memory_bytes()
    return int(0.5 * phys) if phys else 8 * 2 ** 30


@dataclass(frozen=True, slots=True)
class Lattice:
    """The lattice of a viewpoint grid, sized before anything is allocated.

    Attributes
    ----------
    origin_m : (3,) float64
        Lattice point ijk = 0 (the grown box's minimum), metres.
    top_m : (3,) float64
        The grown box's maximum, metres.
    interval_m : float
    dims : (nx, ny, nz)
        Points per axis of the whole box.
    k_first : int
        First layer at or above the minimum height (the layers below are counted, never allocated).
    min_z_m : float
        Lowest allowed viewpoint height, metres.
    """

    origin_m: NDArray[np.float64]
    top_m: NDArray[np.float64]
    interval_m: float
    dims: tuple[int, int, int]
    k_first: int
    min_z_m: float

    @property
    def nz_above(self) -> int:
        """Layers at or above the minimum height."""
        return max(0, self.dims[2] - self.k_first)

    @property
    def n_grid(self) -> int:
        """Every lattice point of the box."""
        return self.dims[0] * self.dims[1] * self.dims[2]

    @property
    def n_alloc(self) -> int:
        """Lattice points at or above the minimum height (the ones the build allocates)."""
        return self.dims[0] * self.dims[1] * self.nz_above

    def describe(self) -> str:
        """``378 x 191 x 92 at grid.interval_m = 0.1 m over a 37.7 x 19.0 x 15.1 m box``."""
        ext = self.top_m - self.origin_m
        return (f"{self.dims[0]} x {self.dims[1]} x {self.nz_above} at grid.interval_m = {self.interval_m} m over a "
                f"{ext[0]:.1f} x {ext[1]:.1f} x {ext[2]:.1f} m box")


def grid_lattice(structure: Structure, cfg: GridConfig, visible_distance_m: float) -> Lattice:
    """Size the lattice of :func:`build_viewpoint_space` (module notes) without allocating it.

    Raises
    ------
    ConfigError
        A margin that is not finite and >= 0.
    """
    h = float(cfg.interval_m)
    margin = float(visible_distance_m if cfg.margin_m is None else cfg.margin_m)
    if not math.isfinite(margin) or margin < 0:
        raise ConfigError(f"visible_distance_m / grid.margin_m must be finite and >= 0, got {margin}")
    bounds = np.asarray(structure.target.bounds, np.float64)
    lo = bounds[0] - margin
    hi = bounds[1] + margin
    dims = (np.floor((hi - lo) / h + 1e-9).astype(np.int64) + 1)
    min_z = float(structure.ground_z_m) + float(cfg.min_height_m)
    k_first = max(0, int(math.ceil((min_z - lo[2]) / h - 1e-9)))
    return Lattice(origin_m=lo, top_m=hi, interval_m=h, dims=(int(dims[0]), int(dims[1]), int(dims[2])),
                   k_first=k_first, min_z_m=min_z)


def refuse_oversized_grid(lattice: Lattice, cfg: GridConfig) -> None:
    """Refuse, before anything is allocated, a grid above ``cfg.max_points`` or whose working memory
    (:data:`GRID_BYTES_PER_POINT` per allocated lattice point) exceeds ``grid.memory_budget_mb``.

    Raises
    ------
    GridError
        The message gives the point count or the memory estimate and the settings that lower it.
    """
    n_alloc = lattice.n_alloc
    if n_alloc > cfg.max_points:
        raise GridError(
            f"the viewpoint grid would have {n_alloc:,} points ({lattice.describe()}), "
            f"above grid.max_points = {cfg.max_points:,}; raise grid.interval_m, lower grid.margin_m "
            f"or raise grid.max_points")
    need = GRID_BYTES_PER_POINT * n_alloc
    budget = memory_budget_bytes(cfg)
    if need > budget:
        mib = 2 ** 20
        default = " (the default: half of this machine's physical memory)" if cfg.memory_budget_mb == 0 else ""
        raise GridError(
            f"the viewpoint grid would need about {need / mib:,.0f} MiB of working memory ({n_alloc:,} points, "
            f"{lattice.describe()}, x {GRID_BYTES_PER_POINT:,} B); grid.memory_budget_mb allows {budget / mib:,.0f} "
            f"MiB{default}. Raise grid.interval_m, lower grid.margin_m, or raise grid.memory_budget_mb")


#: Additive recurrence of Roberts' R3 sequence (1/phi3, 1/phi3**2, 1/phi3**3, phi3 the plastic constant's
#: 3-D analogue): evenly spread sample points of a box, with no alignment to the lattice's axes or layers.
_R3_STEP = np.array([1.0 / 1.2207440846057596 ** k for k in (1, 2, 3)])


@dataclass(frozen=True, eq=False)
class LatticeSample:
    """Free points of an evenly spread sample of a lattice (the grid's own rules, nothing else allocated).

    Attributes
    ----------
    lattice : Lattice
    n_sampled : int
        Lattice points tested (all of them when the lattice is small).
    points_m : (m, 3) float64
        The tested points that are free (clear of every mesh by the safety distance plus the
        margin, inside none, in no no-fly zone), metres.
    """

    lattice: Lattice
    n_sampled: int
    points_m: NDArray[np.float64]

    @property
    def free_share(self) -> float:
        """Share of the tested points that are free."""
        return self.points_m.shape[0] / self.n_sampled if self.n_sampled else 0.0

    @property
    def n_free_estimate(self) -> float:
        """Free points the whole lattice is expected to have (before the reachability cut)."""
        return self.free_share * self.lattice.n_alloc


def sample_free_points(structure: Structure, cfg: GridConfig, zones: Sequence[Zone], visible_distance_m: float,
                       k: int = 2048) -> LatticeSample:
    """Test ``k`` evenly spread lattice points by the grid's rules, without allocating the grid.

    The sample is deterministic (Roberts' R3 sequence over the allocated layers); it sizes
    what a grid implies for the later stages (the visibility forecast) before the grid is built.

    Raises
    ------
    GridError
        The grid itself is refused (:func:`refuse_oversized_grid`).
    """
    lat = grid_lattice(structure, cfg, visible_distance_m)
    refuse_oversized_grid(lat, cfg)
    h = lat.interval_m
    nx, ny, nz = lat.dims[0], lat.dims[1], lat.nz_above
    if lat.n_alloc == 0:
        return LatticeSample(lat, 0, np.zeros((0, 3), np.float64))
    if lat.n_alloc <= k:
        lin = np.arange(lat.n_alloc, dtype=np.int64)
    else:
        u = np.mod(0.5 + np.arange(1, k + 1, dtype=np.float64)[:, None] * _R3_STEP, 1.0)
        ijk = np.minimum((u * np.array([nx, ny, nz])).astype(np.int64), np.array([nx - 1, ny - 1, nz - 1]))
        lin = np.unique((ijk[:, 0] * ny + ijk[:, 1]) * nz + ijk[:, 2])
    ijk = np.stack([lin // (ny * nz), (lin // nz) % ny, lin % nz + lat.k_first], axis=1)
    pts = lat.origin_m + ijk.astype(np.float64) * h
    safety = float(cfg.safety_distance_m) + PLANNING_MARGIN_M
    cap = safety + h * math.sqrt(3.0) / 2.0
    tris = np.ascontiguousarray(structure.all_triangles_m, dtype=np.float64)
    # coarse cells: the sample is sparse, and any cell size gives the same exact distances
    hb = np.stack([pts.min(axis=0), pts.max(axis=0)]) + np.array([[-cap], [cap]])
    thash = build_triangle_hash(tris, cell_m=max(h, 4.0 * cap), radius_m=cap, bounds_m=hb)
    clearance = _geo.points_mesh_distance(np.ascontiguousarray(pts), tris, _geo.triangle_spheres(tris),
                                          *thash.kernel_args(), thash.radius_m, cap)
    free = clearance >= safety
    if free.any():
        solids = SolidTester([structure.target] + ([structure.obstacles] if structure.obstacles is not None else []))
        idx = np.flatnonzero(free)
        free[idx] = ~solids.contains(pts[idx])
    if len(zones) and free.any():
        idx = np.flatnonzero(free)
        free[idx] = ~points_in_zones(zones, pts[idx])
    return LatticeSample(lat, int(lin.size), readonly(np.ascontiguousarray(pts[free])))


def _progress(progress: Progress | None, stage: str, frac: float) -> None:
    if progress is not None:
        progress(stage, float(min(max(frac, 0.0), 1.0)))


def build_viewpoint_space(
    structure: Structure,
    cfg: GridConfig,
    zones: Sequence[Zone],
    takeoff_m: NDArray[np.float64],
    visible_distance_m: float,
    progress: Progress | None = None,
    more_takeoffs_m: Sequence[NDArray[np.float64]] = (),
) -> ViewpointSpace:
    """Build the viewpoint space (see the module notes for the exact rules).

    Parameters
    ----------
    structure : Structure
        Target and obstacle meshes (the ground is an obstacle).
    cfg : GridConfig
        Grid settings.
    zones : sequence of BoxZone / PrismZone
        No-fly zones (may be empty).
    takeoff_m : (3,) float64
        Takeoff ground point, local frame, metres.
    visible_distance_m : float
        Margin of the grid box when ``cfg.margin_m`` is None, metres.
    progress : callable(stage: str, fraction: float), optional
        Called with stage names ``"grid.clearance"``, ``"grid.edges"`` and fractions in [0, 1].
    more_takeoffs_m : sequence of (3,) float64, optional
        Further launch points: each is checked like the takeoff (open ground, a
        safe vertical climb, a safe leg into the graph) and must reach the
        takeoff's part of the graph (:attr:`ViewpointSpace.launches`).

    Returns
    -------
    ViewpointSpace

    Raises
    ------
    GridError
        Grid above ``cfg.max_points`` or ``cfg.memory_budget_mb`` (raised before
        allocating: :func:`refuse_oversized_grid`), no layer above
        the minimum height, takeoff inside the structure or a no-fly zone, no
        safe climb, or no free point at all.
    """
    t_all = time.perf_counter()
    seconds: dict[str, float] = {}
    h = float(cfg.interval_m)
    # every clearance test below keeps the rounding margin on top of the user's safety distance
    safety = float(cfg.safety_distance_m) + PLANNING_MARGIN_M
    takeoff = np.asarray(takeoff_m, np.float64).reshape(-1)
    if takeoff.shape != (3,) or not np.all(np.isfinite(takeoff)):
        raise GridError(f"takeoff point must be 3 finite numbers (x, y, z metres), got {takeoff_m!r}")
    more_takeoffs = [np.asarray(t, np.float64).reshape(3) for t in more_takeoffs_m]

    lat = grid_lattice(structure, cfg, visible_distance_m)
    lo, hi = lat.origin_m, lat.top_m
    nx, ny, nz = lat.dims
    min_z = lat.min_z_m
    k_first = lat.k_first
    nz_above = lat.nz_above
    n_grid = lat.n_grid
    n_alloc = lat.n_alloc
    # refused before allocating: above grid.max_points, or working arrays that would not fit in
    # grid.memory_budget_mb (GRID_BYTES_PER_POINT per lattice point above the minimum height)
    refuse_oversized_grid(lat, cfg)
    if nz_above == 0:
        raise GridError(
            f"no grid layer lies at or above the minimum flight height z = {min_z:.2f} m "
            f"(grid top z = {lo[2] + (nz - 1) * h:.2f} m); lower grid.min_height_m or raise grid.margin_m")
    below = nx * ny * k_first

    # ---- lattice (only the layers above the minimum height) -----------------
    t0 = time.perf_counter()
    ii, jj, kk = np.meshgrid(np.arange(nx, dtype=np.int32), np.arange(ny, dtype=np.int32),
                             np.arange(k_first, nz, dtype=np.int32), indexing="ij")
    ijk_all = np.stack([ii.ravel(), jj.ravel(), kk.ravel()], axis=1)
    del ii, jj, kk
    pts_all = lo + ijk_all.astype(np.float64) * h

    tris = np.ascontiguousarray(structure.all_triangles_m, dtype=np.float64)
    cap = safety + h * math.sqrt(3.0) / 2.0
    hb = np.stack([np.array([lo[0], lo[1], lo[2] + k_first * h]), hi]) + np.array([[-cap], [cap]])
    thash = build_triangle_hash(tris, cell_m=h, radius_m=cap, bounds_m=hb)
    spheres = _geo.triangle_spheres(tris)
    clearance = np.empty(n_alloc, np.float64)
    # chunks of at most 2,000 points (1,024 chunks at most) so that progress comes every few seconds even when
    # each point has many triangles near it (the bridge remeshed to 735k faces: 12k points took 4.5 s in one chunk);
    # each point's clearance is its own, so the chunks change nothing else
    nchunk = max(1, min(1024, -(-n_alloc // 2_000)))
    bnd = np.linspace(0, n_alloc, nchunk + 1).astype(np.int64)
    for c in range(nchunk):
        s, e = bnd[c], bnd[c + 1]
        clearance[s:e] = _geo.points_mesh_distance(pts_all[s:e], tris, spheres, *thash.kernel_args(), thash.radius_m, cap)
        _progress(progress, "grid.clearance", (c + 1) / nchunk)
    too_close = clearance < safety
    seconds["clearance"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    solids = SolidTester([structure.target] + ([structure.obstacles] if structure.obstacles is not None else []))
    clear_idx = np.flatnonzero(~too_close)
    inside = np.zeros(n_alloc, bool)
    if clear_idx.size:
        inside[clear_idx] = solids.contains(pts_all[clear_idx])
    seconds["inside"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    cand = ~too_close & ~inside
    in_zone = np.zeros(n_alloc, bool)
    if len(zones):
        ci = np.flatnonzero(cand)
        in_zone[ci] = points_in_zones(zones, pts_all[ci])
    free = cand & ~in_zone
    nofly_pts = pts_all[cand & in_zone]
    seconds["zones"] = time.perf_counter() - t0

    free_idx = np.flatnonzero(free)
    n_free0 = int(free_idx.size)
    if n_free0 == 0:
        raise GridError(
            f"no free viewpoint: of the {n_alloc:,} grid points above the minimum height, {int(too_close.sum()):,} are "
            f"closer than the safety distance to a mesh, {int(inside.sum()):,} inside one and "
            f"{int((cand & in_zone).sum()):,} in a no-fly zone; lower grid.safety_distance_m or grid.interval_m, "
            f"raise grid.margin_m, or shrink the no-fly zones")
    lattice = np.full(n_alloc, -1, np.int32)
    lattice[free_idx] = np.arange(n_free0, dtype=np.int32)
    fpts = pts_all[free_idx]
    fijk = ijk_all[free_idx]
    fclr = clearance[free_idx]

    # ---- edges ---------------------------------------------------------------
    t0 = time.perf_counter()
    us: list[NDArray[np.int32]] = []
    vs: list[NDArray[np.int32]] = []
    n_exact = 0
    loc = fijk.astype(np.int64) - np.array([0, 0, k_first])
    for o_i, off in enumerate(NEIGHBOUR_OFFSETS):
        nb = loc + off
        ok = ((nb[:, 0] >= 0) & (nb[:, 0] < nx) & (nb[:, 1] >= 0) & (nb[:, 1] < ny)
              & (nb[:, 2] >= 0) & (nb[:, 2] < nz_above))
        u = np.flatnonzero(ok).astype(np.int32)
        lin = (nb[u, 0] * ny + nb[u, 1]) * nz_above + nb[u, 2]
        v = lattice[lin]
        keep = v >= 0
        u, v = u[keep], v[keep]
        half = 0.5 * h * float(np.sqrt(np.sum(off * off)))
        sure = np.minimum(fclr[u], fclr[v]) >= safety + half
        test = np.flatnonzero(~sure)
        good = sure.copy()
        if test.size:
            n_exact += int(test.size)
            good[test] = _geo.segments_keep_clearance(fpts[u[test]], fpts[v[test]], tris, spheres, *thash.kernel_args(),
                                                      thash.radius_m, safety)
        if len(zones):
            g = np.flatnonzero(good)
            good[g] = ~segments_hit_zones(zones, fpts[u[g]], fpts[v[g]])
        us.append(u[good])
        vs.append(v[good])
        _progress(progress, "grid.edges", (o_i + 1) / len(NEIGHBOUR_OFFSETS))
    u = np.concatenate(us)
    v = np.concatenate(vs)
    graph = sp.coo_matrix((np.ones(2 * u.size, np.int8), (np.concatenate([u, v]), np.concatenate([v, u]))),
                          shape=(n_free0, n_free0)).tocsr()
    seconds["edges"] = time.perf_counter() - t0

    # ---- takeoff (and further launch points) -------------------------------
    t0 = time.perf_counter()

    def launch_climb(takeoff: NDArray[np.float64]) -> tuple[list[NDArray[np.float64]], int]:
        """Checked climb (takeoff point, climb top, first node; repeats dropped) and its first node."""
        if bool(solids.contains(takeoff[None, :])[0]):
            raise GridError(f"takeoff point {takeoff.tolist()} is inside the structure or an obstacle; "
                            "move [takeoff] onto open ground")
        if len(zones) and bool(points_in_zones(zones, takeoff[None, :])[0]):
            raise GridError(f"takeoff point {takeoff.tolist()} is inside a no-fly zone; move [takeoff] out of it")
        # the climb top: the lowest layer at least the lift-off (safety distance + margin) above the takeoff point
        k_top = max(k_first, int(math.ceil((takeoff[2] + safety - lo[2]) / h - 1e-9)))
        top = np.array([takeoff[0], takeoff[1], lo[2] + k_top * h])
        lift = takeoff.copy()
        lift[2] = min(takeoff[2] + safety, top[2])
        climb_ok = bool(_geo.segments_keep_clearance(lift[None, :], top[None, :], tris, spheres, *thash.kernel_args(),
                                                     thash.radius_m, safety)[0])
        if climb_ok and lift[2] > takeoff[2]:
            # The lift-off part (the first safety distance) is exempt from the GROUND only: every other
            # triangle (a kerb, a wall, the structure) must keep the safety distance from it too.
            gz = float(structure.ground_z_m)
            on_ground = np.all(np.abs(tris[:, :, 2] - gz) <= 1e-9, axis=1)
            reach = safety + float(np.linalg.norm(lift - takeoff))
            lo_b = tris.min(axis=1)
            hi_b = tris.max(axis=1)
            near = (~on_ground & np.all(lo_b <= np.maximum(takeoff, lift) + reach, axis=1)
                    & np.all(hi_b >= np.minimum(takeoff, lift) - reach, axis=1))
            if near.any():
                cand = np.ascontiguousarray(tris[near])
                k = cand.shape[0]
                d = _geo.segment_triangle_distance(np.repeat(takeoff[None, :], k, axis=0),
                                                   np.repeat(lift[None, :], k, axis=0), cand)
                if float(d.min()) < safety:
                    climb_ok = False
        if climb_ok and len(zones):
            climb_ok = not bool(segments_hit_zones(zones, takeoff[None, :], top[None, :])[0])
        if not climb_ok:
            d = float(_geo.segments_mesh_distance(lift[None, :], top[None, :], tris, spheres, *thash.kernel_args(),
                                                  thash.radius_m, np.inf)[0])
            raise GridError(
                f"no safe vertical climb from the takeoff point {takeoff.tolist()} to z = {top[2]:.2f} m "
                f"(clearance {d:.2f} m, safety distance {cfg.safety_distance_m} m + {PLANNING_MARGIN_M} m rounding margin"
                f"{', or it crosses a no-fly zone' if len(zones) else ''}); move [takeoff] into the open")
        order = np.argsort(np.linalg.norm(fpts - top, axis=1), kind="stable")
        node = -1
        batch = 64
        for s in range(0, order.size, batch):
            cand_nodes = order[s:s + batch]
            a = np.broadcast_to(top, (cand_nodes.size, 3)).copy()
            b = fpts[cand_nodes]
            ok = _geo.segments_keep_clearance(a, b, tris, spheres, *thash.kernel_args(), thash.radius_m, safety)
            if len(zones):
                ok &= ~segments_hit_zones(zones, a, b)
            if ok.any():
                node = int(cand_nodes[int(np.argmax(ok))])
                break
            if s >= 64 * batch:
                break
        if node < 0:
            raise GridError(
                f"no free viewpoint can be reached by a straight safe leg from the top of the climb at the takeoff point "
                f"{top.tolist()}: every leg towards the nearest ones comes closer than the safety distance to a mesh"
                f"{' or crosses a no-fly zone' if len(zones) else ''}; move the takeoff point ([takeoff] position_m) "
                f"into the open{', away from the no-fly zones' if len(zones) else ''}, or lower grid.safety_distance_m")
        climb = [takeoff, top, fpts[node]]
        climb_pts = [climb[0]]
        for p in climb[1:]:
            if not np.array_equal(p, climb_pts[-1]):
                climb_pts.append(p)
        return climb_pts, node

    climb_pts, node = launch_climb(takeoff)
    more_climbs = []
    for k, extra in enumerate(more_takeoffs, start=1):
        try:
            more_climbs.append(launch_climb(extra))
        except GridError as exc:
            raise GridError(f"takeoff[{k}]: {exc}") from None
    seconds["takeoff"] = time.perf_counter() - t0

    # ---- reachability ---------------------------------------------------------
    t0 = time.perf_counter()
    _ncomp, labels = connected_components(graph, directed=False)
    keep = labels == labels[node]
    sub = graph[keep][:, keep].tocsr()
    sub.sort_indices()
    new_id = np.cumsum(keep) - 1
    takeoff_node = int(new_id[node])
    launches = [Launch(takeoff_m=readonly(np.array(climb_pts[0], np.float64)),
                       climb_m=readonly(np.array(climb_pts, np.float64)), node=takeoff_node)]
    for k, (pts_k, node_k) in enumerate(more_climbs, start=1):
        if not keep[node_k]:
            raise GridError(f"takeoff[{k}]: the launch point {np.asarray(pts_k[0]).tolist()} reaches no viewpoint "
                            f"connected to the first one's (the safe graph is cut between them, by the structure or "
                            f"a no-fly zone); move it, or list it in a site of its own")
        launches.append(Launch(takeoff_m=readonly(np.array(pts_k[0], np.float64)),
                               climb_m=readonly(np.array(pts_k, np.float64)), node=int(new_id[node_k])))
    indptr = sub.indptr.astype(np.int64)
    indices = sub.indices.astype(np.int32)
    seconds["reachability"] = time.perf_counter() - t0
    seconds["total"] = time.perf_counter() - t_all

    n_free = int(keep.sum())
    stats = GridStats(
        n_grid=int(n_grid),
        n_free_before_reachability=n_free0,
        n_free=n_free,
        n_edges=int(indices.size // 2),
        rejected_too_close=int(too_close.sum()),
        rejected_inside=int(inside.sum()),
        rejected_no_fly=int((cand & in_zone).sum()),
        rejected_below_min_height=int(below),
        rejected_unreachable=n_free0 - n_free,
        n_exact_edge_tests=n_exact,
        seconds=seconds,
    )
    logger.info("viewpoint space: %d grid points, %d free (%d before reachability), %d edges in %.2f s",
                n_grid, n_free, n_free0, stats.n_edges, seconds["total"])
    return ViewpointSpace(
        points_m=readonly(fpts[keep]),
        ijk=readonly(fijk[keep].astype(np.int32)),
        indptr=readonly(indptr),
        indices=readonly(indices),
        takeoff_node=takeoff_node,
        climb_m=readonly(np.array(climb_pts, np.float64)),
        interval_m=h,
        origin_m=readonly(lo.astype(np.float64)),
        safety_distance_m=float(cfg.safety_distance_m),
        min_z_m=min_z,
        clearance_m=readonly(fclr[keep]),
        clearance_cap_m=float(cap),
        nofly_points_m=readonly(nofly_pts.astype(np.float64)),
        stats=stats,
        launches=tuple(launches),
    )
