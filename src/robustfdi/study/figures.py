"""The study's figures as PNG files (the paper's Figs. 3-7 and the D-K iterations).

Every function takes plain arrays, draws on a private ``matplotlib.figure.Figure``
rendered by the Agg canvas (no pyplot, no global backend switch, safe in a headless
process), laid out with fixed margins (:data:`SINGLE_COLUMN_MARGINS`), and returns the
path it wrote.

Inside ``with BackgroundFigures(background):`` (see :func:`rendering`) the ``plot_*``
functions below hand their arrays to a :class:`robustfdi.study.background.Background`
worker, which builds, draws and writes the same PNG bytes while the caller goes on, and
:func:`save_figure` hands a figure built elsewhere to it pickled;
:meth:`BackgroundFigures.wait` returns once every file is written.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import importlib
import inspect
import pickle
import re
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import Formatter, LogFormatterSciNotation

from robustfdi.errors import BackgroundWorkerError

_DPI = 110

#: The active :class:`BackgroundFigures` (None: figures are drawn by the caller).
_RENDERER = contextvars.ContextVar("robustfdi_figure_renderer", default=None)


#: Fixed margins (inches: left, right, bottom, top, between rows) of the study's one-column
#: figures: they leave room for a 6-character tick label and an axis label on the left,
#: the x label below and, between rows, an x label and a title.  Constrained layout finds such
#: margins by drawing every figure once more, about half of its cost.
SINGLE_COLUMN_MARGINS = (1.0, 0.2, 0.55, 0.4, 0.85)


def new_figure(rows: int = 1, cols: int = 1, *, height: float = 3.6, width: float = 7.0, margins=None,
               suptitle: bool = False, column_gap: float = 0.0):
    """A ``rows`` x ``cols`` figure (``height`` inches per row).  ``margins`` (inches, as
    :data:`SINGLE_COLUMN_MARGINS`) fixes the subplot positions, with ``column_gap`` inches
    between columns; None: constrained layout.  ``suptitle``: leave 0.3 in more above for
    a figure title."""
    figure = Figure(figsize=(width, height * rows), dpi=_DPI, layout=None if margins else "constrained")
    FigureCanvasAgg(figure)
    # Titles at the axes' top (axes.titley 1, read when an Axes is made): matplotlib's automatic
    # placement, which would lift a title over decorations at the top (none here: tick labels
    # and x labels are below), measures every tick label of both axes at each draw.
    with matplotlib.rc_context({"axes.titley": 1.0}):
        axes = figure.subplots(rows, cols, squeeze=False)
    if margins:
        left, right, bottom, top, between = margins
        total = height * rows
        top += 0.3 if suptitle else 0.0
        panel_height = (total - bottom - top - between * (rows - 1)) / rows
        panel_width = (width - left - right - column_gap * (cols - 1)) / cols
        figure.subplots_adjust(left=left / width, right=1.0 - right / width, bottom=bottom / total,
                               top=1.0 - top / total, hspace=between / panel_height, wspace=column_gap / panel_width)
    return figure, axes


class _PlainPowersOfTen(Formatter):
    """A log axis's tick labels (``LogFormatterSciNotation``'s, which writes them as mathtext,
    ``$\\mathdefault{2\\times10^{-1}}$``) as plain text with Unicode superscripts, ``2×10⁻¹``:
    the same labels without a mathtext parse each (0.25 s for the first in a process, then
    about 6 ms a label); a label of another form is passed on as it is."""

    _POWER = re.compile(r"10\^\{(-?\d+)\}")
    _SUPERSCRIPTS = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")

    def __init__(self, mathtext: LogFormatterSciNotation):
        self._mathtext = mathtext

    def set_axis(self, axis):
        super().set_axis(axis)
        self._mathtext.set_axis(axis)

    def set_locs(self, locs):
        self._mathtext.set_locs(locs)

    def __call__(self, x, pos=None):
        label = self._mathtext(x, pos)
        if not (label.startswith("$\\mathdefault{") and label.endswith("}$")):
            return label
        plain = self._POWER.sub(lambda m: "10" + m.group(1).translate(self._SUPERSCRIPTS),
                                label[len("$\\mathdefault{"):-2].replace("\\times", "\u00d7")).replace("-", "\u2212")
        return label if any(c in plain for c in "\\{}^$") else plain


def _plain_log_labels(figure: Figure) -> None:
    """Tick labels of every log axis of ``figure`` as :class:`_PlainPowersOfTen`."""
    for ax in figure.axes:
        for axis in (ax.xaxis, ax.yaxis):
            for formatter, setter in ((axis.get_major_formatter(), axis.set_major_formatter),
                                      (axis.get_minor_formatter(), axis.set_minor_formatter)):
                if type(formatter) is LogFormatterSciNotation:
                    setter(_PlainPowersOfTen(formatter))


def save_figure(figure: Figure, path: Path) -> Path:
    """Write ``figure`` as a PNG at ``path`` (in the background inside :class:`BackgroundFigures`),
    log-axis tick labels as plain text (:class:`_PlainPowersOfTen`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _plain_log_labels(figure)
    renderer = _RENDERER.get()
    if renderer is None or not renderer.submit(figure, path):
        figure.savefig(path, format="png")
    return path


def render_pickled(figure_bytes: bytes, path: str) -> str:
    """Unpickle a figure and write it as a PNG (the background worker's task)."""
    pickle.loads(figure_bytes).savefig(path, format="png")
    return path


@contextlib.contextmanager
def _drawn_here():
    """Figures saved inside are drawn by this process (a queued task the caller took back
    must not queue itself again)."""
    token = _RENDERER.set(None)
    try:
        yield
    finally:
        _RENDERER.reset(token)


def drawn_in_background(plot):
    """Decorator for a figure function ``plot(..., path, ...) -> path`` of plain-data
    arguments: inside :class:`BackgroundFigures` the whole call runs in the worker (the
    caller pickles arrays, not a figure) and the path returns at once."""
    signature = inspect.signature(plot)

    @functools.wraps(plot)
    def plot_or_queue(*args, **kwargs):
        renderer = _RENDERER.get()
        if renderer is None:
            return plot(*args, **kwargs)
        bound = signature.bind(*args, **kwargs)
        path = Path(bound.arguments["path"])
        path.parent.mkdir(parents=True, exist_ok=True)
        bound.arguments["path"] = path.absolute()  # the worker keeps the directory it started in
        if not renderer.queue(path, draw_call, plot.__module__, plot.__qualname__, bound.args, bound.kwargs):
            return plot(*args, **kwargs)
        return path

    return plot_or_queue


def draw_call(module: str, name: str, args, kwargs) -> str:
    """Run the undecorated figure function ``module.name`` (the worker's task)."""
    with _drawn_here():
        return str(getattr(importlib.import_module(module), name).__wrapped__(*args, **kwargs))


class BackgroundFigures:
    """While active (``with``), :func:`save_figure` renders in ``background`` (a
    :class:`robustfdi.study.background.Background`) instead of in the caller.

    A figure that does not pickle is drawn in the caller as before.  :meth:`wait`
    blocks until every submitted file is written and raises
    :class:`robustfdi.errors.BackgroundWorkerError` naming the first file that failed.
    """

    def __init__(self, background):
        self._background = background
        self._pending: list = []  # (path, Pending), in submission order
        self._token = None

    @property
    def background(self):
        """The worker (:class:`robustfdi.study.background.Background`), which may also run
        other tasks of the study."""
        return self._background

    def submit(self, figure: Figure, path: Path) -> bool:
        """Queue ``figure`` for ``path``; False if it does not pickle (the caller draws it)."""
        try:
            payload = pickle.dumps(figure)
        except (pickle.PicklingError, TypeError, AttributeError):
            return False
        return self.queue(path, render_pickled, payload, str(Path(path).absolute()))

    def queue(self, path: Path, task, *args) -> bool:
        """Run ``task(*args)`` (which writes ``path``) in the worker; False if the worker
        takes no more tasks (it has died) or the arguments do not pickle: draw it here."""
        try:
            self._pending.append((path, self._background.submit(task, *args)))
        except BackgroundWorkerError:
            return False
        return True

    def wait(self, *, strict: bool = True) -> list[Path]:
        """Wait for every queued figure; the paths written.  ``strict``: raise
        ``BackgroundWorkerError`` (after all have finished) if any failed; else leave those out."""
        written, failures = [], []
        self._background.drain()  # the caller draws what the worker has not started, instead of idling
        pending, self._pending = self._pending, []
        for path, task in pending:
            try:
                task.result()
                written.append(path)
            except Exception as exc:  # the figure's own error (raised in the worker) or the worker's
                failures.append((Path(path), exc))
        if failures and strict:
            path, exc = failures[0]
            if isinstance(exc, BackgroundWorkerError):
                raise exc
            raise BackgroundWorkerError(f"figure {path.name} could not be rendered in the background process: "
                                        f"{type(exc).__name__}: {exc}") from exc
        return written

    def __enter__(self) -> "BackgroundFigures":
        self._token = _RENDERER.set(self)
        return self

    def __exit__(self, *exc_info) -> None:
        _RENDERER.reset(self._token)


@drawn_in_background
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


@drawn_in_background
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


@drawn_in_background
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


@drawn_in_background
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


@contextlib.contextmanager
def rendering(background: bool | None = None):
    """``with rendering(background) as renderer``: figures saved inside are drawn by a
    fresh background worker (``renderer`` a :class:`BackgroundFigures`; call its
    ``wait`` before using the files), or in the caller (``renderer`` None).
    ``background`` None: a worker only if a second CPU is usable and idle
    (:func:`robustfdi.study.background.worth_a_second_process`); else it would only
    add its start-up to the CPUs the caller needs.  The worker is stopped on leaving (terminated
    if the block raised)."""
    from robustfdi.study.background import Background, worth_a_second_process

    if background is None:
        background = worth_a_second_process()
    if not background:
        yield None
        return
    try:  # the worker imports matplotlib while the caller computes, so its first figure does not wait
        worker = Background(preload=(__name__,))
    except OSError:  # no interpreter to start (a frozen application): draw here
        yield None
        return
    with worker, BackgroundFigures(worker) as renderer:
        yield renderer
