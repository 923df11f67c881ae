"""Fixtures of the sweep tests: the tiny two-box site, a 5-setting x 2-seed design, its reference rows."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from paths import DATA

TINY_SITE = DATA / "e2e" / "tiny" / "site.toml"

#: 5 settings (baseline, ier=0.5, ier=1, fov=60, coverage=0.4) x 2 seeds, 10 generations: ~0.3 s a run
TINY_DESIGN = """\
name = "tiny"
seeds = 2
generations = 10
[parameters]
ier = [0.5, 0.75, 1.0]
fov = [60, 90]
coverage = [0.4, 0.5]
"""


@pytest.fixture(scope="session")
def tiny_site() -> Path:
    return TINY_SITE


@pytest.fixture(scope="session")
def tiny_design(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("design") / "tiny.toml"
    p.write_text(TINY_DESIGN)
    return p


def read_rows(folder: Path) -> dict[str, dict[str, Any]]:
    """Every run of a results folder, by key, without its machine-dependent fields."""
    from missionplan.sweep.runs import comparable

    out = {}
    for p in sorted((folder / "runs").glob("*.json")):
        row = json.loads(p.read_text())
        out[row["key"]] = comparable(row)
    return out


@pytest.fixture(scope="session")
def sweep_tools():
    """Helpers for test modules (tests/ is not a package: no relative imports)."""
    from types import SimpleNamespace

    return SimpleNamespace(read_rows=read_rows, TINY_SITE=TINY_SITE)


@pytest.fixture(scope="session")
def make_sweep(tiny_design: Path):
    """``make_sweep(out, **site_overrides)``: a Sweep of the tiny design on the tiny site, problem built."""
    from missionplan.site import load_site
    from missionplan.sweep.core import build_problem, open_sweep
    from missionplan.sweep.design import load_design

    def make(out: Path, design: Path | None = None, **overrides: Any):
        site = load_site(TINY_SITE, {"preset": "paper", **overrides})
        sw = open_sweep(site, load_design(str(design or tiny_design)), out)
        build_problem(sw)
        return sw

    return make


@pytest.fixture(scope="session")
def reference(tmp_path_factory: pytest.TempPathFactory, make_sweep) -> dict[str, dict[str, Any]]:
    """Rows of the tiny design run in this process (the serial executor), by key."""
    from missionplan.sweep.core import execute, finish
    from missionplan.sweep.executors import SerialExecutor

    out = tmp_path_factory.mktemp("reference") / "sweep"
    sw = make_sweep(out)
    execute(sw, SerialExecutor(sw.prep.problem))
    finish(sw, figures=False)
    rows = read_rows(out)
    assert len(rows) == 10
    return rows
