"""The store: opens the database, checks its schema, writes finished cases, answers queries.

One writer (the runner's parent process) commits each finished case — its run row, parameters
and events — in one transaction, so a kill at any moment loses at most the cases in flight.
Several campaigns (several processes) may write to one database at once:

* SQLite runs in WAL mode with foreign keys on; every writing transaction is ``BEGIN
  IMMEDIATE`` with a 60 s busy timeout (:mod:`torsim.db.engine`).
* The schema is created in one transaction — SQLite: under ``BEGIN IMMEDIATE``, so one process
  creates it and the others wait and then find it; PostgreSQL: under a transaction-scoped
  advisory lock, DDL being transactional there. A kill during creation leaves either nothing
  or the whole schema. A file left with some of torsim's tables but no version row (a kill of
  an older torsim) is completed on the next writing open.
* A file with tables that are not torsim's and no ``schema_info`` is refused, never altered.
* A case stored meanwhile by another process running the same campaign is skipped, not an
  error (``add_result`` returns False).

The schema version is recorded in ``schema_info`` (and Alembic's revision in
``alembic_version``) and checked on open. A writing store upgrades a database of an older
version in place, by the migrations of :mod:`torsim.db.migrations`, in that same transaction:
a failed upgrade leaves it as it was; ``upgraded_from`` then says from which version. A
database newer than this torsim is refused, and so is an older one by a read-only store, with
the command that upgrades it. A read-only store (``readonly=True``: ``status``, ``report``,
``plot``, ``db query``) opens SQLite files with ``mode=ro`` and writes nothing.

What is stored per run and per event is declared in :mod:`torsim.db.metrics`: the core
metrics go into the columns of ``runs``/``events``, the further ones into ``run_metrics``/
``event_metrics``; a key that no metric declares is refused (:class:`UndeclaredMetric`).
"""

from __future__ import annotations

import functools
import json
import math
import sqlite3
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pandas as pd
from sqlalchemy import delete, func, insert, inspect, select, text
from sqlalchemy.engine import Connection
from sqlalchemy.exc import DBAPIError, IntegrityError
from sqlalchemy.orm import Session

from torsim.db import metrics
from torsim.db import readonly as user_sql
from torsim.db.engine import (
    SQLITE_BUSY_TIMEOUT_S,
    check_url,
    connection_lost,
    damage_error,
    driver_line,
    make_engine,
    quick_check,
    reader_target,
    resolve_url,
    resource_error,
    server_text,
    sqlite_in_memory,
    sqlite_path,
    writable_reason,
)
from torsim.db.models import (
    SCHEMA_VERSION,
    Base,
    Campaign,
    EventMetric,
    EventRow,
    Run,
    RunMetric,
    RunParameter,
    RunWheelset,
    SchemaInfo,
)
from torsim.errors import ResourceExhausted, TorsimInputError, failed_outside
from torsim.files import DiskFull, nearly_full

DEFAULT_QUERY_TIMEOUT_S = 30.0
# A lost PostgreSQL connection is retried for RETRY_FOR_S [s] (``--retry-for``: a server
# restart or a managed server's failover takes 10–30 s), after waits that double from
# RETRY_FIRST_WAIT_S up to RETRY_MAX_WAIT_S; then the campaign stops with one line. Only where
# a retry is safe: a case's transaction (all or nothing, stored once), the campaign's row,
# reading which cases are stored. SQLite is not retried: its errors (a full disk) last.
RETRY_FOR_S = 60.0
RETRY_FIRST_WAIT_S = 0.5
RETRY_MAX_WAIT_S = 8.0
# key of the PostgreSQL advisory lock held while the schema is checked or created
_SCHEMA_LOCK_KEY = 0x7043_5349_4D00  # "torsim"-ish, any fixed 64-bit number will do
# fields of a campaign definition that do not change what is run
_DEFINITION_IGNORES = ("description",)


def _reported(method: Callable) -> Callable:
    """A store method whose database errors that are not the caller's to handle become one
    clear line: a damaged file (:class:`~torsim.db.engine.DatabaseDamaged`), a file SQLite
    refuses to write."""

    @functools.wraps(method)
    def wrapper(self: Store, *args: Any, **kwargs: Any) -> Any:
        try:
            return method(self, *args, **kwargs)
        except (DBAPIError, sqlite3.DatabaseError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            where = self.engine_path or self.url
            damaged = damage_error(exc, where)
            if damaged is not None:
                raise damaged from None
            if "readonly database" in str(exc):  # made read-only after the checks on open
                raise TorsimInputError(
                    f"cannot write the database {where}: SQLite says it is read-only "
                    f"({_reason(exc) if isinstance(exc, DBAPIError) else exc}); nothing in it "
                    "changed by this command",
                    source="--db",
                ) from None
            raise

    return wrapper


class Store:
    """A campaign database (SQLite file or PostgreSQL), its schema checked or upgraded on open.

    Parameters
    ----------
    db : str, optional
        An SQLAlchemy URL (``postgresql+psycopg://...``, ``sqlite:///file.db``) or an SQLite
        file path; default ``$TORSIM_DB`` or ``./torsim.db``.
    create : bool, default True
        Create a missing database; False refuses a missing or empty one.
    readonly : bool, default False
        Open for reading only (implies ``create=False``).
    empty_ok : bool, default False
        A read-only store may open a database with no torsim schema yet (empty, or its
        creation rolled back) — for user SQL (``db query``), which then answers on it.
    retry_for : float, default ``RETRY_FOR_S`` (60 s)
        How long a lost PostgreSQL server is waited for [s], with growing waits between the
        attempts (``on_wait`` is told each); then :class:`ResourceExhausted`.

    Raises
    ------
    TorsimInputError
        The database cannot be opened, or its schema is newer than this torsim.

    Examples
    --------
    >>> store = torsim.Store("results.db")                    # doctest: +SKIP
    >>> store.query("select count(*) as n from runs")         # doctest: +SKIP
    >>> events = store.events("adhesion_drop")  # one row per event, SI units  # doctest: +SKIP
    """

    def __init__(
        self,
        db: str | None = None,
        create: bool = True,
        readonly: bool = False,
        retry_for: float = RETRY_FOR_S,
        empty_ok: bool = False,
    ):
        self.url = resolve_url(db)
        self.readonly = readonly
        self.empty_ok = empty_ok
        if not (retry_for >= 0 and math.isfinite(retry_for)):
            raise TorsimInputError(
                f"must be a number of seconds >= 0, got {retry_for}", source="--retry-for"
            )
        self.retry_for = retry_for  # [s] how long a lost server is waited for
        # told what the store waits for (a lost server) and when it is back: progress lines
        self.on_wait: Callable[[str], None] | None = None
        self.notes: list[str] = []  # what the user should know about the file (a journal left)
        check_url(self.url, writing=not readonly)  # in-memory for writing, an empty path
        in_memory = sqlite_in_memory(self.url)
        create = (create and not readonly) or in_memory  # `db query` on an empty schema
        path = sqlite_path(self.url)
        read_from = None
        if path is not None:
            if path.is_dir():
                raise TorsimInputError(f"{path} is a directory, not a database file", source="--db")
            if not path.exists() and not create:
                raise TorsimInputError(f"no database at {path}", source="--db")
            if not path.parent.is_dir():
                raise TorsimInputError(
                    f"cannot open {path}: folder {path.parent} does not exist", source="--db"
                )
            read_from = self._check_file(path)
        self.engine = make_engine(self.url, readonly, read_from)
        self.engine_path = path
        self.backend = self.engine.dialect.name
        self.version = SCHEMA_VERSION  # the schema version of the database once opened
        self.upgraded_from: int | None = None  # schema version before this open upgraded it
        try:
            self._open_schema(create)
            if path is not None and not readonly:
                self._sqlite_wal(path)
                self.release_connections()  # the next one opens in WAL mode (synchronous)
        except DBAPIError as exc:
            lack = resource_error(exc, self.url)  # a full disk: not the user's input
            if isinstance(lack, DiskFull):
                raise lack.stating("nothing in it changed: no case stored by this run") from None
            damaged = damage_error(exc, path or self.url)
            if damaged is not None:
                raise damaged from None
            raise TorsimInputError(
                f"cannot open database '{self.url}': {_reason(exc)}", source="--db"
            ) from None
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise damage_error(exc, path or self.url) or exc from None

    def _check_file(self, path: Path) -> tuple[Path, str] | None:
        """Before anything is written or read: a writing store refuses a file it cannot write
        (one line: which, why, nothing changed); both refuse a damaged file (``PRAGMA
        quick_check``). Returns where a read-only store reads (:func:`reader_target`)."""
        if not self.readonly:
            reason = writable_reason(path)
            if reason is not None:
                verb = "write" if path.exists() else "create"
                raise TorsimInputError(
                    f"cannot {verb} the database {path}: {reason}; nothing in it changed "
                    "(reading commands such as `torsim db query` still work on it)"
                    if path.exists()
                    else f"cannot {verb} the database {path}: {reason}",
                    source="--db",
                )
            if path.exists():
                quick_check(path)
            return None
        target, query, note = reader_target(path)
        if note is not None:
            self.notes.append(note)
        quick_check(target, query)
        return target, query

    def _open_schema(self, create: bool) -> None:
        """Check the schema; create or complete it if allowed. One transaction, one at a time."""
        with self.engine.begin() as conn:
            if self.backend == "postgresql" and not self.readonly:
                conn.execute(text("select pg_advisory_xact_lock(:k)"), {"k": _SCHEMA_LOCK_KEY})
            tables = set(inspect(conn).get_table_names())
            ours = set(Base.metadata.tables) | {"alembic_version"}
            version = (
                conn.execute(select(SchemaInfo.version).where(SchemaInfo.id == 1)).scalar()
                if "schema_info" in tables
                else None
            )
            if version is not None:
                if version != SCHEMA_VERSION:
                    self._upgrade(conn, version)
                return
            if tables - ours:
                raise TorsimInputError(
                    f"'{self.url}' is not a torsim database: it holds other tables "
                    f"({', '.join(sorted(tables - ours)[:5])}); give another --db",
                    source="--db",
                )
            if not create:
                if self.readonly and self.empty_ok:
                    return  # user SQL on a file with no torsim schema (yet): its own answer
                what = "is empty" if not tables else "was left half-created (no schema version)"
                raise TorsimInputError(
                    f"'{self.url}' {what}; `torsim campaign run` creates or completes it",
                    source="--db",
                )
            self._create(conn)

    @staticmethod
    def _create(conn: Connection) -> None:
        from torsim.db import migrations

        Base.metadata.create_all(conn)  # checkfirst: completes a half-created schema too
        conn.execute(delete(SchemaInfo))
        conn.execute(insert(SchemaInfo).values(id=1, version=SCHEMA_VERSION))
        migrations.stamp_head(conn)

    def _upgrade(self, conn: Connection, version: int) -> None:
        """Migrate a database of schema ``version`` to ``SCHEMA_VERSION`` in ``conn``'s
        transaction, or refuse: newer than this torsim, older than the baseline, read-only."""
        from torsim.db import migrations

        where = sqlite_path(self.url) or self.url
        if version > SCHEMA_VERSION:
            raise TorsimInputError(
                f"database schema version {version} is newer than this torsim's "
                f"{SCHEMA_VERSION}: open it with a newer torsim",
                source=self.url,
            )
        if version < migrations.BASELINE_VERSION:
            raise TorsimInputError(
                f"database schema version {version} is older than any this torsim can upgrade "
                f"(from {migrations.BASELINE_VERSION} on)",
                source=self.url,
            )
        if self.readonly:
            raise TorsimInputError(
                f"database schema version {version} is older than this torsim's "
                f"{SCHEMA_VERSION}: `torsim db upgrade --db {where}` upgrades it in place "
                "(so does any writing command, e.g. `torsim campaign run`)",
                source=self.url,
            )
        from alembic.util import CommandError

        try:
            migrations.upgrade(conn, version)
        except CommandError as exc:  # e.g. a revision this torsim does not know
            raise TorsimInputError(
                f"cannot upgrade database schema version {version}: {exc}", source=self.url
            ) from None
        self.upgraded_from = version

    def _sqlite_wal(self, path: Path) -> None:
        """WAL journal of the database file ``path`` (readers never block the writer);
        persistent in the file, so this changes the file only on its first open. Outside any
        transaction, as SQLite demands.

        Switching needs an exclusive lock. While another process is in its first transaction
        on the still rollback-journalled file, SQLite answers "database is locked" at once
        instead of waiting (it would be a deadlock of two lock upgrades), so retry until the
        busy timeout; that transaction ends within milliseconds.
        """
        deadline = time.monotonic() + SQLITE_BUSY_TIMEOUT_S
        raw = self.engine.raw_connection()
        con = raw.driver_connection
        if not isinstance(con, sqlite3.Connection):  # None only for a closed pooled connection
            raw.close()
            raise RuntimeError(f"expected a sqlite3 connection, got {type(con).__name__}")
        try:
            while True:
                try:
                    con.execute("PRAGMA journal_mode=WAL")
                    return
                except sqlite3.OperationalError as exc:
                    full = "full" in str(exc) or "disk I/O error" in str(exc)
                    if full and nearly_full(path.parent):
                        what = f"the database {path}"
                        raise DiskFull(
                            path,
                            what,
                            "nothing in it changed: no case stored by this run",
                        ) from None
                    if "locked" not in str(exc) or time.monotonic() > deadline:
                        raise TorsimInputError(
                            f"cannot open database '{self.url}': {exc}", source="--db"
                        ) from None
                    time.sleep(0.01)
        finally:
            raw.close()

    def release_connections(self) -> None:
        """Close the connections the store keeps open (a writer keeps one between its
        transactions); the next transaction opens a new one. Before a fork, so that no child
        process inherits an open connection (SQLite: https://sqlite.org/howtocorrupt.html
        §2.6; PostgreSQL: a socket shared with the child)."""
        self.engine.dispose()

    # ------------------------------------------------------------------ writing

    @_reported
    def campaign_id(
        self, name: str, description: str = "", spec: dict | None = None, fresh: bool = False
    ) -> int:
        """The id of campaign ``name``, created if new.

        A name is bound to its definition ``spec``: if the stored one differs (apart from its
        description), this is refused unless ``fresh``, which deletes the campaign's runs and
        stores the new definition, in one transaction.
        """
        return self._with_retries(lambda _: self._campaign_id(name, description, spec, fresh))

    def _campaign_id(self, name: str, description: str, spec: dict | None, fresh: bool) -> int:
        spec = spec or {}
        for attempt in range(2):
            try:
                with Session(self.engine) as s, s.begin():
                    row = s.scalar(select(Campaign).where(Campaign.name == name))
                    if row is None:
                        row = Campaign(
                            name=name,
                            description=description,
                            spec=spec,
                            created_at=datetime.now(UTC),
                        )
                        s.add(row)
                    elif fresh:
                        row.runs.clear()
                        row.spec, row.description = spec, description
                    elif _definition(row.spec) != _definition(spec):
                        raise TorsimInputError(
                            f"campaign '{name}' is stored in {self.url} with another definition "
                            f"(differs in {', '.join(_differences(row.spec, spec))}); run with "
                            "--fresh to replace it and its runs, or give the campaign a new name",
                            source="campaign",
                        )
                    s.flush()
                    return row.id
            except IntegrityError:
                # PostgreSQL: another process created the same campaign row meanwhile
                if attempt:
                    raise
        raise AssertionError("unreachable")

    @_reported
    def delete_runs(self, name: str) -> int:
        """Remove every run of campaign ``name``; returns how many."""
        with Session(self.engine) as s, s.begin():
            camp = s.scalar(select(Campaign).where(Campaign.name == name))
            if camp is None:
                return 0
            n = len(camp.runs)
            camp.runs.clear()
            return n

    @_reported
    def failed_hashes(self, campaign_id: int) -> dict[str, str]:
        """The stored failed cases of campaign ``campaign_id``: parameter hash → error."""

        def read(_: bool) -> dict[str, str]:
            with Session(self.engine) as s:
                query = select(Run.param_hash, Run.error).where(
                    Run.campaign_id == campaign_id, Run.status == "failed"
                )
                return {h: e or "" for h, e in s.execute(query)}

        return self._with_retries(read)

    @_reported
    def stored_hashes(self, campaign_id: int) -> set[str]:
        def read(_: bool) -> set[str]:
            with Session(self.engine) as s:
                query = select(Run.param_hash).where(Run.campaign_id == campaign_id)
                return set(s.scalars(query))

        return self._with_retries(read)

    def _with_retries(self, attempt: Callable[[bool], Any]) -> Any:
        """``attempt(retry)``, again while a PostgreSQL connection is lost, for ``retry_for``
        seconds with waits doubling from ``RETRY_FIRST_WAIT_S`` to ``RETRY_MAX_WAIT_S``; a
        resource that ran out (:func:`resource_error`: the disk, the server) is raised as
        :class:`ResourceExhausted`, any other error as it is."""
        t0 = time.monotonic()
        pause, k = RETRY_FIRST_WAIT_S, 0
        while True:
            try:
                answer = attempt(k > 0)
            except DBAPIError as exc:
                waited = time.monotonic() - t0
                lost = self.backend == "postgresql" and connection_lost(exc)
                if lost and waited < self.retry_for:
                    if self.on_wait is not None:
                        self.on_wait(
                            f"lost the database server {server_text(self.url)} "
                            f"({driver_line(exc)}): waiting for it, {waited:.0f} s of "
                            f"{self.retry_for:g} s (--retry-for)"
                        )
                    time.sleep(min(pause, self.retry_for - waited))
                    pause, k = min(2 * pause, RETRY_MAX_WAIT_S), k + 1
                    continue
                lack = resource_error(exc, self.url)
                if lack is None:
                    raise
                if k and not isinstance(lack, DiskFull):
                    tried = f"{k + 1} attempts over {waited:.1f} s"
                    lack = ResourceExhausted(f"{lack} after {tried}")
                raise lack from None
            if k and self.on_wait is not None:
                back = time.monotonic() - t0
                self.on_wait(f"the database server {server_text(self.url)} is back ({back:.0f} s)")
            return answer

    @_reported
    def add_result(
        self, campaign_id: int, result: dict, replace: set[str] | frozenset[str] = frozenset()
    ) -> bool:
        """Store one finished case (run, parameters, events) in one transaction.

        Returns False if the case was already stored (same campaign and hash) — also by another
        process running the same campaign at the same time: never twice. A stored *failed*
        run of a hash in ``replace`` (a case run again) is replaced, in the same transaction.
        A lost PostgreSQL connection is retried (``retry_for``): a retry after a commit that
        did reach the server finds the row it stored itself — same ``wall_time_s``, measured
        anew by every run of a case — and returns True, still once.
        """
        return self._with_retries(
            lambda retry: self._add_result(campaign_id, result, retry, replace)
        )

    def _add_result(
        self, campaign_id: int, result: dict, retry: bool, replace: set[str] | frozenset[str]
    ) -> bool:
        try:
            with Session(self.engine) as s, s.begin():
                exists = s.execute(
                    select(Run.id, Run.wall_time_s, Run.status).where(
                        Run.campaign_id == campaign_id, Run.param_hash == result["param_hash"]
                    )
                ).first()
                if exists is not None:
                    if retry and exists.wall_time_s == result.get("wall_time_s"):
                        return True  # our own commit, which reached the server
                    if exists.status != "failed" or result["param_hash"] not in replace:
                        return False
                    s.delete(s.get_one(Run, exists.id))  # its children by the ORM's cascade
                    s.flush()
                s.add(_run_row(campaign_id, result))
        except IntegrityError:
            # PostgreSQL, READ COMMITTED: another process committed the same case between our
            # select and insert; the unique (campaign_id, param_hash) constraint kept it once
            if result["param_hash"] in self.stored_hashes(campaign_id):
                return False
            raise
        return True

    @_reported
    def add_measured_run(self, campaign: str, record: dict, description: str = "") -> dict:
        """Store one imported ride (run, parameters, events) in one transaction.

        ``record`` has the run's columns (``param_hash``, ``source_hash``, ``params``,
        ``speed_kmh``, ``summary``, ``events``, versions). A file whose ``source_hash`` is
        already stored (in any campaign) is not stored again: returns ``{"stored": False,
        "run_id", "campaign"}`` of the stored one. A campaign holding simulated runs is refused
        (``campaign run --fresh`` would delete the import with them).
        """
        with Session(self.engine) as s, s.begin():
            hit = s.execute(
                select(Run.id, Campaign.name)
                .join(Campaign, Campaign.id == Run.campaign_id)
                .where(Run.source_hash == record["source_hash"])
            ).first()
            if hit is not None:
                return {"stored": False, "run_id": hit[0], "campaign": hit[1]}
            camp = s.scalar(select(Campaign).where(Campaign.name == campaign))
            if camp is None:
                camp = Campaign(
                    name=campaign,
                    description=description,
                    spec={"origin": "measured"},
                    created_at=datetime.now(UTC),
                )
                s.add(camp)
                s.flush()
            elif s.scalar(
                select(Run.id).where(Run.campaign_id == camp.id, Run.origin != "measured")
            ):
                raise TorsimInputError(
                    f"campaign '{campaign}' holds simulated runs; import measured rides into a "
                    "campaign of their own",
                    source="--campaign",
                )
            index = s.execute(
                select(func.count(Run.id)).where(Run.campaign_id == camp.id)
            ).scalar_one()
            summary = record.get("summary") or {}
            run = Run(
                campaign_id=camp.id,
                case_index=int(index),
                param_hash=record["param_hash"],
                status="done",
                params=record["params"],
                origin="measured",
                source_hash=record["source_hash"],
                speed_kmh=record.get("speed_kmh"),
                condition=record.get("condition"),
                **_summary_columns(summary),
                wall_time_s=record.get("wall_time_s"),
                torsim_version=record["torsim_version"],
                exudyn_version=record.get("exudyn_version", ""),
                finished_at=datetime.now(UTC),
            )
            _add_children(run, record["params"], summary, record.get("events", []))
            s.add(run)
            s.flush()
            return {"stored": True, "run_id": run.id, "campaign": campaign}

    # ------------------------------------------------------------------ reading

    @_reported
    def query(self, sql: str, timeout: float = DEFAULT_QUERY_TIMEOUT_S) -> pd.DataFrame:
        """Run a user's SQL: one read-only statement, stopped after ``timeout`` seconds.

        Anything else — a write, DDL, several statements, ATTACH, COPY, a PRAGMA with a value —
        is a TorsimInputError with the reason (see :mod:`torsim.db.readonly`).
        """
        if not (timeout > 0 and math.isfinite(timeout)):
            raise TorsimInputError(
                f"must be a positive number of seconds, got {timeout}", source="--timeout"
            )
        user_sql.check_statement(sql)
        if self.backend == "sqlite":
            # a writing store's connections may write: user SQL goes through a mode=ro one
            engine = self.engine if self.readonly else make_engine(self.url, readonly=True)
            return user_sql.query_sqlite(engine, sql, timeout)
        if self.backend == "postgresql":
            return user_sql.query_postgres(self.engine, sql, timeout)
        raise TorsimInputError(
            f"db query supports SQLite and PostgreSQL, not {self.backend}", source="--db"
        )

    def _read(self, sql: str, params: dict | None = None) -> pd.DataFrame:
        """torsim's own SELECTs (``:name`` placeholders bound from ``params``)."""
        with self.engine.connect() as conn:
            try:
                result = conn.execute(text(sql), params or {})
                return pd.DataFrame(result.fetchall(), columns=list(result.keys()))
            finally:
                conn.rollback()

    @_reported
    def campaign_spec(self, name: str) -> dict | None:
        """The definition stored with campaign ``name``; None if there is no such campaign."""
        with Session(self.engine) as s:
            return s.scalar(select(Campaign.spec).where(Campaign.name == name))

    @_reported
    def has_campaign(self, name: str) -> bool:
        with Session(self.engine) as s:
            return s.scalar(select(Campaign.id).where(Campaign.name == name)) is not None

    @_reported
    def failure_kinds(self, name: str) -> dict[str, int]:
        """Failed runs of campaign ``name`` by kind: ``outside`` (a dead worker, the memory cap:
        run again by a plain rerun) and ``own`` (the case's physics or input: ``--retry-failed``);
        see ``torsim.errors.OUTSIDE_FAILURES``."""
        frame = self._read(
            "select r.error from runs r join campaigns c on c.id = r.campaign_id"
            " where c.name = :name and r.status = 'failed'",
            {"name": name},
        )
        outside = sum(failed_outside(e) for e in frame["error"]) if len(frame) else 0
        return {"outside": outside, "own": len(frame) - outside}

    @_reported
    def status(self, name: str) -> dict:
        """Counts of runs by status for campaign ``name``."""
        frame = self._read(
            "select r.status, count(*) as n from runs r join campaigns c on c.id = r.campaign_id"
            " where c.name = :name group by r.status",
            {"name": name},
        )
        return dict(zip(frame["status"], frame["n"].astype(int), strict=True)) if len(frame) else {}

    @_reported
    def events(self, name: str) -> pd.DataFrame:
        """Every event of campaign ``name`` with its run's columns and its further metrics
        (``event_metrics``, one column each)."""
        return self._with_metrics(
            name,
            "select e.*, r.speed_kmh, r.adhesion_drop, r.train_mass_t, r.condition, r.params,"
            " r.case_index from events e join runs r on r.id = e.run_id join campaigns c"
            " on c.id = r.campaign_id where c.name = :name and r.status = 'done'"
            " order by r.case_index, e.time_s",
            "select m.event_id as owner, m.name, m.value, m.text from event_metrics m"
            " join events e on e.id = m.event_id join runs r on r.id = e.run_id",
        )

    @_reported
    def runs(self, name: str) -> pd.DataFrame:
        """Every run of campaign ``name`` with its further metrics (``run_metrics``)."""
        return self._with_metrics(
            name,
            "select r.* from runs r join campaigns c on c.id = r.campaign_id"
            " where c.name = :name order by r.case_index",
            "select m.run_id as owner, m.name, m.value, m.text from run_metrics m"
            " join runs r on r.id = m.run_id",
        )

    def _with_metrics(self, name: str, rows: str, metrics: str) -> pd.DataFrame:
        """The rows of campaign ``name`` that the SELECT ``rows`` reads, with their further
        metrics (one column each, :func:`_with_further`): ``metrics`` selects (owner, name,
        value, text) up to the owner's run ``r``; here joined on to the campaign."""
        params = {"name": name}
        frame = self._read(rows, params)
        further = self._read(
            f"{metrics} join campaigns c on c.id = r.campaign_id where c.name = :name", params
        )
        return _with_further(frame, further)

    @_reported
    def wheelsets(self, name: str) -> pd.DataFrame:
        """The driven wheelsets of campaign ``name``'s runs on a vehicle of several
        (``run_wheelsets``: run_id, position, name, offset_m, static_load_n, drive)."""
        return self._read(
            "select w.* from run_wheelsets w join runs r on r.id = w.run_id"
            " join campaigns c on c.id = r.campaign_id where c.name = :name"
            " order by w.run_id, w.position",
            {"name": name},
        )


def _run_row(campaign_id: int, result: dict) -> Run:
    """The ORM rows of one finished case (a whole vehicle's wheelsets into run_wheelsets)."""
    summary = dict(result.get("summary") or {})
    wheelsets = summary.pop("wheelsets", None) or []
    varied = result["params"]
    run = Run(
        campaign_id=campaign_id,
        case_index=result["case_index"],
        param_hash=result["param_hash"],
        status=result["status"],
        error=result.get("error"),
        params=varied,
        speed_kmh=result.get("speed_kmh"),
        adhesion_drop=result.get("adhesion_drop"),
        train_mass_t=result.get("train_mass_t"),
        condition=result.get("condition"),
        seed=result.get("seed"),
        **_summary_columns(summary),
        wall_time_s=result.get("wall_time_s"),  # the whole case's, not the summary's
        simulated_s=result.get("simulated_s"),
        torsim_version=result["torsim_version"],
        exudyn_version=result["exudyn_version"],
        finished_at=datetime.now(UTC),
    )
    _add_children(run, varied, summary, result.get("events", []))
    run.wheelsets.extend(RunWheelset(**row) for row in wheelsets)
    return run


def _summary_columns(summary: dict) -> dict:
    """The core run metrics of ``summary`` that are columns of ``runs`` (NaN → NULL); the
    case's own wall time (simulation and analysis) is set by the caller. A key no metric
    declares raises :class:`UndeclaredMetric`."""
    metrics.check_declared("run", summary, "the run's summary")
    core = metrics.declared("run")
    return {
        k: metrics.column_value(v)
        for k, v in summary.items()
        if core[k].column and k != "wall_time_s"
    }


def _add_children(run: Run, params: dict, summary: dict, events: list[dict]) -> None:
    """A run's parameter rows (numbers as ``value``, the rest as ``text``), further run
    metrics, and event rows: core metrics into columns (NaN → NULL), further ones as
    ``event_metrics`` rows. A key no metric declares raises :class:`UndeclaredMetric`."""
    for name, value in params.items():
        num = (
            float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None
        )
        run.parameters.append(
            RunParameter(name=name, value=num, text=None if num is not None else str(value))
        )
    for row in metrics.long_rows("run", summary, "the run's summary"):
        run.metrics.append(RunMetric(**row))
    declared = metrics.declared("event")
    for e in events:
        further = metrics.long_rows("event", e, "an event")  # checks every key first
        event = EventRow(**{k: metrics.column_value(v) for k, v in e.items() if declared[k].column})
        event.metrics.extend(EventMetric(**row) for row in further)
        run.events.append(event)


def _with_further(frame: pd.DataFrame, further: pd.DataFrame) -> pd.DataFrame:
    """``frame`` (rows with an ``id``) with the long ``further`` metrics (owner, name, value,
    text) pivoted into one column per name; NaN where a row has no such metric."""
    if further.empty:
        return frame
    value = further["text"].where(further["text"].notna(), further["value"])
    wide = further.assign(value=value).pivot(index="owner", columns="name", values="value")
    wide.columns.name = None
    return frame.merge(wide, left_on="id", right_index=True, how="left")


def _definition(spec: dict | None) -> dict:
    return {k: v for k, v in (spec or {}).items() if k not in _DEFINITION_IGNORES}


def _differences(stored: dict | None, new: dict) -> list[str]:
    a, b = _definition(stored), _definition(new)
    return sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k)) or ["its content"]


def _reason(exc: DBAPIError) -> str:
    """The driver's message, first line only."""
    return str(exc.orig).strip().splitlines()[0] if exc.orig is not None else str(exc)
