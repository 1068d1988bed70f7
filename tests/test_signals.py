"""Ctrl-C and SIGTERM while the command line starts: one line, exit 128 + signal, no
traceback from inside an import (issue 36)."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

# the console script's first step (torsim.cli.main) with the signal arriving during the
# imports that follow it: deterministic, the signal is sent by the process itself
STARTING = (
    "import os, signal, sys\n"
    "import torsim.cli\n"
    "signal.signal(signal.SIGINT, torsim.cli._interrupted_at_start)\n"
    "signal.signal(signal.SIGTERM, torsim.cli._interrupted_at_start)\n"
    "os.kill(os.getpid(), getattr(signal, sys.argv[1]))\n"
    "import torsim.cli.main\n"
    "print('imports went on')\n"
)


@pytest.mark.skipif(sys.platform.startswith("win"), reason="POSIX signals")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_while_starting_is_one_line(sig):
    proc = subprocess.run(
        [sys.executable, "-c", STARTING, sig.name], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 128 + sig, proc.stderr
    assert proc.stdout == "" and "Traceback" not in proc.stderr
    assert proc.stderr.splitlines() == [
        f"torsim: interrupted ({sig.name}) while starting; nothing was done"
    ]


def test_ctrl_c_inside_a_command_is_one_line_and_130(tmp_path, monkeypatch):
    """Ctrl-C while a command works (here: a query): one line, exit 130, no traceback."""
    from torsim.db.store import Store

    from .inprocess import error_lines, invoke

    def interrupted(*_args, **_kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(Store, "query", interrupted)
    result = invoke("db", "query", "select 1", "--db", "sqlite://")
    assert result.exit_code == 130, (result.stdout, result.stderr)
    assert error_lines(result.stderr) == ["torsim: interrupted (Ctrl-C)"]
