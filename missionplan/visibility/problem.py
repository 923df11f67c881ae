"""The coverage problem every path optimiser solves, as plain read-only arrays.

This is the contract between the geometry stages (viewpoint space, visibility)
and the optimisers (the paper's GA in :mod:`missionplan.optimise.ga`, the
cover-and-tour solver in :mod:`missionplan.optimise.solver`) and the greedy camera
poses (:mod:`missionplan.poses`). None of those modules needs trimesh: they
see a graph of free grid points and a sparse visibility matrix.

Conventions
-----------
* Node ``i`` is a free grid point; ``points_m[i]`` its local position.
* The 26-neighbour graph is CSR: the neighbours of ``i`` are
  ``nbr_indices[nbr_indptr[i]:nbr_indptr[i + 1]]`` (sorted ascending, symmetric,
  never ``i`` itself). Every edge keeps the safety distance and avoids no-fly zones.
* Visibility is CSR too: faces visible from node ``i`` are
  ``vis_faces[vis_indptr[i]:vis_indptr[i + 1]]`` (sorted ascending).
* A *path* is a 1-D int32 array of node ids in which consecutive entries are
  equal or graph neighbours.
* Coverage (Eq. 2 of the paper): face ``j`` is covered when at least
  ``face_weight[j]`` DISTINCT path nodes see it; coverage = covered area /
  ``face_area_m2.sum()`` (always the total target area).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from missionplan.arrays import readonly

__all__ = ["CoverageProblem"]


@dataclass(frozen=True, eq=False)
class CoverageProblem:
    """Everything an optimiser needs, in the local frame (metres, z up).

    Attributes
    ----------
    points_m : (n, 3) float64
        Free viewpoint positions, metres.
    nbr_indptr : (n + 1,) int64
        CSR row pointers of the 26-neighbour safe graph.
    nbr_indices : (e,) int32
        CSR neighbour node ids.
    vis_indptr : (n + 1,) int64
        CSR row pointers of the viewpoint x face visibility matrix.
    vis_faces : (nnz,) int32
        Face ids visible from each viewpoint (sorted per row).
    face_area_m2 : (f,) float64
        Area of each target face.
    face_weight : (f,) int32
        Number of distinct viewpoints that must see face ``j`` (1, or 2 in focused zones).
    face_centroid_m : (f, 3) float64
        Face centroids.
    face_normal : (f, 3) float64
        Unit outward face normals.
    takeoff_node : int
        Node the vehicle reaches first after its vertical climb from the takeoff point.
    coverage_target : float
        Required covered share of the TOTAL target area, in (0, 1].
    segment_edges_m : (s + 1,) float64
        Boundaries along the main (x) axis of the segments used by the GA's
        rule-based initialisation (the spans of the built-in bridge), ascending.
    top_z_m : float
        z of the structure's top (rule-based initialisation puts half its
        random points above it).
    """

    points_m: NDArray[np.float64]
    nbr_indptr: NDArray[np.int64]
    nbr_indices: NDArray[np.int32]
    vis_indptr: NDArray[np.int64]
    vis_faces: NDArray[np.int32]
    face_area_m2: NDArray[np.float64]
    face_weight: NDArray[np.int32]
    face_centroid_m: NDArray[np.float64]
    face_normal: NDArray[np.float64]
    takeoff_node: int
    coverage_target: float
    segment_edges_m: NDArray[np.float64]
    top_z_m: float
    total_area_m2: float = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "points_m", readonly(np.asarray(self.points_m, np.float64)))
        object.__setattr__(self, "nbr_indptr", readonly(np.asarray(self.nbr_indptr, np.int64)))
        object.__setattr__(self, "nbr_indices", readonly(np.asarray(self.nbr_indices, np.int32)))
        object.__setattr__(self, "vis_indptr", readonly(np.asarray(self.vis_indptr, np.int64)))
        object.__setattr__(self, "vis_faces", readonly(np.asarray(self.vis_faces, np.int32)))
        object.__setattr__(self, "face_area_m2", readonly(np.asarray(self.face_area_m2, np.float64)))
        object.__setattr__(self, "face_weight", readonly(np.asarray(self.face_weight, np.int32)))
        object.__setattr__(self, "face_centroid_m", readonly(np.asarray(self.face_centroid_m, np.float64)))
        object.__setattr__(self, "face_normal", readonly(np.asarray(self.face_normal, np.float64)))
        object.__setattr__(self, "segment_edges_m", readonly(np.asarray(self.segment_edges_m, np.float64)))
        object.__setattr__(self, "total_area_m2", float(self.face_area_m2.sum()))
        n = self.points_m.shape[0]
        if self.points_m.ndim != 2 or self.points_m.shape[1] != 3:
            raise ValueError(f"points_m must be (n, 3), got {self.points_m.shape}")
        if self.nbr_indptr.shape != (n + 1,) or self.vis_indptr.shape != (n + 1,):
            raise ValueError("nbr_indptr and vis_indptr must have n + 1 entries")
        if not 0 <= self.takeoff_node < n:
            raise ValueError(f"takeoff_node {self.takeoff_node} is not a node id in [0, {n})")

    @property
    def n_nodes(self) -> int:
        """Number of free viewpoints."""
        return int(self.points_m.shape[0])

    @property
    def n_faces(self) -> int:
        """Number of target faces."""
        return int(self.face_area_m2.shape[0])

    def neighbours(self, i: int) -> NDArray[np.int32]:
        """Neighbour node ids of node ``i`` (read-only view)."""
        return self.nbr_indices[self.nbr_indptr[i] : self.nbr_indptr[i + 1]]

    def visible_faces(self, i: int) -> NDArray[np.int32]:
        """Face ids visible from node ``i`` (read-only view)."""
        return self.vis_faces[self.vis_indptr[i] : self.vis_indptr[i + 1]]

    def achievable_coverage(self) -> float:
        """Covered share if every free node were on the path (upper bound of any plan)."""
        counts = np.bincount(self.vis_faces, minlength=self.n_faces)
        ok = counts >= self.face_weight
        return float(self.face_area_m2[ok].sum() / self.total_area_m2) if self.total_area_m2 > 0 else 0.0
