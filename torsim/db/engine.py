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
  or change its journal mode, whatever runs on it. A file it could not write anyway (another
  user's, a read-only folder or mount) is opened ``immutable=1``: SQLite then needs no
  ``-shm``/``-journal`` beside it. A file with a journal a killed writer left behind (a hot
  ``-journal``, or a ``-wal`` it cannot recover in place) is read from a copy in a temporary
  folder, where SQLite rolls the journal back: the answer is the last committed state and the
  file is not touched (:func:`reader_target`);
* a writing connection to a file in WAL mode commits with ``synchronous=NORMAL`` (no fsync per
  commit; see ``_sqlite_connect`` and docs/guide/database.md).

PostgreSQL connections are checked before use (``pool_pre_ping``: a connection the server
dropped while the campaign computed — a restart — is replaced, not failed on), time out when
the server cannot be reached (``connect_timeout`` 10 s) and notice a network that is gone
(TCP keepalives, ``tcp_user_timeout`` 30 s); a URL's own settings of these win.

:func:`resource_error` tells a resource that ran out (a full disk, a lost server) from other
database errors, for one clear line instead of a driver's traceback.
"""

from __future__ import annotations

import contextlib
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
from sqlalchemy.exc import ArgumentError, DBAPIError, NoSuchModuleError
from sqlalchemy.pool import NullPool

from torsim.errors import ResourceExhausted, TorsimInputError

DEFAULT_DB = "torsim.db"
SQLITE_BUSY_TIMEOUT_S = 60.0
# PRAGMA quick_check on open (O(file size): ~9 ms per MiB measured, 0.6 s at the limit) up to
# this size [bytes]; a damaged page of a larger file is met as an error where it is read
# (:func:`damage_error`)
QUICK_CHECK_MAX_BYTES = 64 * 2**20
_SQLITE_URL = re.compile(r"sqlite(\+\w+)?://(?P<slash>/?)(?P<database>[^?]*)(?P<query>\?.*)?$")


class DatabaseDamaged(TorsimInputError):
    """A database file whose pages or stored texts are not what SQLite wrote (a disk error,
    bytes overwritten): refused in one line, nothing written to it."""

    def __init__(self, path: Path | str, why: str):
        super().__init__(
            f"the database file {path} is damaged ({why}); nothing was written to it — restore "
            "it from a copy or give another --db",
            source="--db",
        )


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


def sqlite_in_memory(url: str) -> bool:
    """Whether ``url`` is an in-memory SQLite database (``sqlite://``, ``sqlite:///:memory:``,
    ``mode=memory``): gone when the process ends."""
    m = _SQLITE_URL.match(url)
    if m is None:
        return False
    database, query = m.group("database"), m.group("query") or ""
    return (
        (not m.group("slash") and not database)
        or database == ":memory:"
        or ("mode=memory" in query)
    )


def check_url(url: str, writing: bool) -> None:
    """Refuse a SQLite URL that names no file: ``sqlite:///`` (an empty path, which SQLAlchemy
    would take for an in-memory database) always; an in-memory one for a command that stores."""
    m = _SQLITE_URL.match(url)
    if m is None:
        return
    if m.group("slash") and not m.group("database"):
        raise TorsimInputError(
            f"'{url}' names no file; expected sqlite:///relative/path.db, "
            "sqlite:////absolute/path.db or a plain file path",
            source="--db",
        )
    if writing and sqlite_in_memory(url):
        raise TorsimInputError(
            f"'{url}' is an in-memory database, gone when this command ends: a campaign "
            "needs a database file (a path, sqlite:///path.db) or a server "
            "(postgresql+psycopg://…)",
            source="--db",
        )


def _sidecar(path: Path, suffix: str) -> Path:
    return path.with_name(path.name + suffix)


def _nonempty(path: Path) -> bool:
    try:
        return path.stat().st_size > 0
    except OSError:
        return False


def writable_reason(path: Path) -> str | None:
    """Why this process cannot write the SQLite file ``path`` (or create it), or None. SQLite
    writes its journal (``-journal``, ``-wal``, ``-shm``) beside the file, so its folder must
    be writable too."""
    import stat

    folder = path.parent
    if not folder.is_dir():
        return None  # the store names a missing folder itself
    with contextlib.suppress(OSError):
        if os.statvfs(folder).f_flag & os.ST_RDONLY:
            return f"it is on a read-only filesystem ({folder})"
    user = _user()
    for target, what in ((path, "the file"), (folder, f"its folder {folder}")):
        if target is path and not path.exists():
            continue
        if not os.access(target, os.W_OK | (os.X_OK if target is folder else 0)):
            st = target.stat()
            why = f"{what} is not writable by user {user} (owner {_owner(st.st_uid)}, "
            why += f"{stat.filemode(st.st_mode)})"
            if target is folder:
                why += ", and SQLite writes its journal beside the database"
            return why
    return None


def _user() -> str:
    return _owner(os.geteuid())


def _owner(uid: int) -> str:
    try:
        import pwd

        return pwd.getpwuid(uid).pw_name
    except (ImportError, KeyError):
        return str(uid)


def reader_target(path: Path) -> tuple[Path, str, str | None]:
    """Where and how a read-only store opens the SQLite file ``path``: (file, SQLite URI
    query, a note for the user or None).

    * ``mode=ro``: the usual case (a file this process could write; SQLite may use its
      ``-shm`` beside it).
    * a copy in a temporary folder, when a killed writer left a journal: a hot ``-journal``
      (a kill during the schema's creation, the only transaction in rollback mode) makes
      ``mode=ro`` fail ("attempt to write a readonly database"), and a ``-wal`` next to a file
      that cannot be written cannot be read in place. SQLite rolls the copy's journal back (or
      recovers its WAL); the answer is the last committed state.
    * ``immutable=1``: a file this process cannot write (another user's, a read-only folder or
      mount) with no journal: SQLite reads it without any lock or ``-shm`` file.
    """
    journal, wal = _sidecar(path, "-journal"), _sidecar(path, "-wal")
    cannot_write = writable_reason(path) is not None
    if _nonempty(journal) or (cannot_write and _nonempty(wal)):
        left = journal if _nonempty(journal) else wal
        copy = _snapshot(path, (journal, wal))
        note = (
            f"{path} has the journal of an unfinished write ({left.name}, left by a killed "
            "process or one still writing): read as of its last commit, from a copy; the next "
            "writing command on it (e.g. `torsim campaign run`) "
            + ("rolls the journal back" if left is journal else "checkpoints it")
        )
        return copy, "mode=ro", note
    return path, "immutable=1" if cannot_write else "mode=ro", None


_SNAPSHOTS: list[Any] = []  # temporary folders of the copies, removed at exit


def _snapshot(path: Path, sidecars: tuple[Path, ...]) -> Path:
    import shutil
    import tempfile

    folder = tempfile.TemporaryDirectory(prefix="torsim-read-")
    _SNAPSHOTS.append(folder)
    copy = Path(folder.name) / path.name
    shutil.copyfile(path, copy)
    for side in sidecars:
        if side.exists():
            shutil.copyfile(side, _sidecar(copy, side.name[len(path.name) :]))
    con = sqlite3.connect(copy)  # a writable connection: rolls back or recovers the journal
    try:
        con.execute("select count(*) from sqlite_master").fetchone()
    except sqlite3.DatabaseError as exc:
        raise DatabaseDamaged(path, str(exc)) from None
    finally:
        con.close()
    return copy


def quick_check(path: Path, uri_query: str = "mode=ro") -> None:
    """``PRAGMA quick_check`` of the SQLite file ``path`` (every page and index entry's form,
    not the rows' values), if not larger than ``QUICK_CHECK_MAX_BYTES``: raises
    :class:`DatabaseDamaged` naming the first problem. Opened ``uri_query`` (read-only)."""
    try:
        if path.stat().st_size == 0 or path.stat().st_size > QUICK_CHECK_MAX_BYTES:
            return
    except OSError:
        return
    con = sqlite3.connect(f"file:{quote(str(path))}?{uri_query}", uri=True)
    try:
        rows = [r[0] for r in con.execute("PRAGMA quick_check(5)").fetchall()]
    except sqlite3.DatabaseError as exc:
        if damage_text(str(exc)):
            raise DatabaseDamaged(path, str(exc)) from None
        return  # not about the pages (a lock, a journal to roll back): met again on use
    finally:
        con.close()
    if rows != ["ok"]:
        first = " ".join(rows[0].split())
        raise DatabaseDamaged(path, f"SQLite's quick_check: {first}")


def damage_text(message: str) -> bool:
    """Whether an SQLite error message says the file is damaged."""
    return any(
        m in message
        for m in (
            "malformed",
            "file is not a database",
            "file is encrypted",
            "corrupt",
            "Could not decode to UTF-8",  # pysqlite, reading a TEXT column
        )
    )


def damage_error(exc: BaseException, where: Path | str) -> DatabaseDamaged | None:
    """The :class:`DatabaseDamaged` that an error met while reading ``where`` stands for, or
    None: SQLite's "database disk image is malformed" (also wrapped by SQLAlchemy), a stored
    text that is not UTF-8 (``UnicodeDecodeError``), a JSON column that is not JSON."""
    if isinstance(exc, DatabaseDamaged):
        return exc
    if isinstance(exc, UnicodeDecodeError):
        return DatabaseDamaged(
            where, f"a stored text is not UTF-8: {exc.reason} at byte {exc.start}"
        )
    if isinstance(exc, json.JSONDecodeError):
        return DatabaseDamaged(where, f"a stored JSON value does not parse: {exc.msg}")
    orig = exc.orig if isinstance(exc, DBAPIError) else exc
    if isinstance(orig, sqlite3.DatabaseError) and damage_text(str(orig)):
        message = str(orig).strip().splitlines()[0]
        return DatabaseDamaged(where, re.sub(r" with text .*", "", message))  # not the bytes
    return None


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


def make_engine(url: str, readonly: bool, read_from: tuple[Path, str] | None = None) -> Engine:
    """The engine for ``url``; a bad URL or a missing driver is a clean ``--db`` error.

    ``read_from``: (file, SQLite URI query) a read-only engine of a SQLite file opens instead
    of ``mode=ro`` on the URL's file (:func:`reader_target`)."""
    path = sqlite_path(url)
    kwargs: dict[str, Any] = {"json_serializer": json_dumps, "json_deserializer": json_loads}
    try:
        if path is not None:
            # A writer keeps its connection open between transactions: a new connection to a
            # WAL file makes its -wal and -shm files anew, and the last one closed checkpoints
            # and deletes them — measured 20–30 ms per stored case (ext4 with discard), against
            # ~2 ms on an open connection. The runner releases it before it forks workers
            # (Store.release_connections), so that no open connection is forked. A reader
            # opens one per query (NullPool): it never holds the file between commands.
            pool: dict[str, Any] = {"poolclass": NullPool} if readonly else {"pool_size": 1}
            engine = create_engine(
                "sqlite://",
                creator=lambda: _sqlite_connect(path, readonly, read_from),
                **pool,
                **kwargs,
            )
        else:
            if url.startswith("postgresql"):
                kwargs.update(pool_pre_ping=True, connect_args=_postgres_connect_args(url))
            if sqlite_in_memory(url):  # one connection: each new one would be a new database
                from sqlalchemy.pool import StaticPool

                kwargs.update(poolclass=StaticPool)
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


def _sqlite_connect(
    path: Path, readonly: bool, read_from: tuple[Path, str] | None = None
) -> sqlite3.Connection:
    if readonly:
        file, query = read_from or (path, "mode=ro")
        target, uri = f"file:{quote(str(file))}?{query}", True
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
    if not readonly and con.execute("PRAGMA journal_mode").fetchone()[0] == "wal":
        wal_settings(con)
    return con


def wal_settings(con: sqlite3.Connection) -> None:
    """A writing connection to a WAL file (docs/guide/database.md, "Durability"):

    * ``synchronous=NORMAL``, SQLite's recommended setting for WAL: no fsync per commit, the
      WAL is synced at each checkpoint. The file stays consistent after a crash or a power
      cut, which may lose the last commits (a killed process loses nothing committed); a
      resumed campaign runs those cases again. Not on a file still in rollback-journal mode
      (its first open creates the schema there), where NORMAL could corrupt it on a power cut.
    * a checkpoint after every commit (``wal_autocheckpoint=1``) and the WAL truncated after
      it (``journal_size_limit=0``): the WAL holds one case at most, as it did when every
      commit closed its connection, so a disk that fills leaves no large WAL behind and the
      space a resumed campaign needs is that of its cases (measured: +0.5 ms a commit).
    """
    con.execute("PRAGMA synchronous=NORMAL")
    con.execute("PRAGMA wal_autocheckpoint=1")
    con.execute("PRAGMA journal_size_limit=0")


# libpq settings for a campaign's PostgreSQL connections (see the module docstring)
_PG_CONNECT = {
    "connect_timeout": 10,  # [s] an unreachable server: an error, not a hang
    "keepalives": 1,
    "keepalives_idle": 30,  # [s]
    "keepalives_interval": 10,  # [s]
    "keepalives_count": 3,
}
_PG_TCP_USER_TIMEOUT_MS = 30_000  # sent data unacknowledged this long: the network is gone


def _postgres_connect_args(url: str) -> dict:
    from sqlalchemy.engine import make_url

    given = set(make_url(url).query)
    args = {k: v for k, v in _PG_CONNECT.items() if k not in given}
    try:
        import psycopg

        if psycopg.pq.version() >= 120000 and "tcp_user_timeout" not in given:  # libpq 12+
            args["tcp_user_timeout"] = _PG_TCP_USER_TIMEOUT_MS
    except ImportError:  # another driver: the URL says what it needs
        return {}
    return args


# SQLSTATEs of a PostgreSQL server that went away or is restarting
# (https://www.postgresql.org/docs/current/errcodes-appendix.html): class 08 connection
# exception, 57P01 admin_shutdown, 57P02 crash_shutdown, 57P03 cannot_connect_now
_PG_GONE = ("57P01", "57P02", "57P03")
_PG_DISK_FULL = "53100"


def _sqlstate(exc: DBAPIError) -> str | None:
    return getattr(exc.orig, "sqlstate", None) or getattr(exc.orig, "pgcode", None)


def connection_lost(exc: BaseException) -> bool:
    """Whether a PostgreSQL error means the server or the network to it is gone (or the server
    is restarting): a connection error, a shut-down server, a dropped connection."""
    if not isinstance(exc, DBAPIError) or exc.orig is None:
        return False
    module = type(exc.orig).__module__.split(".")[0]
    if module not in ("psycopg", "psycopg2"):
        return False
    state = _sqlstate(exc)
    if exc.connection_invalidated or (
        state is not None and (state[:2] == "08" or state in _PG_GONE)
    ):
        return True
    # psycopg raises OperationalError without a SQLSTATE when it cannot connect at all
    return state is None and type(exc.orig).__name__ == "OperationalError"


def server_text(url: str) -> str:
    """'host:port/db' of a server URL, without user or password."""
    from sqlalchemy.engine import make_url

    u = make_url(url)
    return f"{u.host or 'localhost'}:{u.port or 5432}/{u.database or ''}"


def driver_line(exc: DBAPIError) -> str:
    """The driver's message, first line only."""
    text = str(exc.orig if exc.orig is not None else exc).strip()
    return text.splitlines()[0] if text else type(exc.orig or exc).__name__


def resource_error(exc: BaseException, url: str) -> ResourceExhausted | None:
    """The :class:`ResourceExhausted` that database error ``exc`` on ``url`` stands for, or
    None if it is not about a resource: a full disk (SQLite "database or disk is full", or
    "disk I/O error" while the file's filesystem has next to no space left — SQLite gives
    that when it cannot extend its shared-memory file; PostgreSQL SQLSTATE 53100), or a lost
    PostgreSQL server (:func:`connection_lost`)."""
    from torsim.files import DiskFull, nearly_full

    if not isinstance(exc, DBAPIError):
        return None
    path = sqlite_path(url)
    message = driver_line(exc)
    if path is not None:
        if "database or disk is full" in message or (
            "disk I/O error" in message and nearly_full(path.parent)
        ):
            return DiskFull(path, f"the database {path}")
        return None
    if _sqlstate(exc) == _PG_DISK_FULL:
        return ResourceExhausted(
            f"the disk of the database server {server_text(url)} is full ({message})"
        )
    if connection_lost(exc):
        return ResourceExhausted(f"lost the database server {server_text(url)} ({message})")
    return None
