"""plan.json on disk: strict JSON values in, the checked dict out.

The schema is docs/outputs.md; :class:`missionplan.planning.result.Plan` is its
typed form. ``format_version`` changes whenever the schema does, and
:func:`read_plan_dict` refuses files from another version.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from missionplan._version import __version__
from missionplan.errors import PlanFileError

__all__ = ["FORMAT", "FORMAT_VERSION", "clean_for_json", "polyline_length_m", "read_plan_dict"]

FORMAT = "missionplan.plan"
FORMAT_VERSION = 2


def polyline_length_m(points_m: np.ndarray) -> float:
    """Sum of Euclidean steps of a (k, 3) polyline, metres (0 for k < 2)."""
    p = np.asarray(points_m, dtype=np.float64)
    if len(p) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def clean_for_json(x: Any) -> Any:
    """JSON-ready values: arrays to lists, numpy scalars to Python, non-finite floats to null."""
    if isinstance(x, dict):
        return {str(k): clean_for_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean_for_json(v) for v in x]
    if isinstance(x, np.ndarray):
        return clean_for_json(x.tolist())
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, Path):
        return str(x)
    return x


def read_plan_dict(path: Path | str) -> dict[str, Any]:
    """Read and check a plan.json (a folder holding one is accepted too).

    Raises
    ------
    PlanFileError
        Missing or unreadable file, not JSON, another format or format version,
        or missing required parts.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "plan.json"
    if not p.exists():
        raise PlanFileError(f"{p} does not exist; run `missionplan plan SITE.toml --out DIR` first")
    try:
        data = json.loads(p.read_text(encoding="utf-8-sig"))    # a byte-order mark (an editor's) skipped
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PlanFileError(f"{p} is not a readable plan.json: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise PlanFileError(f"{p} is not a missionplan plan.json (no \"format\": \"{FORMAT}\")")
    if data.get("format_version") != FORMAT_VERSION:
        raise PlanFileError(
            f"{p} has format_version {data.get('format_version')!r}, this missionplan {__version__} reads "
            f"version {FORMAT_VERSION}; re-run `missionplan plan` with this version"
        )
    for key in ("path", "poses", "sorties", "takeoff", "anchor", "settings"):
        if key not in data:
            raise PlanFileError(f"{p} lacks the required part \"{key}\"; it may have been edited by hand")
    return data
