"""PNG figures of a sweep in the style of the paper's Figs. 9-16 (matplotlib, Agg; no pyplot state).

* ``convergence.png`` (Fig. 9): best path length against generation, one panel
  per varied parameter, one curve per level (the mean over the runs that met
  the target, drawn from the generation by which all of them had; the band is
  their min-max), a dot at the mean generation to plateau.
* ``length_<parameter>.png`` (Figs. 10-15): the spread of the final path
  lengths per level of one parameter (box plot with every run as a dot; runs
  that missed the target as red crosses, outside the box).
* ``poses_fov.png`` (Fig. 16): camera poses per run against the field of view.

Each is 1600 x 1000 px at 100 dpi, written atomically.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from missionplan.io import write_atomic
from missionplan.sweep.design import PARAMETERS, Setting, SweepDesign, format_value
from missionplan.sweep.results import parameter_groups

__all__ = ["write_figures", "plot_convergence", "plot_spread", "FIGURE_TITLES"]

log = logging.getLogger(__name__)

FIGSIZE_IN = (16.0, 10.0)
DPI = 100
_RC = {"font.size": 13, "axes.titlesize": 15, "axes.labelsize": 14, "xtick.labelsize": 12,
       "ytick.labelsize": 12, "legend.fontsize": 11}

#: Titles of the figures by file name stem (the page uses them as captions).
FIGURE_TITLES = {
    "convergence": "Convergence: best path length per generation (cf. the paper's Fig. 9)",
    "poses_fov": "Camera poses against the field of view (cf. the paper's Fig. 16)",
}

Rows = Mapping[str, Sequence[Mapping[str, Any]]]


def _figure(nrows: int = 1, ncols: int = 1) -> tuple[Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, squeeze=False)


def _save(fig: Any, path: Path) -> Path:
    return write_atomic(path, lambda fh: fig.savefig(fh, format="png", dpi=DPI), binary=True)


def _level_label(value: Any, ss: Sequence[Setting]) -> str:
    text = format_value(value)
    return f"{text} (baseline)" if any(s.is_baseline for s in ss) else text


def _feasible_curves(rows: Sequence[Mapping[str, Any]]) -> tuple[np.ndarray, np.ndarray, int] | None:
    """(runs, generations) best lengths of the successful runs, and the first generation all are feasible."""
    ok = [r for r in rows if r["success"]]
    if not ok:
        return None
    n = min(len(r["history"]["best_length_m"]) for r in ok)
    length = np.array([[np.nan if v is None else v for v in r["history"]["best_length_m"][:n]] for r in ok], float)
    cov = np.array([[np.nan if v is None else v for v in r["history"]["best_coverage"][:n]] for r in ok], float)
    target = np.array([r["coverage_target"] for r in ok], float)[:, None]
    feasible = cov >= target
    first = int(max(np.flatnonzero(f)[0] if f.any() else n - 1 for f in feasible))
    return length, feasible, first


def plot_convergence(design: SweepDesign, settings: Sequence[Setting], rows: Rows, out_path: Path) -> Path:
    """Fig. 9 analogue (module notes)."""
    import matplotlib as mpl

    groups = parameter_groups(design, settings)
    n = len(groups)
    ncols = min(3, n) if n > 1 else 1
    nrows = math.ceil(n / ncols)
    with mpl.rc_context(_RC):
        fig, axes = _figure(nrows, ncols)
        for ax in axes.ravel()[n:]:
            ax.set_visible(False)
        cmap = mpl.colormaps["viridis"]
        for ax, (name, levels) in zip(axes.ravel(), groups.items()):
            drawn = 0
            for i, (value, ss) in enumerate(levels):
                rs = [r for s in ss for r in rows.get(s.label, ())]
                cur = _feasible_curves(rs)
                if cur is None:
                    continue
                length, _, first = cur
                g = np.arange(length.shape[1])
                colour = cmap(i / max(1, len(levels) - 1) * 0.9)
                mean = length.mean(axis=0)
                ax.plot(g[first:], mean[first:], color=colour, lw=2, label=_level_label(value, ss))
                ax.fill_between(g[first:], length.min(axis=0)[first:], length.max(axis=0)[first:],
                                color=colour, alpha=0.15, lw=0)
                plateaus = [r["generations_to_plateau"] for r in rs if r["success"]]
                if plateaus:
                    gp = int(round(float(np.mean(plateaus))))
                    if first <= gp < mean.size:
                        ax.plot([gp], [mean[gp]], "o", color=colour, ms=7, mec="black")
                drawn += 1
            title = PARAMETERS[name].label
            if PARAMETERS[name].table == "camera":
                title += "\n(changes only the poses: the curves coincide)"
            ax.set_title(title)
            ax.set_xlabel("generation")
            ax.set_ylabel("best path length (m)")
            ax.grid(True, alpha=0.3)
            if drawn:
                ax.legend(loc="upper right")
            else:
                ax.text(0.5, 0.5, "no run met its target", ha="center", va="center", transform=ax.transAxes)
        fig.suptitle(f"{design.name}: best path length per generation (mean of the runs that met the target, "
                     f"min-max band; dot = mean generation to plateau)")
        return _save(fig, out_path)


def plot_spread(design: SweepDesign, name: str, levels: Sequence[tuple[Any, Sequence[Setting]]], rows: Rows,
                out_path: Path, *, metric: str = "length_m", ylabel: str = "final path length (m)",
                title: str | None = None) -> Path:
    """Spread of one metric per level of parameter ``name`` (Figs. 10-16 analogues, module notes)."""
    import matplotlib as mpl

    with mpl.rc_context(_RC):
        fig, axes = _figure()
        ax = axes[0, 0]
        data, ticks = [], []
        labelled_bad = False
        for i, (value, ss) in enumerate(levels):
            rs = [r for s in ss for r in rows.get(s.label, ())]
            ok = [float(r[metric]) for r in rs if r["success"]]
            bad = [float(r[metric]) for r in rs if not r["success"]]
            data.append(ok)
            ticks.append(f"{_level_label(value, ss)}\n{len(ok)}/{len(rs)} met target")
            if ok:
                jitter = np.linspace(-0.12, 0.12, len(ok)) if len(ok) > 1 else np.zeros(1)
                ax.plot(i + 1 + jitter, ok, "o", color="tab:blue", alpha=0.7, ms=6)
            if bad:
                ax.plot(np.full(len(bad), i + 1.25), bad, "x", color="tab:red", ms=8, mew=2,
                        label=None if labelled_bad else "missed the target")
                labelled_bad = True
        positions = [i + 1 for i, d in enumerate(data) if d]
        if positions:
            ax.boxplot([d for d in data if d], positions=positions, widths=0.5, showfliers=False,
                       medianprops={"color": "black", "lw": 2})
        ax.set_xticks(range(1, len(ticks) + 1), ticks)
        ax.set_xlim(0.4, len(ticks) + 0.6)
        ax.set_xlabel(PARAMETERS[name].label)
        ax.set_ylabel(ylabel)
        ax.grid(True, axis="y", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right")
        ax.set_title(title or f"{design.name}: {ylabel} per level of {name}")
        return _save(fig, out_path)


def write_figures(out_dir: Path, design: SweepDesign, settings: Sequence[Setting], rows: Rows) -> list[Path]:
    """Write every figure of the sweep into ``out_dir``; returns their paths in display order."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = [plot_convergence(design, settings, rows, out_dir / "convergence.png")]
    groups = parameter_groups(design, settings)
    for name, levels in groups.items():
        written.append(plot_spread(design, name, levels, rows, out_dir / f"length_{name}.png"))
    if "fov" in groups:
        written.append(plot_spread(design, "fov", groups["fov"], rows, out_dir / "poses_fov.png", metric="n_poses",
                                   ylabel="camera poses per run", title=f"{design.name}: camera poses against FOV"))
    log.info("wrote %d figures into %s", len(written), out_dir)
    return written


def figure_title(stem: str) -> str:
    """Caption of a figure by its file name stem."""
    if stem in FIGURE_TITLES:
        return FIGURE_TITLES[stem]
    if stem.startswith("length_"):
        name = stem[len("length_"):]
        label = PARAMETERS[name].label if name in PARAMETERS else name
        return f"Final path lengths per level of {label} (cf. the paper's Figs. 10-15)"
    return stem
