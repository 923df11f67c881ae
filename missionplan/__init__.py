"""missionplan: drone inspection path planning for structures.

The planning stages (structure, viewpoint space, visibility, optimisers,
camera poses) live in this package; georeferencing in ``geo`` and MAVLink
missions in ``exporters``. Importing this package has no side effects and
does not import trimesh or numba; import the stage modules you need.
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__"]
