"""Ctrl-C and SIGTERM during `missionplan plan`, at every moment that matters (issue 16, items 2, 3 and 5).

The contract: the first Ctrl-C stops the optimiser and the best plan so far is written (exit 130);
a second Ctrl-C, or a SIGTERM, any time before the new folder is swapped in, ends the run with
the output folder exactly as it was and no staging folder beside it (exit 130 / 143); never a
traceback; the signal handlers only set flags (the messages come from the main flow); one run
at a time writes into a folder.

The signals are real signals in a subprocess. To hit an exact moment, the subprocess wraps a
function of the run (faults.wrap_hook) so that it sends itself the signal there; the other tests
wait for an event (a marker file, the lock file, a line on stderr) before signalling from
outside. Nothing waits for a time.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from e2e_util import FAST_PLAN_SETS, describe, error_lines, run_cli, snapshot, tiny_site
from faults import GUARD_S, Stderr, ended_at_exit, hidden_entries, hooked_cli, raise_signals, wait_for, wrap_hook

#: the plan of these tests (the tiny site, cover-and-tour: a few seconds), with or without its pictures
PLAN = ["plan", "site.toml", "--out", "out", "-q", *FAST_PLAN_SETS, "--set", "coverage.target=0.55"]


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A project folder (site.toml, tiny.obj) whose out/ holds a complete earlier result, report included."""
    d = tmp_path_factory.mktemp("planned")
    tiny_site(d)
    p = run_cli(PLAN, cwd=d)
    assert p.returncode == 0, describe(p)
    assert (d / "out" / "report.html").is_file()
    return d


@pytest.fixture
def project(planned: Path, tmp_path: Path) -> Path:
    """A copy of ``planned`` of this test's own (copy2 keeps the times, so snapshots compare)."""
    d = tmp_path / "p"
    shutil.copytree(planned, d)
    return d


def _finish(proc: subprocess.Popen[str]) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=GUARD_S)
    return proc.returncode, out, err


def _info(code: int, out: str, err: str) -> str:
    return f"\nexit {code}\n--- stdout ---\n{out[-3000:]}\n--- stderr ---\n{err[-3000:]}"


def _assert_aborted(project: Path, before: dict, code: int, out: str, err: str, expected: int, what: str) -> None:
    info = _info(code, out, err)
    assert code == expected, info
    assert "Traceback" not in err and "Traceback" not in out, info
    last = error_lines(err)[-1]
    assert last.startswith(what) and "keeps its earlier result" in last, info
    assert snapshot(project / "out") == before, "the aborted run changed the output folder" + info
    assert hidden_entries(project) == [], "a staging folder or lock file was left" + info


# ------------------------------------------------------------------ the handlers only count


def test_signals__handlers_only_set_flags_and_write_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 16 item 2: a handler that writes to stderr while the progress bar writes fails with
    'reentrant call inside BufferedWriter'. Ours must not touch stderr (or anything) at all."""
    from missionplan.interrupts import Interrupted, Interrupts

    handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)

    class NoWrites:
        def write(self, *a: object) -> None:
            raise AssertionError("a signal handler wrote")

        flush = write

    with Interrupts() as stops:
        monkeypatch.setattr(sys, "stderr", NoWrites())
        monkeypatch.setattr(sys, "stdout", NoWrites())
        signal.raise_signal(signal.SIGINT)
        assert stops.stop_requested and not stops.abort_requested
        stops.check()                                   # one Ctrl-C: no abort
        signal.raise_signal(signal.SIGINT)
        assert stops.abort_requested and stops.exit_code == 130
        monkeypatch.undo()
        with pytest.raises(Interrupted) as exc:
            stops.check()
        assert exc.value.exit_code == 130
    with Interrupts() as stops:
        signal.raise_signal(signal.SIGTERM)
        assert stops.abort_requested and stops.exit_code == 143
        with pytest.raises(Interrupted) as exc:
            stops.check()
        assert exc.value.exit_code == 143
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == handlers   # restored


# ------------------------------------------------------------------ SIGTERM, a second Ctrl-C: at every moment

#: (module, function, before / after the call, pictures?): the moments of a run, from the geometry to the last file
MOMENTS = {
    "geometry": ("missionplan.planning.pipeline", "prepare", "before", False),
    "optimiser": ("missionplan.planning.run", "optimise", "before", False),
    "poses": ("missionplan.planning.run", "build_plan", "before", False),
    "plan.json written": ("missionplan.planning.outputs", "write_json_atomic", "after", False),
    "mission files written": ("missionplan.planning.outputs", "_write_missions", "after", False),
    "plots written": ("missionplan.report", "write_plots", "after", True),
    "report.html written": ("missionplan.report", "write_report", "after", True),
}


def _hook(moment: str, *signals: str) -> tuple[str, list[str]]:
    module, name, when, pictures = MOMENTS[moment]
    code = wrap_hook(module, name, **{when: raise_signals(*signals)})
    return code, ([] if pictures else ["--no-report"])


@pytest.mark.parametrize("moment", list(MOMENTS))
def test_plan__sigterm_at_any_moment__old_result_kept_no_stage_exit_143(project: Path, moment: str) -> None:
    """Issue 16 item 3: SIGTERM is a second Ctrl-C: the old result stays, the staging folder goes at once."""
    before = snapshot(project / "out")
    hook, extra = _hook(moment, "SIGTERM")
    code, out, err = _finish(hooked_cli([*PLAN, *extra], project, hook))
    _assert_aborted(project, before, code, out, err, 143, "terminated (SIGTERM)")


@pytest.mark.parametrize("moment", ["optimiser", "plan.json written", "report.html written"])
def test_plan__two_ctrl_c_at_any_moment__old_result_kept_exit_130(project: Path, moment: str) -> None:
    before = snapshot(project / "out")
    hook, extra = _hook(moment, "SIGINT", "SIGINT")
    code, out, err = _finish(hooked_cli([*PLAN, *extra], project, hook))
    _assert_aborted(project, before, code, out, err, 130, "interrupted (Ctrl-C)")


def test_plan__one_ctrl_c_while_writing__the_plan_is_finished_exit_0(project: Path) -> None:
    """After the optimiser, one Ctrl-C changes nothing but a notice: the plan is the uninterrupted one."""
    before = snapshot(project / "out")
    hook, extra = _hook("plots written", "SIGINT")
    code, out, err = _finish(hooked_cli(PLAN, project, hook))
    info = _info(code, out, err)
    assert code == 0 and "Traceback" not in err, info
    assert err.count("Ctrl-C: finishing the plan") == 1, info
    after = snapshot(project / "out")
    assert set(after) == set(before) and after["plan.json"] != before["plan.json"], info
    assert json.loads((project / "out" / "plan.json").read_text())["interrupted"] is False
    assert hidden_entries(project) == [], info


def test_plan__ctrl_c_in_the_optimiser_then_sigterm_while_writing__old_result_kept(project: Path) -> None:
    before = snapshot(project / "out")
    hook = (wrap_hook("missionplan.planning.run", "optimise", before=raise_signals("SIGINT"))
            + wrap_hook("missionplan.planning.outputs", "write_npz_atomic", after=raise_signals("SIGTERM")))
    code, out, err = _finish(hooked_cli([*PLAN, "--no-report"], project, hook))
    assert "Ctrl-C: stopping the optimiser" in err, _info(code, out, err)
    _assert_aborted(project, before, code, out, err, 143, "terminated (SIGTERM)")


def test_plan__ctrl_c_once_in_the_optimiser__best_plan_written_exit_130(project: Path) -> None:
    """Issue 16 item 2: the interrupted plan is written, and the exit code says it was interrupted."""
    hook, extra = _hook("optimiser", "SIGINT")
    code, out, err = _finish(hooked_cli([*PLAN, *extra], project, hook))
    info = _info(code, out, err)
    assert code == 130 and "Traceback" not in err, info
    assert "INTERRUPTED: best so far" in out, info
    last = error_lines(err)[-1]
    assert last.startswith("interrupted (Ctrl-C): the best plan found so far is written to"), info
    plan = json.loads((project / "out" / "plan.json").read_text())
    assert plan["interrupted"] is True
    assert hidden_entries(project) == [], info


# ------------------------------------------------------------------ from outside, as systemd / a terminal sends them

_MARK_OPTIMISING = wrap_hook("missionplan.planning.run", "optimise",
                             before="Path('optimising').write_text(str(os.getpid()))")
_LONG_GA = ["--method", "ga", "--set", "optimizer.ga.generations=100000000", "--set", "optimizer.ga.population=30",
            "--set", "optimizer.ga.tournament=4"]


def test_plan__a_second_plan_into_the_folder_is_refused_and_sigterm_ends_the_first(project: Path) -> None:
    """Issue 16 item 5 (the lock) and item 3 (SIGTERM from outside, during the optimiser)."""
    before = snapshot(project / "out")
    first = hooked_cli(["plan", "site.toml", "--out", "out", "-q", "--no-report", *_LONG_GA], project,
                       _MARK_OPTIMISING)
    try:
        wait_for(lambda: (project / "optimising").exists(), "the first plan reached its optimiser", first)
        second = run_cli(PLAN, cwd=project)
        err = error_lines(second.stderr)
        assert second.returncode == 2 and len(err) == 1, describe(second)
        assert err[0].startswith("error: output folder") and f"in use by another missionplan run (process " \
            f"{first.pid}," in err[0], describe(second)
        first.send_signal(signal.SIGTERM)
        code, out, err_text = _finish(first)
    finally:
        if first.poll() is None:
            first.kill()
            first.communicate()
    (project / "optimising").unlink()
    _assert_aborted(project, before, code, out, err_text, 143, "terminated (SIGTERM)")
    # the lock went with it: the next plan runs
    again = run_cli([*PLAN, "--no-report"], cwd=project)
    assert again.returncode == 0, describe(again)
    assert hidden_entries(project) == []


def test_plan__ctrl_c_from_the_terminal_to_the_whole_process_group(project: Path) -> None:
    """As a terminal sends it: SIGINT to every process of the group, while the progress bar writes."""
    proc = hooked_cli(["plan", "site.toml", "--out", "out", "--no-report", *_LONG_GA], project, _MARK_OPTIMISING,
                      start_new_session=True)
    err = Stderr(proc)
    with ended_at_exit(proc):
        wait_for(lambda: (project / "optimising").exists(), "the plan reached its optimiser", proc)
        os.killpg(proc.pid, signal.SIGINT)
        err.wait_for("Ctrl-C: stopping the optimiser")
        proc.wait(timeout=GUARD_S)
    text = err.finish()
    out = proc.stdout.read() if proc.stdout else ""
    info = _info(proc.returncode, out, text)
    assert proc.returncode == 130 and "Traceback" not in text and "reentrant" not in text, info
    assert json.loads((project / "out" / "plan.json").read_text())["interrupted"] is True, info
    assert hidden_entries(project) == [], info


# ------------------------------------------------------------------ the other commands that write


@pytest.mark.parametrize("signals, code, what", [(("SIGINT",), 130, "interrupted (Ctrl-C)"),
                                                 (("SIGTERM",), 143, "terminated (SIGTERM)")])
def test_check__a_signal_during_the_geometry_ends_it_cleanly(project: Path, signals: tuple[str, ...], code: int,
                                                            what: str) -> None:
    """`check` has no optimiser to stop: its first Ctrl-C ends it, at the next progress step."""
    before = snapshot(project / "out")
    hook = wrap_hook("missionplan.planning.pipeline", "prepare", before=raise_signals(*signals))
    got, out, err = _finish(hooked_cli(["check", "site.toml", "--out", "out", "-q"], project, hook))
    info = _info(got, out, err)
    assert got == code and "Traceback" not in err and error_lines(err)[-1] == what, info
    assert snapshot(project / "out") == before and hidden_entries(project) == [], info


def test_view__sigterm_while_redrawing__folder_kept_no_stage(project: Path) -> None:
    """`view` rebuilds the folder beside itself too: SIGTERM ends it through the same clean-up (exit 143)."""
    before = snapshot(project / "out")
    hook = wrap_hook("missionplan.report", "write_plots", after=raise_signals("SIGTERM"))
    got, out, err = _finish(hooked_cli(["view", "out"], project, hook))
    info = _info(got, out, err)
    assert got == 143 and "Traceback" not in err and error_lines(err)[-1] == "terminated (SIGTERM)", info
    assert snapshot(project / "out") == before and hidden_entries(project) == [], info
