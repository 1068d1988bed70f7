"""What the reliability probes R1–R6 share (benchmarks/reliability.py, benchmarks/exhaustion.py):
the probe campaigns, the stored numbers compared after a fault, reading a database by SQLite path
or SQLAlchemy URL, and the processes still alive. The lowest of the three: it imports neither."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

CAMPAIGN = """
name = "{name}"
description = "reliability probe: short adhesion drops"
scenario = "adhesion_step"
[set]
"scenario.duration" = {duration}
"scenario.output_step" = 2.0e-4
[grid]
"scenario.adhesion_drop" = {drops}
"""
NUMBERS = (
    "select r.param_hash, r.status, r.axle_torque_peak_nm, e.wheel, e.time_s, e.d_mu, e.d_vs,"
    " e.dt_max, e.mt_first_max, e.mt_abs_max, e.frequency_hz, e.vogel_mt, e.stress_mpa"
    " from runs r left join events e on e.run_id = r.id order by r.param_hash, e.wheel, e.time_s"
)


def write_campaign(folder: Path, name: str, drops: list[float], duration: float) -> Path:
    """A probe campaign ``name``: one ``adhesion_step`` case per drop, ``duration`` [s] each."""
    path = folder / f"{name}.toml"
    path.write_text(CAMPAIGN.format(name=name, drops=json.dumps(drops), duration=duration))
    return path


def rows(db: str | Path, sql: str) -> list[tuple]:
    """Rows of ``sql`` on a SQLite path or a SQLAlchemy URL."""
    db = str(db)
    if "://" not in db:
        con = sqlite3.connect(db, timeout=30)
        try:
            return con.execute(sql).fetchall()
        finally:
            con.close()
    from sqlalchemy import create_engine, text

    engine = create_engine(db)
    try:
        with engine.connect() as conn:
            return [tuple(r) for r in conn.execute(text(sql))]
    finally:
        engine.dispose()


def has_schema(db: str) -> bool:
    """Whether torsim's schema exists in ``db`` (False while it is not created yet)."""
    try:
        rows(db, "select 1 from schema_info")
        return True
    except Exception:  # noqa: BLE001 — not created yet
        return False


def count_runs(db: str) -> int:
    """Stored runs; 0 while the file or its schema does not exist (killed before creation)."""
    try:
        return rows(db, "select count(*) from runs")[0][0]
    except Exception:  # noqa: BLE001 — no schema yet
        return 0


def new_server_database(server_url: str, name: str) -> str:
    """The URL of database ``name`` created empty on the PostgreSQL server of ``server_url``
    (one of that name before is dropped, its connections ended)."""
    from sqlalchemy import create_engine, make_url, text

    url = make_url(server_url)
    admin = create_engine(url, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(text(f'drop database if exists "{name}" with (force)'))
        conn.execute(text(f'create database "{name}"'))
    admin.dispose()
    return url.set(database=name).render_as_string(hide_password=False)


def live_processes(field: int, value: int) -> list[int]:
    """Live (non-zombie) processes whose /proc stat ``field`` (after the name: 0 state, 1 ppid,
    2 pgrp, 3 session) is ``value`` (Linux /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[field]) == value and fields[0] != "Z":
            found.append(int(stat.parent.name))
    return found
