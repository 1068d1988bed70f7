"""Alembic's environment for torsim's schema (run by :mod:`torsim.db.migrations`).

torsim runs its migrations on a connection it has opened itself, inside the transaction that
checks the schema (``config.attributes["connection"]``): the whole upgrade is one transaction,
under SQLite's ``BEGIN IMMEDIATE`` or PostgreSQL's advisory lock, and Alembic does not commit
it. The ``alembic`` command line (to write a new revision, see README "Database") gets a
connection of its own from ``-x db=URL`` (default TORSIM_DB or ./torsim.db).
"""

from alembic import context

from torsim.db.engine import make_engine, resolve_url
from torsim.db.models import Base


def _migrate(connection) -> None:
    # render_as_batch: SQLite alters a table by copying it; autogenerate writes it so
    context.configure(connection=connection, target_metadata=Base.metadata, render_as_batch=True)
    with context.begin_transaction():  # a no-op inside torsim's own transaction
        context.run_migrations()


_connection = context.config.attributes.get("connection")
if _connection is not None:
    _migrate(_connection)
else:  # the alembic command line
    _url = resolve_url(context.get_x_argument(as_dictionary=True).get("db"))
    with make_engine(_url, readonly=False).begin() as _conn:
        _migrate(_conn)
