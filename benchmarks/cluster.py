"""A real Dask cluster on this machine for B3 (benchmarks.run): ``dask scheduler`` and
``dask worker`` processes started from the command line, as an operator would start them, and
the comparison of two campaign databases row by row.

Every process is started in a session of its own and killed as a process group (a
``dask worker --nworkers 1`` is a nanny with a worker process below it), always — also when the
benchmark fails or is interrupted.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

DASK = Path(sys.executable).parent / "dask"
# columns that differ between two runs of the same campaign without the results differing
VOLATILE = {"id", "campaign_id", "run_id", "wall_time_s", "finished_at", "created_at"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Cluster:
    """``with Cluster() as c: c.set_workers(2); ... c.address``: a scheduler on 127.0.0.1 and as
    many single-process, single-thread workers as asked for; all killed on exit."""

    def __init__(self):
        if not DASK.exists():
            raise SystemExit(f"B3: no dask command next to {sys.executable} (pip install dask)")
        self.port = free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.scheduler: subprocess.Popen | None = None
        self.workers: list[subprocess.Popen] = []

    @staticmethod
    def _start(*args: str) -> subprocess.Popen:
        return subprocess.Popen(
            [str(DASK), *args],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,  # its own process group: a worker's nanny and its child
        )

    @staticmethod
    def _kill(proc: subprocess.Popen) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()

    def __enter__(self) -> Cluster:
        self.scheduler = self._start(
            "scheduler", "--host", "127.0.0.1", "--port", str(self.port), "--no-dashboard"
        )
        return self

    def set_workers(self, n: int, warm: tuple[str, ...] = ()) -> None:
        """Start or kill workers until ``n`` run, and wait until the scheduler counts exactly
        ``n``; import the modules ``warm`` on each, so that no timing includes a worker's first
        imports."""
        import importlib

        from dask.distributed import Client

        while len(self.workers) < n:
            self.workers.append(
                self._start(
                    "worker", self.address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard"
                )
            )
        while len(self.workers) > n:
            self._kill(self.workers.pop())
        with Client(self.address, timeout=60) as client:
            client.wait_for_workers(n, timeout=120)
            deadline = time.monotonic() + 60
            while len(client.scheduler_info()["workers"]) != n:  # a killed one still listed
                if time.monotonic() > deadline:
                    raise SystemExit(f"B3: the scheduler does not count {n} worker(s)")
                time.sleep(0.1)
            for module in warm:
                client.run(importlib.import_module, module)

    def __exit__(self, *exc) -> None:
        for proc in [*reversed(self.workers), self.scheduler]:  # workers first
            if proc is not None:
                self._kill(proc)


def table_rows(db: Path) -> dict[str, tuple[list[str], list[tuple]]]:
    """The runs, run_parameters and events of a campaign database without the columns that
    differ between identical runs (ids, wall times, timestamps): {table: (header, rows)}, each
    row led by its run's parameter hash, in a stable order."""
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        out = {}
        for table, key, order in (
            ("runs", "t.id", "r.param_hash"),
            ("run_parameters", "t.run_id", "r.param_hash, t.name"),
            ("events", "t.run_id", "r.param_hash, t.wheel, t.time_s, t.kind"),
        ):
            cols = [c[1] for c in con.execute(f"pragma table_info({table})")]
            keep = [c for c in cols if c not in VOLATILE]
            select = ", ".join(f"t.{c}" for c in keep)
            rows = con.execute(
                f"select r.param_hash, {select} from {table} t "
                f"join runs r on r.id = {key} order by {order}"
            ).fetchall()
            out[table] = (["param_hash", *keep], rows)
        return out
    finally:
        con.close()


def differences(a: Path, b: Path) -> list[str]:
    """Where the two databases' results differ (empty: identical row by row)."""
    ra, rb = table_rows(a), table_rows(b)
    diffs = []
    for table, (header, rows_a) in ra.items():
        rows_b = rb[table][1]
        if len(rows_a) != len(rows_b):
            diffs.append(f"{table}: {len(rows_a)} rows against {len(rows_b)}")
            continue
        for x, y in zip(rows_a, rows_b, strict=True):
            for name, u, v in zip(header, x, y, strict=True):
                if u != v:
                    diffs.append(f"{table} {x[0][:8]} {name}: {u!r} != {v!r}")
    return diffs
