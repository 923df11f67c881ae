"""Fixtures for the cover-and-tour solver tests: small synthetic CoverageProblems."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest


from _solver_synth import make_box_problem

from missionplan.visibility.problem import CoverageProblem


def random_rule_problem(
    seed: int,
    shape: tuple[int, int, int] = (4, 4, 2),
    n_faces: int = 6,
    p_see: float = 0.15,
    removed: float = 0.1,
    weight2: float = 0.0,
    target: float = 1.0,
) -> CoverageProblem:
    """Tiny grid (26-neighbours, Euclidean edges, some nodes removed) with a random visibility rule.

    Node ``i`` sees face ``j`` with probability ``p_see`` (drawn once), plus
    every face is seen by at least ``max(w_j)`` nodes so the problem is feasible.
    """
    rng = np.random.default_rng(seed)
    nx, ny, nz = shape
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    keep = rng.random(g.shape[0]) >= removed
    keep[0] = True
    g = g[keep].astype(float)
    n = g.shape[0]
    diff = np.abs(g[:, None, :] - g[None, :, :]).max(-1)
    adj = (diff <= 1) & ~np.eye(n, dtype=bool)
    # keep only the component of node 0
    comp = np.zeros(n, dtype=bool)
    comp[0] = True
    while True:
        new = comp | adj[comp].any(0)
        if new.sum() == comp.sum():
            break
        comp = new
    g = g[comp]
    adj = adj[np.ix_(comp, comp)]
    n = g.shape[0]
    indptr = np.concatenate(([0], np.cumsum(adj.sum(1))))
    indices = np.concatenate([np.flatnonzero(r) for r in adj]).astype(np.int32)
    weight = np.where(rng.random(n_faces) < weight2, 2, 1).astype(np.int32)
    see = rng.random((n, n_faces)) < p_see
    for j in range(n_faces):
        while see[:, j].sum() < weight[j]:
            see[rng.integers(n), j] = True
    vis_indptr = np.concatenate(([0], np.cumsum(see.sum(1))))
    vis_faces = np.concatenate([np.flatnonzero(r) for r in see]).astype(np.int32)
    area = rng.uniform(0.5, 1.5, n_faces)
    return CoverageProblem(
        points_m=g,
        nbr_indptr=indptr,
        nbr_indices=indices,
        vis_indptr=vis_indptr,
        vis_faces=vis_faces,
        face_area_m2=area,
        face_weight=weight,
        face_centroid_m=np.zeros((n_faces, 3)),
        face_normal=np.tile([0.0, 0.0, 1.0], (n_faces, 1)),
        takeoff_node=0,
        coverage_target=target,
        segment_edges_m=np.array([0.0, 1.0, 2.0, 3.0]),
        top_z_m=1.0,
    )


@pytest.fixture(scope="session")
def box_problem() -> CoverageProblem:
    """A 1 x 1 x 1 m box on a 7 x 7 x 5 grid (1 m), 5 faces of 1 m2, some nodes removed."""
    return make_box_problem(
        (7, 7, 5), 1.0, [((2.5, 2.5, 0.0), (3.5, 3.5, 1.0))], patch_m=0.5, safety_m=0.4,
        visible_distance_m=2.0, removed_fraction=0.1, coverage_target=0.9, seed=3,
    )


@pytest.fixture(scope="session")
def medium_problem() -> CoverageProblem:
    """Two boxes (a slab on a pier) on a 0.5 m grid; some faces of weight 2."""
    return make_box_problem(
        (22, 12, 12), 0.5,
        [((2.0, 2.0, 2.5), (8.0, 4.0, 3.0)), ((4.5, 2.5, 0.0), (5.5, 3.5, 2.5))],
        patch_m=0.5, safety_m=0.4, visible_distance_m=2.0, removed_fraction=0.05,
        weight2_fraction=0.2, coverage_target=0.8, seed=5,
    )
