"""Viewpoint space: safety of points and edges by independent brute force, zones, takeoff, limits."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from missionplan._kernels import geometry as geo
from missionplan.errors import ConfigError, GridError
from missionplan.space.grid import NEIGHBOUR_OFFSETS, GridConfig, build_viewpoint_space
from missionplan.structure.structure import Structure
from missionplan.space.zones import BoxZone, PrismZone, points_in_zones, segments_hit_zones


@pytest.fixture(scope="module")
def small_bridge(geomtools) -> Structure:
    box, make_structure = geomtools.box, geomtools.make_structure
    deck = box((6.0, 3.0, 0.5), (0.0, 0.0, 3.25))
    p1 = box((0.6, 1.5, 3.0), (-1.5, 0.0, 1.5))
    p2 = box((0.6, 1.5, 3.0), (1.5, 0.0, 1.5))
    t = trimesh.util.concatenate([deck, p1, p2])
    v, f = trimesh.remesh.subdivide_to_size(t.vertices, t.faces, max_edge=2.0)
    return make_structure(trimesh.Trimesh(vertices=v, faces=f, process=False))


ZONES = [BoxZone(center_m=[0.0, 3.0, 2.0], size_m=[2.0, 1.0, 3.0], yaw_deg=20.0),
         PrismZone(polygon_m=[[3.5, -3.0], [5.0, -3.0], [5.0, 0.0]], z_min_m=0.0, z_max_m=10.0)]
TAKEOFF = np.array([-5.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def space(small_bridge: Structure):
    return build_viewpoint_space(small_bridge, GridConfig(interval_m=1.0, safety_distance_m=0.7, min_height_m=1.0),
                                 ZONES, TAKEOFF, 2.5)


def _brute_edges(s: Structure, pts: np.ndarray, ijk: np.ndarray, safety: float, zones: list) -> set[tuple[int, int]]:
    index = {tuple(k): i for i, k in enumerate(ijk.tolist())}
    us, vs = [], []
    for i, k in enumerate(ijk.tolist()):
        for off in NEIGHBOUR_OFFSETS.tolist():
            j = index.get((k[0] + off[0], k[1] + off[1], k[2] + off[2]))
            if j is not None:
                us.append(i)
                vs.append(j)
    u, v = np.array(us), np.array(vs)
    d = geo._segments_mesh_distance_ref(pts[u], pts[v], s.all_triangles_m, np.inf)
    ok = (d >= safety) & ~segments_hit_zones(zones, pts[u], pts[v])
    return {(min(a, b), max(a, b)) for a, b in zip(u[ok].tolist(), v[ok].tolist())}


def test_build_viewpoint_space__points_keep_safety_by_brute_force(small_bridge: Structure, space, geomtools) -> None:
    d = geomtools.brute_point_distance(space.points_m, small_bridge.all_triangles_m)
    assert d.min() >= 0.7
    np.testing.assert_allclose(space.clearance_m, np.minimum(d, space.clearance_cap_m), atol=1e-9)
    assert not points_in_zones(ZONES, space.points_m).any()
    assert np.all(space.points_m[:, 2] >= small_bridge.ground_z_m + 1.0)
    # nothing inside the (closed) boxes
    for part in small_bridge.target.split(only_watertight=False, repair=False):
        assert not part.contains(space.points_m).any()
    # points sit on the lattice
    np.testing.assert_allclose(space.points_m, space.origin_m + space.ijk * space.interval_m, atol=1e-12)


def test_build_viewpoint_space__edges_equal_brute_force_graph(small_bridge: Structure, space) -> None:
    want = _brute_edges(small_bridge, space.points_m, space.ijk, 0.7, ZONES)
    got = {tuple(e) for e in space.edges().tolist()}
    # the reachable component only: brute-force edges among its nodes are exactly the graph's
    assert got == want
    assert space.stats.n_edges == len(got) > 1000


def test_build_viewpoint_space__csr_sorted_symmetric_no_self_loops(space) -> None:
    n = space.n_nodes
    assert space.indptr.dtype == np.int64 and space.indices.dtype == np.int32 and space.ijk.dtype == np.int32
    assert space.indptr[0] == 0 and space.indptr[-1] == space.indices.size
    rows = np.repeat(np.arange(n), np.diff(space.indptr))
    assert not np.any(rows == space.indices)
    for i in range(0, n, 37):
        nb = space.neighbours(i)
        assert np.all(np.diff(nb) > 0)
    pairs = set(zip(rows.tolist(), space.indices.tolist()))
    assert all((b, a) in pairs for a, b in pairs)
    assert not space.points_m.flags.writeable and not space.indices.flags.writeable


def test_build_viewpoint_space__stats_add_up_and_nofly_points_exported(space) -> None:
    st = space.stats
    total = (st.rejected_below_min_height + st.rejected_too_close + st.rejected_inside + st.rejected_no_fly
             + st.rejected_unreachable + st.n_free)
    assert total == st.n_grid
    assert st.n_free == space.n_nodes
    assert st.rejected_no_fly == len(space.nofly_points_m) > 0
    assert points_in_zones(ZONES, space.nofly_points_m).all()


def test_build_viewpoint_space__climb_is_checked_and_ends_at_takeoff_node(small_bridge: Structure, space) -> None:
    c = space.climb_m
    assert np.array_equal(c[0], TAKEOFF)
    assert np.array_equal(c[-1], space.points_m[space.takeoff_node])
    assert c[1, 0] == TAKEOFF[0] and c[1, 1] == TAKEOFF[1]  # vertical first leg
    lifted = c[:-1].copy()
    lifted[0, 2] += 0.7
    d = geo._segments_mesh_distance_ref(lifted, c[1:], small_bridge.all_triangles_m, np.inf)
    assert d.min() >= 0.7
    assert not segments_hit_zones(ZONES, c[:-1], c[1:]).any()


def test_build_viewpoint_space__takeoff_inside_structure_or_zone_raises(small_bridge: Structure) -> None:
    cfg = GridConfig(interval_m=1.0, safety_distance_m=0.5)
    with pytest.raises(GridError, match="inside the structure"):
        build_viewpoint_space(small_bridge, cfg, [], np.array([1.5, 0.0, 0.5]), 2.0)
    with pytest.raises(GridError, match="inside a no-fly zone"):
        build_viewpoint_space(small_bridge, cfg, [BoxZone(center_m=[-5, 0, 0], size_m=[1, 1, 1])],
                              np.array([-5.0, 0.0, 0.0]), 2.0)


def test_build_viewpoint_space__takeoff_under_the_deck_has_no_safe_climb(small_bridge: Structure) -> None:
    cfg = GridConfig(interval_m=1.0, safety_distance_m=0.5, min_height_m=3.0)  # lowest layer above the deck bottom
    with pytest.raises(GridError, match="no safe vertical climb"):
        build_viewpoint_space(small_bridge, cfg, [], np.array([0.0, 0.0, 0.0]), 2.0)


def test_build_viewpoint_space__too_fine_grid_refused_before_allocating(small_bridge: Structure) -> None:
    with pytest.raises(GridError, match=r"would have [\d,]+ points .* raise grid.interval_m"):
        build_viewpoint_space(small_bridge, GridConfig(interval_m=1e-4, max_points=2_000_000_000), [], TAKEOFF, 3.0)
    with pytest.raises(GridError, match="above grid.max_points = 100"):
        build_viewpoint_space(small_bridge, GridConfig(max_points=100), [], TAKEOFF, 3.0)


def test_build_viewpoint_space__memory_budget_refused_before_allocating(small_bridge: Structure) -> None:
    from missionplan.space.grid import GRID_BYTES_PER_POINT, grid_lattice

    cfg = GridConfig(interval_m=0.1, memory_budget_mb=50.0)
    n = grid_lattice(small_bridge, cfg, 3.0).n_alloc
    assert GRID_BYTES_PER_POINT * n > 50 * 2 ** 20
    with pytest.raises(GridError, match=rf"would need about [\d,]+ MiB of working memory \({n:,} points, .* x 1,300 B\); "
                                        r"grid\.memory_budget_mb allows 50 MiB\. Raise grid\.interval_m"):
        build_viewpoint_space(small_bridge, cfg, [], TAKEOFF, 3.0)
    # the default budget (half of the machine) says so
    with pytest.raises(GridError, match=r"allows [\d,]+ MiB \(the default: half of this machine's physical memory\)"):
        build_viewpoint_space(small_bridge, GridConfig(interval_m=0.007, max_points=2_000_000_000), [], TAKEOFF, 3.0)


def test_sample_free_points__a_small_lattice_is_tested_whole_by_the_grid_rules(small_bridge: Structure,
                                                                              space) -> None:
    from missionplan.space.grid import sample_free_points

    cfg = GridConfig(interval_m=1.0, safety_distance_m=0.7, min_height_m=1.0)
    smp = sample_free_points(small_bridge, cfg, ZONES, 2.5, k=100_000)
    assert smp.n_sampled == smp.lattice.n_alloc == space.stats.n_grid - space.stats.rejected_below_min_height
    assert smp.points_m.shape[0] == space.stats.n_free_before_reachability
    got = {tuple(p) for p in np.round(smp.points_m, 9).tolist()}
    assert {tuple(p) for p in np.round(space.points_m, 9).tolist()} <= got


def test_sample_free_points__an_evenly_spread_sample_gives_the_free_share(small_bridge: Structure) -> None:
    from missionplan.space.grid import sample_free_points

    cfg = GridConfig(interval_m=0.25, safety_distance_m=0.5, min_height_m=1.0)
    full = build_viewpoint_space(small_bridge, cfg, ZONES, TAKEOFF, 2.5)
    smp = sample_free_points(small_bridge, cfg, ZONES, 2.5, k=2048)
    assert smp.lattice.n_alloc > 10 * 2048 and 1900 <= smp.n_sampled <= 2048
    share = full.stats.n_free_before_reachability / smp.lattice.n_alloc
    assert abs(smp.free_share - share) < 0.03, (smp.free_share, share)
    # deterministic
    again = sample_free_points(small_bridge, cfg, ZONES, 2.5, k=2048)
    assert np.array_equal(again.points_m, smp.points_m)


@pytest.mark.parametrize(
    ("kw", "match"),
    [({"interval_m": 0.0}, r"grid\.interval_m = 0\.0 is out of range"),
     ({"safety_distance_m": -1.0}, r"grid\.safety_distance_m"),
     ({"margin_m": float("nan")}, r"grid\.margin_m"),
     ({"max_points": 0}, r"grid\.max_points"),
     ({"memory_budget_mb": -1.0}, r"grid\.memory_budget_mb = -1\.0 is out of range; allowed \[0\.0, 100000000\.0\]")],
)
def test_grid_config__range_checks_name_the_key(kw: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        GridConfig(**kw)


def test_build_viewpoint_space__random_boxes_keep_safety(rng: np.random.Generator, geomtools) -> None:
    box, make_structure, brute_point_distance = geomtools.box, geomtools.make_structure, geomtools.brute_point_distance
    for _ in range(1):
        boxes = [box(tuple(rng.uniform(0.5, 2.5, 3)), (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(1.5, 4)))
                 for _ in range(4)]
        s = make_structure(trimesh.util.concatenate(boxes))
        vs = build_viewpoint_space(s, GridConfig(interval_m=0.8, safety_distance_m=0.5), [], np.array([-9.0, -9.0, 0]), 2.0)
        d = brute_point_distance(vs.points_m, s.all_triangles_m)
        assert d.min() >= 0.4
        e = vs.edges()
        de = geo._segments_mesh_distance_ref(vs.points_m[e[:, 0]], vs.points_m[e[:, 1]], s.all_triangles_m, np.inf)
        assert de.min() >= 0.4


_GRID_PEAK_CHILD = r"""
import gc, json, resource, sys
import numpy as np
import missionplan
from missionplan.planning.pipeline import default_takeoff_m
from missionplan.space.grid import build_viewpoint_space
from missionplan.structure.model import load_structure
site = missionplan.load_site(None, {"grid.interval_m": float(sys.argv[1])})
structure, _ = load_structure(site.model, site.obstacles, site.focus_zones, site.base_dir)
takeoff = default_takeoff_m(structure)
args = (structure, site.grid, site.no_fly_zones, takeoff, site.visibility.visible_distance_m)
build_viewpoint_space(*args)   # once first: every kernel it calls is compiled (or loaded) and every version chosen
gc.collect()
with open("/proc/self/clear_refs", "w") as f:   # reset the peak resident size (VmHWM) to the current one
    f.write("5")
def status_kb(key):
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1])
base_kb = status_kb("VmRSS")
space = build_viewpoint_space(*args)
peak_kb = status_kb("VmHWM")
st = space.stats
print(json.dumps({"n_alloc": st.n_grid - st.rejected_below_min_height, "grown_bytes": (peak_kb - base_kb) * 1024}))
"""


@pytest.mark.slow
def test_build_viewpoint_space__memory_estimate_bounds_the_measured_peak() -> None:
    # the estimate that refuses too fine a grid must not be below what the stage really takes
    import json
    import subprocess
    import sys

    from missionplan.space.grid import GRID_BYTES_PER_POINT

    # the child builds the grid twice and measures the second build's peak above what it held before (the
    # first one compiles or loads the kernels, whose memory must not count: on a cold numba cache it did,
    # 1,664-2,601 B/point against 1,012-1,027 warm)
    proc = subprocess.run([sys.executable, "-c", _GRID_PEAK_CHILD, "0.3"], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["n_alloc"] > 200_000
    per_point = got["grown_bytes"] / got["n_alloc"]
    assert per_point <= GRID_BYTES_PER_POINT, f"{per_point:.0f} B per grid point measured"


def test_build_viewpoint_space__clearance_reports_every_2000_points(box_bridge: Structure) -> None:
    """Issue 16 item 9: progress during the clearance pass, not once at its end (a dense mesh makes it long)."""
    b = box_bridge.target.bounds
    calls: list[tuple[str, float]] = []
    vs = build_viewpoint_space(box_bridge, GridConfig(interval_m=0.5), [], np.array([b[0, 0] - 4.0, b[0, 1] - 4.0, 0.0]),
                               5.0, progress=lambda stage, f: calls.append((stage, f)))
    clearance = [f for stage, f in calls if stage == "grid.clearance"]
    n_above = vs.stats.n_grid - vs.stats.rejected_below_min_height
    assert len(clearance) == -(-n_above // 2_000) > 10
    assert clearance == sorted(clearance) and clearance[-1] == 1.0
