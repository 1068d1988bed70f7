"""Schema migrations: a database written by the release before migrations (schema 2, kept as
``tests/data/schema2.db``) is upgraded in place with nothing lost; a failed upgrade changes
nothing; a newer database is refused; two processes upgrading at once upgrade once; the
migrations build exactly the tables of ``torsim/db/models.py``."""

from __future__ import annotations

import json
import multiprocessing
import shutil
import sqlite3
from pathlib import Path

import pytest
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext

from torsim.db import migrations
from torsim.db.engine import json_loads, make_engine
from torsim.db.models import SCHEMA_VERSION, Base
from torsim.db.store import Store
from torsim.errors import TorsimInputError

from .inprocess import assert_clean_error, invoke

RELEASE_DB = Path(__file__).parent / "data" / "schema2.db"
RELEASE_TABLES = ("campaigns", "runs", "run_parameters", "events", "schema_info")


def dump(path: Path) -> dict[str, object]:
    """Every table's rows (by id) and every object's DDL, read with plain sqlite3."""
    con = sqlite3.connect(path)
    try:
        ddl = dict(
            con.execute(
                "select name, sql from sqlite_master where sql is not null"
                " and tbl_name != 'alembic_version'"
            )
        )
        rows = {
            t: con.execute(f"select * from {t} order by id").fetchall()
            for (t,) in con.execute("select name from sqlite_master where type = 'table'")
            if t != "alembic_version"
        }
        return {"ddl": ddl, "rows": rows}
    finally:
        con.close()


@pytest.fixture()
def release_db(tmp_path) -> Path:
    """A copy of the schema-2 file, as the previous release left it."""
    path = tmp_path / "release.db"
    shutil.copyfile(RELEASE_DB, path)
    return path


def test_release_file_is_upgraded_in_place_with_nothing_lost(release_db):
    before = dump(release_db)
    assert before["rows"]["schema_info"] == [(1, 2)]
    assert len(before["rows"]["runs"]) == 4 and len(before["rows"]["events"]) == 8
    # reading refuses the older file and names the command that upgrades it; nothing changes
    assert_clean_error(
        invoke("db", "query", "select 1", "--db", release_db),
        "schema version 2",
        f"torsim db upgrade --db {release_db}",
    )
    assert dump(release_db) == before

    result = invoke("db", "upgrade", "--db", release_db)
    assert result.exit_code == 0, result.stderr
    assert "upgraded from schema 2 to 4" in result.stdout
    after = dump(release_db)
    for table in ("campaigns", "runs", "run_parameters", "events"):
        assert after["rows"][table] == before["rows"][table], table
        assert after["ddl"][table] == before["ddl"][table], table
    assert after["rows"]["schema_info"] == [(1, SCHEMA_VERSION)]
    assert after["rows"]["run_metrics"] == after["rows"]["event_metrics"] == []
    assert after["rows"]["run_wheelsets"] == []  # schema 4: a release run had one wheelset
    con = sqlite3.connect(release_db)
    assert con.execute("select version_num from alembic_version").fetchall() == [("schema4",)]
    assert con.execute("pragma integrity_check").fetchone()[0] == "ok"
    con.close()
    again = invoke("db", "upgrade", "--db", release_db)
    assert again.exit_code == 0 and "nothing to upgrade" in again.stdout

    # the reading commands work on it, on the values the release stored
    query = invoke(
        "db", "query", "select id, mt_abs_max, d_mu from events order by id",
        "--db", release_db, "--format", "json",
    )  # fmt: skip
    assert query.exit_code == 0, query.stderr
    events = before["rows"]["events"]  # columns: id, run_id, wheel, kind, time_s, d_mu, ...
    got = json.loads(query.stdout)  # pandas writes 10 significant digits
    assert [e["id"] for e in got] == [e[0] for e in events]
    assert [e["mt_abs_max"] for e in got] == pytest.approx([e[13] for e in events], rel=1e-9)
    assert [e["d_mu"] is None for e in got] == [e[5] is None for e in events]
    report = invoke("campaign", "report", "release_v2", "measured_ride", "--db", release_db)
    assert report.exit_code == 0, report.stderr
    assert "release_v2" in report.stdout and "measured_ride" in report.stdout
    store = Store(str(release_db), readonly=True)
    assert store.status("release_v2") == {"done": 2, "failed": 1}
    runs = store.runs("release_v2")
    radii = [json_loads(p).get("vehicle.wheel.transverse_radius") for p in runs["params"]]
    radii = [r for r in radii if r is not None]
    assert sorted(radii) == [
        0.3,
        float("inf"),
    ]  # the release's {"$float": "inf"} reads back as a float
    assert runs.loc[runs["status"] == "failed", "error"].str.contains("ran away").all()


def test_writing_open_upgrades_and_stores_on(release_db, tmp_path):
    """A writing command upgrades the file on its own and then stores as usual."""
    from .test_campaigns import small_campaign

    before = dump(release_db)
    spec = small_campaign(tmp_path, "after_upgrade", "[0.5]", 0.3)
    result = invoke("campaign", "run", spec, "--db", release_db, "--workers", "1")
    assert result.exit_code == 0, result.stderr
    assert "database upgraded in place: schema 2 -> 4" in result.stderr
    after = dump(release_db)
    for table in ("campaigns", "runs", "run_parameters", "events"):
        assert after["rows"][table][: len(before["rows"][table])] == before["rows"][table]
    assert len(after["rows"]["runs"]) == 5
    # the summary's further metrics, dropped by the release, now land in run_metrics
    names = {r[2] for r in after["rows"]["run_metrics"]}
    expected = {"step_reductions", "slip_velocity_end_ms.right", "slip_velocity_end_ms.left"}
    assert expected <= names  # and the load spectrum's bins (torsim/analysis/loadspectrum.py)
    assert all(n.startswith("axle_torque_rainflow.") for n in names - expected), names


def test_failed_upgrade_leaves_the_file_as_it_was(release_db, monkeypatch):
    before = dump(release_db)
    real = migrations.upgrade

    def upgrade_then_fail(conn, version):
        real(conn, version)  # every step done: tables created, version and revision written
        conn.exec_driver_sql("insert into no_such_table values (1)")  # then a statement fails

    monkeypatch.setattr(migrations, "upgrade", upgrade_then_fail)
    with pytest.raises(TorsimInputError, match="no such table: no_such_table"):
        Store(str(release_db))
    assert dump(release_db) == before  # no new table, no alembic_version, version still 2
    monkeypatch.setattr(migrations, "upgrade", real)
    assert Store(str(release_db)).upgraded_from == 2


def test_newer_database_is_refused_unchanged(release_db):
    Store(str(release_db))
    con = sqlite3.connect(release_db)
    newer = SCHEMA_VERSION + 1
    con.execute(f"update schema_info set version = {newer}")
    con.commit()
    con.close()
    before = dump(release_db)
    for kwargs in ({}, {"readonly": True}):
        match = f"version {newer} is newer than this torsim's {SCHEMA_VERSION}"
        with pytest.raises(TorsimInputError, match=match):
            Store(str(release_db), **kwargs)
    assert_clean_error(invoke("db", "upgrade", "--db", release_db), "newer than this torsim")
    assert dump(release_db) == before


def _upgrade_after(barrier, path, queue) -> None:
    try:
        barrier.wait()
        queue.put(Store(str(path)).upgraded_from)
    except BaseException as exc:  # report anything, the parent asserts
        queue.put(f"{type(exc).__name__}: {exc}")


def test_two_processes_upgrading_at_once_upgrade_once(release_db):
    before = dump(release_db)
    ctx = multiprocessing.get_context("fork")
    barrier, queue = ctx.Barrier(3), ctx.Queue()
    procs = [ctx.Process(target=_upgrade_after, args=(barrier, release_db, queue)) for _ in "abc"]
    for p in procs:
        p.start()
    outcomes = sorted([queue.get(timeout=120) for _ in procs], key=str)
    for p in procs:
        p.join()
    assert outcomes == [2, None, None]  # one upgraded, the others found it upgraded
    after = dump(release_db)
    assert after["rows"]["schema_info"] == [(1, SCHEMA_VERSION)]
    assert all(after["rows"][t] == before["rows"][t] for t in ("runs", "events"))


def _alembic(path: Path, action, *args) -> None:
    with make_engine(f"sqlite:///{path}", readonly=False).begin() as conn:
        action(migrations.config(conn), *args)


def test_migrations_build_exactly_the_models(tmp_path, release_db):
    """From nothing, the baseline builds the release's schema (its DDL, byte for byte) and the
    migrations to head build what models.py declares; so does the upgraded release file."""
    assert migrations.head() == migrations.revision_of(SCHEMA_VERSION)
    baseline = tmp_path / "baseline.db"
    _alembic(baseline, command.upgrade, "schema2")
    built, release = dump(baseline), dump(release_db)
    assert built["ddl"] == release["ddl"]
    assert built["rows"]["schema_info"] == [(1, 2)]

    head = tmp_path / "head.db"
    _alembic(head, command.upgrade, "head")
    Store(str(release_db))
    for path in (head, release_db):
        with make_engine(f"sqlite:///{path}", readonly=True).connect() as conn:
            diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
        assert diff == [], (path.name, diff)
    created = tmp_path / "created.db"
    Store(str(created))  # a new file: create_all + torsim's stamp, no migrations run
    assert dump(created)["ddl"] == dump(head)["ddl"]
    version_table = (
        "select sql, (select group_concat(version_num) from alembic_version)"
        " from sqlite_master where name = 'alembic_version'"
    )
    by_alembic, by_torsim = (
        sqlite3.connect(p).execute(version_table).fetchall() for p in (head, created)
    )
    assert by_torsim == by_alembic == [(by_alembic[0][0], "schema4")]
