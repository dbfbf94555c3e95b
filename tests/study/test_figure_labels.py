"""Log-axis tick labels as plain text with superscripts (study.figures._PlainPowersOfTen):
the labels matplotlib's LogFormatterSciNotation writes, without their mathtext."""

import numpy as np
import pytest
from matplotlib.ticker import LogFormatterSciNotation

from robustfdi.study import figures


def _labels(ax, which="major"):
    ticks = ax.xaxis.get_majorticklabels() if which == "major" else ax.xaxis.get_minorticklabels()
    return [t.get_text() for t in ticks if t.get_text()]


_SUPER = {"\u207b": "-", "\u2070": "0", "\u00b9": "1", "\u00b2": "2", "\u00b3": "3", "\u2074": "4",
          "\u2075": "5", "\u2076": "6", "\u2077": "7", "\u2078": "8", "\u2079": "9"}


@pytest.mark.parametrize("scale, limits, expected", [
    ("log", (1e-4, 1e4), ["10\u207b\u2074", "10\u2070", "10\u2074"]),
    ("symlog", (0.0, 1.0), ["0", "10\u207b\u00b2", "10\u207b\u00b9", "10\u2070"]),
])
def test_log_axis_labels_are_plain_powers_of_ten(tmp_path, scale, limits, expected):
    """Each label reads as the mathtext label it replaces: the same ticks, the same powers."""
    figure, axes = figures.new_figure(margins=figures.SINGLE_COLUMN_MARGINS)
    ax = axes[0, 0]
    ax.plot(np.linspace(*limits, 5) + (1e-4 if scale == "log" else 0.0), np.arange(5.0))
    ax.set_xscale(scale, **({"linthresh": 0.01} if scale == "symlog" else {}))
    ax.set_xlim(*limits)
    mathtext = _labels(ax)  # matplotlib's own, before save_figure
    figures.save_figure(figure, tmp_path / "log.png")
    assert (tmp_path / "log.png").stat().st_size > 0
    assert isinstance(ax.xaxis.get_major_formatter(), figures._PlainPowersOfTen)
    plain = _labels(ax)
    assert set(expected) <= set(plain) and len(plain) == len(mathtext)
    for before, after in zip(mathtext, plain):
        exponent = "".join(_SUPER.get(c, "?") for c in after[2:])
        assert before == ("$\\mathdefault{0}$" if after == "0" else f"$\\mathdefault{{10^{{{exponent}}}}}$")


def test_minor_labels_within_a_decade_keep_their_mantissa(tmp_path):
    figure, axes = figures.new_figure()
    ax = axes[0, 0]
    ax.semilogx([0.2, 0.9], [0.0, 1.0])
    ax.set_xlim(0.2, 0.9)
    figures.save_figure(figure, tmp_path / "minor.png")
    assert "2\u00d710\u207b\u00b9" in _labels(ax, "minor")


@pytest.mark.parametrize("mathtext, plain", [
    (r"$\mathdefault{10^{-2}}$", "10\u207b\u00b2"),
    (r"$\mathdefault{2\times10^{-1}}$", "2\u00d710\u207b\u00b9"),
    (r"$\mathdefault{-10^{3}}$", "\u221210\u00b3"),
    (r"$\mathdefault{0}$", "0"),
    ("", ""),
    (r"$\mathdefault{10^{\pm 1}}$", r"$\mathdefault{10^{\pm 1}}$"),   # another form: left to mathtext
])
def test_label_forms(mathtext, plain):
    class Fixed(LogFormatterSciNotation):
        def __call__(self, x, pos=None):
            return mathtext

    assert figures._PlainPowersOfTen(Fixed())(1.0) == plain
