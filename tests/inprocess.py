"""The CLI run in this process (typer's CliRunner: ~100x faster than a subprocess), the clean-error
check on its result, and a digest of what a database holds."""

from __future__ import annotations

import hashlib
import re
import sqlite3
from pathlib import Path

from typer.testing import CliRunner

from torsim.cli.main import app

RUNNER = CliRunner()


def invoke(*args: str):
    """``torsim ARGS`` in process; the Result has exit_code, stdout, stderr, exception."""
    return RUNNER.invoke(app, [str(a) for a in args])


# a plain progress line of torsim/cli/progress.py: "NAME: 3/8 cases, failed: 0, elapsed 0:02, …"
PROGRESS_LINE = re.compile(r": \d+/\d+ \w+(, failed: \d+)?, elapsed \d")


def error_lines(stderr: str) -> list[str]:
    """The lines of stderr other than progress: a bar's last frame (a line of '━') or a plain
    progress line (stderr not a terminal), which a campaign refused after its start prints
    before the error message."""
    return [
        ln
        for ln in stderr.splitlines()
        if ln.strip() and "━" not in ln and not PROGRESS_LINE.search(ln)
    ]


def assert_clean_error(result, *needles: str) -> str:
    """Exit code 2, no exception escaped (so no traceback), exactly one message line on stderr
    and it names every one of ``needles``. Returns that line."""
    escaped = result.exception is not None and not isinstance(result.exception, SystemExit)
    assert not escaped, (type(result.exception).__name__, result.exception, result.stderr)
    assert result.exit_code == 2, (result.exit_code, result.stdout, result.stderr)
    assert "Traceback" not in result.stderr + result.stdout
    lines = error_lines(result.stderr)
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("torsim: error: "), lines[0]
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def db_digest(path: Path) -> str:
    """SHA-256 of every row of every table, opened read-only (so reading it changes nothing)."""
    con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        tables = [
            t
            for (t,) in con.execute(
                "select name from sqlite_master where type = 'table' order by name"
            )
        ]
        rows = [(t, con.execute(f'select * from "{t}" order by 1').fetchall()) for t in tables]
    finally:
        con.close()
    return hashlib.sha256(repr(rows).encode()).hexdigest()


def tree(folder: Path) -> list[tuple[str, int]]:
    """Every file under ``folder`` with its size: to show that nothing was written."""
    return sorted((str(p.relative_to(folder)), p.stat().st_size) for p in folder.rglob("*"))
