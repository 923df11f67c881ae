"""What the sweep modules pull in: registering the subcommand and starting a pool worker load no
numba (a worker sets its numba thread count first) and nothing of geo, exporters or Dask."""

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
    return {m.split(".")[0] for m in json.loads(out.stdout.strip().splitlines()[-1])}


@pytest.mark.parametrize("stmt", [
    "import missionplan.sweep.command",
    "import missionplan.sweep.executors",
    "import missionplan.cli; missionplan.cli._build_parser()",
])
def test_sweep_imports__light_until_run(stmt: str) -> None:
    pulled = _modules_after(stmt) & {"numba", "trimesh", "distributed", "dask", "matplotlib", "pyproj",
                                     "pymavlink", "mavsdk"}
    assert not pulled, f"`{stmt}` imports {sorted(pulled)}"
