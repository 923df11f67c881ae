"""Stage 5, the camera poses: Algorithm 2's greedy poses along a path, and coverage counts.

:func:`greedy_poses` picks camera directions that see every face the path sees;
:mod:`missionplan.poses.coverage` counts coverage by path points and by poses
(and recounts it exactly from the geometry).
"""

from missionplan._lazy import lazy_exports

__all__ = ["Poses", "greedy_poses", "coverage_by_points", "coverage_by_poses", "exact_coverage"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "coverage_by_points": "missionplan.poses.coverage",
    "coverage_by_poses": "missionplan.poses.coverage",
    "exact_coverage": "missionplan.poses.coverage",
    "Poses": "missionplan.poses.greedy",
    "greedy_poses": "missionplan.poses.greedy",
}, globals())
