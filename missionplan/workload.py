"""Up-front work estimates: a stage whose work is far beyond reasonable says so before it starts.

A long stage counts its work from sizes known before it starts (the view
tests of the camera poses, the candidate sight lines of the visibility
matrix) and divides it by a rate measured on a reference machine; the rate
constants live beside each stage, with how they were measured. When the
estimate is above :data:`LONG_STAGE_S`, :func:`announce_long_stage` logs one
warning with the estimate and the settings that shorten the stage; the stage
then runs as usual. The estimate depends on the inputs only (never on a clock)
and decides nothing but that warning.
"""

from __future__ import annotations

import logging

__all__ = ["LONG_STAGE_S", "WorkEstimate", "announce_long_stage", "format_duration"]

#: A stage estimated to take longer than this many seconds is announced with a warning (one hour).
LONG_STAGE_S = 3600.0


def format_duration(seconds: float) -> str:
    """``42 s``, ``12 min``, ``3.4 h``, ``2.1 days``: an estimate's order of size, for people."""
    s = max(0.0, float(seconds))
    if s < 120.0:
        return f"{s:.0f} s"
    if s < 7200.0:
        return f"{s / 60.0:.0f} min"
    if s < 2 * 86400.0:
        return f"{s / 3600.0:.1f} h"
    return f"{s / 86400.0:.1f} days"


class WorkEstimate:
    """Work of a stage in its own unit, and the seconds it predicts at a measured rate.

    Parameters
    ----------
    work : float
        Units of work the stage will do (>= 0).
    unit : str
        What one unit is, plural (``"view tests"``).
    rate_per_s : float
        Units per second measured on the reference machine (> 0).
    """

    __slots__ = ("work", "unit", "rate_per_s")

    def __init__(self, work: float, unit: str, rate_per_s: float) -> None:
        if not rate_per_s > 0.0:
            raise ValueError(f"rate_per_s = {rate_per_s!r}: expected a rate > 0")
        self.work, self.unit, self.rate_per_s = float(max(work, 0.0)), unit, float(rate_per_s)

    @property
    def seconds(self) -> float:
        """Predicted seconds on the reference machine."""
        return self.work / self.rate_per_s

    def __repr__(self) -> str:
        return f"WorkEstimate({self.work:.3g} {self.unit} at {self.rate_per_s:.3g}/s = {self.seconds:.3g} s)"


def announce_long_stage(logger: logging.Logger, stage: str, estimate: WorkEstimate, settings: str,
                        *, threshold_s: float | None = None) -> bool:
    """Log a warning when ``estimate`` is above ``threshold_s`` (default :data:`LONG_STAGE_S`).

    Parameters
    ----------
    logger : logging.Logger
        The stage's logger.
    stage : str
        The stage as people call it (``"the camera-pose stage"``).
    estimate : WorkEstimate
    settings : str
        What to change to shorten it, naming the site-file keys.
    threshold_s : float, optional

    Returns
    -------
    bool
        True when the warning was logged.
    """
    limit = LONG_STAGE_S if threshold_s is None else float(threshold_s)
    if estimate.seconds <= limit:
        logger.debug("%s: estimated %s (%.3g %s at %.3g per s)", stage, format_duration(estimate.seconds),
                     estimate.work, estimate.unit, estimate.rate_per_s)
        return False
    logger.warning(
        "%s is estimated to take about %s (%.2g %s at about %.2g per second, the rate measured on a 2-core "
        "reference machine); to shorten it, %s", stage, format_duration(estimate.seconds), estimate.work,
        estimate.unit, estimate.rate_per_s, settings)
    return True
