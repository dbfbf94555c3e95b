"""The H-infinity loop's mu analysis computed by the background worker (study.mu_ahead)."""

import os
import signal
import sys
import time

import control
import numpy as np
import pytest

from robustfdi.robust.mu import mu_analysis
from robustfdi.study.background import Background
from robustfdi.study.mu_ahead import MuAnalysisAhead

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")

BLOCKS = [[1, 1], [2, 2]]


def _loop():
    """A stable 3x3 loop (inputs/outputs: one uncertainty channel, two performance channels)."""
    rng = np.random.default_rng(7)
    A = np.diag([-0.5, -2.0, -7.0]) + 0.3 * rng.standard_normal((3, 3))
    return control.ss(A, rng.standard_normal((3, 3)), rng.standard_normal((3, 3)), 0.1 * rng.standard_normal((3, 3)))


def _same(a, b):
    return all(np.array_equal(getattr(a, name), getattr(b, name))
               for name in ("w", "rs_upper", "rs_lower", "np_upper", "np_lower", "rp_upper", "rp_lower")) \
        and a.rp_peak == b.rp_peak and np.array_equal(a.rp_bounds.D, b.rp_bounds.D)


@pytest.mark.parametrize("fork", [False, True])
def test_the_worker_returns_the_callers_analysis_to_the_bit(fork):
    if fork and not hasattr(os, "fork"):
        pytest.skip("no fork here")
    loop = _loop()
    reference = mu_analysis(loop, BLOCKS)
    assert reference.rp_peak.lower <= reference.rp_peak.upper
    with Background(fork=fork) as worker:
        ahead = MuAnalysisAhead(loop, BLOCKS, worker)
        assert ahead.in_background
        analysis, seconds = ahead.result()
    assert _same(analysis, reference) and seconds > 0


def test_without_a_worker_or_after_its_death_the_caller_computes_it():
    loop = _loop()
    reference = mu_analysis(loop, BLOCKS)
    here = MuAnalysisAhead(loop, BLOCKS)
    assert not here.in_background and _same(here.result()[0], reference)
    with Background() as worker:
        busy = worker.submit(time.sleep, 60.0)
        while worker._queued:  # until the worker runs the sleep
            time.sleep(0.01)
        ahead = MuAnalysisAhead(loop, BLOCKS, worker)  # queued behind it
        os.kill(worker.pid, signal.SIGKILL)
        worker._dispatcher.join()
        busy.discard()
        assert ahead.in_background and _same(ahead.result()[0], reference)  # taken back and computed here
