"""The batched ``mussv`` (Newton D-scaling, issue 11.1) is no worse than the previous release,
frequency by frequency, and keeps its certificates on the batched path.

Reference: ``data/mu_release_bounds.json``, the bounds that ``mussv`` of the previous release
(commit 75d5a10, BFGS on the scalings) returned for the same matrices: the S&P distillation
loop (40 frequencies, complex and mixed RP structures) and 60 random complex 3×3 matrices.
Both releases' bounds are certified, so "no worse" is: our upper bound at most the release's
plus rounding-level tolerances, our lower bound at least the release's minus them (stated per
case below), and for the complex cases both bounds within 1e-9 of each other, i.e. of μ.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_mu_batched import _check_batch_certificates, distillation_response  # noqa: F401 (fixture)

from robustfdi.robust.mu import mussv

RELEASE = json.loads((Path(__file__).parent / "data" / "mu_release_bounds.json").read_text())

# (case, upper may exceed the release by, lower may fall short of it by): relative to the
# release's upper bound.  Complex: the Newton optimum is at least as good to 1e-12 (measured:
# ≤ 4e-13 above, the rounding of σ̄ at double singular values), the lower bound from its
# singular vectors within 2e-10 (measured ≤ 1e-11; the release's own gap on this loop was
# 1.5e-10).  Mixed: the Newton D-G optimum is below the release's BFGS one at every
# frequency (by up to 6.7e-9), the lower bound within 5e-13 of it.
TOLERANCES = {"distillation_complex": (1e-12, 2e-10), "random_3x3": (1e-12, 2e-10),
              "distillation_mixed": (1e-10, 2e-10)}


def _random_batch():
    rng = np.random.default_rng(0)
    return rng.standard_normal((60, 3, 3)) + 1j * rng.standard_normal((60, 3, 3))


@pytest.mark.parametrize("case", ["distillation_complex", "distillation_mixed", "random_3x3"])
def test_bounds_no_worse_than_the_previous_release(case, distillation_response):  # noqa: F811
    M = _random_batch() if case == "random_3x3" else distillation_response
    reference = RELEASE[case]
    b = mussv(M, reference["blocks"])
    upper_ref, lower_ref = np.array(reference["upper"]), np.array(reference["lower"])
    upper_tol, lower_tol = TOLERANCES[case]
    assert np.all(b.upper <= upper_ref * (1 + upper_tol))
    assert np.all(b.lower >= lower_ref - lower_tol * upper_ref)
    # complex, ≤ 3 full blocks: the D-scaled bound is μ and the lower bound meets it; mixed:
    # here too (the release's gap was up to 2.6e-8 on this loop)
    assert np.all(b.lower >= b.upper * (1 - 1e-9))
    assert not np.any(b.lower_fallback)
    _check_batch_certificates(M, b, reference["blocks"])
