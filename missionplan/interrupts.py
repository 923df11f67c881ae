"""Ctrl-C and SIGTERM for the command line: signal handlers that only count, a main flow that acts.

A Python signal handler runs between two bytecodes of the main thread,
wherever that is: in the middle of a progress bar's write to stderr (a handler
that writes there too fails with ``RuntimeError: reentrant call inside
BufferedWriter``), inside numba's dispatcher while it loads a kernel (an
exception raised there comes out as ``SystemError: CPUDispatcher(...) returned
a result with an exception set``), inside a HiGHS callback. So the handlers of
:class:`Interrupts` only count the signals; the command's main flow reads the
counts at its safe points (a progress callback, the optimiser's
``should_stop``, between two output files) and prints, stops or aborts there,
and ``finally`` blocks clean up (a staging folder is removed, pool workers are
stopped).

* The first Ctrl-C (SIGINT) is a *stop request* (:attr:`Interrupts.stop_requested`):
  ``missionplan plan`` stops its optimiser and writes the best plan so far,
  ``missionplan sweep`` keeps its finished runs; both exit 130.
* A second Ctrl-C, or SIGTERM (what systemd, Docker and CI send), is an *abort*
  (:attr:`Interrupts.abort_requested`): :meth:`Interrupts.check` raises
  :class:`Interrupted` at the next safe point, so nothing new is swapped into
  an output folder (it keeps its earlier result); exit 130, or 143 for SIGTERM.

Commands without safe points (``export``, ``view``, ...) use
``Interrupts(polled=False)``: SIGINT keeps Python's own behaviour (an immediate
``KeyboardInterrupt``) and SIGTERM raises :class:`Interrupted` the same way,
so their ``finally`` blocks run instead of the process dying with files half
written.

This module is for the command line (the application layer); the library
itself never installs a signal handler.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType, TracebackType
from typing import Any

__all__ = ["Interrupts", "Interrupted", "EXIT_INTERRUPTED", "EXIT_TERMINATED", "caused_by_interrupt"]

#: exit code after Ctrl-C (128 + SIGINT, as a shell reports a process killed by it)
EXIT_INTERRUPTED = 128 + int(signal.SIGINT)
#: exit code after SIGTERM (128 + SIGTERM)
EXIT_TERMINATED = 128 + int(signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """The run must end now: a second Ctrl-C or a SIGTERM (raised in the main flow, at a safe point).

    A ``KeyboardInterrupt``, so every clean-up written for Ctrl-C (``except
    BaseException``, ``finally``) runs for it too.

    Attributes
    ----------
    signum : int
        The signal that asked for it (``signal.SIGINT`` or ``signal.SIGTERM``).
    exit_code : int
        130 for SIGINT, 143 for SIGTERM.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = int(signum)
        self.exit_code = 128 + self.signum

    @property
    def what(self) -> str:
        """``"terminated (SIGTERM)"`` or ``"interrupted (Ctrl-C)"``."""
        return "terminated (SIGTERM)" if self.signum == signal.SIGTERM else "interrupted (Ctrl-C)"


class Interrupts:
    """SIGINT and SIGTERM handlers for the duration of a ``with`` block (module notes).

    Parameters
    ----------
    polled : bool
        True (default): both handlers only count; the main flow reads
        :attr:`stop_requested` / :attr:`abort_requested` and calls :meth:`check`
        at its safe points. False: SIGINT keeps the handler it had (Python's
        ``KeyboardInterrupt``) and SIGTERM raises :class:`Interrupted` from the
        handler, once (for commands that have no safe points).

    Outside the main thread the ``with`` block installs nothing (Python allows
    signal handlers in the main thread only) and the flags stay False.
    """

    def __init__(self, *, polled: bool = True) -> None:
        self.polled = bool(polled)
        self.sigints = 0
        self.terminated = False
        self.raised = False
        self._announced = False
        self._old: dict[int, Any] = {}

    # ---------------------------------------------------------------- the handlers: count, nothing else

    def _on_sigint(self, signum: int, frame: FrameType | None) -> None:
        self.sigints += 1

    def _on_sigterm(self, signum: int, frame: FrameType | None) -> None:
        self.terminated = True
        if not self.polled and not self.raised:
            self.raised = True
            raise Interrupted(signal.SIGTERM)

    # ---------------------------------------------------------------- what the main flow reads

    @property
    def stop_requested(self) -> bool:
        """A Ctrl-C or a SIGTERM arrived: stop the optimiser / start no new run."""
        return self.sigints >= 1 or self.terminated

    @property
    def abort_requested(self) -> bool:
        """A second Ctrl-C or a SIGTERM arrived: end now, write nothing more."""
        return self.sigints >= 2 or self.terminated

    @property
    def signum(self) -> int:
        """The signal that decides the exit code: SIGTERM if one arrived, else SIGINT."""
        return int(signal.SIGTERM if self.terminated else signal.SIGINT)

    @property
    def exit_code(self) -> int:
        """143 after a SIGTERM, else 130."""
        return 128 + self.signum

    def first_stop_news(self) -> bool:
        """True exactly once: at the first call after the first stop request (to print its notice)."""
        if self._announced or not self.stop_requested:
            return False
        self._announced = True
        return True

    def check(self, *, on_stop: bool = False) -> None:
        """A safe point: raise :class:`Interrupted` when an abort was asked for (``on_stop``: any stop).

        Does nothing outside the main thread (an exception there would not end the run).
        """
        if threading.current_thread() is not threading.main_thread():
            return
        if self.abort_requested or (on_stop and self.stop_requested):
            raise Interrupted(self.signum)

    # ---------------------------------------------------------------- installing

    def __enter__(self) -> Interrupts:
        if threading.current_thread() is not threading.main_thread():
            return self
        if self.polled:
            self._old[signal.SIGINT] = signal.signal(signal.SIGINT, self._on_sigint)
        self._old[signal.SIGTERM] = signal.signal(signal.SIGTERM, self._on_sigterm)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        for signum, old in self._old.items():
            signal.signal(signum, old)
        self._old.clear()


def caused_by_interrupt(exc: BaseException) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt behind ``exc``, if C code wrapped one (numba: ``SystemError`` with it as context)."""
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return e
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return None
