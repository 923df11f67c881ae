"""Fixtures of the GA tests."""

from __future__ import annotations

import numpy as np
import pytest

from _ga_synthetic import grid_graph, grid_problem
from missionplan.visibility.problem import CoverageProblem


@pytest.fixture(scope="session")
def small_problem():
    return grid_problem()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def plane():
    """3 x 3 grid, 8-connected; node id = 3 * x + y."""
    pts, indptr, indices, _ = grid_graph((3, 3, 1))
    n = len(pts)
    return CoverageProblem(
        points_m=pts, nbr_indptr=indptr, nbr_indices=indices, vis_indptr=np.zeros(n + 1, np.int64),
        vis_faces=np.zeros(0, np.int32), face_area_m2=np.ones(1), face_weight=np.ones(1, np.int32),
        face_centroid_m=np.zeros((1, 3)), face_normal=np.tile([0.0, 0, 1], (1, 1)), takeoff_node=0,
        coverage_target=0.5, segment_edges_m=np.array([0.0, 2.0]), top_z_m=0.0,
    )
