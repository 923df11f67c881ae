"""The public API: the README's example runs as written, help() shows it, the example test file passes.

Each runs in a fresh interpreter (the installed package, a neutral working directory), as a user
would run it.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from paths import EXAMPLES, ROOT


def _readme_api_example() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Python API", 1)[1]
    m = re.search(r"```python\n(.*?)```", section, re.S)
    assert m, "README's Python API section has no ```python example"
    return m.group(1)


def test_api__readme_example_runs_as_written(tmp_path: Path) -> None:
    shutil.copytree(EXAMPLES, tmp_path / "examples")
    code = _readme_api_example()
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert re.search(r"\d+\.\d% in \d+ sorties, \d+ m flown", proc.stdout), proc.stdout
    out = tmp_path / "out" / "bridge"
    assert sorted(p.name for p in out.iterdir()) == ["m1.plan", "plan.json", "scene.npz"]


def test_api__help_shows_the_plan_call() -> None:
    proc = subprocess.run([sys.executable, "-c", "import missionplan; help(missionplan.plan)"], capture_output=True,
                          text=True, timeout=300, cwd="/")
    assert proc.returncode == 0, proc.stderr
    for needle in ("plan(site", "progress", "should_stop", "Returns", "Plan", "Raises", "PlannerError"):
        assert needle in proc.stdout, needle


def test_api__names_of_the_package() -> None:
    import missionplan

    for name in ("load_site", "plan", "check", "load_plan", "validate_mission_file", "Plan", "SiteConfig",
                 "PlannerError", "__version__"):
        assert name in dir(missionplan) and getattr(missionplan, name) is not None, name
    assert missionplan.report.write_all and missionplan.testing.assert_mission_safe


def test_api__the_example_test_file_passes_and_names_a_moved_waypoint(tmp_path: Path) -> None:
    """examples/test_my_missions.py: a user's own pytest file; its last test checks the failure message."""
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           str(EXAMPLES / "test_my_missions.py")], cwd=tmp_path, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "3 passed" in proc.stdout, proc.stdout[-2000:]


def test_api__errors_are_the_command_lines_as_exceptions(tmp_path: Path) -> None:
    import missionplan

    with pytest.raises(missionplan.ConfigError, match=r"grid\.safety_distance_m = 0.*floor"):
        missionplan.load_site(None, {"grid.safety_distance_m": 0})
    with pytest.raises(missionplan.PlanFileError, match=r"plan\.json does not exist"):
        missionplan.load_plan(tmp_path)
