"""The SQLite store: schema creation under concurrency, half-created and foreign files,
read-only opening, the guards of user SQL, JSON with non-finite floats, bound definitions."""

from __future__ import annotations

import dataclasses
import hashlib
import math
import multiprocessing
import sqlite3

import pytest
from sqlalchemy import create_engine

from torsim.analysis.events import Event
from torsim.db import metrics, readonly
from torsim.db.engine import json_dumps, json_loads
from torsim.db.metrics import UndeclaredMetric
from torsim.db.models import SCHEMA_VERSION, Base, EventRow, Run
from torsim.db.store import Store
from torsim.errors import TorsimInputError

from .conftest import assert_clean_error, run_cli
from .inprocess import invoke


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
    assert names == set(Base.metadata.tables) | {"alembic_version"}
    assert con.execute("select version from schema_info").fetchall() == [(SCHEMA_VERSION,)]
    assert con.execute("select version_num from alembic_version").fetchall() == [("schema4",)]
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


# ---------------------------------------------------------------- declared metrics


@pytest.fixture()
def registry(monkeypatch):
    """The metric declarations, restored after the test (a test may declare its own)."""
    monkeypatch.setattr(
        metrics, "_DECLARED", {owner: dict(m) for owner, m in metrics._DECLARED.items()}
    )
    return metrics


def test_metric_declarations_agree_with_the_tables():
    """Every Event field is declared; the core metrics are exactly the columns of events and
    columns of runs; further metrics never shadow a column."""
    events, runs = metrics.declared("event"), metrics.declared("run")
    assert {f.name for f in dataclasses.fields(Event)} <= set(events)
    event_columns = set(EventRow.__table__.columns.keys()) - {"id", "run_id"}
    assert {n for n, m in events.items() if m.column} == event_columns
    run_columns = set(Run.__table__.columns.keys())
    assert {n for n, m in runs.items() if m.column} <= run_columns
    assert not {n for n, m in runs.items() if not m.column} & run_columns
    assert all(m.unit and m.meaning for m in [*events.values(), *runs.values()])


def _event(**extra) -> dict:
    """An event's values as the analysis hands them over (numbers are placeholders)."""
    values = {f.name: 1.0 for f in dataclasses.fields(Event)}
    values.update(wheel="left", kind="time_step", change="dry->wet", rails="one", mode=3)
    return {**values, **extra}


def _result(events: list[dict], **summary) -> dict:
    return {
        "case_index": 0,
        "param_hash": "h" * 64,
        "params": {"scenario.adhesion_drop": 0.5},
        "status": "done",
        "summary": {"speed_end_kmh": 20.0, **summary},
        "events": events,
        "torsim_version": "t",
        "exudyn_version": "e",
    }


def test_undeclared_key_is_refused_not_dropped(tmp_path, registry):
    store = Store(str(tmp_path / "m.db"))
    cid = store.campaign_id("c", spec={"name": "c"})
    with pytest.raises(UndeclaredMetric, match=r"an event has the key 'swing_nm'.*declare"):
        store.add_result(cid, _result([_event(swing_nm=3.0)]))
    with pytest.raises(UndeclaredMetric, match="the run's summary has the key 'energy_j'"):
        store.add_result(cid, _result([_event()], energy_j=1.0))
    assert store.stored_hashes(cid) == set()  # nothing half-stored
    registry.declare("event", "swing_nm", "Nm", "largest |M_t| over M_t before the change")
    assert store.add_result(cid, _result([_event(swing_nm=3.0)]))
    with pytest.raises(ValueError, match="already declared"):
        registry.declare("event", "swing_nm", "kNm", "another unit under the same name")


def test_a_declared_metric_lands_in_the_database(tmp_path, registry, monkeypatch):
    """A new per-event metric — the swing of the axle torque over its value before the change —
    is declared once and computed by the analysis; a campaign stores it in event_metrics, and
    `db query` and Store.events read it back equal to the same difference of its core columns."""
    from torsim.analysis.events import Event as EventClass
    from torsim.campaigns.runner import run_campaign
    from torsim.campaigns.spec import load_campaign

    from .test_campaigns import small_campaign

    registry.declare("event", "swing_nm", "Nm", "largest |M_t| over M_t before the change")
    plain = EventClass.to_dict
    monkeypatch.setattr(
        EventClass, "to_dict", lambda e: {**plain(e), "swing_nm": e.mt_abs_max - e.mt_before}
    )
    path = tmp_path / "metric.db"
    spec = load_campaign(str(small_campaign(tmp_path, "swing", "[0.3, 0.6]", 0.3)))
    assert run_campaign(spec, Store(str(path)), workers=1).done == 2
    sql = (
        "select e.mt_abs_max - e.mt_before as expected, m.value, m.unit from events e"
        " join event_metrics m on m.event_id = e.id and m.name = 'swing_nm' order by e.id"
    )
    result = invoke("db", "query", sql, "--db", path, "--format", "csv")
    assert result.exit_code == 0, result.stderr
    rows = [line.split(",") for line in result.stdout.strip().splitlines()[1:]]
    assert len(rows) == 2 and {r[2] for r in rows} == {"Nm"}
    assert [float(r[1]) for r in rows] == pytest.approx([float(r[0]) for r in rows], rel=1e-12)
    events = Store(str(path), readonly=True).events("swing")
    assert events["swing_nm"].tolist() == pytest.approx(
        (events["mt_abs_max"] - events["mt_before"]).tolist(), rel=1e-12
    )
