"""`missionplan sweep` progress in a log: plain lines, no carriage return (issue 16 item 10)."""

from __future__ import annotations

from missionplan.cli import main


def test_sweep__stderr_not_a_terminal_gets_plain_lines(tiny_site, tiny_design, tmp_path, capsys) -> None:
    out = tmp_path / "sw"
    assert main(["sweep", str(tiny_site), "--design", str(tiny_design), "--out", str(out), "--workers", "1",
                 "--no-figures"]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err, repr(err[:2000])
    lines = err.splitlines()
    assert any(ln.startswith("visibility.rays") and " 100%" in ln for ln in lines), err
    # the runs: the first and the last count always, others at most every 5 s
    assert any(ln.startswith("sweep 1/10 runs (10%)") for ln in lines), err
    assert any(ln.startswith("sweep 10/10 runs (100%)") for ln in lines), err
    assert sum(1 for ln in lines if ln.startswith("sweep ") and " runs (" in ln) <= 10
