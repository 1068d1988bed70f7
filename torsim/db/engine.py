"""Opening a database: the ``--db`` URL, the SQLAlchemy engine, JSON that survives both backends.

SQLite (the default, a file) and PostgreSQL (``postgresql+psycopg://…``, ``pip install
'torsim[postgres]'``) are the two backends torsim is tested on.

SQLite connections are made here, not by SQLAlchemy's URL parser, so that

* every transaction of a writing store is ``BEGIN IMMEDIATE``: it takes the write lock at its
  start and waits for it (busy timeout 60 s). A deferred transaction that reads and then writes
  fails at once with "database is locked" when another process committed in between — the
  busy handler is not called for that conflict (https://sqlite.org/lang_transaction.html);
* pysqlite's own transaction handling is off (``isolation_level=None``): pysqlite does not open
  a transaction before DDL, so the schema would otherwise be created statement by statement;
  with it off, the ``BEGIN IMMEDIATE`` above makes the whole creation one transaction;
* a read-only store opens the file with ``mode=ro`` (SQLite URI): it cannot write the database
  or change its journal mode, whatever runs on it.
"""

from __future__ import annotations

import json
import math
import os
import re
import sqlite3
from pathlib import Path
from typing import Any
from urllib.parse import quote

from sqlalchemy import create_engine, event
from sqlalchemy.engine import Engine
from sqlalchemy.exc import ArgumentError, NoSuchModuleError
from sqlalchemy.pool import NullPool

from torsim.errors import TorsimInputError

DEFAULT_DB = "torsim.db"
SQLITE_BUSY_TIMEOUT_S = 60.0

# Non-finite floats in JSON columns (e.g. a varied ``vehicle.wheel.transverse_radius = inf``):
# standard JSON has no Infinity/NaN — PostgreSQL's json type refuses Python's ``Infinity``
# token, SQLite's json functions call it malformed — so each is stored as a one-key object
# {"$float": "inf" | "-inf" | "nan"} and turned back into the float when read. (A plain string
# "inf" would come back as a float wherever it stood, e.g. a campaign named "inf".)
_FLOAT_TAG = "$float"
_NONFINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def resolve_url(db: str | None = None) -> str:
    """``--db`` → SQLAlchemy URL: a URL as given, a path as SQLite; default TORSIM_DB or
    ``torsim.db`` in the working directory."""
    db = db or os.environ.get("TORSIM_DB") or DEFAULT_DB
    if "://" in db:
        return db
    try:
        path = Path(db).expanduser()
    except RuntimeError:  # '~nouser/x.db': no such user, no home to expand
        raise TorsimInputError(
            f"cannot expand '{db}': no such user or home directory", source="--db"
        ) from None
    return f"sqlite:///{path.resolve()}"


def sqlite_path(url: str) -> Path | None:
    """The file of a ``sqlite:///`` URL (None for other URLs and in-memory databases)."""
    m = re.match(r"sqlite(\+\w+)?:///([^?]*)", url)
    return Path(m.group(2)) if m and m.group(2) and m.group(2) != ":memory:" else None


def _encode(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return {_FLOAT_TAG: "nan" if math.isnan(obj) else ("inf" if obj > 0 else "-inf")}
    if isinstance(obj, dict):
        return {k: _encode(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_encode(v) for v in obj]
    return obj


def _decode_object(obj: dict) -> Any:
    if len(obj) == 1 and obj.get(_FLOAT_TAG) in _NONFINITE:
        return _NONFINITE[obj[_FLOAT_TAG]]
    return obj


def json_dumps(obj: Any) -> str:
    """JSON for both backends: non-finite floats tagged (see ``_FLOAT_TAG``)."""
    return json.dumps(_encode(obj), allow_nan=False)


def json_loads(text: str) -> Any:
    """Inverse of :func:`json_dumps`; also reads the ``Infinity`` of older SQLite files."""
    return json.loads(text, object_hook=_decode_object)


def make_engine(url: str, readonly: bool) -> Engine:
    """The engine for ``url``; a bad URL or a missing driver is a clean ``--db`` error."""
    path = sqlite_path(url)
    kwargs: dict[str, Any] = {"json_serializer": json_dumps, "json_deserializer": json_loads}
    try:
        if path is not None:
            # a new connection per transaction (cheap for SQLite): the parent holds no open
            # connection when it forks its workers
            engine = create_engine(
                "sqlite://",
                creator=lambda: _sqlite_connect(path, readonly),
                poolclass=NullPool,
                **kwargs,
            )
        else:
            engine = create_engine(url, **kwargs)
    except (ArgumentError, NoSuchModuleError) as exc:
        raise TorsimInputError(f"cannot open database URL '{url}': {exc}", source="--db") from None
    except ImportError as exc:  # e.g. mysql:// without its driver installed
        raise TorsimInputError(
            f"cannot open database URL '{url}': its driver is not installed ({exc.name}); "
            "torsim is tested on SQLite and on PostgreSQL (pip install 'torsim[postgres]')",
            source="--db",
        ) from None
    if path is not None:
        begin = "BEGIN" if readonly else "BEGIN IMMEDIATE"
        event.listen(engine, "begin", lambda conn: conn.exec_driver_sql(begin))
    return engine


def _sqlite_connect(path: Path, readonly: bool) -> sqlite3.Connection:
    if readonly:
        target, uri = f"file:{quote(str(path))}?mode=ro", True
    else:
        target, uri = str(path), False
    con = sqlite3.connect(
        target,
        uri=uri,
        timeout=SQLITE_BUSY_TIMEOUT_S,
        isolation_level=None,  # transactions are begun by the engine's "begin" event
        check_same_thread=False,  # the pool hands connections between threads (Dask client)
    )
    con.execute("PRAGMA foreign_keys=ON")
    return con
