"""An output folder is always one complete result, old or new; incomplete plans say so and are not exported.

Issue 9, items 4 and 5: two Ctrl-Cs or a kill during the writes, and a re-plan into a used
folder, must never leave a mix of two results; a plan below its coverage target exits
non-zero, its mission files say it in their names, and export / upload refuse it unless told.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from e2e_util import FAST_PLAN_SETS, describe, load_plan, run_cli, snapshot, tiny_site
from missionplan.io import clean_stale_stages, foreign_files, staged_folder

# ------------------------------------------------------------------ the mechanism


def test_staged_folder__interrupted_build_leaves_the_old_folder_and_no_stage(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with staged_folder(out) as stage:
        (stage / "plan.json").write_text("old")
        (stage / "mission_sortie1of2.plan").write_text("old 1")
        (stage / "mission_sortie2of2.plan").write_text("old 2")
    (out / "my-notes.txt").write_text("mine\n")
    inode = (out / "my-notes.txt").stat().st_ino
    before = snapshot(out)
    with pytest.raises(KeyboardInterrupt):
        with staged_folder(out) as stage:
            (stage / "plan.json").write_text("new")
            raise KeyboardInterrupt
    assert snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]          # no staging folder left
    # a complete rebuild replaces every planner file, keeps the user's very file (same inode)
    with staged_folder(out) as stage:
        (stage / "plan.json").write_text("new")
        (stage / "mission_sortie1of1.plan").write_text("new 1")
    assert sorted(p.name for p in out.iterdir()) == ["mission_sortie1of1.plan", "my-notes.txt", "plan.json"]
    assert (out / "plan.json").read_text() == "new"
    assert (out / "my-notes.txt").stat().st_ino == inode and (out / "my-notes.txt").read_text() == "mine\n"
    assert foreign_files(out) == ["my-notes.txt"]


def test_staged_folder__keep_carries_chosen_planner_files(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with staged_folder(out) as stage:
        for name in ("plan.json", "scene.npz", "mission_sortie1of1.plan", "report.html"):
            (stage / name).write_text(name)
    with staged_folder(out, keep=lambda n: n in ("plan.json", "scene.npz")) as stage:
        (stage / "mission_sortie1of1.waypoints").write_text("w")
    assert sorted(p.name for p in out.iterdir()) == ["mission_sortie1of1.waypoints", "plan.json", "scene.npz"]


def test_staged_folder__stages_of_dead_runs_are_cleaned(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    dead = tmp_path / ".out.missionplan-stage-999999999-abc"        # no such process
    dead.mkdir()
    (dead / "plan.json").write_text("half")
    alive = tmp_path / f".out.missionplan-stage-{os.getppid()}-xyz"   # a running process (our parent)
    alive.mkdir()
    assert clean_stale_stages(out) == [dead]
    assert not dead.exists() and alive.exists()


# ------------------------------------------------------------------ through the command line


def _plan(d: Path, *extra: str) -> "object":
    return run_cli(["plan", "site.toml", "--out", "out", "-q", "--no-report", *FAST_PLAN_SETS, *extra], cwd=d)


def test_replan__a_used_folder_holds_only_the_new_result(tmp_path: Path) -> None:
    tiny_site(tmp_path)
    p = _plan(tmp_path, "--set", "mission.max_items=40")
    assert p.returncode == 0, describe(p)
    out = tmp_path / "out"
    first = sorted(x.name for x in out.glob("mission_sortie*"))
    assert len(first) >= 4, first
    (out / "notes.txt").write_text("inspector's notes\n")
    inode = (out / "notes.txt").stat().st_ino
    # a stage a killed run left behind
    (tmp_path / ".out.missionplan-stage-999999999-q").mkdir()
    p = _plan(tmp_path)
    assert p.returncode == 0, describe(p)
    names = sorted(x.name for x in out.iterdir())
    assert names == ["mission_sortie1of1.plan", "mission_sortie1of1.waypoints", "notes.txt", "plan.json",
                     "scene.npz"], names
    assert (out / "notes.txt").stat().st_ino == inode
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out", "site.toml", "tiny.obj"]


def test_replan__a_folder_with_a_sub_folder_is_refused_before_any_work(tmp_path: Path) -> None:
    tiny_site(tmp_path)
    (tmp_path / "out" / "photos").mkdir(parents=True)
    before = snapshot(tmp_path / "out")
    p = _plan(tmp_path)
    assert p.returncode == 2 and "photos" in p.stderr and "--out" in p.stderr, describe(p)
    assert snapshot(tmp_path / "out") == before


def test_incomplete_plan__exit_3_marked_files_and_export_upload_refuse(tmp_path: Path) -> None:
    tiny_site(tmp_path)
    # one GA generation of four paths cannot reach 90 % on the tiny site
    p = run_cli(["plan", "site.toml", "--out", "out", "-q", "--no-report", "--method", "ga", "--set",
                 "optimizer.ga.generations=1", "--set", "optimizer.ga.population=4", "--set",
                 "optimizer.ga.tournament=2", "--set", "coverage.target=0.9"], cwd=tmp_path)
    assert p.returncode == 3, describe(p)
    err = [ln for ln in p.stderr.splitlines() if ln.startswith("error:")]
    assert len(err) == 1 and "INCOMPLETE" in err[0] and "below the target 90.00 %" in err[0], describe(p)
    out = tmp_path / "out"
    plan = load_plan(out)
    assert plan["complete"] is False and "below the target" in plan["incomplete_reason"]
    assert sorted(x.name for x in out.glob("mission*")) == ["mission_sortie1of1_INCOMPLETE.plan",
                                                            "mission_sortie1of1_INCOMPLETE.waypoints"]
    before = snapshot(out)
    for args in (["export", "out", "--format", "all"], ["upload", "out", "--dry-run"]):
        q = run_cli(args, cwd=tmp_path)
        assert q.returncode == 2 and "incomplete" in q.stderr and "--allow-incomplete" in q.stderr, describe(q)
    assert snapshot(out) == before
    q = run_cli(["export", "out", "--format", "plan", "--allow-incomplete"], cwd=tmp_path)
    assert q.returncode == 0, describe(q)
    assert json.loads((out / "mission_sortie1of1_INCOMPLETE.plan").read_text())["fileType"] == "Plan"
    q = run_cli(["upload", "out", "--dry-run", "--allow-incomplete"], cwd=tmp_path)
    assert q.returncode == 0 and "validated" in q.stdout, describe(q)


def _start_plan_and_wait_for_the_writes(d: Path) -> "object":
    """Start a plan of the tiny site with its report; return the process once it writes (its stage exists)."""
    import subprocess
    import time

    from e2e_util import cli_command

    proc = subprocess.Popen([*cli_command(), "plan", "site.toml", "--out", "out", "-q", *FAST_PLAN_SETS,
                             "--set", "coverage.target=0.55"], cwd=str(d), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    t0 = time.monotonic()
    while not any(p.name.startswith(".out.missionplan-stage-") for p in d.iterdir()):
        assert proc.poll() is None, "the plan ended before it started writing"
        assert time.monotonic() - t0 < 300, "the plan never started writing"
        time.sleep(0.005)
    return proc


def _planned(d: Path) -> dict[str, tuple[int, int, str]]:
    tiny_site(d)
    p = _plan(d)
    assert p.returncode == 0, describe(p)
    return snapshot(d / "out")


def test_two_ctrl_c_during_the_writes_keep_the_earlier_result_whole(tmp_path: Path) -> None:
    """Issue 9 item 4: two Ctrl-Cs sent to the process (as a terminal does) while the new plan is written."""
    import signal
    import time

    before = _planned(tmp_path)
    proc = _start_plan_and_wait_for_the_writes(tmp_path)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.05)                  # two separate signals (a pending one is not queued twice)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=300)
    if proc.returncode == 0:          # the swap had already happened: then the folder is the new result, whole
        names = sorted(p.name for p in (tmp_path / "out").iterdir())
        assert "report.html" in names and "plan.json" in names, names
    else:
        assert proc.returncode == 130 and "Traceback" not in err, (proc.returncode, err)
        assert snapshot(tmp_path / "out") == before, "an interrupted re-plan changed the folder"
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")], "a staging folder was left"


def test_kill_9_during_the_writes_leaves_the_folder_whole_and_the_next_run_cleans_up(tmp_path: Path) -> None:
    import signal

    before = _planned(tmp_path)
    proc = _start_plan_and_wait_for_the_writes(tmp_path)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert snapshot(tmp_path / "out") == before                       # the old result, untouched
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".out.missionplan-stage-")]
    p = _plan(tmp_path)                                                 # the next run removes the dead stage
    assert p.returncode == 0, describe(p)
    assert not [q.name for q in tmp_path.iterdir() if q.name.startswith(".")]
