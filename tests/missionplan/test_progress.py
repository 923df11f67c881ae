"""Tests of missionplan.progress: a bar on a terminal, a plain line now and then in a log (issue 16 item 10)."""

from __future__ import annotations

import io

import pytest

from missionplan.progress import (
    LogCounter,
    LogProgress,
    TerminalProgress,
    format_seconds,
    run_counter,
    stage_display,
)


class FakeClock:
    """A clock that moves only when told to."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class TtyStream(io.StringIO):
    def isatty(self) -> bool:
        return True


def _lines(text: str, stage: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.startswith(stage)]


def test_stage_display__picks_the_log_display_unless_the_stream_is_a_terminal() -> None:
    assert isinstance(stage_display(io.StringIO()), LogProgress)
    assert isinstance(stage_display(TtyStream()), TerminalProgress)
    assert isinstance(stage_display(TtyStream(), interactive=False), LogProgress)
    assert isinstance(stage_display(io.StringIO(), interactive=True), TerminalProgress)


def test_log_progress__plain_lines_without_carriage_returns() -> None:
    out, clock = io.StringIO(), FakeClock()
    disp = LogProgress(out, interval_s=5.0, clock=clock)
    for k in range(1001):
        clock.t = 0.01 * k
        disp("visibility.rays", k / 1000)
    disp.close()
    text = out.getvalue()
    assert "\r" not in text
    lines = _lines(text, "visibility.rays")
    # 10 s of reports: the first, the ones 5 s apart, the completion
    assert [ln.split()[1] for ln in lines] == ["0%", "50%", "100%"], text
    assert all(ln.endswith("]") for ln in lines)


def test_log_progress__at_most_one_line_per_stage_per_interval() -> None:
    out, clock = io.StringIO(), FakeClock()
    disp = LogProgress(out, interval_s=5.0, clock=clock)
    times: dict[str, list[float]] = {"poses": [], "sorties": []}
    for k in range(2000):
        clock.t = 0.07 * k                         # 140 s in all
        stage = "poses" if k < 1500 else "sorties"
        before = out.getvalue().count("\n")
        disp(stage, min(k / 1499, 1.0) if stage == "poses" else (k - 1500) / 499)
        if out.getvalue().count("\n") > before:
            times[stage].append(clock.t)
    text = out.getvalue()
    for stage, ts in times.items():
        lines = _lines(text, stage)
        assert len(lines) == len(ts)
        # between a stage's first line and its completion, lines are at least 5 s apart
        gaps = [b - a for a, b in zip(ts[:-1], ts[1:-1])]
        assert all(g >= 5.0 - 1e-9 for g in gaps), (stage, gaps)
        assert lines[-1].split()[1] == "100%"
    assert len(_lines(text, "poses")) <= 105 / 5 + 2


def test_log_progress__a_stopped_clock_prints_first_and_last_only() -> None:
    out = io.StringIO()
    disp = LogProgress(out, interval_s=5.0, clock=lambda: 42.0)
    for k in range(10_000):
        disp("grid.clearance", k / 9_999)
    assert [ln.split()[1] for ln in _lines(out.getvalue(), "grid.clearance")] == ["0%", "100%"]


def test_log_progress__close_prints_the_report_held_back() -> None:
    out, clock = io.StringIO(), FakeClock()
    disp = LogProgress(out, interval_s=5.0, clock=clock)
    disp("optimise.ga", 1 / 500, {"generation": 0, "best_length_m": 300.0, "best_coverage": 0.9})
    clock.t = 1.0
    disp("optimise.ga", 7 / 500, {"generation": 6, "best_length_m": 250.5, "best_coverage": 0.95})
    assert len(out.getvalue().splitlines()) == 1
    disp.close()
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and lines[1].startswith("GA") and "gen 7/500" in lines[1] and "250.5 m" in lines[1]


def test_log_progress__notice_once_before_the_stage() -> None:
    out = io.StringIO()
    disp = LogProgress(out, clock=lambda: 0.0, notices={"compiling": "first run: compiling"})
    disp("compiling", 0.0)
    disp("compiling", 1.0)
    lines = out.getvalue().splitlines()
    assert lines[0] == "first run: compiling" and len(lines) == 3


def test_log_progress__solver_steps_show_the_best_length() -> None:
    out = io.StringIO()
    disp = LogProgress(out, clock=lambda: 0.0)
    disp("optimise.local_search", 0.5, {"best_length_m": 229.37})
    assert out.getvalue().startswith("local_search") and "best    229.4 m" in out.getvalue()


def test_log_progress__bad_interval_refused() -> None:
    with pytest.raises(ValueError, match="interval_s"):
        LogProgress(io.StringIO(), interval_s=-1.0)


def test_terminal_progress__keeps_the_bar() -> None:
    out = TtyStream()
    disp = TerminalProgress(out)
    for k in range(101):
        disp("grid.edges", k / 100)
    disp.close()
    text = out.getvalue()
    assert text.count("\r") > 90 and text.endswith("100%\n")   # one redraw per percent


def test_terminal_progress__ga_gets_a_tqdm_bar() -> None:
    out = TtyStream()
    disp = TerminalProgress(out)
    for g in range(10):
        disp("optimise.ga", (g + 1) / 10, {"generation": g, "best_length_m": 100.0 - g, "best_coverage": 0.95})
    disp.close()
    assert "GA" in out.getvalue() and "gen" in out.getvalue() and "\r" in out.getvalue()


def test_log_counter__a_line_now_and_then_and_the_last() -> None:
    out, clock = io.StringIO(), FakeClock()
    bar = run_counter(100, desc="sweep", unit="run", stream=out, clock=clock, interval_s=5.0)
    assert isinstance(bar, LogCounter)
    for k in range(100):
        clock.t = 0.5 * (k + 1)
        bar.set_postfix_str(f"ier=0.5 seed {k}: 230.0 m", refresh=False)
        bar.update(1)
    bar.close()
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    assert lines[0].startswith("sweep 1/100 runs (1%)") and lines[-1].startswith("sweep 100/100 runs (100%)")
    assert len(lines) <= 50 / 5 + 2


def test_format_seconds__for_people() -> None:
    assert [format_seconds(s) for s in (3.2, 65, 3725)] == ["3 s", "1 min 05 s", "1 h 02 min"]


def test_terminal_progress__a_warning_starts_on_its_own_line() -> None:
    import logging

    out = TtyStream()
    handler = logging.StreamHandler(out)
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        disp = TerminalProgress(out)
        disp("poses", 0.0)
        logging.getLogger("missionplan.test").warning("the camera-pose stage is estimated to take about 3 h")
        disp("poses", 0.5)
        disp.close()
        logging.getLogger("missionplan.test").warning("after close")
    finally:
        root.removeHandler(handler)
    lines = out.getvalue().split("\n")
    assert lines[1] == "the camera-pose stage is estimated to take about 3 h", lines
    assert lines[2].startswith("\rposes") and "50%" in lines[2]
    assert not handler.filters
