"""Stage 2, the viewpoint space: where the drone may be and fly.

:func:`build_viewpoint_space` keeps the grid points that hold the safety
distance (plus the rounding margin) from every mesh and lie in no no-fly zone,
joined by the safe 26-neighbour edges, from the takeoff point's climb;
:class:`SafetyChecker` answers the exact clearance, touch and zone questions
every mission leg is checked with.
"""

from missionplan._lazy import lazy_exports

__all__ = ["GridConfig", "GridStats", "ViewpointSpace", "build_viewpoint_space", "PLANNING_MARGIN_M",
           "SAFETY_FLOOR_M", "SafetyChecker", "Violation", "BoxZone", "PrismZone", "Zone", "zone_from_dict"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "PLANNING_MARGIN_M": "missionplan.space.grid",
    "SAFETY_FLOOR_M": "missionplan.space.grid",
    "GridConfig": "missionplan.space.grid",
    "GridStats": "missionplan.space.grid",
    "ViewpointSpace": "missionplan.space.grid",
    "build_viewpoint_space": "missionplan.space.grid",
    "SafetyChecker": "missionplan.space.safety",
    "Violation": "missionplan.space.safety",
    "BoxZone": "missionplan.space.zones",
    "PrismZone": "missionplan.space.zones",
    "Zone": "missionplan.space.zones",
    "zone_from_dict": "missionplan.space.zones",
}, globals())
