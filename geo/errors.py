"""Errors of the georeferencing package (one small hierarchy, as pyproj does).

``geo`` imports nothing from ``missionplan``; the application layer catches
:class:`GeoreferenceError` beside ``missionplan.errors.PlannerError`` (both are
``ValueError`` subclasses, so a generic ``except ValueError`` catches both).
"""

from __future__ import annotations

__all__ = ["GeoreferenceError"]


class GeoreferenceError(ValueError):
    """An anchor is off the globe or not finite, or points cannot be georeferenced.

    The message names the offending field (``geo.lat_deg`` ...), its value and
    the allowed range.
    """
