"""Small synthetic coverage problems for the GA tests (no meshes)."""

from __future__ import annotations

import itertools

import numpy as np
from missionplan.visibility.problem import CoverageProblem


def grid_graph(shape, removed=(), spacing_m=1.0):
    """26-neighbour graph of a regular grid minus ``removed`` grid indices.

    Returns points (n, 3), indptr (n + 1,), indices (e,) and the (n, 3) int grid index of each node.
    """
    idx = np.array(list(itertools.product(*[range(s) for s in shape])), np.int64)
    keep = np.ones(len(idx), bool)
    for r in removed:
        keep &= ~np.all(idx == np.asarray(r), axis=1)
    idx = idx[keep]
    lookup = {tuple(g): k for k, g in enumerate(idx)}
    rows = []
    for g in idx:
        nb = []
        for off in itertools.product((-1, 0, 1), repeat=3):
            if off == (0, 0, 0):
                continue
            k = lookup.get(tuple(g + np.asarray(off)))
            if k is not None:
                nb.append(k)
        rows.append(sorted(nb))
    indptr = np.zeros(len(idx) + 1, np.int64)
    indptr[1:] = np.cumsum([len(r) for r in rows])
    indices = np.array([k for r in rows for k in r], np.int32)
    return idx.astype(np.float64) * spacing_m, indptr, indices, idx


def grid_problem(shape=(6, 5, 4), n_removed=8, n_faces=60, radius_m=1.6, target=0.9, seed=0,
                 weight2_share=0.2, spans=3):
    """A grid with random holes; faces at random places seen from nodes within ``radius_m``."""
    rng = np.random.default_rng(seed)
    all_idx = np.array(list(itertools.product(*[range(s) for s in shape])))
    removed = all_idx[rng.choice(len(all_idx), size=n_removed, replace=False)]
    removed = [r for r in removed if tuple(r) != (0, 0, 0)]
    pts, indptr, indices, _ = grid_graph(shape, removed)
    cents = rng.random((n_faces, 3)) * (np.asarray(shape) - 1)
    d = np.linalg.norm(pts[:, None, :] - cents[None, :, :], axis=2)
    vis = d <= radius_m
    vis_indptr = np.zeros(len(pts) + 1, np.int64)
    vis_indptr[1:] = np.cumsum(vis.sum(1))
    vis_faces = np.concatenate([np.flatnonzero(r) for r in vis]).astype(np.int32)
    weight = np.where(rng.random(n_faces) < weight2_share, 2, 1).astype(np.int32)
    area = rng.uniform(0.05, 0.2, n_faces)
    normals = np.tile([0.0, 0.0, 1.0], (n_faces, 1))
    p = CoverageProblem(
        points_m=pts, nbr_indptr=indptr, nbr_indices=indices, vis_indptr=vis_indptr, vis_faces=vis_faces,
        face_area_m2=area, face_weight=weight, face_centroid_m=cents, face_normal=normals, takeoff_node=0,
        coverage_target=1.0, segment_edges_m=np.linspace(0.0, shape[0] - 1, spans + 1),
        top_z_m=float(shape[2] - 1) / 2,
    )
    target = min(target, p.achievable_coverage())
    return CoverageProblem(
        points_m=pts, nbr_indptr=indptr, nbr_indices=indices, vis_indptr=vis_indptr, vis_faces=vis_faces,
        face_area_m2=area, face_weight=weight, face_centroid_m=cents, face_normal=normals, takeoff_node=0,
        coverage_target=target, segment_edges_m=np.linspace(0.0, shape[0] - 1, spans + 1),
        top_z_m=float(shape[2] - 1) / 2,
    )


def random_continuous_paths(problem, rng, n, max_len):
    """Random continuous paths: walks that sometimes stay in place (equal consecutive nodes)."""
    out = []
    for _ in range(n):
        L = int(rng.integers(1, max_len + 1))
        v = int(rng.integers(problem.n_nodes))
        p = [v]
        for _ in range(L - 1):
            nb = problem.neighbours(v)
            if rng.random() < 0.15 or nb.size == 0:
                p.append(v)
                continue
            v = int(nb[rng.integers(nb.size)])
            p.append(v)
        out.append(np.asarray(p, np.int32))
    return out


def tiny_problem(target=0.5):
    """3 nodes on a line, 4 faces (areas 1..4, weights 1, 2, 1, 2).

    node 0 sees faces {0, 1}, node 1 sees {1, 2}, node 2 sees {3}.
    """
    pts = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    indptr = np.array([0, 1, 3, 4])
    indices = np.array([1, 0, 2, 1], np.int32)
    vis_indptr = np.array([0, 2, 4, 5])
    vis_faces = np.array([0, 1, 1, 2, 3], np.int32)
    return CoverageProblem(
        points_m=pts, nbr_indptr=indptr, nbr_indices=indices, vis_indptr=vis_indptr, vis_faces=vis_faces,
        face_area_m2=np.array([1.0, 2.0, 3.0, 4.0]), face_weight=np.array([1, 2, 1, 2], np.int32),
        face_centroid_m=np.zeros((4, 3)), face_normal=np.tile([0.0, 0, 1], (4, 1)), takeoff_node=0,
        coverage_target=target, segment_edges_m=np.array([0.0, 2.0]), top_z_m=0.5,
    )
