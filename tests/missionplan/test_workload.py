"""Tests of missionplan.workload: the up-front estimate of a long stage and its one warning (issue 16 item 9)."""

from __future__ import annotations

import logging

import pytest

import missionplan.workload as workload
from missionplan.workload import WorkEstimate, announce_long_stage, format_duration


def test_work_estimate__seconds_from_the_work_and_the_rate() -> None:
    e = WorkEstimate(3.6e10, "view tests", 1e7)
    assert e.seconds == pytest.approx(3600.0)
    assert WorkEstimate(-5.0, "pairs", 1.0).work == 0.0
    with pytest.raises(ValueError, match="rate_per_s"):
        WorkEstimate(1.0, "pairs", 0.0)


def test_announce_long_stage__warns_above_the_threshold_only(caplog: pytest.LogCaptureFixture) -> None:
    log = logging.getLogger("missionplan.test_workload")
    with caplog.at_level(logging.DEBUG, logger=log.name):
        assert not announce_long_stage(log, "the pose stage", WorkEstimate(3.5e10, "view tests", 1e7), "lower x.y")
        assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
        assert announce_long_stage(log, "the pose stage", WorkEstimate(7.2e10, "view tests", 1e7), "lower x.y")
    (rec,) = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert rec.getMessage() == ("the pose stage is estimated to take about 2.0 h (7.2e+10 view tests at about "
                                "1e+07 per second, the rate measured on a 2-core reference machine); to shorten "
                                "it, lower x.y")


def test_announce_long_stage__threshold_from_the_module_or_the_call(monkeypatch: pytest.MonkeyPatch,
                                                                    caplog: pytest.LogCaptureFixture) -> None:
    log = logging.getLogger("missionplan.test_workload")
    small = WorkEstimate(10.0, "pairs", 1.0)
    with caplog.at_level(logging.WARNING, logger=log.name):
        assert announce_long_stage(log, "s", small, "x", threshold_s=5.0)
        monkeypatch.setattr(workload, "LONG_STAGE_S", 1.0)
        assert announce_long_stage(log, "s", small, "x")
    assert len(caplog.records) == 2


def test_format_duration__order_of_size() -> None:
    assert [format_duration(s) for s in (42, 600, 3 * 3600, 5 * 86400)] == ["42 s", "10 min", "3.0 h", "5.0 days"]
