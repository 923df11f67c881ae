"""The SITL flight checker (benchmarks/_sitl.py) as one importable module, shared by the SITL tests."""

from __future__ import annotations

import importlib.util
import sys
from typing import Any

from paths import ROOT


def load_sitl() -> Any:
    """``benchmarks/_sitl.py`` loaded once under a fixed name (dataclasses look their module up there)."""
    spec = importlib.util.spec_from_file_location("missionplan_bench_sitl", ROOT / "benchmarks" / "_sitl.py")
    assert spec is not None and spec.loader is not None
    mod = sys.modules.get(spec.name)
    if mod is None:
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
    return mod
