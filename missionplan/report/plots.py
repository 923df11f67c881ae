"""PNG plots of a planner output folder (matplotlib, Agg; no pyplot state).

Figures follow the paper's: convergence of the GA (Fig. 9), coverage along the
path (Fig. 11a), each viewpoint's own and exclusive coverage (Fig. 11b), the
face-visit heatmap of the structure (Fig. 19), and the spread of several runs
(the 10-seed benchmark). Each is 1600 x 1000 px at 100 dpi with fonts >= 11 pt,
written atomically (temporary file, then ``os.replace``).
"""

from __future__ import annotations

import functools
import logging
from pathlib import Path
from typing import Any, Callable, ParamSpec, Sequence, TypeVar

import matplotlib as mpl
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from numpy.typing import NDArray

from missionplan.io import write_atomic
from missionplan.errors import PlanFileError
from missionplan.report.scene import (
    OutputFolder,
    cumulative_coverage,
    history_arrays,
    load_output,
    path_distance_m,
    viewpoint_coverage,
)

__all__ = [
    "PLOT_FILES",
    "write_plots",
    "plot_convergence",
    "plot_cumulative_coverage",
    "plot_viewpoint_coverage",
    "plot_heatmap",
    "plot_runs",
]

log = logging.getLogger(__name__)
P = ParamSpec("P")
R = TypeVar("R")

#: the PNG files :func:`write_plots` writes, in the order the report shows them
PLOT_FILES = ("convergence.png", "cumulative_coverage.png", "viewpoint_coverage.png", "heatmap.png")

FIGSIZE_IN = (16.0, 10.0)
DPI = 100
NEVER_SEEN_COLOUR = "#ff00ff"  # magenta: outside every colormap used here
_RC = {"font.size": 14, "axes.titlesize": 17, "axes.labelsize": 15, "xtick.labelsize": 13,
       "ytick.labelsize": 13, "legend.fontsize": 13}


def _with_rc(func: Callable[P, R]) -> Callable[P, R]:
    """Run a plotting function under the report's font sizes (rcParams restored afterwards)."""

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with mpl.rc_context(_RC):
            return func(*args, **kwargs)

    return wrapper


def _figure(ncols: int = 1) -> tuple[Figure, Any]:
    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, ncols)
    return fig, axes


def _save(fig: Figure, out_path: Path) -> Path:
    """Write ``fig`` to ``out_path`` as PNG atomically."""
    out_path = Path(out_path)
    write_atomic(out_path, lambda fh: fig.savefig(fh, format="png", dpi=DPI), binary=True)
    log.info("wrote %s", out_path)
    return out_path


def _style(ax: Any) -> None:
    ax.grid(True, alpha=0.3)
    for item in (ax.xaxis.label, ax.yaxis.label):
        item.set_fontsize(_RC["axes.labelsize"])
    ax.tick_params(labelsize=_RC["xtick.labelsize"])
    ax.title.set_fontsize(_RC["axes.titlesize"])


def _no_data(ax: Any, message: str) -> None:
    ax.text(0.5, 0.5, message, ha="center", va="center", fontsize=16, transform=ax.transAxes,
            bbox={"boxstyle": "round", "facecolor": "#fff3cd", "edgecolor": "#c9a227"})


@_with_rc
def plot_convergence(folder: OutputFolder, out_path: Path) -> Path:
    """Best inspection path length and coverage per generation, on twin axes (Fig. 9).

    Parameters
    ----------
    folder : OutputFolder
        Read by :func:`missionplan.report.scene.load_output`.
    out_path : Path
        PNG to write.

    Returns
    -------
    Path
        ``out_path``.
    """
    hist = folder.history()
    fig, ax = _figure()
    gen = hist["generation"]
    method = str(folder.plan.get("method", "?"))
    ax.set_title(f"Optimiser convergence ({method}), {folder.site_name}")
    ax.set_xlabel("generation")
    ax.set_ylabel("best inspection path length (m)", color="tab:blue")
    if gen.size == 0:
        _no_data(ax, f"no optimiser history in plan.json (method {method!r})")
        _style(ax)
        return _save(fig, out_path)
    ax.plot(gen, hist["best_length_m"], color="tab:blue", lw=2.2, label="best path length (m)")
    ax.tick_params(axis="y", colors="tab:blue")
    ax2 = ax.twinx()
    ax2.plot(gen, 100.0 * hist["best_coverage"], color="tab:red", lw=2.0, label="coverage of best (%)")
    target = (folder.plan.get("coverage") or {}).get("target_absolute")
    if isinstance(target, (int, float)):
        ax2.axhline(100.0 * target, color="tab:red", ls="--", lw=1.2,
                    label=f"coverage target {100 * target:.1f} %")
    ax2.set_ylabel("coverage of the best path (% of target area)", color="tab:red",
                   fontsize=_RC["axes.labelsize"])
    ax2.tick_params(axis="y", colors="tab:red", labelsize=_RC["ytick.labelsize"])
    lines = ax.get_lines() + ax2.get_lines()
    ax.legend(lines, [ln.get_label() for ln in lines], loc="center right")
    _style(ax)
    return _save(fig, out_path)


@_with_rc
def plot_cumulative_coverage(folder: OutputFolder, out_path: Path) -> Path:
    """Coverage reached by the poses so far against distance along the inspection path (Fig. 11a)."""
    dist, cov = cumulative_coverage(folder)
    fig, ax = _figure()
    ax.set_title(f"Coverage along the inspection path, {folder.site_name}")
    ax.set_xlabel("distance flown along the inspection path (m)")
    ax.set_ylabel("covered share of the target area (%)")
    if folder.n_poses == 0:
        _no_data(ax, "the plan has no camera poses")
    else:
        ax.step(dist, 100.0 * cov, where="post", color="tab:green", lw=2.4,
                label="covered by the poses taken so far (Eq. 2 on poses)")
        cov_tab = folder.plan.get("coverage") or {}
        for key, colour, label in (("target_absolute", "tab:red", "target"),
                                   ("achieved", "tab:blue", "achieved by the path (Eq. 2)"),
                                   ("achievable", "tab:gray", "achievable")):
            v = cov_tab.get(key)
            if isinstance(v, (int, float)):
                ax.axhline(100.0 * v, color=colour, ls="--", lw=1.3, label=f"{label}: {100 * v:.1f} %")
        length = path_distance_m(folder.path_m)
        if length.size:
            ax.axvline(length[-1], color="k", ls=":", lw=1.2, label=f"path length {length[-1]:.1f} m")
        ax.set_ylim(0, 105)
        ax.legend(loc="lower right")
    _style(ax)
    return _save(fig, out_path)


@_with_rc
def plot_viewpoint_coverage(folder: OutputFolder, out_path: Path) -> Path:
    """Each photographing viewpoint's own and exclusive coverage (Fig. 11b)."""
    vps, own, exclusive = viewpoint_coverage(folder)
    fig, ax = _figure()
    ax.set_title(f"Coverage of each viewpoint ({len(vps)} viewpoints with poses), {folder.site_name}")
    ax.set_xlabel("viewpoint, in order along the path")
    ax.set_ylabel("share of the total target area (%)")
    if len(vps) == 0:
        _no_data(ax, "the plan has no camera poses")
    else:
        x = np.arange(1, len(vps) + 1)
        width = 0.85
        ax.bar(x, 100.0 * own, width=width, color="#9ecae1", label="seen by its poses")
        ax.bar(x, 100.0 * exclusive, width=width, color="#08519c",
               label="seen by its poses only (exclusive)")
        ax.set_xlim(0.3, len(vps) + 0.7)
        ax.legend(loc="upper right")
    _style(ax)
    return _save(fig, out_path)


def _painter(ax: Any, tri2d: NDArray[np.float64], depth: NDArray[np.float64],
             values: NDArray[np.float64], cmap: Any, norm: Normalize) -> Any:
    """Draw triangles far-to-near (``depth`` larger = farther) so near faces hide far ones.

    ``tri2d`` is (k, 3, 2) float64 projected triangles, metres; ``depth`` and ``values`` (k,).
    """
    if len(tri2d) == 0:
        tri2d = np.zeros((1, 3, 2))
        depth = np.zeros(1)
        values = np.zeros(1)
    order = np.argsort(-depth, kind="stable")
    pc = PolyCollection(tri2d[order], array=values[order], cmap=cmap, norm=norm,
                        edgecolors="face", linewidths=0.15)
    ax.add_collection(pc)
    lo = tri2d.reshape(-1, 2).min(axis=0)
    hi = tri2d.reshape(-1, 2).max(axis=0)
    pad = 0.03 * (hi - lo).max()
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    return pc


@_with_rc
def plot_heatmap(folder: OutputFolder, out_path: Path) -> Path:
    """Face-visit heatmap of the structure seen from two sides (Fig. 19).

    Left: elevation seen from -y (x right, z up). Right: the structure seen from
    below (x right, y drawn downwards, as a person under it looking up sees it).
    Faces are coloured by ``view_count`` (distinct path points that see them);
    faces no path point sees are magenta.
    """
    tri = folder.target_vertices_m[folder.target_faces]  # (f, 3, 3)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1), 1e-300)[:, None]
    counts = folder.view_count.astype(np.float64)
    vmax = max(2.0, float(counts.max()))
    cmap = mpl.colormaps["viridis"].with_extremes(under=NEVER_SEEN_COLOUR)
    norm = Normalize(vmin=0.5, vmax=vmax)
    ext = np.ptp(folder.target_vertices_m, axis=0)
    stacked = ext[0] > 1.5 * max(ext[1], ext[2])  # long structure: one view above the other
    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(2, 1) if stacked else fig.subplots(1, 2)
    # faces seen edge-on (|normal . view| small) are slivers in a projection: leave them out
    side = np.abs(normal[:, 1]) > 0.05
    _painter(ax1, tri[side][:, :, [0, 2]], tri[side][:, :, 1].mean(axis=1), counts[side], cmap, norm)
    ax1.set_title(f"Elevation seen from -y, {folder.site_name}")
    ax1.set_xlabel("x (m)")
    ax1.set_ylabel("z (m)")
    below = np.abs(normal[:, 2]) > 0.05
    pc = _painter(ax2, tri[below][:, :, [0, 1]], tri[below][:, :, 2].mean(axis=1), counts[below], cmap, norm)
    ax2.invert_yaxis()
    ax2.set_title(f"Seen from below (looking up), {folder.site_name}")
    ax2.set_xlabel("x (m)")
    ax2.set_ylabel("y (m), mirrored as seen from below")
    for ax in (ax1, ax2):
        _style(ax)
    cb = fig.colorbar(pc, ax=[ax1, ax2], location="right" if stacked else "bottom", shrink=0.8,
                      extend="min", pad=0.02)
    cb.set_label("distinct path points that see the face (view count)", fontsize=_RC["axes.labelsize"])
    cb.ax.tick_params(labelsize=_RC["xtick.labelsize"])
    n_never = int((counts == 0).sum())
    ax1.legend(handles=[Patch(color=NEVER_SEEN_COLOUR, label=f"seen from no path point ({n_never} faces)")],
               loc="upper right")
    return _save(fig, out_path)


@_with_rc
def plot_runs(histories: Sequence[dict[str, Any]], out_path: Path, site_name: str) -> Path:
    """Mean and spread of the best path length per generation over several runs (e.g. 10 seeds).

    Parameters
    ----------
    histories : sequence of dict
        ``plan.json`` ``history`` tables, one per run. Runs of different lengths
        are cut to the shortest (logged).
    out_path : Path
        PNG to write.
    site_name : str
        Shown in the title.

    Returns
    -------
    Path
        ``out_path``.

    Raises
    ------
    PlanFileError
        When ``histories`` is empty or a history has no generations.
    """
    if len(histories) == 0:
        raise PlanFileError("plot_runs needs at least one history (plan.json 'history' tables)")
    cols = [history_arrays(h) for h in histories]
    n_gen = [len(c["generation"]) for c in cols]
    if min(n_gen) == 0:
        raise PlanFileError(f"plot_runs: run {n_gen.index(0)} has an empty history")
    g = min(n_gen)
    if len(set(n_gen)) > 1:
        log.warning("plot_runs: runs have %s generations; cutting all to %d", sorted(set(n_gen)), g)
    lengths = np.stack([c["best_length_m"][:g] for c in cols])  # (runs, g)
    gen = cols[0]["generation"][:g]
    mean = np.nanmean(lengths, axis=0)
    std = np.nanstd(lengths, axis=0)
    fig, ax = _figure()
    ax.set_title(f"Best inspection path length over {len(cols)} runs, {site_name}")
    ax.set_xlabel("generation")
    ax.set_ylabel("best inspection path length (m)")
    ax.fill_between(gen, np.nanmin(lengths, axis=0), np.nanmax(lengths, axis=0), color="tab:blue",
                    alpha=0.12, lw=0, label="min to max")
    ax.fill_between(gen, mean - std, mean + std, color="tab:blue", alpha=0.3, lw=0, label="mean ± 1 std")
    for row in lengths:
        ax.plot(gen, row, color="tab:blue", lw=0.6, alpha=0.35)
    ax.plot(gen, mean, color="navy", lw=2.4,
            label=f"mean (final {mean[-1]:.1f} m, std {std[-1]:.1f} m)")
    ax.legend(loc="upper right")
    _style(ax)
    return _save(fig, out_path)


def write_plots(out_dir: Path) -> list[Path]:
    """Write :data:`PLOT_FILES` into a planner output folder.

    Parameters
    ----------
    out_dir : Path
        Folder holding ``plan.json`` and ``scene.npz``.

    Returns
    -------
    list of Path
        The PNG files written, in :data:`PLOT_FILES` order.

    Raises
    ------
    PlanFileError
        When the folder does not follow docs/outputs.md.
    """
    out_dir = Path(out_dir)
    folder = load_output(out_dir)
    return [
        plot_convergence(folder, out_dir / PLOT_FILES[0]),
        plot_cumulative_coverage(folder, out_dir / PLOT_FILES[1]),
        plot_viewpoint_coverage(folder, out_dir / PLOT_FILES[2]),
        plot_heatmap(folder, out_dir / PLOT_FILES[3]),
    ]
