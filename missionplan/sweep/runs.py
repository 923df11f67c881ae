"""One run of a sweep: the GA on the shared coverage problem with one setting and one seed, then the poses.

:func:`run_task` is the pure function every executor calls (in this process,
in a local pool worker, or on a Dask worker): it depends only on the problem
and the :class:`RunTask` (plain, picklable values), so a row is the same
whichever executor made it, except its timing fields (:data:`TIMING_KEYS`).

Random numbers: repetition ``r`` of every setting uses seed ``site.seed + r``
(:func:`~missionplan.sweep.design.repetition_seeds`) and the GA's generator is
drawn from it exactly as ``missionplan plan`` draws it
(``default_rng(SeedSequence(seed).spawn(2)[0])``), so ``missionplan plan --seed S``
with a row's settings gives that row's path.

Times: ``cpu_s`` (process CPU time, every thread of the worker) and ``wall_s`` cover the GA and the
poses of this run alone; each worker process loads its numba kernels in an untimed warm-up before
its first run.

Generations to plateau (:func:`generations_to_plateau`): the first generation
``g`` (0 = the initial population) at which the best path so far already
meets the coverage target and is within ``tol`` (1 % by default) of the run's
final best length: ``coverage[g] >= target`` and
``length[g] <= (1 + tol) * length[final]``. Once a path meets the target the
best length never increases (the best-so-far is kept), so from ``g`` on the
run improves its length by at most ``tol``. Undefined (None) when the run
never met the target.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import os
import socket
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from missionplan.visibility.problem import CoverageProblem

__all__ = ["RunTask", "run_task", "run_key", "generations_to_plateau", "comparable", "TIMING_KEYS", "RunStopped"]

log = logging.getLogger(__name__)

#: Row fields that depend on the machine and executor (left out when rows are compared).
TIMING_KEYS = ("cpu_s", "wall_s", "ga_wall_s", "poses_wall_s", "worker")

# numba's default work-queue threading layer must not launch parallel kernels from two threads at
# once; a Dask worker runs tasks in threads, so runs in one process take turns.
_RUN_LOCK = threading.Lock()


class RunStopped(Exception):
    """``should_stop`` ended a run's GA early: the run is not finished and gives no row."""


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def run_key(ga: Mapping[str, Any], coverage_target: float, camera: Mapping[str, Any], seed: int) -> str:
    """Stable identifier of a run: a hash of everything that decides its result.

    Parameters
    ----------
    ga : dict
        ``GAConfig.to_dict()`` of the setting.
    coverage_target : float
        Absolute coverage target (share of the total target area).
    camera : dict
        The camera table of the setting.
    seed : int
        The repetition's seed.

    Returns
    -------
    str
        16 hex digits (the file name of the run in the results folder).
    """
    text = _canonical({"ga": dict(ga), "coverage_target": float(coverage_target), "camera": dict(camera),
                       "seed": int(seed)})
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class RunTask:
    """Everything one run needs besides the problem (plain values, cheap to send).

    Attributes
    ----------
    key : str
        :func:`run_key` of the run.
    setting : str
        Label of its setting.
    repetition : int
        Repetition index (0-based).
    seed : int
        Seed of the GA (``site seed + repetition``).
    values : dict of str -> value
        The design parameters' values in this setting.
    ga : dict
        ``GAConfig.to_dict()``.
    coverage_target : float
        Absolute coverage target, share of the total target area, in (0, 1].
    camera : dict
        Camera table (``CameraConfig`` fields).
    plateau_tolerance : float
        Relative tolerance of :func:`generations_to_plateau`.
    """

    key: str
    setting: str
    repetition: int
    seed: int
    values: dict[str, Any]
    ga: dict[str, Any]
    coverage_target: float
    camera: dict[str, Any]
    plateau_tolerance: float = 0.01


def generations_to_plateau(best_length_m: NDArray[np.float64], best_coverage: NDArray[np.float64],
                           target: float, tol: float = 0.01) -> int | None:
    """First generation at which the best path meets ``target`` and is within ``tol`` of the final length.

    Parameters
    ----------
    best_length_m : (g + 1,) float64, metres
        Best-so-far path length per generation (entry 0: initial population).
    best_coverage : (g + 1,) float64
        Its covered share of the total area.
    target : float
        Absolute coverage target.
    tol : float
        Relative tolerance (0.01 = within 1 % of the final length).

    Returns
    -------
    int or None
        The generation, or None when the target was never met.
    """
    length = np.asarray(best_length_m, np.float64)
    cov = np.asarray(best_coverage, np.float64)
    if length.size == 0 or cov[-1] < target:
        return None
    ok = (cov >= target) & (length <= (1.0 + tol) * length[-1])
    return int(np.flatnonzero(ok)[0])


def _plain_list(a: NDArray[np.float64]) -> list[float | None]:
    return [float(x) if math.isfinite(x) else None for x in np.asarray(a, np.float64).tolist()]


_WARM = False


def _warm_up(problem: CoverageProblem, task: RunTask) -> None:
    """Once per process, before the first timed run: a 1-generation GA of 4 paths and its poses.

    A fresh worker loads (or compiles) the numba kernels at its first GA call; without this its
    first run's CPU and wall times would include that, and the times of the settings a worker
    happens to start with would not compare with the others. Results are unaffected (own rng).
    """
    global _WARM
    if _WARM:
        return
    from missionplan.optimise.ga.config import GAConfig
    from missionplan.optimise.ga.engine import GeneticPlanner
    from missionplan.poses.greedy import greedy_poses
    from missionplan.visibility.camera import CameraConfig

    t0 = time.perf_counter()
    cfg = GAConfig(**{**task.ga, "population": 4, "generations": 1, "tournament": 2, "elitism": 1})
    prob = dataclasses.replace(problem, coverage_target=min(task.coverage_target, problem.achievable_coverage()))
    res = GeneticPlanner(cfg).run(prob, np.random.default_rng(0))
    greedy_poses(prob, res.best_path, CameraConfig(**task.camera))
    _WARM = True
    log.info("warm-up (kernels loaded) in %.1f s", time.perf_counter() - t0)


def run_task(problem: CoverageProblem, task: RunTask,
             should_stop: Callable[[], bool] | None = None) -> dict[str, Any]:
    """Run the GA of one (setting, seed) pair on ``problem`` and count its camera poses.

    Parameters
    ----------
    problem : CoverageProblem
        The shared problem (its coverage target is replaced by the task's).
    task : RunTask
    should_stop : callable() -> bool, optional
        Polled by the GA before every generation (the serial executor's Ctrl-C flag); when it
        stops the GA the run raises :class:`RunStopped` (an unfinished run is not a row).

    Returns
    -------
    dict
        The row (JSON-ready): ``key``, ``setting``, ``repetition``, ``seed``, the
        parameter values, ``generations`` (configured), ``generations_run``,
        ``length_m``, ``coverage_achieved``, ``coverage_target`` (absolute), ``success``
        (target met),
        ``generations_to_plateau``, ``n_poses``, ``path_nodes``, the timing
        fields of :data:`TIMING_KEYS`, ``history`` (per generation: best length
        m, best coverage, best fitness, mean fitness) and ``path`` (node ids).
    """
    from missionplan.visibility.camera import CameraConfig
    from missionplan.optimise.ga.config import GAConfig
    from missionplan.optimise.ga.engine import GeneticPlanner
    from missionplan.poses.greedy import greedy_poses

    with _RUN_LOCK:
        _warm_up(problem, task)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        prob = problem
        if prob.coverage_target != task.coverage_target:
            prob = dataclasses.replace(problem, coverage_target=task.coverage_target)
        cfg = GAConfig(**task.ga)
        rng = np.random.default_rng(np.random.SeedSequence(task.seed).spawn(2)[0])
        res = GeneticPlanner(cfg).run(prob, rng, should_stop=should_stop)
        if res.interrupted:
            raise RunStopped(f"run {task.setting} seed {task.seed} stopped after {res.generations_run} generations")
        ga_wall = time.perf_counter() - wall0
        t1 = time.perf_counter()
        poses = greedy_poses(prob, res.best_path, CameraConfig(**task.camera))
        poses_wall = time.perf_counter() - t1
        cpu = time.process_time() - cpu0
        wall = time.perf_counter() - wall0
    h = res.history
    target = float(prob.coverage_target)
    plateau = generations_to_plateau(h["best_length_m"], h["best_coverage"], target, task.plateau_tolerance)
    row: dict[str, Any] = {
        "key": task.key, "setting": task.setting, "repetition": task.repetition, "seed": task.seed,
        **task.values,
        "generations": int(cfg.generations), "generations_run": int(res.generations_run),
        "length_m": float(res.best_length_m), "coverage_achieved": float(res.best_coverage), "coverage_target": target,
        "success": bool(res.best_coverage >= target), "generations_to_plateau": plateau,
        "n_poses": int(poses.n_poses), "path_nodes": int(res.best_path.size),
        "cpu_s": round(cpu, 4), "wall_s": round(wall, 4), "ga_wall_s": round(ga_wall, 4),
        "poses_wall_s": round(poses_wall, 4), "worker": f"{socket.gethostname()}:{os.getpid()}",
        "history": {k: _plain_list(v) for k, v in h.items()},
        "path": [int(x) for x in res.best_path],
    }
    log.info("run %s seed %d: %.1f m, coverage %.4f, %d poses, %.1f s",
             task.setting, task.seed, row["length_m"], row["coverage_achieved"], row["n_poses"], wall)
    return row


def comparable(row: Mapping[str, Any]) -> dict[str, Any]:
    """``row`` without its machine-dependent fields (:data:`TIMING_KEYS`), for comparing executors."""
    return {k: v for k, v in row.items() if k not in TIMING_KEYS}
