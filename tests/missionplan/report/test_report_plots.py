"""PNG plots: exist, are valid PNGs, readable size, not blank."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from _report_helpers import edit_plan
from missionplan.errors import PlanFileError
from missionplan.report.plots import PLOT_FILES, plot_runs, write_plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def pack_rgb(rgb: np.ndarray) -> np.ndarray:
    """(h, w, 3) float RGB in [0, 1] -> (h*w,) uint32 colour codes."""
    q = (rgb.reshape(-1, 3) * 255).astype(np.uint32)
    return (q[:, 0] << 16) | (q[:, 1] << 8) | q[:, 2]


def check_png(path: Path, *, min_colours: int = 20) -> np.ndarray:
    """Assert ``path`` is a valid, non-blank 1600 x 1000 PNG; returns its RGB pixels in [0, 1]."""
    assert path.is_file(), path
    assert path.read_bytes()[:8] == PNG_MAGIC, f"{path} is not a PNG"
    img = mpimg.imread(path)
    assert img.shape[:2] == (1000, 1600), img.shape
    rgb = img[:, :, :3]
    assert rgb.std() > 0.05, f"{path} looks blank (pixel std {rgb.std():.3f})"
    colours = np.unique(pack_rgb(rgb))
    assert len(colours) >= min_colours, f"{path} has only {len(colours)} colours"
    return rgb


@pytest.mark.parametrize("name", PLOT_FILES)
def test_write_plots__png_valid_and_not_blank(small_report: Path, name: str) -> None:
    check_png(small_report / name)


def test_write_plots__returns_files_and_leaves_no_temp(small_output: Path) -> None:
    paths = write_plots(small_output)
    assert [p.name for p in paths] == list(PLOT_FILES)
    assert not list(small_output.glob(".*tmp"))


def test_heatmap__never_seen_faces_in_magenta(small_report: Path) -> None:
    rgb = check_png(small_report / "heatmap.png")
    magenta = (rgb[:, :, 0] > 0.9) & (rgb[:, :, 1] < 0.15) & (rgb[:, :, 2] > 0.9)
    assert magenta.sum() > 2000  # the fixture has faces seen from no path point
    # and the viridis colours of seen faces (green channel high, not grey)
    green = (rgb[:, :, 1] > 0.55) & (rgb[:, :, 0] < 0.5) & (rgb[:, :, 2] < 0.6)
    assert green.sum() > 2000


def test_convergence__no_history_still_draws(small_output: Path) -> None:
    edit_plan(small_output, history={"generation": [], "best_length_m": [], "best_coverage": [],
                                     "best_fitness": []}, method="cover_tour")
    paths = write_plots(small_output)
    check_png(paths[0], min_colours=5)


def test_plot_runs__ten_seeds(small_output_src: Path, tmp_path: Path) -> None:
    h = json.loads((small_output_src / "plan.json").read_text())["history"]
    rng = np.random.default_rng(0)
    runs = []
    for _ in range(10):
        scale = 1.0 + 0.05 * rng.normal()
        runs.append({**h, "best_length_m": [x * scale for x in h["best_length_m"]]})
    runs[3] = {k: v[:400] for k, v in runs[3].items()}  # a shorter run is cut, not refused
    out = plot_runs(runs, tmp_path / "runs.png", "synthetic box-girder bridge")
    rgb = check_png(out)
    band = (np.abs(rgb[:, :, 2] - rgb[:, :, 0]) > 0.2)  # blue band and lines
    assert band.sum() > 5000


def test_plot_runs__empty(tmp_path: Path) -> None:
    with pytest.raises(PlanFileError, match="at least one history"):
        plot_runs([], tmp_path / "runs.png", "x")


def test_plot_runs__empty_history(tmp_path: Path) -> None:
    with pytest.raises(PlanFileError, match="run 0 has an empty history"):
        plot_runs([{"generation": [], "best_length_m": []}], tmp_path / "runs.png", "x")
