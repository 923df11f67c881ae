"""Pictures of a planner output folder: report.html (interactive 3-D) and PNG plots.

Reads only the output folder contract (docs/outputs.md: plan.json + scene.npz),
so it works on any finished or interrupted run without the site file.

>>> from missionplan.report import write_plots, write_report  # doctest: +SKIP
>>> write_plots(out_dir); write_report(out_dir)                # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path

from .html import REPORT_FILE, build_figure, cluster_decimate, write_report
from .plots import PLOT_FILES, plot_runs, write_plots
from .scene import OutputFolder, load_output

__all__ = [
    "write_report",
    "write_plots",
    "write_all",
    "plot_runs",
    "load_output",
    "OutputFolder",
    "build_figure",
    "cluster_decimate",
    "PLOT_FILES",
    "REPORT_FILE",
]


def write_all(out_dir: Path, *, title: str | None = None, max_display_faces: int = 150_000) -> list[Path]:
    """Write the PNG plots and then report.html into ``out_dir``; returns every file written."""
    pngs = write_plots(Path(out_dir))
    return [*pngs, write_report(Path(out_dir), title=title, max_display_faces=max_display_faces)]
