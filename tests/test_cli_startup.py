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


def _command(code: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)


def test_the_command_ends_without_teardown_but_with_its_output_exit_handlers_and_status():
    """cli.run skips the interpreter's teardown: everything printed arrives through the pipe,
    the exit handlers run (after the command's output), and the status is the command's."""
    done = _command("import atexit, sys\natexit.register(print, 'exit handler ran')\n"
                    "sys.argv = ['robustfdi', 'trim']\nfrom robustfdi.cli import run\nrun()\n")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[-1] == "exit handler ran" and any(line.split()[:1] == ["residual"] for line in lines[:-1])
    failed = _command("import sys\nsys.argv = ['robustfdi', 'reproduce', '--preset', '/nonexistent.toml']\n"
                      "from robustfdi.cli import run\nrun()\n")
    assert failed.returncode == 2
    assert "robustfdi reproduce: error: preset file '/nonexistent.toml' does not exist" in failed.stderr


def test_python_dash_m_is_the_same_command():
    done = subprocess.run([sys.executable, "-m", "robustfdi", "--help"], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert done.returncode == 0 and "reproduce" in done.stdout


def test_study_commands_freeze_the_objects_alive_at_their_start_only_while_they_run():
    import gc

    from robustfdi.cli.study import _imports_frozen

    assert gc.get_freeze_count() == 0
    alive = [object()]  # a container: tracked by the collector
    with _imports_frozen():
        assert gc.get_freeze_count() > 0
        assert not any(o is alive for g in range(3) for o in gc.get_objects(generation=g))  # frozen
    assert gc.get_freeze_count() == 0
    assert any(o is alive for o in gc.get_objects(generation=2))  # back, in the oldest generation
