"""Errors of the exporters package.

``exporters`` may not import ``missionplan``, so these do not derive from
``missionplan.errors.PlannerError``; the application layer catches
:class:`ExportError` beside it.  All are ``ValueError`` subclasses except
:class:`UploadError` (a link problem, not bad input).
"""

from __future__ import annotations

from typing import Any

__all__ = ["ExportError", "ExportConfigError", "MissionValidationError", "MissionFileError", "UploadError"]


class ExportError(ValueError):
    """A plan cannot be turned into a mission the firmware flies as planned."""


class ExportConfigError(ExportError):
    """A ``[mission]`` key is out of range (the message names ``mission.key``, value, range)."""


class MissionValidationError(ExportError):
    """A mission failed :func:`exporters.validate.validate_mission`; nothing was written.

    Attributes
    ----------
    problems : tuple of (int, str)
        ``(item index, reason)`` pairs, as in the validation report.
    """

    def __init__(self, message: str, problems: tuple[tuple[int, str], ...] = ()) -> None:
        super().__init__(message)
        self.problems = problems


class MissionFileError(ExportError):
    """A ``.plan`` / ``.waypoints`` file cannot be read (the message says which line or key)."""


class UploadError(ExportError):
    """A mission upload failed (kept for exporters.mavsdk_upload; carries the result code and the call).

    Attributes
    ----------
    result : Any
        The MAVSDK result (``MissionRawResult``) or None.
    origin : str
        The call that failed, e.g. ``"upload_mission()"``.
    """

    def __init__(self, message: str, *, result: Any = None, origin: str = "") -> None:
        super().__init__(message)
        self.result = result
        self.origin = origin
