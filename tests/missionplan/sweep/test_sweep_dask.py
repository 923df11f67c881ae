"""The Dask executor on a real LocalCluster (two worker processes on 127.0.0.1): same rows as the local
executors, the problem scattered once, and a worker killed mid-sweep."""

from __future__ import annotations

import os
import signal

import pytest

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, silence_logs=50) as c:
        yield c


def test_dask__cli_rows_identical_to_the_local_executors(cluster, tiny_site, tiny_design, tmp_path, reference,
                                                         sweep_tools, capsys) -> None:
    from missionplan.cli import main

    out = tmp_path / "sw"
    assert main(["sweep", str(tiny_site), "--design", str(tiny_design), "--out", str(out), "--scheduler",
                 cluster.scheduler_address, "-q", "--no-figures"]) == 0
    assert "10 runs in" in capsys.readouterr().out
    assert sweep_tools.read_rows(out) == reference


def test_dask__problem_scattered_once_to_every_worker(cluster, make_sweep, tmp_path) -> None:
    from missionplan.sweep.executors import DaskExecutor

    sw = make_sweep(tmp_path / "sw")
    ex = DaskExecutor.connect(cluster.scheduler_address, timeout_s=10)
    try:
        ex.scatter(sw.prep.problem)
        who = ex.client.who_has([ex._problem])
        assert len(next(iter(who.values()))) == 2          # broadcast: a copy on each worker
        tasks = sw.tasks[:4]
        gen = ex.run(tasks)
        rows = [next(gen)]
        # every task depends on the one scattered problem and carries only its small RunTask
        problem_key = ex._problem.key
        deps = ex.client.run_on_scheduler(
            lambda dask_scheduler: [sorted(d.key for d in ts.dependencies) for ts in dask_scheduler.tasks.values()
                                    if str(ts.key).startswith("missionplan-sweep-")])
        assert deps and all(d == [problem_key] for d in deps)
        rows += list(gen)
        assert {r["key"] for r in rows} == {t.key for t in tasks}
    finally:
        ex.close()


def test_dask__a_killed_worker_mid_sweep__the_sweep_completes_with_identical_rows(cluster, make_sweep, tmp_path,
                                                                                  reference, sweep_tools) -> None:
    from missionplan.sweep.core import execute
    from missionplan.sweep.executors import DaskExecutor

    sw = make_sweep(tmp_path / "sw")
    ex = DaskExecutor.connect(cluster.scheduler_address, timeout_s=10, retries=2)
    killed: list[int] = []

    def kill_one(row: dict) -> None:
        if not killed:
            pids = ex.client.run(os.getpid)               # worker address -> process id
            victim = sorted(pids.values())[0]
            os.kill(victim, signal.SIGKILL)                # a LocalCluster worker this test started
            killed.append(victim)

    try:
        ex.scatter(sw.prep.problem)
        assert execute(sw, ex, kill_one) == 10
    finally:
        ex.close()
    assert killed
    assert sweep_tools.read_rows(tmp_path / "sw") == reference
