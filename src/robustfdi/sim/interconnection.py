"""Exact interconnection of linear blocks whose signals are joined by name.

python-control's ``interconnect`` of ``StateSpace`` blocks builds a nonlinear
``InterconnectedSystem`` and recovers A, B, C, D by finite differences of its
right-hand side and output (``linearize`` with eps = 1e-6), one Python evaluation of
every block per state and input: 35-70 ms per closed loop of the study, 0.5 s of a
``robustfdi reproduce``.  :func:`connect` forms the same system in closed form.
"""

from __future__ import annotations

from collections.abc import Sequence

import control as ct
import numpy as np
import scipy.linalg as la

from robustfdi.errors import InputError

__all__ = ["connect"]


def connect(systems: Sequence[ct.StateSpace], inputs: Sequence[str], outputs: Sequence[str], *,
            name: str | None = None, singular_rtol: float = 1e-12) -> ct.StateSpace:
    """The interconnection of ``systems`` in which every block input is driven by the
    sum of the block outputs and the external ``inputs`` of the same name (an input
    named by nothing stays zero), with the block outputs ``outputs`` as its outputs:
    what ``control.interconnect(systems, inplist=inputs, outlist=outputs, inputs=inputs,
    outputs=outputs, check_unused=False)`` returns, up to rounding.

    The blocks side by side are x' = A x + B v, y = C x + D v (block diagonal; states in
    the order of ``systems``, named ``<block name>_<state name>`` as python-control names
    them); the connections are v = M y + N w for the external inputs w, so
    y = E^-1 (C x + D N w) with E = I - D M, and the system is
    (A + B M E^-1 C, B (N + M E^-1 D N), S E^-1 C, S E^-1 D N) with S selecting
    ``outputs`` (Zhou, Doyle & Glover 1996, section 3.8, well-posed feedback).

    ``InputError`` when a block is not a ``StateSpace``, the blocks' sampling times
    differ, two blocks have an output of the same name, a name is repeated in
    ``inputs`` or ``outputs``, an output names no block output, or the algebraic loop
    is not well posed (E singular: its smallest singular value below ``singular_rtol``
    times its largest).
    """
    systems = list(systems)
    for index, sys in enumerate(systems):
        if not isinstance(sys, ct.StateSpace):
            raise InputError(f"connect: block {index} is a {type(sys).__name__}, not a control.StateSpace")
    dt = _common_dt(systems)
    inputs, outputs = list(inputs), list(outputs)
    for label, names in (("inputs", inputs), ("outputs", outputs)):
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise InputError(f"connect: {label} name {repeated[0]!r} more than once")
    produced: dict[str, int] = {}
    for sys in systems:
        for label in sys.output_labels:
            if label in produced:
                raise InputError(f"connect: two blocks have an output named {label!r} "
                                 f"({systems[produced[label]].name!r} and {sys.name!r})")
            produced[label] = len(produced)
    missing = [n for n in outputs if n not in produced]
    if missing:
        raise InputError(f"connect: output {missing[0]!r} is no block's output")

    A = la.block_diag(*(np.asarray(s.A, dtype=float) for s in systems))
    B = la.block_diag(*(np.asarray(s.B, dtype=float).reshape(s.nstates, s.ninputs) for s in systems))
    C = la.block_diag(*(np.asarray(s.C, dtype=float).reshape(s.noutputs, s.nstates) for s in systems))
    D = la.block_diag(*(np.asarray(s.D, dtype=float).reshape(s.noutputs, s.ninputs) for s in systems))
    ny = len(produced)
    block_inputs = [label for s in systems for label in s.input_labels]
    M = np.zeros((len(block_inputs), ny))
    N = np.zeros((len(block_inputs), len(inputs)))
    external = {label: j for j, label in enumerate(inputs)}
    for i, label in enumerate(block_inputs):
        if label in produced:
            M[i, produced[label]] = 1.0
        if label in external:
            N[i, external[label]] = 1.0
    E = np.eye(ny) - D @ M
    singular = la.svdvals(E) if ny else np.ones(1)
    if singular[-1] <= singular_rtol * singular[0]:
        raise InputError(f"connect: the algebraic loop is not well posed: I - D M is singular "
                         f"(smallest singular value {singular[-1]:.3g}, largest {singular[0]:.3g})")
    lu = la.lu_factor(E)
    Y_x, Y_w = la.lu_solve(lu, C), la.lu_solve(lu, D @ N)   # y = Y_x x + Y_w w
    select = [produced[label] for label in outputs]
    states = [f"{s.name}_{label}" for s in systems for label in s.state_labels]
    return ct.ss(A + B @ M @ Y_x, B @ (N + M @ Y_w), Y_x[select], Y_w[select], dt,
                 inputs=inputs, outputs=outputs, states=states, name=name)


def _common_dt(systems):
    """The blocks' common sampling time (python-control's None, "any", is compatible with
    every other; 0 when every block has None)."""
    specified = {s.dt for s in systems if s.dt is not None}
    if len(specified) > 1:
        raise InputError(f"connect: the blocks have different sampling times {sorted(map(str, specified))}")
    return specified.pop() if specified else 0
