"""Where a sweep's runs execute: this process, a local process pool, or a Dask distributed cluster.

Every executor takes the coverage problem once and then a list of
:class:`~missionplan.sweep.runs.RunTask`; :meth:`run` yields each finished
row as soon as it is done (in completion order), so the caller can write it
at once, and returns early once its ``should_stop()`` (the command's Ctrl-C
flag, polled in this process) is true; unfinished runs give no row. All of
them call the same pure :func:`~missionplan.sweep.runs.run_task`, so rows are
identical whichever executor made them (timings aside).

* :class:`SerialExecutor`: runs in this process (``--workers 1``).
* :class:`LocalPoolExecutor`: a pool of ``spawn``-ed worker processes; each
  worker receives the problem once, when it starts (the pool initializer), and
  then only the small tasks. Workers ignore Ctrl-C (the main process stops
  them): SIGINT is blocked in the main thread while they start, so they
  inherit it blocked until their initializer ignores it, and a Ctrl-C typed
  to the terminal (which signals every process of its group) never reaches a
  starting worker's Python. SIGTERM ends a worker as usual. A worker that dies
  (killed, out of memory) breaks the pool: the pool is rebuilt and the
  unfinished runs are submitted again, each at most ``retries`` more times.
* :class:`DaskExecutor`: a Dask ``distributed`` cluster named by its
  scheduler address. The problem is scattered to every worker once
  (``client.scatter(problem, broadcast=True)``) and each task refers to it.
  Tasks that raise are retried ``retries`` times (Dask's ``retries=``); tasks
  of a worker that is lost are rescheduled by the scheduler itself. Needs the
  optional dependency ``distributed`` (``pip install "missionplan[cluster]"``).

This module imports nothing heavy at import time: the pool workers import it
first and set their numba thread count before numba is loaded.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import pickle
import signal
import threading
import time
import uuid
from contextlib import contextmanager
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol

from missionplan.visibility.problem import CoverageProblem
from missionplan.sweep.errors import SweepError
from missionplan.sweep.runs import RunStopped, RunTask, run_task

__all__ = ["Executor", "SerialExecutor", "LocalPoolExecutor", "DaskExecutor", "CLUSTER_HINT"]

log = logging.getLogger(__name__)

#: How to install the optional Dask dependency (named in the error when it is missing).
CLUSTER_HINT = 'pip install "missionplan[cluster]"'


class Executor(Protocol):
    """What the sweep needs from an executor."""

    description: str

    def run(self, tasks: Sequence[RunTask],
            should_stop: Callable[[], bool] | None = None) -> Iterator[dict[str, Any]]:
        """Yield the row of every task as it finishes (completion order); return early once ``should_stop()``."""
        ...

    def close(self) -> None:
        """Stop every worker this executor started and release the cluster connection."""
        ...


class SerialExecutor:
    """Runs every task in this process, in order."""

    def __init__(self, problem: CoverageProblem) -> None:
        self.problem = problem
        self.description = "this process"

    def run(self, tasks: Sequence[RunTask],
            should_stop: Callable[[], bool] | None = None) -> Iterator[dict[str, Any]]:
        for t in tasks:
            if should_stop is not None and should_stop():
                return
            try:
                row = run_task(self.problem, t, should_stop=should_stop)   # the GA polls it every generation
            except RunStopped:
                return
            yield row

    def close(self) -> None:
        pass


# ------------------------------------------------------------------------------------------ local pool

_WORKER_PROBLEM: CoverageProblem | None = None
#: seconds between two looks at ``should_stop`` while the pool works (how soon a Ctrl-C is seen)
_POLL_S = 0.2


@contextmanager
def _sigint_blocked() -> Iterator[None]:
    """Block SIGINT in this thread while pool workers are started (module notes); a Ctrl-C meanwhile waits."""
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _init_worker(problem_bytes: bytes, numba_threads: int) -> None:
    """Pool initializer: ignore Ctrl-C, set numba's thread count (before numba loads), keep the problem."""
    global _WORKER_PROBLEM
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if numba_threads > 0:
        os.environ.setdefault("NUMBA_NUM_THREADS", str(numba_threads))
    os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")
    problem = pickle.loads(problem_bytes)
    _WORKER_PROBLEM = dataclasses.replace(problem)   # read-only arrays again


def _pool_run(task: RunTask) -> dict[str, Any]:
    if _WORKER_PROBLEM is None:  # pragma: no cover - the initializer always ran
        raise RuntimeError("sweep pool worker has no problem")
    return run_task(_WORKER_PROBLEM, task)


class LocalPoolExecutor:
    """A pool of local worker processes (module notes).

    Parameters
    ----------
    problem : CoverageProblem
    workers : int
        Worker processes (>= 1).
    retries : int
        Extra attempts of a run whose worker died or that raised.
    numba_threads : int, optional
        numba threads per worker; default ``max(1, cpu_count // workers)``
        (a ``NUMBA_NUM_THREADS`` already in the environment wins).
    """

    def __init__(self, problem: CoverageProblem, workers: int, retries: int = 2,
                 numba_threads: int | None = None) -> None:
        if workers < 1:
            raise SweepError(f"--workers {workers}: expected at least 1")
        self.workers = int(workers)
        self.retries = int(retries)
        cpu = os.cpu_count() or 1
        self.numba_threads = int(numba_threads) if numba_threads else max(1, cpu // self.workers)
        self._problem_bytes = pickle.dumps(problem, protocol=pickle.HIGHEST_PROTOCOL)
        self._pool: Any = None
        self.description = f"local pool of {self.workers} worker processes"

    def _new_pool(self) -> Any:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self._pool = ProcessPoolExecutor(
            max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_worker, initargs=(self._problem_bytes, self.numba_threads))
        return self._pool

    def worker_pids(self) -> list[int]:
        """Process ids of the current pool's workers (for tests and for stopping them)."""
        procs = getattr(self._pool, "_processes", None) or {}
        return [p.pid for p in procs.values() if p.pid is not None]

    def run(self, tasks: Sequence[RunTask],
            should_stop: Callable[[], bool] | None = None) -> Iterator[dict[str, Any]]:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        pending = {t.key: t for t in tasks}
        attempts: Counter[str] = Counter()
        poll = _POLL_S if should_stop is not None else None
        try:
            while pending:
                if should_stop is not None and should_stop():
                    return
                pool = self._new_pool()
                with _sigint_blocked():           # workers start inside submit()
                    futs = {pool.submit(_pool_run, t): t for t in pending.values()}
                broken = False
                while futs and not broken:
                    done, _ = wait(list(futs), timeout=poll, return_when=FIRST_COMPLETED)
                    if should_stop is not None and should_stop():
                        return
                    for fut in done:
                        t = futs.pop(fut)
                        try:
                            row = fut.result()
                        except BrokenProcessPool:
                            broken = True
                            continue
                        except Exception as exc:  # the run raised: retry it in this pool
                            attempts[t.key] += 1
                            if attempts[t.key] > self.retries:
                                raise SweepError(f"run {t.setting} seed {t.seed} failed {attempts[t.key]} times: "
                                                 f"{type(exc).__name__}: {exc}") from exc
                            log.warning("run %s seed %d raised %s; retrying", t.setting, t.seed, exc)
                            with _sigint_blocked():
                                futs[pool.submit(_pool_run, t)] = t
                            continue
                        del pending[t.key]
                        yield row
                if broken:
                    for key in pending:
                        attempts[key] += 1
                    worst = max(pending, key=lambda k: attempts[k])
                    if attempts[worst] > self.retries:
                        t = pending[worst]
                        raise SweepError(f"a local worker process died {attempts[worst]} times while running "
                                         f"{t.setting} seed {t.seed} (out of memory? killed?); "
                                         f"{len(pending)} runs not done")
                    log.warning("a local worker process died; restarting the pool for %d unfinished runs",
                                len(pending))
                    self._stop_pool()
                else:
                    self._stop_pool(wait=True)
        finally:
            self._stop_pool()

    def _stop_pool(self, wait: bool = False) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        if wait:
            pool.shutdown(wait=True)
            return
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:   # the workers this executor started, by their process handles
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5)

    def close(self) -> None:
        self._stop_pool()


# ------------------------------------------------------------------------------------------ Dask


class DaskExecutor:
    """Runs the tasks on a Dask ``distributed`` cluster (module notes).

    Build with :meth:`connect` (before the geometry is built, so that a
    scheduler that does not answer is reported at once), then :meth:`scatter`
    the problem, then :meth:`run`.
    """

    def __init__(self, client: Any, address: str, retries: int = 2) -> None:
        self.client = client
        self.address = address
        self.retries = int(retries)
        self._problem: Any = None
        self._futures: list[Any] = []
        n = len(client.scheduler_info().get("workers", {}))
        self.description = f"Dask cluster at {address} ({n} workers)"

    @classmethod
    def connect(cls, address: str, *, timeout_s: float = 10.0, retries: int = 2) -> DaskExecutor:
        """Connect to the scheduler at ``address`` and wait for a worker, each within ``timeout_s``.

        Raises
        ------
        SweepError
            ``distributed`` is not installed, the scheduler does not answer, or it has no worker.
        """
        try:
            from distributed import Client
        except ImportError:
            raise SweepError(f"--scheduler needs the optional Dask dependency: {CLUSTER_HINT}") from None
        if not (timeout_s > 0):
            raise SweepError(f"--connect-timeout {timeout_s}: expected a positive number of seconds")
        try:
            client = Client(address, timeout=timeout_s, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"cannot reach the Dask scheduler at {address}: no answer within {timeout_s:g} s "
                             f"(--connect-timeout): {exc}") from None
        try:
            client.wait_for_workers(1, timeout=timeout_s)
        except (TimeoutError, OSError):
            client.close()
            raise SweepError(f"the Dask scheduler at {address} has no workers (waited {timeout_s:g} s); start some "
                             f"with: dask worker {address} --nthreads 1") from None
        log.info("connected to %s", address)
        return cls(client, address, retries)

    def scatter(self, problem: CoverageProblem) -> None:
        """Send the problem to every worker once; tasks then refer to it."""
        self._problem = self.client.scatter(problem, broadcast=True, hash=False)

    def run(self, tasks: Sequence[RunTask],
            should_stop: Callable[[], bool] | None = None) -> Iterator[dict[str, Any]]:
        from distributed import as_completed

        if self._problem is None:
            raise RuntimeError("scatter the problem first")
        token = uuid.uuid4().hex[:8]
        by_future: dict[Any, RunTask] = {}
        for t in tasks:
            fut = self.client.submit(run_task, self._problem, t, key=f"missionplan-sweep-{t.key}-{token}",
                                     retries=self.retries, pure=False)
            by_future[fut] = t
        self._futures = list(by_future)
        try:
            done = as_completed(self._futures, loop=self.client.loop)
            while not done.is_empty():
                if should_stop is not None and should_stop():
                    return
                batch = done.next_batch(block=should_stop is None)
                if not batch:
                    time.sleep(_POLL_S)
                    continue
                for fut in batch:
                    t = by_future[fut]
                    try:
                        row = fut.result()
                    except Exception as exc:
                        raise SweepError(f"run {t.setting} seed {t.seed} failed on the cluster after "
                                         f"{self.retries} retries: {type(exc).__name__}: {exc}") from exc
                    yield row
        finally:
            self._cancel()

    def _cancel(self) -> None:
        futs, self._futures = self._futures, []
        if futs:
            try:
                self.client.cancel(futs)
            except Exception:  # pragma: no cover - the connection may be gone already
                log.debug("cancel failed", exc_info=True)

    def close(self) -> None:
        self._cancel()
        try:
            self.client.close()
        except Exception:  # pragma: no cover
            log.debug("client close failed", exc_info=True)
