"""Schema version 2, the baseline: the tables of the release before migrations (510804b).

A database written by that release has no ``alembic_version`` table; torsim recognises it by
``schema_info.version = 2`` and stamps it with this revision before upgrading it. Run on an
empty database, this revision builds exactly what that release's ``create_all`` built (the
test data ``tests/data/schema2.db`` is such a file).

Revision ID: schema2
Revises:
"""

import sqlalchemy as sa
from alembic import op

revision = "schema2"
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "schema_info",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("version", sa.Integer(), nullable=False),
        sa.PrimaryKeyConstraint("id"),
    )
    op.create_table(
        "campaigns",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=200), nullable=False),
        sa.Column("description", sa.Text(), nullable=False),
        sa.Column("spec", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint("name"),
    )
    op.create_table(
        "runs",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("campaign_id", sa.Integer(), nullable=False),
        sa.Column("case_index", sa.Integer(), nullable=False),
        sa.Column("param_hash", sa.String(length=64), nullable=False),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("params", sa.JSON(), nullable=False),
        sa.Column("origin", sa.String(length=16), server_default="simulated", nullable=False),
        sa.Column("source_hash", sa.String(length=64), nullable=True),
        sa.Column("speed_kmh", sa.Float(), nullable=True),
        sa.Column("adhesion_drop", sa.Float(), nullable=True),
        sa.Column("train_mass_t", sa.Float(), nullable=True),
        sa.Column("condition", sa.String(length=200), nullable=True),
        sa.Column("seed", sa.Integer(), nullable=True),
        sa.Column("speed_end_kmh", sa.Float(), nullable=True),
        sa.Column("max_total_tangential_force_kn", sa.Float(), nullable=True),
        sa.Column("axle_torque_peak_nm", sa.Float(), nullable=True),
        sa.Column("controller_switches", sa.Integer(), nullable=True),
        sa.Column("wall_time_s", sa.Float(), nullable=True),
        sa.Column("simulated_s", sa.Float(), nullable=True),
        sa.Column("torsim_version", sa.String(length=40), nullable=False),
        sa.Column("exudyn_version", sa.String(length=40), nullable=False),
        sa.Column("finished_at", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint("campaign_id", "param_hash"),
        sa.ForeignKeyConstraint(["campaign_id"], ["campaigns.id"], ondelete="CASCADE"),
    )
    op.create_index("ix_runs_campaign_id", "runs", ["campaign_id"])
    op.create_index("ix_runs_source_hash", "runs", ["source_hash"])
    op.create_table(
        "run_parameters",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=200), nullable=False),
        sa.Column("value", sa.Float(), nullable=True),
        sa.Column("text", sa.Text(), nullable=True),
        sa.ForeignKeyConstraint(["run_id"], ["runs.id"], ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("id"),
    )
    op.create_index("ix_run_parameters_run_id", "run_parameters", ["run_id"])
    op.create_table(
        "events",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("wheel", sa.String(length=8), nullable=False),
        sa.Column("kind", sa.String(length=16), nullable=False),
        sa.Column("time_s", sa.Float(), nullable=False),
        sa.Column("d_mu", sa.Float(), nullable=True),
        sa.Column("d_mu_transmitted", sa.Float(), nullable=True),
        sa.Column("d_vs", sa.Float(), nullable=False),
        sa.Column("slip_before", sa.Float(), nullable=False),
        sa.Column("dt_max", sa.Float(), nullable=True),
        sa.Column("mt_before", sa.Float(), nullable=False),
        sa.Column("mt_first_max", sa.Float(), nullable=True),
        sa.Column("mt_dynamic", sa.Float(), nullable=True),
        sa.Column("mt_abs_max", sa.Float(), nullable=False),
        sa.Column("frequency_hz", sa.Float(), nullable=True),
        sa.Column("vogel_mt", sa.Float(), nullable=False),
        sa.Column("vogel_ratio", sa.Float(), nullable=True),
        sa.Column("energy_mt", sa.Float(), nullable=False),
        sa.Column("stress_mpa", sa.Float(), nullable=False),
        sa.Column("change", sa.String(length=16), nullable=True),
        sa.Column("rails", sa.String(length=8), nullable=True),
        sa.Column("mode", sa.Integer(), nullable=True),
        sa.Column("amplitude_before_nm", sa.Float(), nullable=True),
        sa.Column("working_point", sa.Float(), nullable=True),
        sa.Column("utilisation", sa.Float(), nullable=True),
        sa.Column("growth_rate", sa.Float(), nullable=True),
        sa.Column("trip_delay_s", sa.Float(), nullable=True),
        sa.Column("traction_mean_n", sa.Float(), nullable=True),
        sa.Column("window_s", sa.Float(), nullable=True),
        sa.ForeignKeyConstraint(["run_id"], ["runs.id"], ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("id"),
    )
    op.create_index("ix_events_run_id", "events", ["run_id"])
    op.execute("insert into schema_info (id, version) values (1, 2)")


def downgrade() -> None:
    for table in ("events", "run_parameters", "runs", "campaigns", "schema_info"):
        op.drop_table(table)
