"""The study's figures as PNG files (the paper's Figs. 3-7 and the D-K iterations).

Every function takes plain arrays, draws on a private ``matplotlib.figure.Figure``
rendered by the Agg canvas (no pyplot, no global backend switch, safe in a headless
process), laid out with fixed margins (:data:`SINGLE_COLUMN_MARGINS`), and returns the
path it wrote.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

_DPI = 110


#: Fixed margins (inches: left, right, bottom, top, between rows) of the study's one-column
#: figures: they leave room for a 6-character tick label and an axis label on the left,
#: the x label below and, between rows, an x label and a title.  Constrained layout finds such
#: margins by drawing every figure once more, about half of its cost.
SINGLE_COLUMN_MARGINS = (1.0, 0.2, 0.55, 0.4, 0.85)


def new_figure(rows: int = 1, cols: int = 1, *, height: float = 3.6, width: float = 7.0, margins=None,
               suptitle: bool = False):
    """A ``rows`` x ``cols`` figure (``height`` inches per row).  ``margins`` (inches, as
    :data:`SINGLE_COLUMN_MARGINS`) fixes the subplot positions; None: constrained layout.
    ``suptitle``: leave 0.3 in more above for a figure title."""
    figure = Figure(figsize=(width, height * rows), dpi=_DPI, layout=None if margins else "constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(rows, cols, squeeze=False)
    if margins:
        left, right, bottom, top, between = margins
        total = height * rows
        top += 0.3 if suptitle else 0.0
        panel = (total - bottom - top - between * (rows - 1)) / rows
        figure.subplots_adjust(left=left / width, right=1.0 - right / width, bottom=bottom / total,
                               top=1.0 - top / total, hspace=between / panel)
    return figure, axes


def save_figure(figure: Figure, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, format="png")
    return path


def plot_weights(w, magnitudes: dict[str, tuple[np.ndarray, str]], path) -> Path:
    """Fig. 3: weight magnitudes vs frequency; ``magnitudes[label] = (|W(jw)|, linestyle)``."""
    figure, axes = new_figure(margins=SINGLE_COLUMN_MARGINS)
    ax = axes[0, 0]
    for label, (magnitude, style) in magnitudes.items():
        ax.loglog(w, magnitude, style, label=label)
    ax.set_xlabel("frequency (rad/s)")
    ax.set_ylabel("magnitude")
    ax.set_title("Fig. 3: robust (dashed) and tracking performance (solid) weights")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return save_figure(figure, path)


def plot_mu_panels(panels: list[tuple[str, np.ndarray, dict[str, tuple[np.ndarray, np.ndarray]]]], path) -> Path:
    """Fig. 4: one panel per controller; ``curves[label] = (upper, lower)`` vs ``w`` (lower may be None)."""
    figure, axes = new_figure(len(panels), 1, height=3.2, margins=SINGLE_COLUMN_MARGINS)
    for ax, (title, w, curves) in zip(axes[:, 0], panels):
        for label, (upper, lower) in curves.items():
            (line,) = ax.semilogx(w, upper, label=f"{label} (upper)")
            if lower is not None:
                ax.semilogx(w, lower, ":", color=line.get_color(), label=f"{label} (lower)")
        ax.axhline(1.0, color="k", linewidth=0.8)
        ax.set_title(title)
        ax.set_xlabel("frequency (rad/s)")
        ax.set_ylabel("mu / max singular value")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize="small", ncol=3)
    return save_figure(figure, path)


def plot_dk_iterations(curves: list[tuple[str, np.ndarray, np.ndarray]], path) -> Path:
    """Robust-performance mu upper bound vs frequency, one curve ``(label, w, mu)`` per D-K iteration."""
    figure, axes = new_figure(margins=SINGLE_COLUMN_MARGINS)
    ax = axes[0, 0]
    for label, w, mu in curves:
        ax.semilogx(w, mu, label=label)
    ax.axhline(1.0, color="k", linewidth=0.8)
    ax.set_xlabel("frequency (rad/s)")
    ax.set_ylabel("RP mu upper bound")
    ax.set_title("D-K iteration: mu versus frequency")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    return save_figure(figure, path)


def plot_time_histories(t, panels: list[tuple[str, str, list[tuple[np.ndarray, str, str]]]], path, *,
                        title: str) -> Path:
    """Stacked time plots; each panel ``(ylabel, panel_title, [(y, style, label), ...])``.

    ``style`` is a matplotlib format string ("k--") or a dict of line properties
    (e.g. ``{"color": "0.75", "linewidth": 0.5}`` for a faint background trace).
    """
    figure, axes = new_figure(len(panels), 1, height=2.6, margins=SINGLE_COLUMN_MARGINS, suptitle=True)
    for ax, (ylabel, panel_title, traces) in zip(axes[:, 0], panels):
        for y, style, label in traces:
            if isinstance(style, dict):
                ax.plot(t, y, label=label, **{"linewidth": 1.0, **style})
            else:
                ax.plot(t, y, style, label=label, linewidth=1.0)
        ax.set_ylabel(ylabel)
        if panel_title:
            ax.set_title(panel_title, fontsize="medium")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small", loc="best")
    axes[-1, 0].set_xlabel("time (s)")
    figure.suptitle(title)
    return save_figure(figure, path)
