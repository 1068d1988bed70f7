"""Schema version 3: declared metrics without schema changes (``run_metrics``, ``event_metrics``).

Adds the two long tables of :mod:`torsim.db.metrics` — one row per further metric of a run or
an event — and sets ``schema_info.version`` to 3. Nothing stored is touched: the core tables
keep every row and value (a version-2 database had no place for further metrics, so there is
nothing to move).

Revision ID: schema3
Revises: schema2
"""

import sqlalchemy as sa
from alembic import op

revision = "schema3"
down_revision = "schema2"
branch_labels = None
depends_on = None


def _metric_table(name: str, owner: str, owner_table: str) -> None:
    op.create_table(
        name,
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column(owner, sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=200), nullable=False),
        sa.Column("value", sa.Float(), nullable=True),
        sa.Column("text", sa.Text(), nullable=True),
        sa.Column("unit", sa.String(length=40), nullable=False),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint(owner, "name"),
        sa.ForeignKeyConstraint([owner], [f"{owner_table}.id"], ondelete="CASCADE"),
    )
    op.create_index(f"ix_{name}_{owner}", name, [owner])


def upgrade() -> None:
    _metric_table("run_metrics", "run_id", "runs")
    _metric_table("event_metrics", "event_id", "events")
    op.execute("update schema_info set version = 3 where id = 1")


def downgrade() -> None:
    op.drop_table("event_metrics")
    op.drop_table("run_metrics")
    op.execute("update schema_info set version = 2 where id = 1")
