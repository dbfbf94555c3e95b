"""The command line's start-up: SciPy's import-time docstring rewriting is skipped, nothing else changes."""

import os
import subprocess
import sys

import pytest

NOTE = "Array API Standard Support"

PROBE = """
import sys
if sys.argv[1] == "after":
    import scipy.signal
import robustfdi.cli
import numpy as np, scipy.signal, scipy.stats
doc = scipy.signal.convolve.__doc__ or ""
x = np.linspace(-1.0, 2.0, 7)
print(int({note!r} in doc), int(doc.lstrip().startswith("Convolve two N-dimensional arrays")),
      scipy.signal.convolve(x, x[::-1]).tolist() == np.convolve(x, x[::-1]).tolist(),
      repr(float(scipy.stats.norm.cdf(0.3))))
""".format(note=NOTE)


def _probe(when: str) -> list[str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    done = subprocess.run([sys.executable, "-c", PROBE, when], capture_output=True, text=True, env=env, check=True)
    return done.stdout.split()


def test_scipy_docstrings_stay_as_written_and_the_functions_the_same():
    import scipy.signal

    if NOTE not in (scipy.signal.convolve.__doc__ or ""):
        pytest.skip("this SciPy does not append array-API notes at import")
    fresh = _probe("fresh")
    assert fresh[:3] == ["0", "1", "True"]  # the docstring as written, without the note; same numbers
    already = _probe("after")  # scipy.signal imported before the command line: left as SciPy made it
    assert already[:3] == ["1", "1", "True"]
    assert fresh[3] == already[3]
    assert float(fresh[3]) == pytest.approx(0.617911422188952633, rel=1e-15)  # Phi(0.3), mpmath.ncdf
