"""Numba kernels against their NumPy reference twins, on random and degenerate inputs."""

from __future__ import annotations

import numpy as np
import pytest

from missionplan._kernels import geometry as geo
from missionplan.space.spatial import build_point_hash, build_triangle_hash

TOL = 1e-9


def _rand_tris(rng: np.random.Generator, n: int, scale: float = 1.0) -> np.ndarray:
    return rng.normal(size=(n, 3, 3)) * scale


def _degenerate_tris(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.normal(size=(n, 3))
    d = rng.normal(size=(n, 3))
    t = np.stack([a, a + d, a + 2.5 * d], axis=1)  # collinear
    t[: n // 3, 1] = t[: n // 3, 0]  # two equal vertices
    t[: n // 6, 2] = t[: n // 6, 0]  # a point
    return t


def test_point_triangle_distance__random_matches_reference(rng: np.random.Generator) -> None:
    p = rng.normal(size=(3000, 3)) * 2
    t = _rand_tris(rng, 3000)
    np.testing.assert_allclose(geo.point_triangle_distance(p, t), geo._point_triangle_distance_ref(p, t), atol=TOL)


def test_point_triangle_distance__degenerate_triangles_match_reference(rng: np.random.Generator) -> None:
    p = rng.normal(size=(600, 3))
    t = _degenerate_tris(rng, 600)
    d = geo.point_triangle_distance(p, t)
    assert np.all(np.isfinite(d))
    np.testing.assert_allclose(d, geo._point_triangle_distance_ref(p, t), atol=TOL)


def test_point_triangle_distance__hand_cases() -> None:
    t = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], float)
    cases = {(0.25, 0.25, 2.0): 2.0, (0, 0, 0): 0.0, (-1, 0, 0): 1.0, (0.5, -3, 4): 5.0, (1, 1, 0): np.sqrt(0.5)}
    for p, want in cases.items():
        assert geo.point_triangle_distance(np.array([p], float), t)[0] == pytest.approx(want, abs=1e-12)


def test_segment_segment_distance__random_matches_reference(rng: np.random.Generator) -> None:
    a, b, c, d = (rng.normal(size=(3000, 3)) for _ in range(4))
    np.testing.assert_allclose(geo.segment_segment_distance(a, b, c, d),
                               geo._segment_segment_distance_ref(a, b, c, d), atol=TOL)


def test_segment_segment_distance__parallel_collinear_and_zero_length(rng: np.random.Generator) -> None:
    n = 500
    a = rng.normal(size=(n, 3))
    d = rng.normal(size=(n, 3))
    off = rng.normal(size=(n, 3))
    s = rng.uniform(-2, 2, size=(n, 1))
    # parallel (offset) and collinear (no offset) pairs, zero-length segments
    cases = [
        (a, a + d, a + off, a + off + 2 * d),
        (a, a + d, a + s * d, a + (s + 0.5) * d),
        (a, a, a + off, a + off + d),
        (a, a, a + off, a + off),
    ]
    for p0, p1, q0, q1 in cases:
        np.testing.assert_allclose(geo.segment_segment_distance(p0, p1, q0, q1),
                                   geo._segment_segment_distance_ref(p0, p1, q0, q1), atol=1e-8)
    # collinear overlapping -> 0
    assert geo.segment_segment_distance(np.zeros((1, 3)), np.array([[2.0, 0, 0]]),
                                        np.array([[1.0, 0, 0]]), np.array([[3.0, 0, 0]]))[0] == 0.0


def test_segment_triangle_distance__random_matches_reference(rng: np.random.Generator) -> None:
    a, b = rng.normal(size=(3000, 3)), rng.normal(size=(3000, 3))
    t = _rand_tris(rng, 3000)
    d = geo.segment_triangle_distance(a, b, t)
    np.testing.assert_allclose(d, geo._segment_triangle_distance_ref(a, b, t), atol=TOL)
    assert np.sum(d == 0) > 100  # many crossings among random segments


def test_segment_triangle_distance__crossing_is_zero_and_parallel_is_height() -> None:
    t = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], float)
    assert geo.segment_triangle_distance(np.array([[0.2, 0.2, -1]]), np.array([[0.2, 0.2, 1]]), t)[0] == 0.0
    assert geo.segment_triangle_distance(np.array([[0.1, 0.1, 0.3]]), np.array([[0.3, 0.3, 0.3]]), t)[0] == \
        pytest.approx(0.3)
    assert geo.segment_triangle_distance(np.array([[0.1, 0.1, 0.3]]), np.array([[0.1, 0.1, 0.3]]), t)[0] == \
        pytest.approx(0.3)


def test_segment_triangle_intersect__random_matches_reference(rng: np.random.Generator) -> None:
    a, b = rng.normal(size=(5000, 3)), rng.normal(size=(5000, 3))
    t = _rand_tris(rng, 5000)
    h1, t1, n1 = geo.segment_triangle_intersect(a, b, t, geo.INTERSECT_EPS)
    h2, t2, n2 = geo._segment_triangle_intersect_ref(a, b, t, geo.INTERSECT_EPS)
    assert np.array_equal(h1, h2)
    np.testing.assert_allclose(t1[h1], t2[h2], atol=1e-9)
    assert np.all(np.isinf(t1[~h1]))
    assert np.array_equal(n1, n2)
    # hits agree with the exact distance being zero
    d = geo._segment_triangle_distance_ref(a, b, t)
    assert np.array_equal(h1, d <= 1e-9) or np.sum(h1 != (d <= 1e-9)) <= 2


@pytest.mark.parametrize(
    ("p", "q", "hit", "near"),
    [
        ((0.0, 0.0, -1.0), (0.0, 0.0, 1.0), True, True),      # through a vertex
        ((0.5, 0.0, -1.0), (0.5, 0.0, 1.0), True, True),      # through an edge
        ((0.5, 0.5, -1.0), (0.5, 0.5, 1.0), True, True),      # through the hypotenuse
        ((0.5, -1e-6, -1.0), (0.5, -1e-6, 1.0), False, False),  # just outside
        ((0.2, 0.2, -1.0), (0.2, 0.2, 1.0), True, False),     # clean interior crossing
        ((0.2, 0.2, 1.0), (0.2, 0.2, 0.0), True, True),       # ends on the face
        ((0.2, 0.2, 1.0), (0.2, 0.2, 1e-6), False, False),    # stops short
        ((-1.0, 0.2, 0.0), (2.0, 0.2, 0.0), True, True),      # coplanar, across the face
        ((-1.0, 2.0, 0.0), (2.0, 2.0, 0.0), False, False),    # coplanar, beside the face
        ((0.2, 0.2, 0.0), (0.2, 0.2, 0.0), True, True),       # zero-length, on the face
        ((0.2, 0.2, 0.5), (0.2, 0.2, 0.5), False, False),     # zero-length, above
    ],
)
def test_segment_triangle_intersect__grazing_cases(p: tuple, q: tuple, hit: bool, near: bool) -> None:
    t = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], float)
    pa, qa = np.array([p], float), np.array([q], float)
    for fn in (geo.segment_triangle_intersect, geo._segment_triangle_intersect_ref):
        h, _tt, ne = fn(pa, qa, t, geo.INTERSECT_EPS)
        assert bool(h[0]) is hit and bool(ne[0]) is near, fn.__name__


def _soup(rng: np.random.Generator, n: int = 300) -> np.ndarray:
    c = rng.uniform(-5, 5, size=(n, 1, 3))
    return c + rng.normal(size=(n, 3, 3)) * 0.4


@pytest.mark.parametrize("radius", [0.0, 0.3, 1.5])
@pytest.mark.parametrize("cap", [np.inf, 0.7])
def test_points_mesh_distance__hash_matches_brute_force(rng: np.random.Generator, radius: float, cap: float) -> None:
    tris = _soup(rng)
    h = build_triangle_hash(tris, cell_m=0.8, radius_m=radius, bounds_m=np.array([[-3.0] * 3, [3.0] * 3]))
    pts = rng.uniform(-8, 8, size=(400, 3))  # many outside the hashed box
    got = geo.points_mesh_distance(pts, tris, geo.triangle_spheres(tris), *h.kernel_args(), h.radius_m, cap)
    want = geo._points_mesh_distance_ref(pts, tris, cap)
    np.testing.assert_allclose(got, want, atol=TOL)


@pytest.mark.parametrize("radius", [0.0, 1.2])
def test_segments_mesh_distance__hash_matches_brute_force(rng: np.random.Generator, radius: float) -> None:
    tris = _soup(rng)
    h = build_triangle_hash(tris, cell_m=1.0, radius_m=radius)
    a = rng.uniform(-7, 7, size=(150, 3))
    b = a + rng.normal(size=(150, 3)) * np.array([[0.3], [3.0], [0.0]]).repeat(50, 0)  # short, long, zero-length
    sph = geo.triangle_spheres(tris)
    got = geo.segments_mesh_distance(a, b, tris, sph, *h.kernel_args(), h.radius_m, np.inf)
    np.testing.assert_allclose(got, geo._segments_mesh_distance_ref(a, b, tris, np.inf), atol=TOL)
    for d in (0.1, 0.5, 1.0):
        keep = geo.segments_keep_clearance(a, b, tris, sph, *h.kernel_args(), h.radius_m, d)
        assert np.array_equal(keep, geo._segments_keep_clearance_ref(a, b, tris, d))


@pytest.mark.parametrize("cell", [0.5, 1.7])
def test_segments_first_hit__hash_walk_matches_brute_force(rng: np.random.Generator, cell: float) -> None:
    tris = _soup(rng, 200)
    h = build_triangle_hash(tris, cell_m=cell, radius_m=1e-7, bounds_m=np.array([[-6.0] * 3, [6.0] * 3]))
    a = rng.uniform(-5, 5, size=(1500, 3))
    b = a + rng.normal(size=(1500, 3)) * 2.5
    b[:100] = rng.uniform(-12, 12, size=(100, 3))  # leaving the hashed box
    skip = rng.integers(-1, len(tris), size=1500)
    t1, tt1, n1 = geo.segments_first_hit(a, b, skip, tris, *h.kernel_args(), geo.INTERSECT_EPS)
    t2, tt2, n2 = geo._segments_first_hit_ref(a, b, skip, tris, geo.INTERSECT_EPS)
    assert np.array_equal(t1, t2)
    np.testing.assert_allclose(tt1[t1 >= 0], tt2[t2 >= 0], atol=1e-9)
    assert np.array_equal(n1, n2)
    assert (t1 >= 0).sum() > 100
    blk = geo.segments_blocked(a, b, skip, tris, *h.kernel_args(), geo.INTERSECT_EPS)
    assert np.array_equal(blk, geo._segments_blocked_ref(a, b, skip, tris, geo.INTERSECT_EPS))


def test_segments_blocked__grazing_lines_through_grid_aligned_edges() -> None:
    """Box edges on cell boundaries and sight lines exactly through edges and vertices."""
    import trimesh

    tris = np.asarray(trimesh.creation.box(extents=(2, 2, 2)).triangles, float)  # [-1, 1]^3
    h = build_triangle_hash(tris, cell_m=1.0, radius_m=1e-7, bounds_m=np.array([[-4.0] * 3, [4.0] * 3]))
    a = np.array([[-3.0, -1.0, 0.0], [-3.0, -3.0, -3.0], [-3.0, 1.0, 1.0], [-3.0, -1.0 - 1e-6, 0.0],
                  [-3.0, 3.0, 0.0]])
    b = np.array([[3.0, -1.0, 0.0], [3.0, 3.0, 3.0], [3.0, 1.0, 1.0], [3.0, -1.0 - 1e-6, 0.0],
                  [3.0, -3.0, 0.0]])
    skip = np.full(len(a), -1)
    got = geo.segments_blocked(a, b, skip, tris, *h.kernel_args(), geo.INTERSECT_EPS)
    # along a face / through two vertices / along an edge / just beside / across the middle
    assert got.tolist() == [True, True, True, False, True]
    assert np.array_equal(got, geo._segments_blocked_ref(a, b, skip, tris, geo.INTERSECT_EPS))


def test_visibility_candidates__matches_brute_force(rng: np.random.Generator) -> None:
    cent = rng.uniform(-4, 4, size=(800, 3))
    nrm = rng.normal(size=(800, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    pts = rng.uniform(-5, 5, size=(200, 3))
    h = build_point_hash(cent, cell_m=1.5)
    for ds, lo, hi in ((False, -2.0, 2.0), (True, -2.0, 2.0), (False, np.sin(np.radians(-60)), np.sin(np.radians(10)))):
        ip1, f1 = geo.visibility_candidates(pts, cent, nrm, *h.kernel_args(), 3.0, np.cos(np.radians(45)), ds, lo, hi)
        ip2, f2 = geo._visibility_candidates_ref(pts, cent, nrm, 3.0, np.cos(np.radians(45)), ds, lo, hi)
        assert np.array_equal(ip1, ip2) and np.array_equal(f1, f2)
        assert f1.dtype == np.int32 and ip1.dtype == np.int64 and f1.size > 100


def test_kernels__empty_input_gives_empty_typed_output() -> None:
    tris = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], float)
    e3 = np.zeros((0, 3))
    h = build_triangle_hash(tris, cell_m=1.0, radius_m=0.5)
    sph = geo.triangle_spheres(tris)
    out = geo.points_mesh_distance(e3, tris, sph, *h.kernel_args(), 0.5, 1.0)
    assert out.shape == (0,) and out.dtype == np.float64
    out = geo.segments_keep_clearance(e3, e3, tris, sph, *h.kernel_args(), 0.5, 0.3)
    assert out.shape == (0,) and out.dtype == np.bool_
    k, t, n = geo.segments_first_hit(e3, e3, np.zeros(0, np.int64), tris, *h.kernel_args(), 1e-9)
    assert k.shape == (0,) and k.dtype == np.int64 and t.dtype == np.float64 and n.dtype == np.bool_
    ip, f = geo.visibility_candidates(e3, e3, e3, *build_point_hash(e3, 1.0).kernel_args(), 3.0, 0.7, False, -2, 2)
    assert ip.tolist() == [0] and f.shape == (0,) and f.dtype == np.int32
    # no triangle at all: uncapped distance is inf, nothing blocks
    none = np.zeros((0, 3, 3))
    hn = build_triangle_hash(none, cell_m=1.0)
    d = geo.points_mesh_distance(np.zeros((2, 3)), none, geo.triangle_spheres(none), *hn.kernel_args(), 0.0, np.inf)
    assert np.all(np.isinf(d))


# --------------------------------------------------------------------------
# kernels of the guarded visibility pass


def _random_pairs(rng: np.random.Generator, n: int, f: int, per_row: int) -> tuple[np.ndarray, np.ndarray]:
    rows = [np.sort(rng.choice(f, size=rng.integers(0, per_row + 1), replace=False)) for _ in range(n)]
    indptr = np.zeros(n + 1, np.int64)
    indptr[1:] = np.cumsum([len(r) for r in rows])
    return indptr, (np.concatenate(rows) if rows else np.zeros(0)).astype(np.int32)


def test_visibility_candidate_counts__matches_reference(rng: np.random.Generator) -> None:
    cen = rng.uniform(-5, 5, size=(400, 3))
    nrm = rng.normal(size=(400, 3))
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    pts = rng.uniform(-6, 6, size=(150, 3))
    h = build_point_hash(cen, cell_m=1.5)
    for ds in (False, True):
        got = geo.visibility_candidate_counts(pts, cen, nrm, *h.kernel_args(), 3.0, 0.5, ds, -0.8, 0.9)
        want = geo._visibility_candidate_counts_ref(pts, cen, nrm, 3.0, 0.5, ds, -0.8, 0.9)
        np.testing.assert_array_equal(got, want)
        ip, _ = geo.visibility_candidates(pts, cen, nrm, *h.kernel_args(), 3.0, 0.5, ds, -0.8, 0.9)
        np.testing.assert_array_equal(got, np.diff(ip))
    assert geo.visibility_candidate_counts(np.zeros((0, 3)), cen, nrm, *h.kernel_args(), 3.0, 0.5, False,
                                           -2.0, 2.0).shape == (0,)


def test_guard_rays__matches_reference_with_flags_and_degenerate_pairs(rng: np.random.Generator) -> None:
    n, f = 60, 80
    pts = rng.uniform(-4, 4, size=(n, 3))
    cen = rng.uniform(-4, 4, size=(f, 3))
    nrm = rng.normal(size=(f, 3))
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    ip, fc = _random_pairs(rng, n, f, 12)
    r = int(np.flatnonzero(np.diff(ip))[0])
    cen[fc[ip[r]]] = pts[r]  # a zero-length sight line
    pflag = rng.random(n) < 0.1
    fflag = rng.random(f) < 0.1
    shift = np.array([0.3, -1.2, 2.0])
    for ds in (False, True):
        got = geo.guard_rays(pts, cen, nrm, ip, fc, ds, shift, 0.01, 0.002, 0.3, pflag, fflag)
        want = geo._guard_rays_ref(pts, cen, nrm, ip, fc, ds, shift, 0.01, 0.002, 0.3, pflag, fflag)
        np.testing.assert_array_equal(got[3], want[3])  # confirm
        np.testing.assert_allclose(got[0], want[0], atol=1e-6)
        np.testing.assert_allclose(got[1], want[1], atol=1e-6)
        np.testing.assert_allclose(got[2], want[2], atol=1e-5)
        assert got[3].any() and (~got[3]).any()
    # a CSR slice (indptr not starting at 0) writes pair q at q - indptr[0]
    sub = geo.guard_rays(pts[5:9], cen, nrm, ip[5:10], fc, False, shift, 0.01, 0.002, 0.3, pflag[5:9], fflag)
    full = geo.guard_rays(pts, cen, nrm, ip, fc, False, shift, 0.01, 0.002, 0.3, pflag, fflag)
    np.testing.assert_array_equal(sub[2], full[2][ip[5]:ip[9]])


def test_guard_decide__matches_reference(rng: np.random.Generator) -> None:
    n, f = 50, 40
    tris = _rand_tris(rng, f, 2.0)
    cen = tris.mean(axis=1)
    pts = rng.uniform(-3, 3, size=(n, 3))
    ip, fc = _random_pairs(rng, n, f, 10)
    m = fc.size
    per = 8
    piece_src = rng.integers(0, f, size=3 * f).astype(np.int32)
    prim = rng.integers(-1, 3 * f * per, size=m).astype(np.int32)
    prim[rng.random(m) < 0.3] = -1
    # a few hits on the pair's own face
    own = np.flatnonzero(rng.random(m) < 0.1)
    for q in own:
        k = np.flatnonzero(piece_src == fc[q])
        if k.size:
            prim[q] = k[0] * per + 3
    confirm = rng.random(m) < 0.1
    tail_ptr, tail_ids = _random_pairs(rng, f, f, 4)
    head_ptr, head_ids = _random_pairs(rng, n, f, 3)
    args = (pts, cen, ip, fc, tris, prim, piece_src, per, confirm, geo.INTERSECT_EPS)
    got = geo.guard_decide(*args, tail_ptr, tail_ids, head_ptr, head_ids)
    want = geo._guard_decide_ref(*args, tail_ptr, tail_ids, head_ptr, head_ids)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    assert got[0].any() and got[1].any()
    assert not np.any(got[0] & got[1])
    assert np.any(got[0][prim < 0]) and np.all(got[1][confirm])
    # without neighbour lists a pair with no guard hit is clear
    e_f, e_n = np.zeros(f + 1, np.int64), np.zeros(n + 1, np.int64)
    none = geo.guard_decide(*args, e_f, np.zeros(0, np.int32), e_n, np.zeros(0, np.int32))
    assert not np.any(none[0][prim < 0])


def test_guard_decide__hand_case() -> None:
    tris = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[5, 5, 5], [6, 5, 5], [5, 6, 5]]], float)
    cen = tris.mean(axis=1)
    pts = np.array([[0.25, 0.25, -1.0]])
    ip = np.array([0, 2], np.int64)
    fc = np.array([0, 1], np.int32)
    piece_src = np.array([0, 1], np.int32)
    # both pairs report a guard triangle of piece 0 (face 0): for pair 0 that is its own face; pair 1's
    # sight line (0.25, 0.25, -1) -> (5.33, 5.33, 5) crosses z = 0 at x = y = 1.10, outside face 0
    prim = np.array([3, 2], np.int32)
    e_f, e_n, e_i = np.zeros(3, np.int64), np.zeros(2, np.int64), np.zeros(0, np.int32)
    blocked, confirm = geo.guard_decide(pts, cen, ip, fc, tris, prim, piece_src, 8, np.zeros(2, bool),
                                        geo.INTERSECT_EPS, e_f, e_i, e_n, e_i)
    assert blocked.tolist() == [False, False] and confirm.tolist() == [True, True]
    pts2 = np.array([[0.2, 0.2, -1.0]])
    tris2 = tris.copy()
    tris2[1] = [[0.2, 0.2, 3.0], [1.2, 0.2, 3.0], [0.2, 1.2, 3.0]]
    cen2 = tris2.mean(axis=1)  # face 1 right above: the line crosses face 0 at (0.24, 0.24, 0)
    blocked, confirm = geo.guard_decide(pts2, cen2, np.array([0, 1]), np.array([1], np.int32), tris2,
                                        np.array([0], np.int32), piece_src, 8, np.zeros(1, bool), geo.INTERSECT_EPS,
                                        e_f, e_i, e_n, e_i)
    assert blocked.tolist() == [True] and confirm.tolist() == [False]
    # no guard hit, but face 0 is in face 1's tail list: blocked by the float64 rule
    blocked, confirm = geo.guard_decide(pts2, cen2, np.array([0, 1]), np.array([1], np.int32), tris2,
                                        np.array([-1], np.int32), piece_src, 8, np.zeros(1, bool), geo.INTERSECT_EPS,
                                        np.array([0, 0, 1]), np.array([0], np.int32), e_n, e_i)
    assert blocked.tolist() == [True] and confirm.tolist() == [False]


def test_triangles_within__matches_brute_force(rng: np.random.Generator) -> None:
    tris = _rand_tris(rng, 120, 1.0) + rng.uniform(-5, 5, size=(120, 1, 3))
    pts = rng.uniform(-6, 6, size=(500, 3))
    pts[:40] = tris[:40].mean(axis=1)  # on their own triangle
    skip = np.full(500, -1, np.int64)
    skip[:40] = np.arange(40)
    skip[40:80] = rng.integers(0, 120, size=40)
    for radius in (0.05, 0.7):
        h = build_triangle_hash(tris, cell_m=max(4 * radius, 0.25), radius_m=radius)
        got = geo.triangles_within(pts, skip, tris, *h.kernel_args(), radius)
        want = geo._triangles_within_ref(pts, skip, tris, radius)
        np.testing.assert_array_equal(got, want)
        assert got.any() and (~got).any()


def test_merge_csr_rows__matches_reference(rng: np.random.Generator) -> None:
    ia, fa = _random_pairs(rng, 30, 50, 8)
    ib, fb = _random_pairs(rng, 30, 50, 8)
    got = geo.merge_csr_rows(ia, fa, ib, fb)
    want = geo._merge_csr_rows_ref(ia, fa, ib, fb)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    e = np.zeros(31, np.int64)
    got = geo.merge_csr_rows(ia, fa, e, np.zeros(0, np.int32))
    np.testing.assert_array_equal(got[1], fa)


def test_triangles_within_csr__matches_brute_force_and_flags(rng: np.random.Generator) -> None:
    tris = _rand_tris(rng, 80, 1.0) + rng.uniform(-4, 4, size=(80, 1, 3))
    pts = rng.uniform(-5, 5, size=(200, 3))
    pts[:30] = tris[:30].mean(axis=1)
    skip = np.full(200, -1, np.int64)
    skip[:30] = np.arange(30)
    h = build_triangle_hash(tris, cell_m=1.0, radius_m=0.4)
    ip, ids = geo.triangles_within_csr(pts, skip, tris, *h.kernel_args(), 0.4)
    wp, wi = geo._triangles_within_csr_ref(pts, skip, tris, 0.4)
    np.testing.assert_array_equal(ip, wp)
    np.testing.assert_array_equal(ids, wi)
    np.testing.assert_array_equal(np.diff(ip) > 0, geo.triangles_within(pts, skip, tris, *h.kernel_args(), 0.4))
