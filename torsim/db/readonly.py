"""User SQL (``torsim db query``): one read-only statement, under a time limit.

Layers, each enough on its own for the cases it names:

1. The statement must be a single ``SELECT`` / ``WITH`` / ``VALUES`` / ``EXPLAIN`` (leading
   comments and parentheses skipped). This refuses ``COPY … TO PROGRAM``, ``ATTACH``,
   ``VACUUM INTO``, ``PRAGMA x = …``, transaction control and every DDL/DML by its first word.
2. More than one statement is refused by the driver: SQLite's ``execute`` runs one statement
   only; on PostgreSQL the statement is sent as a prepared statement (extended protocol), which
   the server refuses to hold several commands ("delete …; commit", "commit; drop …").
3. SQLite: the file is opened ``mode=ro`` and an authorizer denies every action but reading
   (``sqlite3.Connection.set_authorizer``): no ``ATTACH``, no write, no ``PRAGMA`` but the
   reporting ones (``pragma_table_info`` …).
   PostgreSQL: the transaction is ``READ ONLY`` (so ``WITH d AS (DELETE …) SELECT`` and
   ``EXPLAIN ANALYZE DELETE`` fail) and always rolled back.
4. Time limit: SQLite's progress handler stops the statement after ``timeout`` seconds;
   PostgreSQL's ``statement_timeout`` does the same on the server.

What a PostgreSQL login may read on the server (``pg_read_file`` and the like) is the role's
business: give torsim's query connection a role that can only SELECT (README, "Database").
"""

from __future__ import annotations

import math
import re
import sqlite3
import time
from typing import Any, TypeVar

import pandas as pd
from sqlalchemy.engine import Engine

from torsim.db.engine import damage_text
from torsim.errors import TorsimInputError

SOURCE = "db query"
READ_KEYWORDS = ("select", "with", "values", "explain")
_C = TypeVar("_C")  # a driver's connection class

# SQLite pragmas that only report, whatever their argument (a table name), usable as the
# table-valued functions of a SELECT: "select * from pragma_table_info('runs')"
_REPORTING_PRAGMAS = {
    "table_info",
    "table_xinfo",
    "table_list",
    "index_list",
    "index_info",
    "index_xinfo",
    "foreign_key_list",
    "collation_list",
    "function_list",
    "pragma_list",
}
_SQLITE_READ_ACTIONS = {sqlite3.SQLITE_SELECT, sqlite3.SQLITE_READ, sqlite3.SQLITE_FUNCTION}
_SQLITE_READ_ACTIONS.add(getattr(sqlite3, "SQLITE_RECURSIVE", 33))  # WITH RECURSIVE


def first_keyword(sql: str) -> str:
    """The statement's first word, lower case, after comments, whitespace and '('."""
    rest = sql
    while True:
        stripped = rest.lstrip().lstrip("(")
        if stripped.startswith("--"):
            rest = stripped.partition("\n")[2]
        elif stripped.startswith("/*"):
            rest = stripped.partition("*/")[2]
        elif stripped != rest:
            rest = stripped
        else:
            break
    m = re.match(r"[A-Za-z_]+", rest)
    return m.group(0).lower() if m else ""


def check_statement(sql: str) -> None:
    """Refuse anything that is not a read statement by its first word."""
    word = first_keyword(sql)
    if word not in READ_KEYWORDS:
        shown = word.upper() if word else repr(sql.strip()[:30])
        raise TorsimInputError(
            f"only a single SELECT, WITH, VALUES or EXPLAIN statement is allowed "
            f"(read-only), got {shown}",
            source=SOURCE,
        )


def _timeout_message(timeout: float) -> str:
    return f"the query ran longer than its time limit of {timeout:g} s (--timeout)"


def _frame(cursor) -> pd.DataFrame:
    if cursor.description is None:
        return pd.DataFrame()
    return pd.DataFrame(cursor.fetchall(), columns=[d[0] for d in cursor.description])


def _sqlite_authorizer(action, arg1, arg2, _db, _trigger):
    if action in _SQLITE_READ_ACTIONS:
        return sqlite3.SQLITE_OK
    if action == sqlite3.SQLITE_PRAGMA and arg1 in _REPORTING_PRAGMAS:
        return sqlite3.SQLITE_OK
    return sqlite3.SQLITE_DENY


def _connection(engine: Engine, kind: type[_C], name: str, invalidate: bool) -> tuple[Any, _C]:
    """A pooled connection of ``engine`` and its driver's connection, which must be a ``kind``
    (else the pooled one is closed, or dropped where ``invalidate``, and a RuntimeError)."""
    raw = engine.raw_connection()
    con = raw.driver_connection
    if not isinstance(con, kind):  # None only for a closed pooled connection
        if invalidate:
            raw.invalidate()
        else:
            raw.close()
        raise RuntimeError(f"expected a {name} connection, got {type(con).__name__}")
    return raw, con


def query_sqlite(engine: Engine, sql: str, timeout: float) -> pd.DataFrame:
    """User SQL on a read-only SQLite engine (``mode=ro``)."""
    raw, con = _connection(engine, sqlite3.Connection, "sqlite3", invalidate=False)
    deadline = time.monotonic() + timeout
    try:
        con.execute("PRAGMA query_only = ON")
        con.set_progress_handler(lambda: time.monotonic() > deadline, 10_000)
        con.set_authorizer(_sqlite_authorizer)
        cur = con.cursor()
        try:
            cur.execute(sql)
            return _frame(cur)
        except (sqlite3.DatabaseError, UnicodeDecodeError) as exc:
            if isinstance(exc, UnicodeDecodeError) or damage_text(str(exc)):
                raise  # the file is damaged: the store says so, naming it
            if str(exc) == "interrupted":
                raise TorsimInputError(_timeout_message(timeout), source=SOURCE) from None
            raise TorsimInputError(f"SQL failed: {exc}", source=SOURCE) from None
        except (sqlite3.Error, ValueError, OverflowError) as exc:
            # sqlite3.ProgrammingError "You can only execute one statement at a time."
            raise TorsimInputError(f"SQL failed: {exc}", source=SOURCE) from None
    finally:
        con.set_authorizer(None)
        con.set_progress_handler(None, 0)
        raw.close()


def query_postgres(engine: Engine, sql: str, timeout: float) -> pd.DataFrame:
    """User SQL on PostgreSQL in a read-only transaction with a statement timeout."""
    import psycopg

    raw, con = _connection(engine, psycopg.Connection, "psycopg", invalidate=True)
    try:
        con.rollback()
        con.autocommit = False
        with con.cursor() as cur:
            cur.execute("SET TRANSACTION READ ONLY")
            limit_ms = max(1, math.ceil(timeout * 1000))
            cur.execute(f"SET LOCAL statement_timeout = {limit_ms}")
            try:
                # prepare=True: a prepared statement, which the server refuses to hold more
                # than one command — "delete …; commit" never reaches the executor
                cur.execute(sql, prepare=True)
                return _frame(cur)
            except psycopg.errors.QueryCanceled:
                raise TorsimInputError(_timeout_message(timeout), source=SOURCE) from None
            except psycopg.Error as exc:
                reason = str(exc).strip().splitlines()[0]
                raise TorsimInputError(f"SQL failed: {reason}", source=SOURCE) from None
    finally:
        try:
            con.rollback()
        finally:
            raw.invalidate()  # never hand this session (its prepared statement) to anyone else
