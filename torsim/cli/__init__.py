"""The ``torsim`` command line: a thin typer face over the Python API.

Every command module imports at its top only typer, :mod:`torsim.cli.common` and
:mod:`torsim.errors`; a command imports what it needs (numpy, pandas, scipy, Exudyn, SQLAlchemy,
matplotlib, rich's tables and bars) in its own body, so that ``torsim --help``, a command's
``--help`` and ``torsim campaign list`` start in ~0.2 s instead of loading the numerical stack
(tests/test_architecture.py checks it in a fresh interpreter).
"""

from __future__ import annotations

import os
import signal
import sys

EXIT_INTERRUPTED = 130  # 128 + SIGINT, the shell's code for a command ended by Ctrl-C


def _interrupted_at_start(signum: int, _frame: object) -> None:
    """Ctrl-C (or SIGTERM) while the command line imports its modules: nothing has been done
    yet, so one line and out — no ``KeyboardInterrupt`` traceback from inside an import."""
    name = signal.Signals(signum).name
    os.write(2, f"torsim: interrupted ({name}) while starting; nothing was done\n".encode())
    os._exit(128 + signum)


def main() -> None:
    """The ``torsim`` console script: the signal handlers go in first, before the command
    modules (typer, rich) are imported; then the commands handle Ctrl-C themselves (one line,
    exit 130; ``campaign run`` says what is stored)."""
    signal.signal(signal.SIGINT, _interrupted_at_start)
    signal.signal(signal.SIGTERM, _interrupted_at_start)
    from torsim.cli.main import app

    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.exit(app())
