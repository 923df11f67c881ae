"""A git revision's ``missionplan`` package, exported for a benchmark to run beside this tree's.

Used by ``bench_ga.py --baseline`` and ``bench_poses.py --baseline`` (imported as a sibling module:
the benchmarks run as scripts from this folder).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def export_revision(ref: str, out: Path) -> tuple[str, Path]:
    """``git archive`` the ``missionplan`` package of ``ref`` into ``out/baseline-<sha>`` (kept for reuse).

    Returns
    -------
    (str, Path)
        The revision's short SHA (12 digits) and the folder holding its ``missionplan``.
    """
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short=12", ref], check=True, capture_output=True,
                         text=True).stdout.strip()
    tree = out / f"baseline-{sha}"
    if not (tree / "missionplan" / "__init__.py").exists():
        tree.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", sha, "missionplan"], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
    return sha, tree
