"""Faults made on purpose, for the exhaustion tests: a tiny filesystem, a worker that dies, a
PostgreSQL server of the test's own that it stops and starts."""

from __future__ import annotations

import contextlib
import ctypes
import faulthandler
import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

from torsim.run.simulation import Simulation

# ----------------------------------------------------------------------------- a full disk


@contextlib.contextmanager
def tiny_filesystem(folder: Path, size_kib: int = 300):
    """A tmpfs of ``size_kib`` KiB mounted at ``folder`` (root only; else the test skips)."""
    folder.mkdir(parents=True, exist_ok=True)
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size_kib}k", "tmpfs", str(folder)],
        capture_output=True,
        text=True,
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {mounted.stderr.strip()}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)


def fill(folder: Path, leave_kib: int) -> Path:
    """Fill the filesystem of ``folder`` with one file, leaving about ``leave_kib`` KiB free."""
    filler = folder / "filler"
    free = shutil.disk_usage(folder).free
    size = max(free - leave_kib * 1024, 0)
    with open(filler, "ab") as fh:
        fh.write(b"\0" * size)
    return filler


# ----------------------------------------------------------------------------- dying workers

REAL_RUN = Simulation.run


def dying_run(fault: str, drops: tuple[float, ...] | None):
    """A ``Simulation.run`` that, for the cases of adhesion drop in ``drops`` (None: every
    case), kills its own process (``sigkill``), crashes in native code (``segv``: reads
    address 0) or allocates 4 GiB (``memory``, a MemoryError under ``--worker-memory``).
    Workers are forked, so a monkeypatched ``Simulation.run`` of the test process is theirs."""

    def run(self, *args, **kwargs):
        if drops is None or self.scenario.adhesion_drop in drops:
            if fault == "sigkill":
                os.kill(os.getpid(), signal.SIGKILL)
            elif fault == "segv":
                faulthandler.disable()  # pytest's would print the worker's stack
                ctypes.string_at(0)
            elif fault == "memory":
                bytearray(4 << 30)
            elif fault == "gate":  # wait until the test opens the gate (a file appears)
                gate = Path(os.environ["TORSIM_TEST_GATE"])
                while not gate.exists():
                    time.sleep(0.01)
        return REAL_RUN(self, *args, **kwargs)

    return run


def faulty_cli() -> None:
    """``torsim ARGS`` with a fault in the cases of adhesion drop 0.4: ``python -c "from
    tests.faults import faulty_cli; faulty_cli()" FAULT ARGS`` (a fault of
    :func:`dying_run`); its workers are forked and so inherit it."""
    import sys

    from torsim.cli.main import app

    fault = sys.argv.pop(1)
    Simulation.run = dying_run(fault, (0.4,))
    sys.argv[0] = "torsim"
    app()


FAULTY_CLI = "from tests.faults import faulty_cli; faulty_cli()"


# ----------------------------------------------------------------------------- PostgreSQL


def _pg_bin() -> Path | None:
    for b in sorted(Path("/usr/lib/postgresql").glob("*/bin")):
        if (b / "initdb").exists():
            return b
    found = shutil.which("pg_ctl")
    return Path(found).parent if found else None


class OwnPostgres:
    """A PostgreSQL cluster of the test's own in ``folder`` (never the CI's shared server),
    on a fixed free port, so that it can be stopped and started again at the same URL."""

    def __init__(self, folder: Path):
        self.bin = _pg_bin()
        if self.bin is None:
            pytest.skip("PostgreSQL is not installed (bash .ci/postgres start installs it)")
        self.folder = folder
        self.data = folder / "data"
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.url = f"postgresql+psycopg://torsim@127.0.0.1:{self.port}/torsim"
        folder.mkdir(parents=True, exist_ok=True)
        if os.geteuid() == 0:
            shutil.chown(folder, "postgres")
        self._run("initdb", "-D", self.data, "-U", "torsim", "-A", "trust", "-E", "UTF8")
        self.start()
        self._run(
            "psql", "-h", "127.0.0.1", "-p", self.port, "-U", "torsim", "-d", "postgres",
            "-qc", "create database torsim",
        )  # fmt: skip

    def _run(self, program: str, *args) -> None:
        cmd = [str(self.bin / program), *map(str, args)]
        if os.geteuid() == 0:  # PostgreSQL refuses to run as root
            cmd = ["runuser", "-u", "postgres", "--", *cmd]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        if done.returncode != 0:
            pytest.skip(f"own PostgreSQL server: {program} failed: {done.stderr.strip()}")

    def start(self) -> None:
        options = f"-c listen_addresses=127.0.0.1 -p {self.port} -k {self.folder} -c fsync=off"
        self._run(
            "pg_ctl", "-D", self.data, "-l", self.folder / "server.log", "-w", "-t", "60",
            "-o", options, "start",
        )  # fmt: skip

    def stop(self) -> None:
        """Stop the server (fast: sessions are ended, as by an administrator's shutdown);
        returns once it is down (``-w``)."""
        self._run("pg_ctl", "-D", self.data, "-m", "fast", "-w", "stop")

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._run("pg_ctl", "-D", self.data, "-m", "immediate", "-w", "stop")


def wait_for(condition, timeout: float = 120.0, what: str = "a state") -> None:
    """Poll ``condition`` until it holds (the state a test waits for, not a fixed time)."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)
