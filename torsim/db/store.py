"""The store: opens the database, checks its schema, writes finished cases, answers queries.

One writer (the runner's parent process) commits each finished case — its run row, parameters
and events — in one transaction, so a kill at any moment loses at most the cases in flight.
SQLite runs in WAL mode with foreign keys on and a 60 s busy timeout, so that two campaigns can
write to the same file at once. The schema version is recorded in ``schema_info`` and checked
on open; a database of another version is refused with a clear message (future schema changes
come with Alembic migrations).
"""

from __future__ import annotations

import math
import os
import re
from datetime import UTC, datetime
from pathlib import Path

import pandas as pd
from sqlalchemy import create_engine, event, select, text
from sqlalchemy.engine import Engine
from sqlalchemy.exc import ArgumentError, DBAPIError, NoSuchModuleError, SQLAlchemyError
from sqlalchemy.orm import Session

from torsim.db.models import (
    SCHEMA_VERSION,
    Base,
    Campaign,
    EventRow,
    Run,
    RunParameter,
    SchemaInfo,
)
from torsim.errors import TorsimInputError

DEFAULT_DB = "torsim.db"


def resolve_url(db: str | None = None) -> str:
    """``--db`` → SQLAlchemy URL: a URL as given, a path as SQLite; default TORSIM_DB or
    ``torsim.db`` in the working directory."""
    db = db or os.environ.get("TORSIM_DB") or DEFAULT_DB
    if "://" in db:
        return db
    return f"sqlite:///{Path(db).expanduser().resolve()}"


def _sqlite_path(url: str) -> Path | None:
    m = re.match(r"sqlite(\+\w+)?:///(.*)", url)
    return Path(m.group(2)) if m and m.group(2) and m.group(2) != ":memory:" else None


class Store:
    """A campaign database. ``create=False`` refuses to create a missing SQLite file."""

    def __init__(self, db: str | None = None, create: bool = True):
        self.url = resolve_url(db)
        path = _sqlite_path(self.url)
        if path is not None:
            if not path.exists() and not create:
                raise TorsimInputError(f"no database at {path}", source="--db")
            if not path.parent.is_dir():
                raise TorsimInputError(
                    f"cannot open {path}: folder {path.parent} does not exist", source="--db"
                )
        try:
            self.engine: Engine = create_engine(self.url)
        except (ArgumentError, NoSuchModuleError) as exc:
            raise TorsimInputError(
                f"cannot open database URL '{self.url}': {exc}", source="--db"
            ) from None
        if self.engine.dialect.name == "sqlite":
            event.listen(self.engine, "connect", _sqlite_pragmas)
        try:
            self._check_schema(create)
        except DBAPIError as exc:
            raise TorsimInputError(
                f"cannot open database '{self.url}': {exc.orig}", source="--db"
            ) from None

    def _check_schema(self, create: bool) -> None:
        with self.engine.begin() as conn:
            has = self.engine.dialect.has_table(conn, "schema_info")
            if not has:
                if not create:
                    raise TorsimInputError(f"'{self.url}' is not a torsim database", source="--db")
                Base.metadata.create_all(conn)
                conn.execute(SchemaInfo.__table__.insert().values(id=1, version=SCHEMA_VERSION))
                return
            version = conn.execute(select(SchemaInfo.version)).scalar()
        if version != SCHEMA_VERSION:
            raise TorsimInputError(
                f"database schema version {version}, this torsim needs {SCHEMA_VERSION}",
                source=self.url,
            )

    # ------------------------------------------------------------------ writing

    def campaign_id(self, name: str, description: str = "", spec: dict | None = None) -> int:
        """The id of campaign ``name``, created if new."""
        with Session(self.engine) as s, s.begin():
            row = s.scalar(select(Campaign).where(Campaign.name == name))
            if row is None:
                row = Campaign(
                    name=name,
                    description=description,
                    spec=spec or {},
                    created_at=datetime.now(UTC),
                )
                s.add(row)
                s.flush()
            return row.id

    def delete_runs(self, name: str) -> int:
        """Remove every run of campaign ``name`` (``--fresh``); returns how many."""
        with Session(self.engine) as s, s.begin():
            camp = s.scalar(select(Campaign).where(Campaign.name == name))
            if camp is None:
                return 0
            n = len(camp.runs)
            camp.runs.clear()
            return n

    def stored_hashes(self, campaign_id: int) -> set[str]:
        with Session(self.engine) as s:
            return set(s.scalars(select(Run.param_hash).where(Run.campaign_id == campaign_id)))

    def add_result(self, campaign_id: int, result: dict) -> bool:
        """Store one finished case (run, parameters, events) in one transaction.

        Returns False if the case was already stored (same campaign and hash): never twice.
        """
        summary = result.get("summary") or {}
        varied = result["params"]
        with Session(self.engine) as s, s.begin():
            exists = s.scalar(
                select(Run.id).where(
                    Run.campaign_id == campaign_id, Run.param_hash == result["param_hash"]
                )
            )
            if exists is not None:
                return False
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
                speed_end_kmh=summary.get("speed_end_kmh"),
                max_total_tangential_force_kn=summary.get("max_total_tangential_force_kn"),
                axle_torque_peak_nm=summary.get("axle_torque_peak_nm"),
                controller_switches=summary.get("controller_switches"),
                wall_time_s=result.get("wall_time_s"),
                simulated_s=result.get("simulated_s"),
                torsim_version=result["torsim_version"],
                exudyn_version=result["exudyn_version"],
                finished_at=datetime.now(UTC),
            )
            for name, value in varied.items():
                num = (
                    float(value)
                    if isinstance(value, int | float) and not isinstance(value, bool)
                    else None
                )
                run.parameters.append(
                    RunParameter(name=name, value=num, text=None if num is not None else str(value))
                )
            columns = set(EventRow.__table__.columns.keys()) - {"id", "run_id"}
            for e in result.get("events", []):
                row = {
                    k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                    for k, v in e.items()
                    if k in columns
                }  # NaN → NULL
                run.events.append(EventRow(**row))
            s.add(run)
        return True

    # ------------------------------------------------------------------ reading

    def query(self, sql: str, params: dict | None = None) -> pd.DataFrame:
        """Run read-only SQL (``:name`` placeholders bound from ``params``); a failing statement
        is a TorsimInputError with the reason."""
        sqlite = self.engine.dialect.name == "sqlite"
        with self.engine.connect() as conn:
            try:
                if sqlite:
                    conn.exec_driver_sql("PRAGMA query_only = ON")
                result = conn.execute(text(sql), params or {})
                frame = (
                    pd.DataFrame(result.fetchall(), columns=list(result.keys()))
                    if result.returns_rows
                    else pd.DataFrame()
                )
            except (SQLAlchemyError, ValueError) as exc:
                msg = getattr(exc, "orig", None) or exc
                raise TorsimInputError(f"SQL failed: {msg}", source="db query") from None
            finally:
                conn.rollback()  # read-only: never commit anything
                if sqlite:
                    conn.exec_driver_sql("PRAGMA query_only = OFF")
                    conn.rollback()
        return frame

    def campaign_spec(self, name: str) -> dict:
        """The definition stored with campaign ``name``."""
        with Session(self.engine) as s:
            return s.scalar(select(Campaign.spec).where(Campaign.name == name))

    def has_campaign(self, name: str) -> bool:
        with Session(self.engine) as s:
            return s.scalar(select(Campaign.id).where(Campaign.name == name)) is not None

    def status(self, name: str) -> dict:
        """Counts of runs by status for campaign ``name``."""
        frame = self.query(
            "select r.status, count(*) as n from runs r join campaigns c on c.id = r.campaign_id"
            " where c.name = :name group by r.status",
            {"name": name},
        )
        return dict(zip(frame["status"], frame["n"].astype(int), strict=True)) if len(frame) else {}

    def events(self, name: str) -> pd.DataFrame:
        """Every event of campaign ``name`` with its run's columns."""
        return self.query(
            "select e.*, r.speed_kmh, r.adhesion_drop, r.train_mass_t, r.condition, r.params,"
            " r.case_index from events e join runs r on r.id = e.run_id join campaigns c"
            " on c.id = r.campaign_id where c.name = :name and r.status = 'done'"
            " order by r.case_index, e.time_s",
            {"name": name},
        )

    def runs(self, name: str) -> pd.DataFrame:
        """Every run of campaign ``name``."""
        return self.query(
            "select r.* from runs r join campaigns c on c.id = r.campaign_id"
            " where c.name = :name order by r.case_index",
            {"name": name},
        )


def _sqlite_pragmas(dbapi_conn, _record) -> None:
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA journal_mode=WAL")
    cur.execute("PRAGMA foreign_keys=ON")
    cur.execute("PRAGMA busy_timeout=60000")
    cur.close()
