"""Table lookup of the Stevens & Lewis F-16 data.

The book's lookup functions (Stevens & Lewis, *Aircraft Control and
Simulation*, Appendix A: ``CX``, ``CM``, ``DAMP``, ``THRUST``) interpolate
linearly between uniformly spaced breakpoints and extrapolate linearly from the
first / last interval outside the table.  On a uniform grid that index/fraction
scheme is exactly piecewise-(bi)linear interpolation, which is what
:class:`UniformTable` computes.  Lookups are scalar and pure Python on purpose:
the equations of motion are evaluated one state at a time inside the ODE solver,
where numpy's per-call overhead would dominate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class UniformAxis:
    """A uniformly spaced breakpoint axis ``start + k*step``, k = 0..count-1."""

    name: str
    start: float
    step: float
    count: int

    @classmethod
    def from_breakpoints(cls, name: str, breakpoints, *, spacing_rtol: float = 1e-12) -> "UniformAxis":
        """Build the axis, checking that the breakpoints are uniform to ``spacing_rtol``."""
        points = np.asarray(breakpoints, dtype=float)
        if points.ndim != 1 or points.size < 2:
            raise ValueError(f"axis {name!r} needs at least two breakpoints, got {points.tolist()}")
        steps = np.diff(points)
        if np.any(np.abs(steps - steps[0]) > spacing_rtol * abs(steps[0])) or steps[0] <= 0:
            raise ValueError(f"axis {name!r} is not uniformly increasing: {points.tolist()}")
        return cls(name, float(points[0]), float(steps[0]), int(points.size))

    @property
    def stop(self) -> float:
        return self.start + self.step * (self.count - 1)

    def cell(self, x: float) -> tuple[int, float]:
        """Interval index k (0..count-2) and fraction f with x = start + (k + f)*step.

        Outside the table k is the first/last interval and f < 0 or f > 1, which
        gives the book's linear extrapolation.
        """
        s = (x - self.start) / self.step
        k = math.floor(s)
        # clamped by comparisons, not min/max: this runs ~10 times per ODE right-hand side
        if k < 0:
            k = 0
        elif k > self.count - 2:
            k = self.count - 2
        return k, s - k


class UniformTable:
    """Piecewise-linear (1-D) or bilinear (2-D) table on uniform axes, with linear extrapolation.

    ``values`` has shape ``(n,)`` for one axis, ``(n1, n2)`` for two axes (first
    index along the first axis), or ``(rows, n)`` when several functions share
    one axis (``lookup_rows``).
    """

    def __init__(self, axes: tuple[UniformAxis, ...], values) -> None:
        array = np.asarray(values, dtype=float)
        expected = tuple(axis.count for axis in axes)
        if array.shape[-len(axes):] != expected:
            raise ValueError(f"table shape {array.shape} does not match axes {expected}")
        self.axes = axes
        self._first, self._one_axis = axes[0], len(axes) == 1
        self._values = array.tolist()
        self.values = array

    def __call__(self, *x: float) -> float:
        """Interpolated value at the point ``x`` (one coordinate per axis)."""
        if self._one_axis:
            k, f = self._first.cell(x[0])
            row = self._values
            return row[k] + f * (row[k + 1] - row[k])
        (i, fi), (j, fj) = self._first.cell(x[0]), self.axes[1].cell(x[1])
        lo, hi = self._values[i], self._values[i + 1]
        v0 = lo[j] + fj * (lo[j + 1] - lo[j])
        v1 = hi[j] + fj * (hi[j + 1] - hi[j])
        return v0 + fi * (v1 - v0)

    def lookup_rows(self, x: float, rows: tuple[int, ...]) -> list[float]:
        """Values of several 1-D functions stored as rows, all at the same abscissa."""
        k, f = self._first.cell(x)
        values = self._values
        return [values[r][k] + f * (values[r][k + 1] - values[r][k]) for r in rows]
