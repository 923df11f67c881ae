"""Progress display of the command line: a bar on a terminal, a plain line now and then in a log.

Used by :mod:`missionplan.cli` and :mod:`missionplan.sweep.command` only; the
planning stages never write anything, they call
``progress(stage, fraction, info=None)`` callbacks (:mod:`missionplan.planning.run`).

Two displays, chosen by whether the stream is a terminal (:func:`stage_display`):

* :class:`TerminalProgress` (a terminal): each stage's line redrawn in place
  with ``\\r``, a tqdm bar for the GA.
* :class:`LogProgress` (a pipe, a file, a CI log): plain lines, never a ``\\r``.
  A stage's first report and its completion are always printed; in between, at
  most one line per stage every ``interval_s`` seconds (default
  :data:`LOG_INTERVAL_S`). The wall clock decides only WHEN a line is printed,
  never what a stage computes. The clock is a parameter so that tests can
  drive the throttle with a fake one.

:func:`run_counter` is the same choice for a count of finished items (the
sweep's runs): a tqdm bar on a terminal, a :class:`LogCounter` otherwise.
"""

from __future__ import annotations

import logging
import sys
import time
from typing import IO, Any, Callable, Mapping

__all__ = ["LOG_INTERVAL_S", "TerminalProgress", "LogProgress", "LogCounter", "stage_display", "run_counter",
           "is_terminal", "format_seconds"]

#: Seconds between two lines of one stage in a log (the first and the last line of a stage are always printed).
LOG_INTERVAL_S = 5.0

#: Width of the stage label column.
_LABEL_WIDTH = 28


def is_terminal(stream: IO[str]) -> bool:
    """True when ``stream`` is an interactive terminal (False for pipes, files, closed or odd streams)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


def format_seconds(seconds: float) -> str:
    """``42 s``, ``3 min 05 s``, ``2 h 07 min``: a duration for people."""
    s = max(0.0, float(seconds))
    if s < 60.0:
        return f"{s:.0f} s"
    if s < 3600.0:
        m, r = divmod(int(round(s)), 60)
        return f"{m} min {r:02d} s"
    h, r = divmod(int(round(s)) // 60, 60)
    return f"{h} h {r:02d} min"


def _label_and_text(stage: str, info: Mapping[str, Any] | None) -> tuple[str, str]:
    """The label of a stage's line and the figures after its percentage."""
    if stage.startswith("optimise."):
        label = stage[len("optimise."):]
        text = f"  best {info['best_length_m']:8.1f} m" if info and "best_length_m" in info else ""
        return label, text
    return stage, ""


def _ga_text(fraction: float, info: Mapping[str, Any]) -> str:
    """``gen 12/500  best 229.4 m, coverage 95.00%`` (what the terminal bar shows)."""
    gen = int(info.get("generation", -1)) + 1
    total = int(info.get("generations", round(gen / fraction) if fraction > 0 else 0))
    parts = [f"gen {gen}" + (f"/{total}" if total else "")]
    if "best_length_m" in info:
        parts.append(f"best {info['best_length_m']:.1f} m, coverage {info.get('best_coverage', 0.0) * 100:.2f}%")
    return "  " + "  ".join(parts)


class TerminalProgress:
    """Progress on a terminal: a line per stage redrawn in place (``\\r``), a tqdm bar for the GA.

    Parameters
    ----------
    stream : text stream, optional
        Default ``sys.stderr``.
    notices : mapping stage -> str, optional
        A line printed once, before the stage's first report (the first-run compile notice).

    While it is open, a log record written to the same stream (a stage's
    warning) first ends the stage line, so that the next redraw cannot
    overwrite the warning.
    """

    def __init__(self, stream: IO[str] | None = None, *, notices: Mapping[str, str] | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.notices = dict(notices or {})
        self.last: dict[str, int] = {}
        self.bar: Any = None
        self.line_open = False
        self.total = 1
        self._filter = _EndLineBeforeRecord(self)
        self._handlers = [h for h in logging.getLogger().handlers if getattr(h, "stream", None) is self.stream]
        for h in self._handlers:
            h.addFilter(self._filter)

    def end_line(self) -> None:
        """End the stage line if one is open (before something else is written to the stream)."""
        if self.line_open:
            self.stream.write("\n")
            self.stream.flush()
            self.line_open = False

    def __call__(self, stage: str, fraction: float, info: Mapping[str, Any] | None = None) -> None:
        if stage == "optimise.ga":
            self._ga(fraction, info or {})
            return
        self.close_bar()
        out = self.stream
        if stage in self.notices and stage not in self.last:
            if self.line_open:
                out.write("\n")
            out.write(self.notices[stage] + "\n")
            self.line_open = False
        label, text = _label_and_text(stage, info)
        pct = int(fraction * 100)
        if self.last.get(stage) == pct and not text:
            return
        self.last[stage] = pct
        out.write(f"\r{label:<{_LABEL_WIDTH}s} {pct:3d}%{text}")
        self.line_open = True
        if fraction >= 1.0:
            out.write("\n")
            self.line_open = False
        out.flush()

    def _ga(self, fraction: float, info: Mapping[str, Any]) -> None:
        if self.bar is None:
            from tqdm import tqdm

            if self.line_open:
                self.stream.write("\n")
                self.line_open = False
            self.total = max(1, round(1.0 / max(fraction, 1e-9))) if fraction > 0 else 1
            self.bar = tqdm(total=self.total, desc="GA", unit="gen", file=self.stream, dynamic_ncols=True, leave=True)
        gen = int(info.get("generation", self.bar.n)) + 1
        if "best_length_m" in info:
            self.bar.set_postfix_str(f"best {info['best_length_m']:.1f} m, coverage "
                                     f"{info.get('best_coverage', 0.0) * 100:.2f}%")
        self.bar.update(max(0, gen - self.bar.n))

    def close_bar(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def close(self) -> None:
        """End the open line or bar (call once the run is over, also after an error)."""
        self.close_bar()
        self.end_line()
        for h in self._handlers:
            h.removeFilter(self._filter)
        self._handlers = []
        self.stream.flush()


class _EndLineBeforeRecord(logging.Filter):
    """A handler filter that ends the terminal's stage line before the handler writes a record."""

    def __init__(self, display: TerminalProgress) -> None:
        super().__init__()
        self.display = display

    def filter(self, record: logging.LogRecord) -> bool:
        self.display.end_line()
        return True


class LogProgress:
    """Progress in a log (stderr not a terminal): plain lines, at most one per stage every ``interval_s``.

    A line reads ``<stage> <percent>%<figures>  [<seconds since the stage's first report>]``.
    The first report of a stage and its completion (``fraction >= 1``) are
    always printed; any other report only when ``interval_s`` has passed since
    the stage's last line. :meth:`close` prints the last report if it was held
    back (a run stopped mid-stage ends with where it stopped).

    Parameters
    ----------
    stream : text stream, optional
        Default ``sys.stderr``.
    interval_s : float
        Least seconds between two lines of one stage, >= 0.
    clock : callable() -> float
        Seconds on a monotonic scale (default :func:`time.monotonic`; tests pass a fake one).
    notices : mapping stage -> str, optional
        A line printed once, before the stage's first line.
    """

    def __init__(self, stream: IO[str] | None = None, *, interval_s: float = LOG_INTERVAL_S,
                 clock: Callable[[], float] = time.monotonic, notices: Mapping[str, str] | None = None) -> None:
        if not interval_s >= 0.0:
            raise ValueError(f"interval_s = {interval_s!r}: expected seconds >= 0")
        self.stream = stream if stream is not None else sys.stderr
        self.interval_s = float(interval_s)
        self.clock = clock
        self.notices = dict(notices or {})
        self._started: dict[str, float] = {}     # stage -> clock at its first report
        self._printed: dict[str, float] = {}     # stage -> clock at its last line
        self._done: set[str] = set()             # stages whose completion is printed
        self._pending: tuple[str, str] | None = None   # (stage, line) of a report held back

    def __call__(self, stage: str, fraction: float, info: Mapping[str, Any] | None = None) -> None:
        now = self.clock()
        first = stage not in self._started
        if first:
            self._started[stage] = now
            if stage in self.notices:
                self._write(self.notices[stage])
        complete = fraction >= 1.0
        if complete and stage in self._done:
            return
        due = first or complete or now - self._printed.get(stage, now) >= self.interval_s
        line = self._line(stage, fraction, info, now)
        if not due:
            self._pending = (stage, line)
            return
        self._pending = None
        self._printed[stage] = now
        if complete:
            self._done.add(stage)
        self._write(line)

    def _line(self, stage: str, fraction: float, info: Mapping[str, Any] | None, now: float) -> str:
        if stage == "optimise.ga":
            label, text = "GA", _ga_text(fraction, info or {})
        else:
            label, text = _label_and_text(stage, info)
        pct = int(min(max(fraction, 0.0), 1.0) * 100)
        return f"{label:<{_LABEL_WIDTH}s} {pct:3d}%{text}  [{format_seconds(now - self._started[stage])}]"

    def _write(self, line: str) -> None:
        self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        """Print the last report if it was held back."""
        if self._pending is not None:
            self._write(self._pending[1])
            self._pending = None


def stage_display(stream: IO[str] | None = None, *, interactive: bool | None = None,
                  interval_s: float = LOG_INTERVAL_S, clock: Callable[[], float] = time.monotonic,
                  notices: Mapping[str, str] | None = None) -> TerminalProgress | LogProgress:
    """The stage progress display for ``stream`` (default ``sys.stderr``).

    ``interactive`` None (default) asks the stream (:func:`is_terminal`): a
    terminal gets :class:`TerminalProgress`, anything else :class:`LogProgress`.
    """
    out = stream if stream is not None else sys.stderr
    tty = is_terminal(out) if interactive is None else bool(interactive)
    if tty:
        return TerminalProgress(out, notices=notices)
    return LogProgress(out, interval_s=interval_s, clock=clock, notices=notices)


class LogCounter:
    """A count of finished items in a log: ``<desc> <n>/<total> <unit>s (<percent>%)`` now and then.

    The subset of tqdm's interface that :mod:`missionplan.sweep.command` uses
    (``update``, ``set_postfix_str``, ``close``). The first update and the last
    (``n == total``) are always printed; any other only when ``interval_s`` has
    passed since the last line.
    """

    def __init__(self, total: int, *, desc: str, unit: str, stream: IO[str] | None = None,
                 interval_s: float = LOG_INTERVAL_S, clock: Callable[[], float] = time.monotonic) -> None:
        self.total, self.desc, self.unit = int(total), desc, unit
        self.stream = stream if stream is not None else sys.stderr
        self.interval_s = float(interval_s)
        self.clock = clock
        self.n = 0
        self.postfix = ""
        self._t0 = clock()
        self._printed: float | None = None
        self._held = False

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        self.postfix = str(s)

    def update(self, n: int = 1) -> None:
        self.n += int(n)
        now = self.clock()
        if self._printed is None or self.n >= self.total or now - self._printed >= self.interval_s:
            self._print(now)
        else:
            self._held = True

    def _print(self, now: float) -> None:
        pct = int(100 * self.n / self.total) if self.total else 100
        tail = f"  {self.postfix}" if self.postfix else ""
        self.stream.write(f"{self.desc} {self.n}/{self.total} {self.unit}s ({pct}%){tail}  "
                          f"[{format_seconds(now - self._t0)}]\n")
        self.stream.flush()
        self._printed = now
        self._held = False

    def close(self) -> None:
        """Print the count if its last update was held back."""
        if self._held:
            self._print(self.clock())


def run_counter(total: int, *, desc: str, unit: str, stream: IO[str] | None = None,
                interactive: bool | None = None, interval_s: float = LOG_INTERVAL_S,
                clock: Callable[[], float] = time.monotonic) -> Any:
    """A counter of finished items: a tqdm bar on a terminal, a :class:`LogCounter` otherwise."""
    out = stream if stream is not None else sys.stderr
    tty = is_terminal(out) if interactive is None else bool(interactive)
    if tty:
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, unit=unit, file=out, dynamic_ncols=True)
    return LogCounter(total, desc=desc, unit=unit, stream=out, interval_s=interval_s, clock=clock)
