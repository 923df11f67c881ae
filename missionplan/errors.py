"""Exception hierarchy of the planner (one file, as pyproj does).

Every error the user can cause is a :class:`PlannerError`; the command line
prints its message (no traceback) and exits with a non-zero code.
"""

from __future__ import annotations

__all__ = [
    "PlannerError",
    "ConfigError",
    "MeshError",
    "GridError",
    "InfeasiblePlanError",
    "PlanFileError",
    "OutputError",
]


class PlannerError(Exception):
    """Base class of every error the planner reports to the user."""


class ConfigError(PlannerError, ValueError):
    """A site-file key or command-line setting is unknown, missing or out of range."""


class MeshError(PlannerError):
    """A model file is missing, unreadable, empty, non-finite or of an absurd size."""


class GridError(PlannerError):
    """The viewpoint space cannot be built (too fine, takeoff inside the structure...)."""


class InfeasiblePlanError(PlannerError):
    """The coverage target cannot be reached (the message names the achievable maximum)."""


class PlanFileError(PlannerError):
    """A plan.json is missing, from another version, or fails its checks."""


class OutputError(PlannerError):
    """An output folder cannot be written: its file system is read-only or full, we may not write there,
    or another missionplan run is writing into it (the message names that run's process id)."""
