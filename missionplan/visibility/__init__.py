"""Stage 3, visibility: which target face each free viewpoint sees (distance, incidence, occlusion).

:func:`compute_visibility` builds the sparse viewpoint x face matrix (embree
guarded so that it equals the float64 rule pair for pair); :class:`CoverageProblem`
is what every optimiser and the greedy poses solve (graph + matrix + faces);
:mod:`missionplan.visibility.camera` holds the field-of-view model.
"""

from missionplan._lazy import lazy_exports

__all__ = ["Visibility", "VisibilityConfig", "compute_visibility", "CoverageProblem", "CameraConfig",
           "direction_pitch_yaw", "half_vertical_fov_deg", "in_view"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "CameraConfig": "missionplan.visibility.camera",
    "direction_pitch_yaw": "missionplan.visibility.camera",
    "half_vertical_fov_deg": "missionplan.visibility.camera",
    "in_view": "missionplan.visibility.camera",
    "Visibility": "missionplan.visibility.matrix",
    "VisibilityConfig": "missionplan.visibility.matrix",
    "compute_visibility": "missionplan.visibility.matrix",
    "CoverageProblem": "missionplan.visibility.problem",
}, globals())
