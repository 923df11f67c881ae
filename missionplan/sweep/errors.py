"""The sweep's one exception (a :class:`~missionplan.errors.PlannerError`, so the CLI prints it as one line)."""

from __future__ import annotations

from missionplan.errors import PlannerError

__all__ = ["SweepError"]


class SweepError(PlannerError):
    """A sweep cannot start or go on: a results folder from another site, a scheduler that does not
    answer, a run that failed on every retry, ..."""
