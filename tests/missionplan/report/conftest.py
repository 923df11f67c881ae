"""Fixtures of the report tests: synthetic planner output folders (tests/support/report_fixture.py)."""

from __future__ import annotations

import shutil
from pathlib import Path
from types import ModuleType

import pytest
import report_fixture as _report_fixture


def load_fixture_module() -> ModuleType:
    """tests/support/report_fixture.py."""
    return _report_fixture


@pytest.fixture(scope="session")
def report_fixture() -> ModuleType:
    return load_fixture_module()


@pytest.fixture(scope="session")
def small_output_src(tmp_path_factory: pytest.TempPathFactory, report_fixture: ModuleType) -> Path:
    """A ~4.7k-face synthetic output folder (plan.json + scene.npz only); do not modify."""
    return report_fixture.build_output_folder(tmp_path_factory.mktemp("small_src"), cell_m=0.8)


@pytest.fixture(scope="session")
def small_report(tmp_path_factory: pytest.TempPathFactory, small_output_src: Path) -> Path:
    """The small folder with the PNG plots and report.html written once for the session."""
    from missionplan.report import write_all

    out = tmp_path_factory.mktemp("small_report")
    for name in ("plan.json", "scene.npz"):
        shutil.copy2(small_output_src / name, out / name)
    write_all(out)
    return out


@pytest.fixture
def small_output(tmp_path: Path, small_output_src: Path) -> Path:
    """A private copy of the small folder that a test may change."""
    for name in ("plan.json", "scene.npz"):
        shutil.copy2(small_output_src / name, tmp_path / name)
    return tmp_path


