"""Stage 1, the structure: the model file (or the built-in reference bridge) loaded and cleaned.

:func:`load_structure` reads a mesh through trimesh, fixes units, up axis and
placement, remeshes, drops degenerate, duplicate and hidden faces, orients the
normals, and returns a :class:`Structure` (target mesh, obstacles with the
ground, face weights); :func:`build_reference_bridge` is the parametric bridge.
"""

from missionplan._lazy import lazy_exports

__all__ = ["Structure", "load_structure", "LoadReport", "ModelConfig", "ObstacleConfig", "FocusZone",
           "BridgeParams", "BridgeMeshes", "build_reference_bridge", "save_mesh"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "BridgeMeshes": "missionplan.structure.bridge",
    "BridgeParams": "missionplan.structure.bridge",
    "build_reference_bridge": "missionplan.structure.bridge",
    "save_mesh": "missionplan.structure.bridge",
    "FocusZone": "missionplan.structure.model",
    "LoadReport": "missionplan.structure.model",
    "ModelConfig": "missionplan.structure.model",
    "ObstacleConfig": "missionplan.structure.model",
    "load_structure": "missionplan.structure.model",
    "Structure": "missionplan.structure.structure",
}, globals())
