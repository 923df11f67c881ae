"""Progress of the ``missionplan`` command line: plain lines in a log, the bar on a terminal (issue 16 item 10).

The installed console script plans the tiny site with the GA twice: once with
stderr a pipe (a CI log: no carriage return at all) and once with stderr a
pseudo-terminal (the redrawn stage line and the tqdm bar stay).
"""

from __future__ import annotations

import os
import subprocess
import threading
from pathlib import Path

import pytest
from e2e_util import TINY_GA_SETS, cli_command, describe, run_cli, tiny_site

PLAN = ["plan", "site.toml", "--out", "out", "--no-report", *TINY_GA_SETS]


def test_plan__stderr_a_pipe_gets_plain_progress_lines(tmp_path: Path) -> None:
    tiny_site(tmp_path)
    proc = run_cli(PLAN, cwd=tmp_path)
    assert proc.returncode == 0, describe(proc)
    err = proc.stderr
    assert "\r" not in err, repr(err[:2000])
    lines = err.splitlines()
    stages = [ln.split()[0] for ln in lines if ln and "%" in ln]
    for stage in ("load", "grid.forecast", "grid.clearance", "visibility.setup", "visibility.rays", "GA", "poses",
                  "sorties"):
        assert stage in stages, err
    # each stage: its first report, lines every few seconds, its completion (a tiny site: few lines)
    assert len(lines) < 60, err
    assert any(ln.startswith("GA") and "gen 10/10" in ln for ln in lines), err
    assert any(ln.startswith("poses") and " 100%" in ln for ln in lines), err


def _run_on_a_terminal(args: list[str], cwd: Path, timeout_s: float = 300.0) -> tuple[int, str]:
    """Run the console script with stderr on a pseudo-terminal; (exit code, everything it wrote there)."""
    pty = pytest.importorskip("pty")
    import fcntl
    import struct
    import termios

    master, slave = pty.openpty()
    # a terminal of 40 x 120 (a new pseudo-terminal is 0 x 0, where tqdm draws nothing)
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    env = dict(os.environ, COLUMNS="120", PYTHONHASHSEED="0")
    env.pop("PYTHONPATH", None)
    proc = subprocess.Popen([*cli_command(), *args], cwd=str(cwd), stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=slave, env=env)
    os.close(slave)
    chunks: list[bytes] = []

    def drain() -> None:
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:          # EIO once the child has closed the terminal
                return
            if not data:
                return
            chunks.append(data)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    try:
        proc.communicate(timeout=timeout_s)
    finally:
        reader.join(timeout=10)
        os.close(master)
    return proc.returncode, b"".join(chunks).decode("utf-8", "replace")


def test_plan__stderr_a_terminal_keeps_the_bar(tmp_path: Path) -> None:
    tiny_site(tmp_path)
    code, err = _run_on_a_terminal(PLAN, tmp_path)
    assert code == 0, err[-3000:]
    assert "\r" in err
    assert "GA" in err and "gen" in err, err[-3000:]
    assert "\rposes" in err, err[-3000:]
