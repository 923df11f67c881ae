"""Pictures of a planner output folder: report.html (interactive 3-D) and PNG plots.

Reads only the output folder contract (docs/outputs.md: plan.json + scene.npz),
so it works on any finished or interrupted run without the site file.

>>> from missionplan.report import write_plots, write_report  # doctest: +SKIP
>>> write_plots(out_dir); write_report(out_dir)                # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path

from missionplan.report.html import REPORT_FILE, build_figure, cluster_decimate, write_report
from missionplan.report.plots import PLOT_FILES, plot_runs, write_plots
from missionplan.report.scene import OutputFolder, load_output

__all__ = [
    "write_report",
    "write_plots",
    "write_all",
    "redraw",
    "estimated_bytes",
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


def estimated_bytes() -> int:
    """About how many bytes :func:`write_all` needs at least: the plotly.js bundle report.html embeds, and the PNGs.

    A low estimate (the model's faces and the path come on top), for refusing a full disk before any work.
    """
    import importlib.util

    bundle = 5_000_000
    try:
        spec = importlib.util.find_spec("plotly")
        if spec is not None and spec.origin:
            bundle = (Path(spec.origin).parent / "package_data" / "plotly.min.js").stat().st_size
    except (OSError, ImportError, ValueError):
        pass
    return int(bundle) + 500_000


def redraw(out_dir: Path | str) -> list[Path]:
    """Re-draw report.html and the PNG plots of a saved plan; the rest of the folder is carried over untouched
    (the folder is rebuilt beside itself and swapped in whole)."""
    from missionplan.io import staged_folder
    from missionplan.planning.outputs import load_plan

    out = Path(out_dir)
    load_plan(out)
    redrawn = {REPORT_FILE, *PLOT_FILES}
    with staged_folder(out, keep=lambda name: name not in redrawn) as stage:
        return [out / p.name for p in write_all(stage)]
