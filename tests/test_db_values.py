"""Every ``--db`` value — URLs and files — gives an answer or one line, never a traceback, and
changes no file it was given (issue 36: the ``--db`` fuzz probe as tests).

A generated set: URL forms (in-memory, an empty path, unknown schemes and drivers, folders)
and files (random bytes over a page, a stored text that is not UTF-8, not a database, another
program's database, a file this user cannot write, a journal a killed writer left). Each is
given to ``db query`` (reads) and to ``campaign run`` of a one-case campaign (writes), which
refuses a bad database before any case runs.
"""

from __future__ import annotations

import hashlib
import os
import random
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from torsim.db.store import Store

from .inprocess import assert_clean_error, error_lines, invoke

ONE_CASE = """
name = "one"
description = "one short adhesion step"
scenario = "adhesion_step"
[set]
"scenario.duration" = 0.2
"scenario.output_step" = 2.0e-4
[grid]
"scenario.adhesion_drop" = [0.5]
"""
COUNT = "select count(*) as n from runs"


@pytest.fixture(scope="module")
def torsim_db(tmp_path_factory) -> Path:
    """A torsim database with one stored campaign and run (texts in JSON columns)."""
    folder = tmp_path_factory.mktemp("db-values")
    path = folder / "good.db"
    store = Store(str(path))
    # campaign "one" (ONE_CASE's name) with another definition: `campaign run` reads it
    cid = store.campaign_id("one", "probe campaign", {"name": "one", "note": "spec text"})
    for k in range(40):  # enough rows that the runs table spans several pages
        store.add_result(
            cid,
            {
                "case_index": k,
                "param_hash": f"{k:064x}",
                "params": {"scenario.adhesion_drop": 0.01 * k, "label": "wet rail " * 20},
                "status": "done",
                "torsim_version": "test",
                "exudyn_version": "test",
            },
        )
    store.release_connections()
    return path


@pytest.fixture
def campaign(tmp_path) -> Path:
    path = tmp_path / "one.toml"
    path.write_text(ONE_CASE)
    return path


def _digest(folder: Path) -> dict[str, str]:
    """SHA-256 of every file in ``folder``, but the ``-shm`` index and an empty ``-wal`` that
    SQLite makes beside a WAL-mode file for any reader: nothing written and no journal left."""
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest()
        for p in folder.iterdir()
        if not p.name.endswith("-shm") and not (p.name.endswith("-wal") and p.stat().st_size == 0)
    }


def _with_page_overwritten(source: Path, target: Path, page: int) -> Path:
    """``source`` with random bytes over its page ``page`` (1-based) — damaged."""
    data = bytearray(source.read_bytes())
    size = sqlite3.connect(source).execute("pragma page_size").fetchone()[0]
    rng = random.Random(page)
    data[(page - 1) * size : page * size] = bytes(rng.randrange(256) for _ in range(size))
    target.write_bytes(bytes(data))
    return target


def _with_text_not_utf8(source: Path, target: Path) -> Path:
    """``source`` with two bytes of the stored campaign definition (JSON) replaced by an
    invalid UTF-8 sequence (its pages intact: quick_check passes, reading the text fails —
    a damaged text is met where it is read, not on open)."""
    data = bytearray(source.read_bytes())
    at = data.index(b"spec text")
    data[at : at + 2] = b"\xc5\x28"
    target.write_bytes(bytes(data))
    return target


# ------------------------------------------------------------------ URLs

BAD_URLS = {
    # URL: what the one line names, for a reading and a writing command (None: reading works)
    "sqlite:///": ("names no file", "names no file"),
    "sqlite+pysqlite:///": ("names no file", "names no file"),
    "sqlite:///?mode=ro": ("names no file", "names no file"),
    "sqlite://": (None, "in-memory"),
    "sqlite:///:memory:": (None, "in-memory"),
    "sqlite+pysqlite://": (None, "in-memory"),
    "nosuch://host/db": ("cannot open database URL", "cannot open database URL"),
    "postgresql+nosuchdriver://u@localhost/db": ("cannot open database URL",) * 2,
    "sqlite:////": ("is a directory", "is a directory"),
    "sqlite:///no/such/folder/x.db": ("no database at", "does not exist"),
}


@pytest.mark.parametrize("url", list(BAD_URLS))
def test_a_url_is_answered_or_refused_in_one_line(url, campaign, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a relative path resolves here: nothing created elsewhere
    before = sorted(os.listdir(tmp_path))
    reading, writing = BAD_URLS[url]
    result = invoke("db", "query", COUNT, "--db", url, "--format", "csv")
    if reading is None:  # an in-memory database: an empty schema, answered
        assert result.exit_code == 0, result.stderr
        assert result.stdout.split() == ["n", "0"]
    else:
        assert_clean_error(result, "--db", reading)
    assert_clean_error(invoke("campaign", "run", campaign, "--db", url, "--workers", "1"), writing)
    assert sorted(os.listdir(tmp_path)) == before


# ------------------------------------------------------------------ files


def _damaged_page(good: Path, folder: Path) -> Path:
    return _with_page_overwritten(good, folder / "page2.db", 2)


def _damaged_later_page(good: Path, folder: Path) -> Path:
    pages = good.stat().st_size // 4096
    return _with_page_overwritten(good, folder / "later.db", pages - 1)


def _text_not_utf8(good: Path, folder: Path) -> Path:
    return _with_text_not_utf8(good, folder / "text.db")


def _not_a_database(_good: Path, folder: Path) -> Path:
    path = folder / "noise.db"
    path.write_bytes(random.Random(1).randbytes(8192))
    return path


def _header_damaged(good: Path, folder: Path) -> Path:
    data = bytearray(good.read_bytes())
    data[:16] = b"not sqlite at al"
    path = folder / "header.db"
    path.write_bytes(bytes(data))
    return path


def _another_programs(_good: Path, folder: Path) -> Path:
    path = folder / "other.db"
    con = sqlite3.connect(path)
    con.execute("create table invoices (id integer primary key, total real)")
    con.commit()
    con.close()
    return path


FILES = {
    # maker: what the one line names (reading, writing)
    _damaged_page: ("is damaged", "is damaged"),
    _damaged_later_page: ("is damaged", "is damaged"),
    _text_not_utf8: ("is damaged", "is damaged"),
    _not_a_database: ("is damaged", "is damaged"),
    _header_damaged: ("is damaged", "is damaged"),
    _another_programs: ("is not a torsim database", "is not a torsim database"),
}


@pytest.mark.parametrize("make", list(FILES), ids=lambda f: f.__name__.strip("_"))
def test_a_bad_file_is_one_line_and_left_as_it_was(make, torsim_db, campaign, tmp_path):
    folder = tmp_path / "db"
    folder.mkdir()
    path = make(torsim_db, folder)
    before = _digest(folder)
    reading, writing = FILES[make]
    query = "select spec from campaigns" if make is _text_not_utf8 else COUNT
    line = assert_clean_error(invoke("db", "query", query, "--db", path), reading)
    assert str(path) in line or "torsim database" in line, line
    line = assert_clean_error(
        invoke("campaign", "run", campaign, "--db", path, "--workers", "1"), writing
    )
    assert str(path) in line, line
    assert _digest(folder) == before  # not a byte written, no journal left beside it


def test_a_journal_left_by_a_kill_is_read_around_and_left_for_the_writer(torsim_db, tmp_path):
    """A writer killed inside a transaction in rollback-journal mode (as during the schema's
    creation) leaves a hot journal: `db query` answers the last committed state, says what
    the next writing command repairs, and changes neither file."""
    path = tmp_path / "hot.db"
    shutil.copyfile(torsim_db, path)
    code = (
        "import os, signal, sqlite3, sys\n"
        "c = sqlite3.connect(sys.argv[1], isolation_level=None)\n"
        "c.execute('pragma journal_mode=delete'); c.execute('pragma cache_size=1')\n"
        "c.execute('begin immediate'); c.execute('delete from run_parameters')\n"
        "c.execute('delete from runs')\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    subprocess.run([sys.executable, "-c", code, str(path)], check=False)
    journal = path.with_name("hot.db-journal")
    assert journal.stat().st_size > 0
    before = _digest(tmp_path)
    result = invoke("db", "query", COUNT, "--db", path, "--format", "csv")
    assert result.exit_code == 0, result.stderr
    assert result.stdout.split() == ["n", "40"]  # the delete was never committed
    (note,) = error_lines(result.stderr)
    assert "journal" in note and "rolls the journal back" in note, note
    assert _digest(tmp_path) == before


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to act as another user")
def test_a_file_of_another_user_is_refused_for_writing_and_read(torsim_db, campaign, tmp_path):
    """A database file (and folder) owned by root, used by ``nobody``: `campaign run` one line,
    exit 2, nothing changed; `db query` answers (``immutable=1``). Run as nobody with the
    capability to read any file (setpriv), so that it can use this interpreter at all."""
    folder = tmp_path / "owned"
    folder.mkdir()
    path = folder / "owned.db"
    shutil.copyfile(torsim_db, path)
    os.chmod(tmp_path, 0o755)
    os.chmod(folder, 0o755)
    os.chmod(path, 0o644)
    as_nobody = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups",
                 "--inh-caps=+dac_read_search", "--ambient-caps=+dac_read_search"]  # fmt: skip
    probe = subprocess.run([*as_nobody, "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"setpriv cannot run as nobody here: {probe.stderr.decode().strip()}")
    before = _digest(folder)
    cli = [*as_nobody, sys.executable, "-m", "torsim.cli.main"]
    run = subprocess.run(
        [*cli, "campaign", "run", str(campaign), "--db", str(path), "--workers", "1"],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 2, run.stderr
    (line,) = error_lines(run.stderr)
    assert str(path) in line and "not writable by user nobody" in line, line
    assert "nothing in it changed" in line and "Traceback" not in run.stderr
    query = subprocess.run(
        [*cli, "db", "query", COUNT, "--db", str(path), "--format", "csv"],
        capture_output=True,
        text=True,
    )
    assert query.returncode == 0, query.stderr
    assert query.stdout.split() == ["n", "40"]
    assert _digest(folder) == before
