"""The SQLite store: schema creation under concurrency, half-created and foreign files,
read-only opening, the guards of user SQL, JSON with non-finite floats, bound definitions."""

from __future__ import annotations

import hashlib
import math
import multiprocessing
import sqlite3

import pytest
from sqlalchemy import create_engine

from torsim.db import readonly
from torsim.db.engine import json_dumps, json_loads
from torsim.db.models import SCHEMA_VERSION, Base
from torsim.db.store import Store
from torsim.errors import TorsimInputError

from .conftest import assert_clean_error, run_cli


def file_digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _open_after(barrier, path, queue) -> None:
    try:
        barrier.wait()
        Store(str(path))
        queue.put("ok")
    except BaseException as exc:  # report anything, the parent asserts
        queue.put(f"{type(exc).__name__}: {exc}")


def test_schema_race_on_a_new_file(tmp_path):
    """Six processes open one new file at the same instant, five times over: every open
    succeeds, and the file holds the schema once with its version."""
    ctx = multiprocessing.get_context("fork")
    for trial in range(5):
        path = tmp_path / f"race{trial}.db"
        barrier, queue = ctx.Barrier(6), ctx.Queue()
        procs = [ctx.Process(target=_open_after, args=(barrier, path, queue)) for _ in range(6)]
        for p in procs:
            p.start()
        outcomes = [queue.get(timeout=120) for _ in procs]
        for p in procs:
            p.join()
        assert outcomes == ["ok"] * 6
        con = sqlite3.connect(path)
        assert con.execute("select id, version from schema_info").fetchall() == [
            (1, SCHEMA_VERSION)
        ]
        assert con.execute("pragma integrity_check").fetchone()[0] == "ok"
        assert con.execute("pragma journal_mode").fetchone()[0] == "wal"
        con.close()


@pytest.mark.parametrize("left", ["some_tables", "no_version_row"])
def test_half_created_file_is_completed(tmp_path, left):
    """What an older torsim killed during the first open left behind opens again."""
    path = tmp_path / "half.db"
    engine = create_engine(f"sqlite:///{path}")
    tables = ["campaigns", "runs"] if left == "some_tables" else list(Base.metadata.tables)
    Base.metadata.create_all(engine, tables=[Base.metadata.tables[t] for t in tables])
    engine.dispose()
    with pytest.raises(TorsimInputError, match="half-created"):
        Store(str(path), readonly=True)  # reading cannot complete it; says so
    Store(str(path))
    con = sqlite3.connect(path)
    names = {r[0] for r in con.execute("select name from sqlite_master where type = 'table'")}
    assert names == set(Base.metadata.tables)
    assert con.execute("select version from schema_info").fetchall() == [(SCHEMA_VERSION,)]
    con.close()


def test_foreign_file_is_refused_not_altered(tmp_path):
    path = tmp_path / "foreign.db"
    con = sqlite3.connect(path)
    con.execute("create table measurements (t real, torque real)")
    con.execute("insert into measurements values (0.1, 2.5)")
    con.commit()
    con.close()
    before = file_digest(path)
    for kwargs in ({}, {"readonly": True}):
        with pytest.raises(TorsimInputError, match="not a torsim database.*measurements"):
            Store(str(path), **kwargs)
    proc = run_cli("campaign", "status", "x", "--db", str(path))
    assert_clean_error(proc, "--db", "not a torsim database")
    assert file_digest(path) == before
    con = sqlite3.connect(path)
    assert con.execute("pragma journal_mode").fetchone()[0] == "delete"
    con.close()


def test_read_only_store_changes_nothing(tmp_path):
    """status/report/plot/db query open with mode=ro: a file the user switched back to a
    rollback journal stays so, and its bytes stay the same."""
    path = tmp_path / "t.db"
    Store(str(path))
    con = sqlite3.connect(path)
    con.execute("pragma journal_mode=delete")
    con.close()
    before = file_digest(path)
    store = Store(str(path), readonly=True)
    assert store.query("select count(*) as n from runs")["n"].tolist() == [0]
    assert not store.has_campaign("x")
    assert_clean_error(run_cli("campaign", "status", "x", "--db", str(path)), "no campaign 'x'")
    assert file_digest(path) == before
    con = sqlite3.connect(path)
    assert con.execute("pragma journal_mode").fetchone()[0] == "delete"
    con.close()


REFUSED_BY_KEYWORD = [
    "delete from runs",
    "drop table runs",
    "attach 'other.db' as o",
    "vacuum into 'copy.db'",
    "pragma journal_mode=delete",
    "begin; delete from runs; commit",
    "/* comment */ update runs set status = 'x'",
]
# statements that pass the first-word check and must be stopped by the driver or authorizer
REFUSED_BY_SQLITE = [
    "select 1; delete from runs",
    "with t as (select 1) select * from t; drop table runs",
    "select * from runs; attach 'other.db' as o",
]


@pytest.fixture()
def stored_db(tmp_path):
    path = tmp_path / "q.db"
    store = Store(str(path))
    store.campaign_id("c", spec={"name": "c"})
    return path


@pytest.mark.parametrize("sql", REFUSED_BY_KEYWORD + REFUSED_BY_SQLITE)
def test_db_query_refuses_anything_but_one_read(stored_db, sql):
    before = file_digest(stored_db)
    with pytest.raises(TorsimInputError, match="db query"):
        Store(str(stored_db), readonly=True).query(sql)
    assert file_digest(stored_db) == before
    assert sorted(p.name for p in stored_db.parent.iterdir() if p.suffix == ".db") == ["q.db"]


@pytest.mark.parametrize(
    "sql",
    [
        "attach 'other.db' as o",
        "vacuum into 'copy.db'",
        "pragma journal_mode=delete",
        "pragma wal_checkpoint",
        "delete from campaigns",
        "insert into campaigns (name) values ('y')",
        "create temp table t (x)",
    ],
)
def test_sqlite_authorizer_alone_refuses_writes(stored_db, sql, monkeypatch):
    """The second line of defence: with the first-word check out of the way, the authorizer
    of the mode=ro connection still refuses, and no file is created."""
    before = file_digest(stored_db)
    store = Store(str(stored_db), readonly=True)
    with pytest.raises(TorsimInputError, match="not authorized|authorization denied"):
        readonly.query_sqlite(store.engine, sql, timeout=10)
    assert file_digest(stored_db) == before
    assert sorted(p.name for p in stored_db.parent.iterdir() if p.suffix == ".db") == ["q.db"]
    con = sqlite3.connect(stored_db)
    assert con.execute("pragma journal_mode").fetchone()[0] == "wal"
    assert con.execute("select count(*) from campaigns").fetchone()[0] == 1
    con.close()


def test_db_query_reads_and_stops_at_its_time_limit(stored_db):
    store = Store(str(stored_db), readonly=True)
    frame = store.query("-- a comment first\n/* and another */ select name from campaigns")
    assert frame["name"].tolist() == ["c"]
    assert store.query("values (1, 2)").shape == (1, 2)
    endless = (
        "with recursive n(x) as (select 1 union all select x + 1 from n) select count(*) from n"
    )
    with pytest.raises(TorsimInputError, match=r"time limit of 0.3 s \(--timeout\)"):
        store.query(endless, timeout=0.3)
    proc = run_cli("db", "query", endless, "--db", str(stored_db), "--timeout", "0.3")
    assert_clean_error(proc, "db query", "time limit")
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(TorsimInputError, match="--timeout"):
            store.query("select 1", timeout=bad)


def test_json_keeps_non_finite_floats():
    data = {"r": math.inf, "l": [-math.inf, 1.5, "inf"], "n": {"x": math.nan}, "name": "nan"}
    text = json_dumps(data)
    assert "Infinity" not in text and "NaN" not in text  # valid JSON for PostgreSQL
    back = json_loads(text)
    assert back["r"] == math.inf and back["l"][:2] == [-math.inf, 1.5]
    assert back["l"][2] == "inf" and back["name"] == "nan"  # strings stay strings
    assert math.isnan(back["n"]["x"])
    assert json_loads('{"r": Infinity}') == {"r": math.inf}  # files of older torsim


def test_campaign_name_is_bound_to_its_definition(tmp_path):
    store = Store(str(tmp_path / "b.db"))
    spec = {"name": "c", "description": "a", "grid": {"scenario.adhesion_drop": [0.2]}}
    cid = store.campaign_id("c", "a", spec)
    assert store.campaign_id("c", "new words", {**spec, "description": "new words"}) == cid
    other = {**spec, "grid": {"scenario.adhesion_drop": [0.3]}}
    with pytest.raises(TorsimInputError, match="another definition.*grid.*--fresh"):
        store.campaign_id("c", "a", other)
    assert store.campaign_spec("c") == spec
    assert store.campaign_id("c", "a", other, fresh=True) == cid
    assert store.campaign_spec("c") == other


def test_bad_db_locations_are_clean_errors(tmp_path):
    spec = tmp_path / "none.toml"
    for db, needles in [
        ("~nosuchuser_h13/x.db", ["--db", "~nosuchuser_h13"]),
        ("mysql://u@localhost/x", ["--db", "driver is not installed"]),
        (str(tmp_path), ["--db", "is a directory"]),
        (str(tmp_path / "no" / "x.db"), ["--db", "no database at"]),
    ]:
        proc = run_cli("db", "query", "select 1", "--db", db)
        assert_clean_error(proc, *needles)
    assert not spec.exists()
