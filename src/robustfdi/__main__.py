"""``python -m robustfdi``: the same command line as the ``robustfdi`` script."""

from robustfdi.cli import run

run()
