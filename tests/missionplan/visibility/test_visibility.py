"""Visibility: hand-worked cube cases, occlusion, reasons, pitch filter, embree vs exact."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from missionplan._kernels import geometry as geo
from missionplan.errors import ConfigError
from missionplan.space.grid import GridConfig, GridStats, ViewpointSpace, build_viewpoint_space
from missionplan.structure.structure import Structure
from missionplan.visibility.matrix import (REASON_NO_FLY_ZONE, REASON_OCCLUDED, REASON_TOO_FAR, REASON_TOO_OBLIQUE,
                                    REASON_VISIBLE, VisibilityConfig, compute_visibility, embree_available)

BACKENDS = ["exact"] + (["embree"] if embree_available() else [])


def _space(points: np.ndarray, nofly: np.ndarray | None = None) -> ViewpointSpace:
    """A viewpoint space holding exactly the given points (no graph needed by visibility)."""
    p = np.asarray(points, float).reshape(-1, 3)
    n = len(p)
    stats = GridStats(n_grid=n, n_free_before_reachability=n, n_free=n, n_edges=0, rejected_too_close=0,
                      rejected_inside=0, rejected_no_fly=0, rejected_below_min_height=0, rejected_unreachable=0,
                      n_exact_edge_tests=0)
    return ViewpointSpace(points_m=p, ijk=np.zeros((n, 3), np.int32), indptr=np.zeros(n + 1, np.int64),
                          indices=np.zeros(0, np.int32), takeoff_node=0, climb_m=p[:1], interval_m=1.0,
                          origin_m=np.zeros(3), safety_distance_m=0.0, min_z_m=0.0, clearance_m=np.zeros(n),
                          clearance_cap_m=0.0, nofly_points_m=np.zeros((0, 3)) if nofly is None else np.asarray(nofly, float),
                          stats=stats)


def _cube(offset: tuple[float, float, float] = (0.0, 0.0, 10.0)) -> trimesh.Trimesh:
    m = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    m.apply_translation(np.array([0.5, 0.5, 0.5]) + np.asarray(offset))
    return m


def _struct(target: trimesh.Trimesh, weight: np.ndarray | None = None) -> Structure:
    w = np.ones(len(target.faces), np.int32) if weight is None else weight
    return Structure(target=target, obstacles=None, face_weight=w)


def _faces_with_normal(s: Structure, n: tuple[float, float, float]) -> list[int]:
    return np.flatnonzero(np.all(np.isclose(s.face_normal, n), axis=1)).tolist()


@pytest.mark.parametrize("backend", BACKENDS)
def test_compute_visibility__unit_cube_hand_cases(backend: str) -> None:
    s = _struct(_cube())
    # p1 in front of the +x face: its two triangles are at 1.027 m, 13.3 deg; every other face is
    # either facing away or seen at >= 73 deg. p2 1 m above the top: only +z, at 1.014 m, 9.5 deg.
    # p3 off the (+x, +y, +z) corner: the three faces' triangles are at 69.1 deg (1.68 m).
    pts = np.array([[2.0, 0.5, 10.5], [0.5, 0.5, 12.0], [1.6, 1.6, 11.6]])
    vis = compute_visibility(s, _space(pts), VisibilityConfig(visible_distance_m=3.0, backend=backend))
    assert vis.visible_faces(0).tolist() == _faces_with_normal(s, (1, 0, 0))
    assert vis.visible_faces(1).tolist() == _faces_with_normal(s, (0, 0, 1))
    assert vis.visible_faces(2).tolist() == []
    wide = compute_visibility(s, _space(pts[2:]), VisibilityConfig(max_incidence_deg=75.0, backend=backend))
    want = sorted(_faces_with_normal(s, (1, 0, 0)) + _faces_with_normal(s, (0, 1, 0)) + _faces_with_normal(s, (0, 0, 1)))
    assert wide.visible_faces(0).tolist() == want
    # too far: the top face centroids are 1.014 m from p2
    far = compute_visibility(s, _space(pts[1:2]), VisibilityConfig(visible_distance_m=1.0, backend=backend))
    assert far.faces.size == 0
    assert set(far.reason[_faces_with_normal(s, (0, 0, 1))].tolist()) == {REASON_TOO_FAR}


@pytest.mark.parametrize("backend", BACKENDS)
def test_compute_visibility__two_boxes_occlude_and_reasons(backend: str) -> None:
    a, b = _cube((0, 0, 10)), _cube((2, 0, 10))
    s = _struct(trimesh.util.concatenate([a, b]))
    na = len(a.faces)
    p = np.array([[4.2, 0.5, 10.5]])
    vis = compute_visibility(s, _space(p), VisibilityConfig(visible_distance_m=5.0, backend=backend))
    plus_x = _faces_with_normal(s, (1, 0, 0))
    a_plus = [j for j in plus_x if j < na]
    b_plus = [j for j in plus_x if j >= na]
    assert vis.visible_faces(0).tolist() == b_plus
    assert set(vis.reason[a_plus].tolist()) == {REASON_OCCLUDED}
    assert set(vis.reason[b_plus].tolist()) == {REASON_VISIBLE}
    others = sorted(set(range(len(s.target.faces))) - set(plus_x))
    assert set(vis.reason[others].tolist()) == {REASON_TOO_OBLIQUE}
    assert vis.unreachable_area_m2_by_reason["occluded"] == pytest.approx(1.0)
    assert vis.achievable_coverage == pytest.approx(1.0 / 12.0)
    # a no-fly grid point between the boxes would see A's +x face: reason 4
    vis2 = compute_visibility(s, _space(p, nofly=np.array([[1.5, 0.5, 10.5]])),
                              VisibilityConfig(visible_distance_m=5.0, backend=backend))
    assert set(vis2.reason[a_plus].tolist()) == {REASON_NO_FLY_ZONE}
    assert vis2.unreachable_area_m2_by_reason["no_fly_zone"] > 0


def test_compute_visibility__edge_touching_sight_line_is_blocked() -> None:
    """A sight line through the edge of another box counts as blocked (conservative reading)."""
    target = _cube((0, 0, 10))
    blocker = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    blocker.apply_translation([2.5, 0.5, 10.0])  # occupies x in [2, 3], z in [9.5, 10.5]
    s = Structure(target=target, obstacles=blocker, face_weight=np.ones(12, np.int32))
    j = _faces_with_normal(s, (1, 0, 0))[0]
    c = s.face_centroid_m[j]
    # a point on the line from c through the blocker's top edge at (2, y, 10.5), beyond it
    edge_pt = np.array([2.0, c[1], 10.5])
    p = c + 2.0 * (edge_pt - c) / np.linalg.norm(edge_pt - c) * 1.2
    vis = compute_visibility(s, _space(p[None, :]), VisibilityConfig(visible_distance_m=3.0, backend="exact"))
    assert j not in vis.visible_faces(0).tolist()
    p_up = p + np.array([0.0, 0.0, 0.05])  # clear of the edge
    vis_up = compute_visibility(s, _space(p_up[None, :]), VisibilityConfig(visible_distance_m=3.0, backend="exact"))
    assert j in vis_up.visible_faces(0).tolist()


def test_compute_visibility__pitch_filter_widened_by_half_fov() -> None:
    s = _struct(_cube())
    p = np.array([[0.5, 0.5, 12.0]])  # looks down at -80.6 deg
    cfg = VisibilityConfig(pitch_min_deg=-30.0, pitch_max_deg=30.0, backend="exact")
    assert compute_visibility(s, _space(p), cfg).faces.size == 0
    assert compute_visibility(s, _space(p), cfg, fov_half_vertical_deg=60.0).faces.size == 2
    with pytest.raises(ConfigError, match="fov_half_vertical_deg"):
        compute_visibility(s, _space(p), cfg, fov_half_vertical_deg=-1.0)


def test_compute_visibility__matches_brute_force_reference(rng: np.random.Generator, geomtools) -> None:
    boxes = [geomtools.box(tuple(rng.uniform(0.5, 2.0, 3)), (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(1.5, 3)))
             for _ in range(4)]
    t = trimesh.util.concatenate(boxes)
    v, f = trimesh.remesh.subdivide_to_size(t.vertices, t.faces, max_edge=0.8)
    s = geomtools.make_structure(trimesh.Trimesh(vertices=v, faces=f, process=False))
    vs = build_viewpoint_space(s, GridConfig(interval_m=1.0, safety_distance_m=0.5), [], np.array([-8.0, -8.0, 0]), 2.0)
    cfg = VisibilityConfig(visible_distance_m=3.0, backend="exact")
    vis = compute_visibility(s, vs, cfg)
    ip, cf = geo._visibility_candidates_ref(vs.points_m, s.face_centroid_m, s.face_normal, 3.0,
                                            np.cos(np.radians(45.0)), False, -2.0, 2.0)
    rows = np.repeat(np.arange(vs.n_nodes), np.diff(ip))
    blocked = geo._segments_blocked_ref(vs.points_m[rows], s.face_centroid_m[cf], cf.astype(np.int64),
                                        s.all_triangles_m, geo.INTERSECT_EPS)
    want = {(int(r), int(j)) for r, j in zip(rows[~blocked], cf[~blocked])}
    m = vis.to_csr().tocoo()
    assert {(int(r), int(j)) for r, j in zip(m.row, m.col)} == want
    assert vis.stats["candidate_pairs"] == cf.size
    assert np.array_equal(vis.view_count, np.bincount(cf[~blocked], minlength=s.n_faces))


@pytest.mark.skipif(not embree_available(), reason="embreex not installed")
def test_compute_visibility__embree_agrees_with_exact_on_bridge_and_random_boxes(box_bridge: Structure, rng, geomtools,
                                                                                 capsys) -> None:
    structures = [box_bridge]
    for _ in range(2):
        boxes = [geomtools.box(tuple(rng.uniform(0.5, 2.5, 3)), (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(1.5, 4)))
                 for _ in range(5)]
        t = trimesh.util.concatenate(boxes)
        v, f = trimesh.remesh.subdivide_to_size(t.vertices, t.faces, max_edge=0.7)
        structures.append(geomtools.make_structure(trimesh.Trimesh(vertices=v, faces=f, process=False)))
    total = diff = 0
    for s in structures:
        b = s.target.bounds
        vs = build_viewpoint_space(s, GridConfig(), [], np.array([b[0, 0] - 2.5, b[0, 1] - 2.5, 0.0]), 3.0)
        e = compute_visibility(s, vs, VisibilityConfig(backend="exact"))
        m = compute_visibility(s, vs, VisibilityConfig(backend="embree"))
        assert e.stats["candidate_pairs"] == m.stats["candidate_pairs"]
        d = (e.to_csr() != m.to_csr()).nnz
        total += e.stats["candidate_pairs"]
        diff += d
    rate = diff / total
    with capsys.disabled():
        print(f"\nembree vs exact: {diff} differing pairs of {total} candidate pairs (rate {rate:.2e})")
    assert rate <= 1e-3


def test_visibility__csr_and_readonly_and_weights() -> None:
    s = _struct(_cube(), weight=np.full(12, 2, np.int32))
    pts = np.array([[2.0, 0.5, 10.5], [2.0, 0.4, 10.6]])
    vis = compute_visibility(s, _space(pts), VisibilityConfig(backend="exact"))
    csr = vis.to_csr()
    assert csr.shape == (2, 12) and csr.dtype == bool
    assert vis.view_count[_faces_with_normal(s, (1, 0, 0))].tolist() == [2, 2]
    assert vis.achievable_coverage == pytest.approx(1.0 / 6.0)  # the +x face, seen twice
    one = compute_visibility(s, _space(pts[:1]), VisibilityConfig(backend="exact"))
    assert one.achievable_coverage == 0.0  # weight 2 needs two distinct points
    assert not vis.faces.flags.writeable and vis.reason.dtype == np.int8


@pytest.mark.parametrize(
    ("kw", "match"),
    [({"visible_distance_m": 0.0}, r"visibility\.visible_distance_m"),
     ({"max_incidence_deg": 95.0}, r"visibility\.max_incidence_deg"),
     ({"pitch_min_deg": 10.0, "pitch_max_deg": 0.0}, r"visibility\.pitch_min_deg = 10\.0 is above"),
     ({"backend": "optix"}, r"visibility\.backend = 'optix' is unknown")],
)
def test_visibility_config__range_checks_name_the_key(kw: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        VisibilityConfig(**kw)


def test_visibility_config__embree_requested_but_missing_names_embreex(monkeypatch: pytest.MonkeyPatch) -> None:
    import missionplan.visibility.matrix as v

    monkeypatch.setattr(v, "embree_available", lambda: False)
    with pytest.raises(ConfigError, match="embreex"):
        v.VisibilityConfig(backend="embree")
    assert v.VisibilityConfig(backend="AUTO").backend == "auto"


def test_compute_visibility__refuses_a_matrix_over_the_memory_budget_before_casting(box_bridge: Structure,
                                                                                     monkeypatch) -> None:
    import missionplan.visibility.matrix as v

    b = box_bridge.target.bounds
    vs = build_viewpoint_space(box_bridge, GridConfig(), [], np.array([b[0, 0] - 4.0, b[0, 1] - 4.0, 0.0]), 5.0)
    cast = []
    monkeypatch.setattr(v, "_pairs_pass", lambda *a, **k: cast.append(1) or (_ for _ in ()).throw(AssertionError))
    with pytest.raises(ConfigError, match=r"would need about [\d,]+ MiB \(an estimated [\d,]+ visible sight lines"
                                          r".*visibility\.memory_budget_mb allows 20 MiB.*grid\.interval_m"):
        compute_visibility(box_bridge, vs, VisibilityConfig(memory_budget_mb=20.0))
    assert cast == []  # refused before the first block


def test_compute_visibility__blocks_of_rows_give_the_same_matrix(box_bridge: Structure) -> None:
    b = box_bridge.target.bounds
    vs = build_viewpoint_space(box_bridge, GridConfig(), [], np.array([b[0, 0] - 4.0, b[0, 1] - 4.0, 0.0]), 10.0)
    one = compute_visibility(box_bridge, vs, VisibilityConfig(visible_distance_m=10.0))
    small = compute_visibility(box_bridge, vs, VisibilityConfig(visible_distance_m=10.0, memory_budget_mb=200.0))
    assert small.stats["chunk_pairs"] < one.stats["candidate_pairs"] / 3  # several blocks
    np.testing.assert_array_equal(one.indptr, small.indptr)
    np.testing.assert_array_equal(one.faces, small.faces)
    assert one.faces.dtype == np.int32 and one.indptr.dtype == np.int64


def test_visibility_config__memory_budget_range_and_default() -> None:
    from missionplan.visibility.matrix import memory_budget_bytes

    with pytest.raises(ConfigError, match=r"visibility\.memory_budget_mb = -1\.0 is out of range"):
        VisibilityConfig(memory_budget_mb=-1.0)
    assert memory_budget_bytes(VisibilityConfig(memory_budget_mb=300.0)) == 300 * 2 ** 20
    import os

    phys = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    assert memory_budget_bytes(VisibilityConfig()) == int(0.5 * phys)


def test_compute_visibility__over_large_estimate_warned_before_the_first_ray(box_bridge: Structure,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 16 item 9: the estimate (candidate pairs / the measured rate) is logged before anything is cast."""
    import logging

    import missionplan.visibility.matrix as v

    b = box_bridge.target.bounds
    vs = build_viewpoint_space(box_bridge, GridConfig(), [], np.array([b[0, 0] - 4.0, b[0, 1] - 4.0, 0.0]), 5.0)
    events: list[str] = []
    caster_built = v._ExactCaster.__init__

    def note_caster(self, *a, **k):  # type: ignore[no-untyped-def]
        events.append("ray casters")
        caster_built(self, *a, **k)

    class Record(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if record.levelno >= logging.WARNING:
                events.append(f"WARNING {record.getMessage()}")

    def progress(stage: str, fraction: float) -> None:
        events.append(f"{stage} {fraction:.2f}")

    monkeypatch.setattr(v._ExactCaster, "__init__", note_caster)
    logger = logging.getLogger("missionplan.visibility.matrix")
    logger.addHandler(handler := Record())
    try:
        normal = compute_visibility(box_bridge, vs, VisibilityConfig(), progress=progress)
        assert not [e for e in events if e.startswith("WARNING")]        # an ordinary size: no word
        # a machine a billion times slower: the same work is far beyond an hour
        monkeypatch.setattr(v, "CANDIDATE_PAIRS_PER_S", {k: r * 1e-9 for k, r in v.CANDIDATE_PAIRS_PER_S.items()})
        events.clear()
        slow = compute_visibility(box_bridge, vs, VisibilityConfig(), progress=progress)
    finally:
        logger.removeHandler(handler)
    warning = next(e for e in events if e.startswith("WARNING"))
    assert events[0] == "visibility.setup 0.00"
    first_block = next(e for e in events if e.startswith("visibility.rays"))
    assert events.index(warning) < events.index("ray casters") < events.index(first_block), events
    assert "the visibility stage is estimated to take about" in warning and "candidate sight lines" in warning
    assert "visibility.visible_distance_m" in warning and "grid.interval_m" in warning
    np.testing.assert_array_equal(normal.faces, slow.faces)   # it only warns
