"""The μ analysis of the H∞ loop, computed by the background worker while D-K runs.

The study's ``mu_hinf`` step (RS, NP and RP of the H∞ controller's loop, Fig. 4a) needs only
that loop, and nothing before the figures needs its answer, while the D-K iteration after
it keeps the main process busy for seconds and leaves the study's background worker
(:class:`robustfdi.study.background.Background`) idle.  :class:`MuAnalysisAhead` hands the
analysis to the worker, ahead of the figures queued there, and :meth:`MuAnalysisAhead.result`
collects it: the same :func:`robustfdi.robust.mu_analysis.mu_analysis` call on the same
matrices (the loop travels as its A, B, C, D, :func:`robustfdi.study.nonlinear_runs.portable_system`),
so the same numbers, to the bit.  Without a worker, or if it has died, the analysis runs in
the caller when first asked for.
"""

from __future__ import annotations

import time

from robustfdi.errors import BackgroundWorkerError
from robustfdi.study.nonlinear_runs import portable_system, restored_system


def timed_mu_analysis(loop: dict, blocks) -> tuple:
    """(``mu_analysis`` of the loop :func:`portable_system` described, its wall time in s):
    the background worker's task."""
    from robustfdi.robust.mu import mu_analysis

    started = time.perf_counter()
    analysis = mu_analysis(restored_system(loop), [list(b) for b in blocks])
    return analysis, time.perf_counter() - started


class MuAnalysisAhead:
    """``mu_analysis(closed_loop, blocks)``, submitted to ``background`` (a
    :class:`robustfdi.study.background.Background`, or None: computed in :meth:`result`)."""

    def __init__(self, closed_loop, blocks, background=None):
        self._loop, self._blocks = portable_system(closed_loop), [list(b) for b in blocks]
        self._pending = None
        if background is not None:
            try:
                self._pending = background.submit_first(timed_mu_analysis, self._loop, self._blocks)
            except BackgroundWorkerError:  # the worker takes no more tasks: computed here
                self._pending = None
        #: Whether the analysis was handed to the worker (else :meth:`result` computes it).
        self.in_background = self._pending is not None

    def result(self) -> tuple:
        """(the ``MuAnalysis``, the seconds it took); waits for the worker, or computes it here."""
        pending, self._pending = self._pending, None
        if pending is not None:
            try:
                return pending.result()
            except BackgroundWorkerError:  # the worker died (not the analysis's own error): here
                pass
        return timed_mu_analysis(self._loop, self._blocks)
