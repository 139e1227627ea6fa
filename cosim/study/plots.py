"""Paper-style figures: dPe2, dVdc and dw against time, one controller set solid, the next dashed.

The layout follows Figs. 13-17 of Taher et al. (2008): deviations in pu against time in s, the first set drawn
solid and the second dashed (the paper: solid mu-based, dashed classical), a legend naming the sets, the title
naming scenario and loading. Figures are built with matplotlib's object API on the Agg canvas (no pyplot, no
global backend switch, nothing left open), returned as :class:`~matplotlib.figure.Figure` so tests and callers
can inspect them, and saved as PNG by :func:`save`.

``runs`` arguments map a set label (``mu``, ``pi``, ``published`` or any ``--set`` label) to ``(time, signals)``:
time in s, signals keyed ``plant.dPe2`` / ``plant.dVdc`` / ``plant.dw`` (or the bare names), in pu. Dict order is
drawing order: the first run is solid.
"""
from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cosim.master.errors import CosimError
from cosim.study.metrics import get_signal
from cosim.master.outputs import atomic_file

PAPER_SIGNALS = ("dPe2", "dVdc", "dw")
"""Rows of Figs. 13-15: (a) power-flow deviation on line 2, (b) DC-voltage deviation, (c) speed deviation."""

Y_LABELS = {"dPe2": "ΔPe2 (pu)", "dVdc": "ΔVdc (pu)", "dw": "Δω (pu)"}
X_LABEL = "time (s)"

LINE_STYLES = ("-", "--", ":", "-.")
COLOURS = ("black", "tab:red", "tab:blue", "tab:green")

SET_NAMES = {
    "mu": "μ-based (redesigned)",
    "pi": "classical PI (GA-tuned)",
    "published": "published (printed Kpe2, Kvdc)",
}

DPI = 120

Runs = Mapping[str, tuple]


def display_name(label: str) -> str:
    """Legend text for a set label (unknown labels, e.g. mixed ``--set`` specs, are shown as they are)."""
    return SET_NAMES.get(label, label)


def _style(index: int) -> dict:
    return {"linestyle": LINE_STYLES[index % len(LINE_STYLES)], "color": COLOURS[index % len(COLOURS)]}


def _check(signals: Sequence[str]) -> None:
    unknown = [s for s in signals if s not in Y_LABELS]
    if unknown:
        raise CosimError(f"cannot plot {', '.join(unknown)}; signals: {', '.join(Y_LABELS)}")


def _draw(ax, runs: Runs, signal: str, window: tuple[float, float] | None = None) -> None:
    if not runs:
        raise CosimError("nothing to plot: no runs given")
    for index, (label, (time, signals)) in enumerate(runs.items()):
        y = get_signal(signals, signal)
        y = np.where(np.isfinite(y), y, np.nan)  # a diverged run is drawn up to where it left the numbers
        ax.plot(np.asarray(time, dtype=float), y, label=display_name(label), linewidth=1.2, **_style(index))
    ax.set_ylabel(Y_LABELS[signal])
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3), useMathText=True)
    ax.grid(True, linewidth=0.4, alpha=0.5)
    ax.margins(x=0)
    if window is not None:
        t_max = max(float(np.asarray(time, dtype=float)[-1]) for time, _ in runs.values())
        window = (window[0], min(window[1], t_max))  # a shorter run than the paper's window: up to its end
        ax.set_xlim(*window)
        _autoscale_y(ax, window)


def _autoscale_y(ax, window: tuple[float, float]) -> None:
    """Fit the y-axis to the data inside the time window (matplotlib scales to all data)."""
    lo, hi = np.inf, -np.inf
    for line in ax.get_lines():
        x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
        seg = y[(x >= window[0]) & (x <= window[1]) & np.isfinite(y)]
        if seg.size:
            lo, hi = min(lo, seg.min()), max(hi, seg.max())
    if np.isfinite(lo) and np.isfinite(hi):
        pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi), 1e-12) * 0.05
        ax.set_ylim(lo - pad, hi + pad)


def _new_figure(width: float, height: float, layout: str | None = "constrained") -> Figure:
    fig = Figure(figsize=(width, height), layout=layout)
    FigureCanvasAgg(fig)
    return fig


CASE_MARGINS_IN = {"left": 0.95, "right": 0.2, "top": 0.55, "bottom": 0.5, "gap": 0.3}
"""Fixed margins (inches) of :func:`case_figure`: its layout is always the same stack of axes, so it is placed
directly instead of by the constrained-layout engine, which measured every tick label twice (0.5 s of the run
command's 1.7 s)."""


def case_figure(runs: Runs, title: str, signals: Sequence[str] = PAPER_SIGNALS,
                window: tuple[float, float] | None = None) -> Figure:
    """One case: ``signals`` stacked top to bottom on a shared time axis, every run on each axis.

    ``window`` (s) limits the time axis, e.g. to the paper's plotted window; default: the whole record.
    """
    _check(signals)
    width, height = 7.0, 1.0 + 2.1 * len(signals)
    fig = _new_figure(width, height, layout=None)
    m = CASE_MARGINS_IN
    axes_height = (height - m["top"] - m["bottom"] - m["gap"] * (len(signals) - 1)) / len(signals)
    fig.subplots_adjust(left=m["left"] / width, right=1 - m["right"] / width, top=1 - m["top"] / height,
                        bottom=m["bottom"] / height, hspace=m["gap"] / axes_height)
    axes = np.atleast_1d(fig.subplots(len(signals), 1, sharex=True, squeeze=False)[:, 0])
    for ax, signal in zip(axes, signals):
        _draw(ax, runs, signal, window)
    axes[-1].set_xlabel(X_LABEL)
    axes[0].legend(loc="best", fontsize="small")
    fig.suptitle(title)
    return fig


def grid_figure(columns: Sequence[tuple[str, Runs]], title: str, signals: Sequence[str] = PAPER_SIGNALS,
                windows: Sequence[tuple[float, float] | None] | None = None) -> Figure:
    """Several cases side by side (e.g. the three loadings of Fig. 16): one column per case, one row per signal.

    ``columns`` is a sequence of ``(column title, runs)``; ``windows`` optionally one time window (s) per column.
    Every column is drawn with the same set styles, so the legend (on the first axis) holds for all.
    """
    _check(signals)
    if not columns:
        raise CosimError("nothing to plot: no columns given")
    fig = _new_figure(1.0 + 4.0 * len(columns), 1.0 + 2.0 * len(signals))
    grid = fig.subplots(len(signals), len(columns), sharex="col", squeeze=False)
    windows = list(windows) if windows is not None else [None] * len(columns)
    if len(windows) != len(columns):
        raise CosimError(f"{len(windows)} time windows for {len(columns)} columns")
    for j, (heading, runs) in enumerate(columns):
        for i, signal in enumerate(signals):
            _draw(grid[i, j], runs, signal, windows[j])
        grid[0, j].set_title(textwrap.fill(heading, 48), fontsize="medium")
        grid[-1, j].set_xlabel(X_LABEL)
    grid[0, 0].legend(loc="best", fontsize="small")
    fig.suptitle(title)
    return fig


def save(fig: Figure, path) -> Path:
    """Write ``fig`` as PNG to ``path`` (folders created) and return the path."""
    path = Path(path)
    with atomic_file(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
    return path


def paper_window(case) -> tuple[float, float] | None:
    """The paper's plotted time window for a case, in simulation time: (0, disturbance + window) (s)."""
    paper = getattr(case, "paper", None) or {}
    return (0.0, case.event_time + paper["window_s"]) if "window_s" in paper else None


def case_title(case) -> str:
    """Title for a :class:`cosim.study.scenarios.Case`: its paper figure and description."""
    figure = f"{case.figure}: " if getattr(case, "figure", "") else ""
    return f"{figure}{case.title}"


def plot_case(runs: Runs, path, case=None, title: str | None = None, signals: Sequence[str] = PAPER_SIGNALS,
              window: tuple[float, float] | None = None) -> Path:
    """Save :func:`case_figure` as PNG; the title defaults to the case's (see :func:`case_title`)."""
    if title is None:
        if case is None:
            raise CosimError("plot_case needs a case or a title")
        title = case_title(case)
    return save(case_figure(runs, title, signals, window), path)


def plot_grid(columns: Sequence[tuple[str, Runs]], path, title: str, signals: Sequence[str] = PAPER_SIGNALS,
              windows: Sequence[tuple[float, float] | None] | None = None) -> Path:
    """Save :func:`grid_figure` as PNG and return its path."""
    return save(grid_figure(columns, title, signals, windows), path)
