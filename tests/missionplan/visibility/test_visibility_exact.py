"""The default (embree) visibility equals the float64 rule pair for pair, on scenes built to graze.

Each scene is built so that many sight lines only touch an edge or a vertex of
another face (blocked by DESIGN.md's rule), or run inside the plane of another
face: exactly where float32 ray casting and the float64 rule disagree. The
tests assert that the scenes do graze (counted by the float64 first-hit kernel's
``near_edge`` flag) and that both backends return the same matrix.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
import trimesh

from missionplan._kernels import geometry as geo
from missionplan.space.grid import GridStats, ViewpointSpace
from missionplan.space.spatial import build_triangle_hash
from missionplan.structure.structure import Structure
from missionplan.visibility.matrix import (VisibilityConfig, compute_visibility, embree_available, fat_triangles,
                                    guard_mesh, guard_tolerances, split_long_triangles)

needs_embree = pytest.mark.skipif(not embree_available(), reason="embreex not installed")


def _space(points: np.ndarray) -> ViewpointSpace:
    p = np.asarray(points, float).reshape(-1, 3)
    n = len(p)
    stats = GridStats(n_grid=n, n_free_before_reachability=n, n_free=n, n_edges=0, rejected_too_close=0,
                      rejected_inside=0, rejected_no_fly=0, rejected_below_min_height=0, rejected_unreachable=0,
                      n_exact_edge_tests=0)
    return ViewpointSpace(points_m=p, ijk=np.zeros((n, 3), np.int32), indptr=np.zeros(n + 1, np.int64),
                          indices=np.zeros(0, np.int32), takeoff_node=0, climb_m=p[:1], interval_m=1.0,
                          origin_m=np.zeros(3), safety_distance_m=0.0, min_z_m=0.0, clearance_m=np.zeros(n),
                          clearance_cap_m=0.0, nofly_points_m=np.zeros((0, 3)), stats=stats)


def _box(lo: np.ndarray, hi: np.ndarray) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    m = trimesh.creation.box(extents=hi - lo)
    m.apply_translation(0.5 * (lo + hi))
    # put the corners exactly where asked (the translation rounds)
    v = np.where(m.vertices < 0.5 * (lo + hi), lo, hi)
    return trimesh.Trimesh(vertices=v, faces=m.faces, process=False)


def _subdivided(m: trimesh.Trimesh, edge: float) -> trimesh.Trimesh:
    v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=edge)
    return trimesh.Trimesh(vertices=v, faces=f, process=False)


def _candidates(s: Structure, points: np.ndarray, cfg: VisibilityConfig) -> tuple[np.ndarray, np.ndarray]:
    return geo._visibility_candidates_ref(points, s.face_centroid_m, s.face_normal, cfg.visible_distance_m,
                                          np.cos(np.radians(cfg.max_incidence_deg)), s.double_sided, -2.0, 2.0)


def _near_edge_blocked(s: Structure, points: np.ndarray, cfg: VisibilityConfig) -> int:
    """Candidate sight lines whose first float64 hit (another face) is within the rule's tolerance of an edge."""
    ip, cf = _candidates(s, points, cfg)
    rows = np.repeat(np.arange(len(points)), np.diff(ip))
    tris = np.ascontiguousarray(s.all_triangles_m)
    h = build_triangle_hash(tris, cell_m=1.0, radius_m=1e-6)
    tri, _t, near = geo.segments_first_hit(np.ascontiguousarray(points[rows]),
                                           np.ascontiguousarray(s.face_centroid_m[cf]), cf.astype(np.int64), tris,
                                           *h.kernel_args(), geo.INTERSECT_EPS)
    return int(np.sum((tri >= 0) & near))


def _assert_same(s: Structure, points: np.ndarray, cfg: VisibilityConfig) -> tuple[int, int]:
    exact = compute_visibility(s, _space(points), VisibilityConfig(**{**_kw(cfg), "backend": "exact"}))
    fast = compute_visibility(s, _space(points), VisibilityConfig(**{**_kw(cfg), "backend": "auto"}))
    assert fast.stats["candidate_pairs"] == exact.stats["candidate_pairs"]
    np.testing.assert_array_equal(fast.indptr, exact.indptr)
    np.testing.assert_array_equal(fast.faces, exact.faces)
    np.testing.assert_array_equal(fast.view_count, exact.view_count)
    return int(exact.stats["candidate_pairs"]), int(fast.stats["confirmed_in_float64"])


def _kw(cfg: VisibilityConfig) -> dict:
    return {k: getattr(cfg, k) for k in ("visible_distance_m", "max_incidence_deg", "pitch_min_deg", "pitch_max_deg")}


def _plain_embree_disagreements(s: Structure, points: np.ndarray, cfg: VisibilityConfig, exact_vis) -> int:
    """How many candidate pairs plain float32 embree (first hit is the face itself) decides otherwise."""
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    tris = np.asarray(s.all_triangles_m)
    mesh = trimesh.Trimesh(vertices=tris.reshape(-1, 3), faces=np.arange(len(tris) * 3).reshape(-1, 3), process=False)
    ip, cf = _candidates(s, points, cfg)
    rows = np.repeat(np.arange(len(points)), np.diff(ip))
    d = s.face_centroid_m[cf] - points[rows]
    first = RayMeshIntersector(mesh).intersects_first(points[rows], d / np.linalg.norm(d, axis=1)[:, None])
    plain = first == cf
    m = exact_vis.to_csr()
    return int(np.sum(plain != np.asarray(m[rows, cf]).ravel()))


# --------------------------------------------------------------------------
# scenes


def _lattice_scene(rng: np.random.Generator, n_blockers: int = 60):
    """A target box seen from lattice points; small boxes whose edges lie exactly on sight lines.

    For each blocker a lattice point ``p`` and a target face centroid ``c`` are
    drawn and a point ``x`` on ``p -> c``; an axis-aligned box gets an edge along
    an axis exactly through ``x``, on the side of the line it does not cross, so
    the line touches the edge only.
    """
    target = _subdivided(_box(np.array([4.0, -2.0, 1.0]), np.array([6.0, 2.0, 4.0])), 0.7)
    cen = np.asarray(target.triangles_center)
    nrm = np.asarray(target.face_normals)
    pts = np.array([[x, y, z] for x in (0.0, 1.0, 2.0) for y in np.arange(-3.0, 3.5, 1.0) for z in (1.0, 2.0, 3.0, 4.0)])
    blockers = []
    for _k in range(n_blockers):
        for _try in range(50):
            p = pts[rng.integers(len(pts))]
            j = int(rng.integers(len(cen)))
            v = p - cen[j]
            if np.dot(nrm[j], v) / np.linalg.norm(v) < 0.75 or np.linalg.norm(v) > 6.0:
                continue
            s_ = rng.uniform(0.3, 0.7)
            x = p + s_ * (cen[j] - p)
            d = cen[j] - p
            axis = int(rng.integers(3))
            a, b = [i for i in range(3) if i != axis]
            if abs(d[a]) < 1e-6 or abs(d[b]) < 1e-6:
                continue
            # the box lies in the quadrant (sa, sb) about the edge that the line's projection avoids
            sa = 1.0 if rng.random() < 0.5 else -1.0
            sb = -sa * np.sign(d[a] * d[b])
            size = rng.uniform(0.15, 0.5, 3)
            lo, hi = x.copy(), x.copy()  # the edge: coordinates a and b of x, along the axis
            lo[axis], hi[axis] = x[axis] - size[0], x[axis] + size[0]
            for i, si, sz in ((a, sa, size[1]), (b, sb, size[2])):
                if si > 0:
                    hi[i] = x[i] + sz
                else:
                    lo[i] = x[i] - sz
            blockers.append(_box(lo, hi))
            break
    obstacles = trimesh.util.concatenate(blockers)
    s = Structure(target=target, obstacles=obstacles, face_weight=np.ones(len(target.faces), np.int32))
    return s, pts


def _coplanar_scene():
    """Sight lines lying in the plane of abutting coplanar faces.

    A wall (target, facing -x) of triangles whose centroids sit at heights
    ``z_c``; in front of it a row of abutting unit slabs whose top faces lie in
    the plane ``z = z_c`` of one row of centroids; viewpoints at that height.
    """
    wall = _subdivided(_box(np.array([8.0, -3.0, 0.5]), np.array([8.5, 3.0, 3.5])), 0.8)
    s0 = Structure(target=wall, obstacles=None, face_weight=np.ones(len(wall.faces), np.int32))
    front = np.flatnonzero(s0.face_normal[:, 0] < -0.99)
    zc = float(np.round(s0.face_centroid_m[front, 2], 12)[0])
    zs = np.unique(s0.face_centroid_m[front, 2])
    slabs = [_box(np.array([3.0 + i, -3.0, zc - 0.5]), np.array([4.0 + i, 3.0, zc])) for i in range(3)]
    # a second row at another centroid height, abutting in y
    z2 = float(zs[len(zs) // 2])
    slabs += [_box(np.array([3.5, -2.0 + k, z2 - 0.3]), np.array([5.5, -1.0 + k, z2])) for k in range(3)]
    target = trimesh.util.concatenate([wall] + [_subdivided(b, 0.5) for b in slabs[:2]])
    obstacles = trimesh.util.concatenate(slabs[2:])
    s = Structure(target=target, obstacles=obstacles, face_weight=np.ones(len(target.faces), np.int32))
    pts = np.array([[x, y, z] for x in (0.5, 1.5, 2.5) for y in np.arange(-2.5, 2.6, 0.5) for z in (zc, z2)])
    return s, pts


def _vertex_scene(rng: np.random.Generator):
    """Sight lines through shared vertices of a subdivided blocker box."""
    target = _subdivided(_box(np.array([6.0, -2.0, 0.5]), np.array([7.0, 2.0, 3.5])), 0.6)
    blocker = _subdivided(_box(np.array([3.0, -1.0, 1.0]), np.array([4.0, 1.0, 2.5])), 0.4)
    s = Structure(target=target, obstacles=blocker, face_weight=np.ones(len(target.faces), np.int32))
    cen = s.face_centroid_m
    facing = np.flatnonzero(s.face_normal[:, 0] < -0.99)
    pts = []
    verts = np.asarray(blocker.vertices)
    for _ in range(400):
        v = verts[rng.integers(len(verts))]
        c = cen[facing[rng.integers(len(facing))]]
        lam = rng.uniform(0.3, 1.2)
        p = v + lam * (v - c)
        if p[0] < 2.7 and np.linalg.norm(p - c) < 7.0:
            pts.append(p)
    return s, np.array(pts)


# --------------------------------------------------------------------------
# tests


@needs_embree
def test_default_backend__equals_float64_rule_on_edges_along_lattice_sight_lines(rng: np.random.Generator,
                                                                                 capsys) -> None:
    total = 0
    grazing = 0
    for _ in range(3):
        s, pts = _lattice_scene(rng)
        cfg = VisibilityConfig(visible_distance_m=7.0)
        g = _near_edge_blocked(s, pts, cfg)
        assert g >= 40  # the scene does graze
        n, _conf = _assert_same(s, pts, cfg)
        total += n
        grazing += g
        exact = compute_visibility(s, _space(pts), VisibilityConfig(visible_distance_m=7.0, backend="exact"))
        plain = _plain_embree_disagreements(s, pts, cfg, exact)
        with capsys.disabled():
            print(f"\nlattice scene: {n} candidate pairs, {g} blocked only at an edge; plain float32 embree "
                  f"decides {plain} of them otherwise")
    assert total > 5000


@needs_embree
def test_default_backend__equals_float64_rule_in_planes_of_coplanar_abutting_faces() -> None:
    s, pts = _coplanar_scene()
    cfg = VisibilityConfig(visible_distance_m=9.0, max_incidence_deg=60.0)
    assert _near_edge_blocked(s, pts, cfg) >= 20
    _assert_same(s, pts, cfg)


@needs_embree
def test_default_backend__equals_float64_rule_through_shared_vertices(rng: np.random.Generator) -> None:
    s, pts = _vertex_scene(rng)
    cfg = VisibilityConfig(visible_distance_m=8.0, max_incidence_deg=70.0)
    assert _near_edge_blocked(s, pts, cfg) >= 50
    _assert_same(s, pts, cfg)


@needs_embree
def test_default_backend__equals_float64_rule_on_the_box_bridge_at_ten_metres(box_bridge: Structure) -> None:
    from missionplan.space.grid import GridConfig, build_viewpoint_space

    b = box_bridge.target.bounds
    vs = build_viewpoint_space(box_bridge, GridConfig(), [], np.array([b[0, 0] - 4.0, b[0, 1] - 4.0, 0.0]), 10.0)
    e = compute_visibility(box_bridge, vs, VisibilityConfig(visible_distance_m=10.0, backend="exact"))
    m = compute_visibility(box_bridge, vs, VisibilityConfig(visible_distance_m=10.0, backend="embree"))
    np.testing.assert_array_equal(e.indptr, m.indptr)
    np.testing.assert_array_equal(e.faces, m.faces)
    assert m.stats["confirmed_in_float64"] < 0.2 * m.stats["candidate_pairs"]


# --------------------------------------------------------------------------
# the guards


def _inside_convex(q: np.ndarray, verts: np.ndarray, tol: float) -> np.ndarray:
    """q (m, 3) inside the convex hull of verts (k, 3)? Half-space test on the hull's facets."""
    from scipy.spatial import ConvexHull

    eq = ConvexHull(verts).equations  # (facets, 4): normal . x + offset <= 0 inside
    return np.all(q @ eq[:, :3].T + eq[:, 3] <= tol, axis=1)


def test_guards__contain_every_point_within_delta_of_degenerate_and_sliver_pieces(rng: np.random.Generator) -> None:
    tris = rng.normal(size=(200, 3, 3))
    tris[:50, 2] = tris[:50, 0] + 0.01 * rng.normal(size=(50, 3)) + 3.0 * (tris[:50, 1] - tris[:50, 0])  # slivers
    tris[50:60, 2] = 0.5 * (tris[50:60, 0] + tris[50:60, 1])  # collinear
    tris[60:65, 1] = tris[60:65, 0] + 1e-9
    tris[60:65, 2] = tris[60:65, 0] - 1e-9  # (nearly) a point
    delta = 0.01
    fat, n = fat_triangles(tris)
    v, f, piece = guard_mesh(fat, n, delta)
    for t in range(len(tris)):
        gv = v[np.unique(f[piece == t])]
        w = rng.dirichlet(np.ones(3), size=200)
        off = rng.normal(size=(200, 3))
        off *= (delta * rng.uniform(0, 1, (200, 1)) ** (1 / 3)) / np.linalg.norm(off, axis=1)[:, None]
        q = w @ tris[t] + off
        q[:3] = tris[t] + delta * n[t]  # the vertices lifted by delta: on the boundary
        assert np.all(_inside_convex(q, gv, 1e-9)), t
        # no spike: every guard vertex within delta * sqrt(1 / sin(22.5 deg)^2 + 1) of the (fat) triangle
        d = geo.point_triangle_distance(gv, np.repeat(fat[t][None], len(gv), axis=0))
        assert d.max() <= delta * np.sqrt(1.0 / np.sin(np.radians(22.5)) ** 2 + 1.0) * (1 + 1e-9), t
    # fat triangles contain their piece
    for t in range(len(tris)):
        w = rng.dirichlet(np.ones(3), size=50)
        d = geo.point_triangle_distance(w @ tris[t], np.repeat(fat[t][None], 50, axis=0))
        assert d.max() < 1e-9, t


def test_guard_mesh__closed_convex_guards_containing_the_delta_ball(rng: np.random.Generator) -> None:
    tris = rng.normal(size=(120, 3, 3))
    tris[:30, 2] = tris[:30, 0] + 0.02 * rng.normal(size=(30, 3)) + 2.0 * (tris[:30, 1] - tris[:30, 0])
    delta = 0.02
    fat, n = fat_triangles(tris)
    v, f, piece = guard_mesh(fat, n, delta)
    assert f.shape[0] == piece.shape[0] and set(np.unique(piece)) == set(range(120))
    counts = np.bincount(piece, minlength=120)
    assert set(counts.tolist()) <= {8, 12, 16} and 16 in counts and 8 in counts  # < 45 deg: at most 2 corners
    for t in range(120):
        g = trimesh.Trimesh(vertices=v, faces=f[piece == t], process=False)
        g.remove_unreferenced_vertices()
        assert g.is_watertight and g.is_winding_consistent, t
        w = rng.dirichlet(np.ones(3), size=100)
        off = rng.normal(size=(100, 3))
        off *= (delta * rng.uniform(0, 1, (100, 1)) ** (1 / 3)) / np.linalg.norm(off, axis=1)[:, None]
        assert np.all(_inside_convex(w @ tris[t] + off, g.vertices, 1e-9)), t
        # every vertex of the guard is on its convex hull (the guard is convex)
        from scipy.spatial import ConvexHull

        assert len(ConvexHull(g.vertices).vertices) == len(g.vertices), t


def test_split_long_triangles__pieces_cover_the_kept_triangles(rng: np.random.Generator) -> None:
    tris = rng.normal(size=(50, 3, 3)) * 3.0
    pieces, src = split_long_triangles(tris, 1.0, np.full(3, -100.0), np.full(3, 100.0), 0.0)
    assert np.all(np.linalg.norm(pieces[:, [1, 2, 0]] - pieces, axis=2) <= 1.0 + 1e-12)
    area = 0.5 * np.linalg.norm(np.cross(pieces[:, 1] - pieces[:, 0], pieces[:, 2] - pieces[:, 0]), axis=1)
    want = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    np.testing.assert_allclose(np.bincount(src, weights=area, minlength=50), want, rtol=1e-9)
    far, _ = split_long_triangles(tris + 1000.0, 1.0, np.full(3, -10.0), np.full(3, 10.0), 0.1)
    assert far.shape == (0, 3, 3)


def test_guard_tolerances__delta_and_tau_are_small_and_grow_with_size() -> None:
    d1, t1 = guard_tolerances(100.0, 11.0, 1.2)
    d2, t2 = guard_tolerances(1000.0, 110.0, 1.2)
    assert 1e-3 < d1 < 1e-2 and 1e-3 < t1 < 2e-2
    assert d2 > d1


# --------------------------------------------------------------------------
# faces seen from their back


def _open_sheet_scene():
    """An open wall (single triangles, no thickness) facing +x, viewpoints only at x < 0 (its back)."""
    sheet = _subdivided(trimesh.Trimesh(vertices=[[0, -2, 1], [0, 2, 1], [0, 2, 4], [0, -2, 4]],
                                        faces=[[0, 1, 2], [0, 2, 3]], process=False), 0.8)
    assert np.all(sheet.face_normals[:, 0] > 0.99)  # away from the viewpoints
    s = Structure(target=sheet, obstacles=None, face_weight=np.ones(len(sheet.faces), np.int32))
    pts = np.array([[x, y, z] for x in (-1.5, -2.5, -3.5) for y in (-1.0, 0.0, 1.0) for z in (2.0, 3.0)])
    return s, pts


@pytest.mark.parametrize("backend", ["exact"] + (["embree"] if embree_available() else []))
def test_back_faces__open_sheet_seen_only_from_behind_is_reported(backend: str, caplog) -> None:
    s, pts = _open_sheet_scene()
    cfg = VisibilityConfig(visible_distance_m=6.0, backend=backend)
    with caplog.at_level(logging.WARNING, logger="missionplan.visibility.matrix"):
        vis = compute_visibility(s, _space(pts), cfg)
    assert vis.faces.size == 0 and vis.achievable_coverage == 0.0
    assert vis.back_side_faces.size == s.n_faces
    assert vis.back_side_area_m2 == pytest.approx(12.0)
    assert vis.achievable_if_reoriented == pytest.approx(1.0)
    assert any("model.orient_normals" in r.message and "12.00 m2" in r.message for r in caplog.records)


@pytest.mark.parametrize("backend", ["exact"] + (["embree"] if embree_available() else []))
def test_back_faces__reoriented_rows_equal_the_flipped_structure(backend: str) -> None:
    s, pts = _open_sheet_scene()
    # a second sheet facing the viewpoints stays as it is
    good = _subdivided(trimesh.Trimesh(vertices=[[-6, -2, 1], [-6, 2, 1], [-6, 2, 4], [-6, -2, 4]],
                                       faces=[[0, 1, 2], [0, 2, 3]], process=False), 0.8)
    assert np.all(good.face_normals[:, 0] > 0.99)  # toward the viewpoints
    target = trimesh.util.concatenate([s.target, good])
    s = Structure(target=target, obstacles=None, face_weight=np.ones(len(target.faces), np.int32))
    cfg = VisibilityConfig(visible_distance_m=6.0, backend=backend)
    re = compute_visibility(s, _space(pts), cfg, reorient_back_faces=True)
    assert re.back_side_faces.size == 0
    assert re.reoriented_faces.size > 0
    flipped = s.with_flipped_faces(re.reoriented_faces)
    direct = compute_visibility(flipped, _space(pts), cfg)
    np.testing.assert_array_equal(re.indptr, direct.indptr)
    np.testing.assert_array_equal(re.faces, direct.faces)
    assert re.achievable_coverage == pytest.approx(direct.achievable_coverage)
    assert direct.back_side_faces.size == 0
    np.testing.assert_allclose(flipped.face_normal[re.reoriented_faces], -s.face_normal[re.reoriented_faces])
