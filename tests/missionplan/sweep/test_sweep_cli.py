"""`missionplan sweep` end to end on the tiny site: results folder, resume, Ctrl-C, executors, bad input."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from missionplan.cli import main


def _snapshot(folder: Path) -> dict[str, bytes]:
    if not folder.exists():
        return {}
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _sweep(*args: str) -> int:
    return main(["sweep", *args])


def test_sweep__folder_layout_and_identical_rows(tiny_site, tiny_design, tmp_path, reference, sweep_tools,
                                                 capsys) -> None:
    out = tmp_path / "sw"
    assert _sweep(str(tiny_site), "--design", str(tiny_design), "--out", str(out), "--workers", "2", "-q") == 0
    text = capsys.readouterr().out
    assert "### ier: IER" in text and "**0.75** (baseline)" in text and "10 runs in" in text
    # the local pool gives the serial executor's rows, number for number
    assert sweep_tools.read_rows(out) == reference
    man = json.loads((out / "sweep.json").read_text())
    assert man["format"] == "missionplan-sweep/1" and man["seeds"] == [3, 4]
    assert [s["label"] for s in man["settings"]] == ["baseline", "ier=0.5", "ier=1", "fov=60", "coverage=0.4"]
    assert len(man["problem_fingerprint"]) == 64 and man["site"]["preset"] == "paper"
    with open(out / "runs.csv") as fh:
        runs = list(csv.DictReader(fh))
    assert len(runs) == 10 and runs[0]["setting"] == "baseline" and runs[0]["seed"] == "3"
    assert {"length_m", "coverage_achieved", "success", "generations_to_plateau", "n_poses", "cpu_s",
            "wall_s"} <= set(runs[0])
    with open(out / "summary.csv") as fh:
        summary = list(csv.DictReader(fh))
    assert [s["setting"] for s in summary] == ["baseline", "ier=0.5", "ier=1", "fov=60", "coverage=0.4"]
    assert all(s["runs"] == "2" and s["success_rate"] == "1.0" for s in summary)
    with open(out / "history.csv") as fh:
        assert sum(1 for _ in fh) == 1 + 10 * 11
    # the FOV only changes the poses: fov=60 has the baseline's paths (same seeds), and more poses
    rows = list(sweep_tools.read_rows(out).values())
    for seed in (3, 4):
        b = next(r for r in rows if r["setting"] == "baseline" and r["seed"] == seed)
        f = next(r for r in rows if r["setting"] == "fov=60" and r["seed"] == seed)
        assert f["path"] == b["path"] and f["n_poses"] > b["n_poses"]
    figs = sorted(p.name for p in (out / "figures").iterdir())
    assert figs == ["convergence.png", "length_coverage.png", "length_fov.png", "length_ier.png", "poses_fov.png"]
    assert all((out / "figures" / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for f in figs)
    page = (out / "index.html").read_text()
    assert page.count("data:image/png;base64,") == 5
    assert "<script" not in page and "http://" not in page and "https://" not in page
    assert not list(out.rglob(".*.tmp"))


def test_sweep__resume_runs_only_what_is_missing(tiny_site, tiny_design, tmp_path, reference, sweep_tools,
                                                  capsys) -> None:
    out = tmp_path / "sw"
    assert _sweep(str(tiny_site), "--design", str(tiny_design), "--out", str(out), "--workers", "1", "-q",
                  "--no-figures") == 0
    capsys.readouterr()
    before = _snapshot(out / "runs")
    assert _sweep(str(tiny_site), "--design", str(tiny_design), "--out", str(out), "-q", "--no-figures") == 0
    assert "(0 new, 10 already there)" in capsys.readouterr().out
    assert _snapshot(out / "runs") == before
    victim = sorted((out / "runs").glob("*.json"))[3]
    victim.unlink()
    assert _sweep(str(tiny_site), "--design", str(tiny_design), "--out", str(out), "-q", "--no-figures") == 0
    assert "(1 new, 9 already there)" in capsys.readouterr().out
    assert sweep_tools.read_rows(out) == reference
    # more seeds later: the first two are reused, the third is new for every setting
    assert _sweep(str(tiny_site), "--design", str(tiny_design), "--out", str(out), "-q", "--no-figures",
                  "--seeds", "3") == 0
    assert "(5 new, 10 already there)" in capsys.readouterr().out


def test_sweep__a_dead_pool_worker_is_replaced_and_rows_are_identical(make_sweep, tmp_path, reference,
                                                                     sweep_tools) -> None:
    from missionplan.sweep.core import execute
    from missionplan.sweep.executors import LocalPoolExecutor

    sw = make_sweep(tmp_path / "sw")
    ex = LocalPoolExecutor(sw.prep.problem, 2, retries=2)
    killed: list[int] = []

    def kill_one(row: dict) -> None:
        if not killed:
            pid = ex.worker_pids()[0]
            os.kill(pid, signal.SIGKILL)       # a worker process this test's executor started
            killed.append(pid)

    try:
        assert execute(sw, ex, kill_one) == 10
    finally:
        ex.close()
    assert killed
    assert sweep_tools.read_rows(tmp_path / "sw") == reference


def test_sweep__ctrl_c_keeps_finished_runs_and_resumes(tiny_site, tiny_design, tmp_path) -> None:
    out = tmp_path / "sw"
    cmd = [sys.executable, "-m", "missionplan.cli", "sweep", str(tiny_site), "--design", str(tiny_design),
           "--out", str(out), "--workers", "2", "--generations", "120", "-q", "--no-figures"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and len(list((out / "runs").glob("*.json"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted:" in err and "run the same command again" in err
    kept = sorted((out / "runs").glob("*.json"))
    assert 2 <= len(kept) < 10
    for p in kept:                      # whole runs only, no temporary files
        assert json.loads(p.read_text())["key"] == p.stem
    assert not list(out.rglob(".*.tmp"))
    with open(out / "runs.csv") as fh:
        assert sum(1 for _ in fh) == 1 + len(kept)
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert res.returncode == 0, res.stderr
    assert f"({10 - len(kept)} new, {len(kept)} already there)" in res.stdout


@pytest.mark.parametrize("args, message", [
    (["--design", "table3"], "error: --design 'table3': unknown design; give one of table2"),
    (["--design", "{bad}"], "error: sweep design 'bad', setting ier = 1.5: optimizer.ga.ier = 1.5 is out of range"),
    (["--design", "{tiny}", "--generations", "0"], "optimizer.ga.generations = 0 is out of range"),
    (["--design", "{tiny}", "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "1"],
     "error: cannot reach the Dask scheduler at tcp://127.0.0.1:9: no answer within 1 s (--connect-timeout)"),
])
def test_sweep__bad_input__one_error_line_nothing_written(tiny_site, tiny_design, tmp_path, capsys, args,
                                                           message) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\n[parameters]\nier = [0.5, 1.5]\n')
    args = [a.replace("{bad}", str(bad)).replace("{tiny}", str(tiny_design)) for a in args]
    out = tmp_path / "sw"
    t0 = time.monotonic()
    assert _sweep(str(tiny_site), *args, "--out", str(out), "-q") == 2
    assert time.monotonic() - t0 < 30
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0]
    assert not out.exists()


def test_sweep__a_folder_of_another_site_is_refused(tiny_site, tiny_design, tmp_path, capsys) -> None:
    out = tmp_path / "sw"
    assert _sweep(str(tiny_site), "--design", str(tiny_design), "--out", str(out), "-q", "--no-figures",
                  "--workers", "1") == 0
    capsys.readouterr()
    before = _snapshot(out)
    # other geometry settings: refused before the geometry is built
    assert _sweep(str(tiny_site), "--design", str(tiny_design), "--out", str(out), "-q",
                  "--set", "grid.interval_m=0.9") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds a sweep of another site or other geometry settings" in err[0]
    # same settings, but the folder's problem differs (model or geometry code changed): refused after it
    man = json.loads((out / "sweep.json").read_text())
    man["problem_fingerprint"] = "0" * 64
    (out / "sweep.json").write_text(json.dumps(man))
    before["sweep.json"] = (out / "sweep.json").read_bytes()
    assert _sweep(str(tiny_site), "--design", str(tiny_design), "--out", str(out), "-q") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "was made from a different coverage problem" in err[0]
    assert _snapshot(out) == before
    # a non-empty folder that is not a sweep's
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert _sweep(str(tiny_site), "--design", str(tiny_design), "--out", str(other), "-q") == 2
    assert "holds no sweep.json" in capsys.readouterr().err
    assert sorted(p.name for p in other.iterdir()) == ["notes.txt"]


def test_sweep__unreachable_level_is_not_run_and_reported(tiny_site, tmp_path, capsys) -> None:
    d = tmp_path / "d.toml"
    d.write_text('seeds = 1\ngenerations = 3\n[parameters]\ncoverage = [0.5, 0.99]\n')
    out = tmp_path / "sw"
    assert _sweep(str(tiny_site), "--design", str(d), "--out", str(out), "--workers", "1", "--no-figures") == 0
    cap = capsys.readouterr()
    assert "warning: setting coverage=0.99 is not run: coverage target 0.9900 is above the achievable" in cap.err
    with open(out / "summary.csv") as fh:
        s = {r["setting"]: r for r in csv.DictReader(fh)}
    assert s["coverage=0.99"]["runs"] == "0" and "above the achievable" in s["coverage=0.99"]["status"]
    assert s["baseline"]["runs"] == "1"


def test_sweep__scheduler_without_distributed_names_the_extra(tiny_site, tiny_design, tmp_path, capsys,
                                                              monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)      # as if it were not installed
    assert _sweep(str(tiny_site), "--design", str(tiny_design), "--out", str(tmp_path / "sw"),
                  "--scheduler", "tcp://127.0.0.1:8786") == 2
    err = capsys.readouterr().err
    assert 'pip install "missionplan[cluster]"' in err
    assert not (tmp_path / "sw").exists()
