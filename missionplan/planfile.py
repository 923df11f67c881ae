"""plan.json: assemble the whole result (local frame and WGS84) and read it back.

Application layer: it georeferences through ``geo``. The schema is
docs/outputs.md; ``format_version`` changes whenever it does, and
:func:`read_plan` refuses files from another version.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .errors import PlanFileError

__all__ = ["FORMAT", "FORMAT_VERSION", "OptimiserOutcome", "polyline_length_m", "read_plan"]

FORMAT = "missionplan.plan"
FORMAT_VERSION = 2


@dataclass(frozen=True)
class OptimiserOutcome:
    """What any path optimiser hands to the plan file, whichever method ran."""

    method: str
    path: np.ndarray
    history: dict[str, list[float]]
    interrupted: bool = False
    extras: dict[str, Any] = field(default_factory=dict)


def polyline_length_m(points_m: np.ndarray) -> float:
    """Sum of Euclidean steps of a (k, 3) polyline, metres (0 for k < 2)."""
    p = np.asarray(points_m, dtype=np.float64)
    if len(p) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def _clean(x: Any) -> Any:
    """JSON-ready values: arrays to lists, non-finite floats refused loudly."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        if not math.isfinite(v):
            return None
        return v
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, Path):
        return str(x)
    return x


def clean_for_json(data: Any) -> Any:
    """Public alias of the JSON cleaner (NaN/inf become null, numpy types become Python)."""
    return _clean(data)


def read_plan(path: Path | str) -> dict[str, Any]:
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
        data = json.loads(p.read_text(encoding="utf-8"))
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
