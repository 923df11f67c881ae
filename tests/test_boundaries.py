"""Package boundaries (STYLE.md): each package pulls in only what it may.

Each import runs in a fresh interpreter from a neutral working directory, so
the installed package is what is imported, not the checkout.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile

import pytest


def _modules_after(stmt: str) -> set[str]:
    code = f"import sys, json\n{stmt}\nprint(json.dumps(sorted(sys.modules)))"
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run([sys.executable, "-c", code], cwd=tmp, capture_output=True, text=True, check=True)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def _top(mods: set[str]) -> set[str]:
    return {m.split(".")[0] for m in mods}


@pytest.mark.parametrize(
    "stmt, forbidden",
    [
        ("import missionplan", {"trimesh", "numba", "geo", "exporters", "pyproj", "pymavlink", "mavsdk"}),
        ("import geo", {"missionplan", "exporters", "trimesh", "numba", "pymavlink", "mavsdk"}),
        ("import exporters", {"missionplan", "trimesh", "numba", "mavsdk"}),
        ("import missionplan.grid, missionplan.visibility, missionplan.poses",
         {"geo", "exporters", "pyproj", "pymavlink", "mavsdk"}),
        ("import missionplan.ga.engine", {"geo", "exporters", "pyproj", "pymavlink", "mavsdk", "trimesh"}),
        ("import missionplan.solver.engine", {"geo", "exporters", "pyproj", "pymavlink", "mavsdk", "trimesh"}),
    ],
)
def test_imports__respect_package_boundaries(stmt: str, forbidden: set[str]) -> None:
    pulled = _top(_modules_after(stmt)) & forbidden
    assert not pulled, f"`{stmt}` imports {sorted(pulled)}"


def test_imports__installed_package_is_used() -> None:
    mods = _modules_after("import missionplan, geo, exporters; print(missionplan.__file__)")
    assert "missionplan" in mods and "geo" in mods and "exporters" in mods
