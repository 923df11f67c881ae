"""Shared fixtures of the geometry-engine tests: small structures and brute-force references."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from missionplan._kernels import geometry as geo
from missionplan.structure.structure import Structure


def ground_plane(lo_xy: tuple[float, float], hi_xy: tuple[float, float], z: float = 0.0) -> trimesh.Trimesh:
    """Two-triangle ground sheet facing up."""
    (x0, y0), (x1, y1) = lo_xy, hi_xy
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    return trimesh.Trimesh(vertices=v, faces=[[0, 1, 2], [0, 2, 3]], process=False)


def make_structure(target: trimesh.Trimesh, obstacles: trimesh.Trimesh | None = None,
                   ground: bool = True, double_sided: bool = False) -> Structure:
    """Structure with an optional ground sheet added to the obstacles."""
    parts = [] if obstacles is None else [obstacles]
    if ground:
        b = target.bounds
        parts.append(ground_plane((b[0, 0] - 30, b[0, 1] - 30), (b[1, 0] + 30, b[1, 1] + 30), 0.0))
    obs = trimesh.util.concatenate(parts) if parts else None
    return Structure(target=target, obstacles=obs, face_weight=np.ones(len(target.faces), np.int32),
                     double_sided=double_sided)


def box(size: tuple[float, float, float], center: tuple[float, float, float]) -> trimesh.Trimesh:
    m = trimesh.creation.box(extents=size)
    m.apply_translation(center)
    return m


def brute_point_distance(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Independent reference: NumPy brute force over every triangle."""
    return geo._points_mesh_distance_ref(points, tris, np.inf)


def brute_segment_distance(a: np.ndarray, b: np.ndarray, tris: np.ndarray) -> np.ndarray:
    return geo._segments_mesh_distance_ref(a, b, tris, np.inf)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def box_bridge() -> Structure:
    """Box-based bridge-like structure: deck on two piers, ground obstacle (all boxes)."""
    deck = box((12.0, 4.0, 0.5), (0.0, 0.0, 4.25))
    pier1 = box((0.8, 2.0, 4.0), (-3.0, 0.0, 2.0))
    pier2 = box((0.8, 2.0, 4.0), (3.0, 0.0, 2.0))
    target = trimesh.util.concatenate([deck, pier1, pier2])
    v, f = trimesh.remesh.subdivide_to_size(target.vertices, target.faces, max_edge=0.7)
    target = trimesh.Trimesh(vertices=v, faces=f, process=False)
    return make_structure(target)


@pytest.fixture(scope="session", autouse=True)
def _warm_jit() -> None:
    """Compile (or load from cache) the kernels once, so no test times a first call."""
    tris = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], float)
    p = np.array([[0.2, 0.2, 1.0]])
    geo.point_triangle_distance(p, tris)


@pytest.fixture(scope="session")
def geomtools():
    """The helpers above, for test modules (tests/ is not a package, so no relative imports)."""
    from types import SimpleNamespace

    return SimpleNamespace(box=box, make_structure=make_structure, ground_plane=ground_plane,
                           brute_point_distance=brute_point_distance, brute_segment_distance=brute_segment_distance)
