"""Campaign results in a database (embedded SQLite by default, any SQLAlchemy URL)."""

from torsim.db.store import Store, resolve_url

__all__ = ["Store", "resolve_url"]
