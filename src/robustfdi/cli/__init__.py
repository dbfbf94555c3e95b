"""Command-line entry point ``robustfdi``.

Each subcommand family lives in its own module with a ``register(subparsers)``
function that adds its parsers and sets ``func`` on them; this module only
dispatches and turns robustfdi errors into a clear message and exit status 2.
"""

from __future__ import annotations

import argparse
import atexit
import importlib
import os
import sys

#: Whether the user chose the BLAS thread count; if not, every command runs OpenBLAS on one
#: thread (set here for libraries loaded later, and in ``main`` for those already loaded).
_USER_BLAS_THREADS = "OPENBLAS_NUM_THREADS" in os.environ
if not _USER_BLAS_THREADS:
    os.environ.update({"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"})


def _leave_scipy_docstrings_alone() -> None:
    """Make SciPy keep its functions' docstrings as written instead of rewriting them at import.

    SciPy >= 1.15 parses the docstring of every array-API-aware function when its module
    is imported (``scipy._lib._array_api.xp_capabilities`` runs numpydoc's ``FunctionDoc``
    on it to append a support table): 0.35-0.45 s CPU of the 2-2.5 s that every command
    spends importing python-control, which imports scipy.signal and scipy.stats (measured
    on the 2-core machine, docs/notes/repro8.md).  A command never shows those docstrings;
    the functions are the same objects.  Only where SciPy has that hook and scipy.signal
    is not imported yet; elsewhere nothing changes."""
    if "scipy.signal" in sys.modules:
        return
    try:
        from scipy._lib import _array_api
    except ImportError:
        return
    if not isinstance(getattr(_array_api, "FunctionDoc", None), type):
        return

    class _UnchangedDocstring:
        """What ``xp_capabilities`` needs of a ``FunctionDoc``: a Notes list to append to,
        and as text a signature line followed by the docstring as written."""

        def __init__(self, function):
            self._doc = getattr(function, "__doc__", None) or ""
            self._notes = []

        def __getitem__(self, section):
            return self._notes

        def __str__(self):
            return "\n" + self._doc

    _array_api.FunctionDoc = _UnchangedDocstring


_leave_scipy_docstrings_alone()

from robustfdi.errors import RobustFDIError  # noqa: E402  (after the BLAS environment)
from robustfdi.study.blas import set_single_threaded_blas  # noqa: E402

_COMMAND_MODULES = ("robustfdi.cli.aircraft", "robustfdi.cli.study", "robustfdi.cli.envelope", "robustfdi.cli.evaluate",
                    "robustfdi.cli.schedule")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="robustfdi",
        description="Robust pitch-axis control and fault detection for the F-16 (Szaszi & Kulcsar 2002).",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name in _COMMAND_MODULES:
        importlib.import_module(module_name).register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    # On the 13-40-state matrices of every command, OpenBLAS threads only contend:
    # `reproduce` took 55 s wall with two threads and 21 s with one on the same machine.
    if not _USER_BLAS_THREADS:
        set_single_threaded_blas()
    try:
        return int(args.func(args) or 0)
    except RobustFDIError as exc:
        print(f"robustfdi {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"robustfdi {args.command}: interrupted", file=sys.stderr)
        return 130


def run() -> None:
    """The ``robustfdi`` command (console script and ``python -m robustfdi``): :func:`main`,
    then the process ends without tearing the interpreter down.

    Once a command has returned, its files are written and closed and its workers
    stopped; what normal interpreter exit adds is freeing every object of the ~1500
    modules a study imports (matplotlib, SciPy, python-control): 0.3-0.6 s of wall time
    before the prompt returns, measured on the 2-core machine.  So the exit handlers run
    (``atexit``, as at a normal exit), the standard streams are flushed and the process
    exits with the command's status.  An exception :func:`main` does not turn into a status
    (a bug's traceback, ``SystemExit`` from ``--help``) takes the normal way out."""
    code = main()
    atexit._run_exitfuncs()  # noqa: SLF001  (what a normal exit runs first; no public equivalent)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more can be said on it
            pass
    os._exit(code)


if __name__ == "__main__":
    run()
