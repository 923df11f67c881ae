"""The structure to inspect: target mesh, obstacle meshes and face weights.

A :class:`Structure` is what :mod:`missionplan.structure.model` (loading and cleaning
real meshes) and :mod:`missionplan.structure.bridge` (the built-in reference bridge)
produce, and what the viewpoint space and the visibility read.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import trimesh
from numpy.typing import NDArray

from missionplan.arrays import readonly

__all__ = ["Structure"]


@dataclass(frozen=True, eq=False)
class Structure:
    """Target and obstacle meshes in the local frame (metres, right-handed, z up).

    Attributes
    ----------
    target : trimesh.Trimesh
        The surface to photograph. Its faces are the faces of coverage.
    obstacles : trimesh.Trimesh or None
        Everything else the drone must keep clear of but need not photograph
        (the ground, trees, other structures). None when there are none.
    face_weight : (f,) int32
        Distinct viewpoints required per target face (1, or 2 in focused zones).
    double_sided : bool
        Treat target faces as seen from both sides (meshes with inconsistent winding).
    ground_z_m : float
        Height of the ground plane; viewpoints stay ``min_height_m`` above it.
    segment_edges_m : (s + 1,) float64
        Boundaries of the structure's segments along the main (x) axis
        (the spans of the built-in bridge; equal thirds of the x extent otherwise).
    name : str
        Human-readable name for reports.
    """

    target: trimesh.Trimesh
    obstacles: trimesh.Trimesh | None
    face_weight: NDArray[np.int32]
    double_sided: bool = False
    ground_z_m: float = 0.0
    segment_edges_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    name: str = "structure"

    def __post_init__(self) -> None:
        w = np.asarray(self.face_weight, dtype=np.int32)
        if w.shape != (len(self.target.faces),):
            raise ValueError(
                f"face_weight must have one entry per target face ({len(self.target.faces)}), got {w.shape}"
            )
        object.__setattr__(self, "face_weight", readonly(w))
        edges = np.asarray(self.segment_edges_m, dtype=np.float64)
        if edges.size < 2:
            lo, hi = self.target.bounds[:, 0]
            edges = np.linspace(lo, hi, 4)
        object.__setattr__(self, "segment_edges_m", readonly(edges))

    @cached_property
    def face_centroid_m(self) -> NDArray[np.float64]:
        """(f, 3) float64 centroid of each target face, metres."""
        return readonly(np.asarray(self.target.triangles_center, dtype=np.float64))

    @cached_property
    def face_normal(self) -> NDArray[np.float64]:
        """(f, 3) float64 unit normal of each target face (from the winding)."""
        return readonly(np.asarray(self.target.face_normals, dtype=np.float64))

    @cached_property
    def face_area_m2(self) -> NDArray[np.float64]:
        """(f,) float64 area of each target face, square metres."""
        return readonly(np.asarray(self.target.area_faces, dtype=np.float64))

    @property
    def total_area_m2(self) -> float:
        """Total target area (the denominator of every coverage figure)."""
        return float(self.face_area_m2.sum())

    @cached_property
    def all_triangles_m(self) -> NDArray[np.float64]:
        """(t, 3, 3) float64 every triangle the drone must keep clear of (target first, then obstacles)."""
        tris = [np.asarray(self.target.triangles, dtype=np.float64)]
        if self.obstacles is not None and len(self.obstacles.faces):
            tris.append(np.asarray(self.obstacles.triangles, dtype=np.float64))
        return readonly(np.concatenate(tris, axis=0))

    @property
    def n_faces(self) -> int:
        """Number of target faces."""
        return int(len(self.target.faces))

    def with_flipped_faces(self, faces: object) -> "Structure":
        """A copy whose listed target faces have their winding reversed (normals flipped).

        Face order, centroids, areas, weights and obstacles are unchanged.

        Parameters
        ----------
        faces : (k,) int
            Target face ids, each in ``[0, n_faces)``.
        """
        ids = np.unique(np.asarray(faces, dtype=np.int64).reshape(-1))
        if ids.size and (ids[0] < 0 or ids[-1] >= self.n_faces):
            raise ValueError(f"face ids must be in [0, {self.n_faces}), got {ids[0]}..{ids[-1]}")
        f = np.array(self.target.faces, dtype=np.int64)
        f[ids] = f[ids][:, ::-1]
        target = trimesh.Trimesh(vertices=np.array(self.target.vertices, dtype=np.float64), faces=f, process=False)
        return Structure(target=target, obstacles=self.obstacles, face_weight=self.face_weight,
                         double_sided=self.double_sided, ground_z_m=self.ground_z_m,
                         segment_edges_m=self.segment_edges_m, name=self.name)

    @property
    def top_z_m(self) -> float:
        """Highest z of the target."""
        return float(self.target.bounds[1, 2])
