"""End-to-end tests of solve_cover_tour / plain_greedy_tour on synthetic problems."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import random_rule_problem
from scipy.sparse import csgraph

from missionplan.errors import ConfigError, InfeasiblePlanError
from missionplan.visibility.problem import CoverageProblem
from missionplan.optimise.solver import CoverTourConfig, plain_greedy_tour, solve_cover_tour
from missionplan.optimise.solver.tour import edge_graph

FAST = CoverTourConfig(tour_solution_limit=100)


# ----------------------------------------------------------------- independent checks (plain sets)


def coverage_by_sets(problem: CoverageProblem, path: np.ndarray) -> float:
    """Covered share recomputed with Python sets: face j needs w_j distinct path nodes."""
    viewers: dict[int, set[int]] = {}
    for node in set(int(v) for v in path):
        for j in problem.vis_faces[problem.vis_indptr[node] : problem.vis_indptr[node + 1]]:
            viewers.setdefault(int(j), set()).add(node)
    covered = sum(
        float(problem.face_area_m2[j]) for j, s in viewers.items() if len(s) >= int(problem.face_weight[j])
    )
    return covered / float(problem.face_area_m2.sum())


def assert_continuous(problem: CoverageProblem, path: np.ndarray) -> None:
    nbrs = [set(problem.nbr_indices[problem.nbr_indptr[i] : problem.nbr_indptr[i + 1]].tolist()) for i in range(problem.n_nodes)]
    for a, b in zip(path[:-1], path[1:]):
        assert a == b or int(b) in nbrs[int(a)], f"{a} -> {b} is not a graph edge"


def euclid_length(problem: CoverageProblem, path: np.ndarray) -> float:
    p = problem.points_m[np.asarray(path)]
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def brute_force_optimum(problem: CoverageProblem, closed: bool) -> tuple[float, int]:
    """Shortest tour (closed, via takeoff) or open path over any node subset meeting the target.

    Any valid path's distinct nodes form a covering set and its length is at
    least the best tour through that set with shortest graph distances; a
    superset never has a shorter tour (triangle inequality), so it suffices to
    enumerate the MINIMAL covering subsets (all orders of each), by size, up
    to ``sum(w)`` nodes and while ``(size - 1) * min_edge`` is below the best
    found. Returns (optimum length, minimum cover size).
    """
    dist = csgraph.dijkstra(edge_graph(problem), directed=False)
    min_edge = float(edge_graph(problem).data.min())
    sees = [set(problem.visible_faces(i).tolist()) for i in range(problem.n_nodes)]
    cand = [i for i in range(problem.n_nodes) if sees[i]]
    target = problem.coverage_target * problem.total_area_m2 * (1 - 1e-9)
    w, area = problem.face_weight, problem.face_area_m2
    t = problem.takeoff_node

    def covers(s: tuple[int, ...]) -> bool:
        cnt = np.zeros(problem.n_faces, dtype=int)
        for v in s:
            for j in sees[v]:
                cnt[j] += 1
        return float(area[cnt >= w].sum()) >= target

    best = np.inf
    k_min = None
    # a minimal cover has at most sum(w) nodes (each is needed by some face requirement)
    for size in range(1, min(len(cand), int(w.sum())) + 1):
        if (size - 1) * min_edge > best:
            break
        for s in itertools.combinations(cand, size):
            if not covers(s):
                continue
            if size > 1 and any(covers(s[:i] + s[i + 1 :]) for i in range(size)):
                continue  # not minimal: some smaller cover has a tour at most as long
            k_min = size if k_min is None else k_min
            for perm in itertools.permutations(s):
                if not closed and perm[0] > perm[-1]:
                    continue
                c = sum(dist[a, b] for a, b in zip(perm[:-1], perm[1:]))
                if closed:
                    c += dist[t, perm[0]] + dist[perm[-1], t]
                best = min(best, c)
    return float(best), int(k_min)


# ----------------------------------------------------------------- tests


@pytest.mark.parametrize("closed", [True, False])
def test_solve__coverage_target_met_and_path_continuous(medium_problem, closed):
    cfg = CoverTourConfig(
        closed_tour=closed, tour_solution_limit=100
    )
    r = solve_cover_tour(medium_problem, cfg, np.random.default_rng(0))
    cov = coverage_by_sets(medium_problem, r.path)
    assert cov >= medium_problem.coverage_target - 1e-9
    assert cov == pytest.approx(r.coverage, abs=1e-12)
    assert_continuous(medium_problem, r.path)
    assert r.inspection_length_m == pytest.approx(euclid_length(medium_problem, r.path), rel=1e-12)
    assert set(r.viewpoints.tolist()) <= set(r.path.tolist())
    assert r.path[0] == r.viewpoints[0] and r.path[-1] == r.viewpoints[-1]
    assert r.n_viewpoints == r.viewpoints.size
    assert np.unique(r.path).size >= r.lower_bound.k
    if closed:
        assert r.tour_order[0] == r.tour_order[-1] == medium_problem.takeoff_node
        assert r.tour_length_m == pytest.approx(r.inspection_length_m + r.transit_out_m + r.transit_return_m)
    else:
        assert np.array_equal(r.tour_order, r.viewpoints)
        assert r.tour_length_m == pytest.approx(r.inspection_length_m)
    assert not r.path.flags.writeable


def test_solve__weights_honoured(medium_problem):
    w2 = np.flatnonzero(medium_problem.face_weight == 2)
    assert w2.size > 0
    r = solve_cover_tour(medium_problem, FAST, np.random.default_rng(1))
    nodes = set(r.path.tolist())
    covered_w2 = 0
    for j in w2:
        viewers = {v for v in nodes if j in set(medium_problem.visible_faces(v).tolist())}
        if r.view_count[j] >= 2:
            assert len(viewers) >= 2
            covered_w2 += 1
        assert len(viewers) == r.view_count[j]
    assert covered_w2 > 0


def test_solve__all_faces_weight_two_full_target():
    p = random_rule_problem(4, p_see=0.35, weight2=1.0, target=1.0)
    assert np.all(p.face_weight == 2)
    r = solve_cover_tour(p, FAST, np.random.default_rng(0))
    assert coverage_by_sets(p, r.path) == pytest.approx(1.0)
    for j in range(p.n_faces):
        viewers = {v for v in set(r.path.tolist()) if j in set(p.visible_faces(v).tolist())}
        assert len(viewers) >= 2


def test_solve__same_seed_same_path(medium_problem):
    a = solve_cover_tour(medium_problem, FAST, np.random.default_rng(7))
    b = solve_cover_tour(medium_problem, FAST, np.random.default_rng(7))
    assert a.deterministic and b.deterministic
    assert np.array_equal(a.path, b.path)
    assert a.inspection_length_m == b.inspection_length_m
    assert a.history == b.history


def test_plain_greedy__same_seed_same_path_and_valid(medium_problem):
    a = plain_greedy_tour(medium_problem, np.random.default_rng(3))
    b = plain_greedy_tour(medium_problem, np.random.default_rng(3))
    assert np.array_equal(a.path, b.path)
    assert coverage_by_sets(medium_problem, a.path) >= medium_problem.coverage_target - 1e-9
    assert_continuous(medium_problem, a.path)
    assert a.method == "plain_greedy"


def test_solve__not_longer_than_plain_greedy(medium_problem):
    base = plain_greedy_tour(medium_problem, np.random.default_rng(0))
    r = solve_cover_tour(medium_problem, FAST, np.random.default_rng(0))
    assert r.tour_length_m <= base.tour_length_m + 1e-9


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4, 5])
@pytest.mark.parametrize("closed", [True, False])
def test_solve__tiny_equals_brute_force_optimum(seed, closed):
    p = random_rule_problem(
        seed, shape=(3, 3, 2), n_faces=5, p_see=0.3, target=1.0 if seed % 2 else 0.75,
        weight2=0.3 if seed > 3 else 0.0,
    )
    opt, k_min = brute_force_optimum(p, closed)
    cfg = CoverTourConfig(closed_tour=closed, tour_solution_limit=100)
    r = solve_cover_tour(p, cfg, np.random.default_rng(seed))
    got = r.tour_length_m
    assert got >= opt - 1e-9  # nothing valid beats the optimum
    assert got == pytest.approx(opt, rel=1e-9, abs=1e-9)
    assert r.lower_bound.kind == "exact" and r.lower_bound.k == k_min


def test_solve__infeasible_target_names_achievable(medium_problem):
    ach = medium_problem.achievable_coverage()
    p = _with_target(medium_problem, min(1.0, ach + 0.01))
    with pytest.raises(InfeasiblePlanError, match=f"achievable coverage .* is {ach:.6f}"):
        solve_cover_tour(p, FAST, np.random.default_rng(0))
    with pytest.raises(InfeasiblePlanError, match=f"{ach:.6f}"):
        plain_greedy_tour(p, np.random.default_rng(0))


def test_solve__unreachable_nodes_do_not_count(box_problem):
    # cut every edge of node set S (the far half) from the rest: its views become unreachable
    p = box_problem
    far = p.points_m[:, 0] > 3.0
    rows = np.repeat(np.arange(p.n_nodes), np.diff(p.nbr_indptr))
    keep = far[rows] == far[p.nbr_indices]
    indptr = np.concatenate(([0], np.cumsum(np.bincount(rows[keep], minlength=p.n_nodes))))
    cut = CoverageProblem(
        points_m=p.points_m, nbr_indptr=indptr, nbr_indices=p.nbr_indices[keep], vis_indptr=p.vis_indptr,
        vis_faces=p.vis_faces, face_area_m2=p.face_area_m2, face_weight=p.face_weight,
        face_centroid_m=p.face_centroid_m, face_normal=p.face_normal, takeoff_node=int(np.flatnonzero(~far)[0]),
        coverage_target=0.9, segment_edges_m=p.segment_edges_m, top_z_m=p.top_z_m,
    )
    with pytest.raises(InfeasiblePlanError, match="not connected to the takeoff node"):
        solve_cover_tour(cut, FAST, np.random.default_rng(0))


def test_solve__callback_progress_and_stop(medium_problem):
    seen: list[tuple[str, float, float]] = []
    r = solve_cover_tour(medium_problem, FAST, np.random.default_rng(0), callback=lambda *a: seen.append(a))
    fr = [s[1] for s in seen]
    assert fr == sorted(fr) and fr[-1] == 1.0 and all(0.0 <= f <= 1.0 for f in fr)
    assert seen[-1][0] == "done" and seen[-1][2] == pytest.approx(r.tour_length_m)
    stopped = solve_cover_tour(medium_problem, FAST, np.random.default_rng(0), should_stop=lambda: True)
    assert stopped.interrupted
    assert coverage_by_sets(medium_problem, stopped.path) >= medium_problem.coverage_target - 1e-9
    assert_continuous(medium_problem, stopped.path)


def test_config__time_limit_must_be_positive():
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ConfigError, match=r"optimizer\.cover_tour\.time_limit_s"):
            CoverTourConfig(time_limit_s=bad)


def test_config__unknown_key_and_round_trip():
    with pytest.raises(ConfigError, match="unknown key.*time_limit"):
        CoverTourConfig.from_dict({"time_limit": 3.0})
    cfg = CoverTourConfig.from_dict({"time_limit_s": 5.0, "closed_tour": False})
    assert CoverTourConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ConfigError, match=r"optimizer\.cover_tour\.closed_tour"):
        CoverTourConfig(closed_tour="yes")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"optimizer\.cover_tour\.local_search_rounds"):
        CoverTourConfig(local_search_rounds=-1)


def _with_target(p: CoverageProblem, target: float) -> CoverageProblem:
    return CoverageProblem(
        points_m=p.points_m, nbr_indptr=p.nbr_indptr, nbr_indices=p.nbr_indices, vis_indptr=p.vis_indptr,
        vis_faces=p.vis_faces, face_area_m2=p.face_area_m2, face_weight=p.face_weight,
        face_centroid_m=p.face_centroid_m, face_normal=p.face_normal, takeoff_node=p.takeoff_node,
        coverage_target=target, segment_edges_m=p.segment_edges_m, top_z_m=p.top_z_m,
    )
