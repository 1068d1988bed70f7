"""The campaign database: SQLAlchemy 2.0 typed ORM.

Tables and their column names are the public interface users' SQL relies on:

* ``campaigns``: one row per campaign name (its definition as JSON).
* ``runs``: one row per case — campaign, ``param_hash`` (SHA-256 of the full parameter tree),
  ``status`` ('done' / 'failed'), ``error``, the varied parameters as JSON (``params``) and, for
  the commonly varied ones, as columns (``speed_kmh``, ``adhesion_drop``, ``train_mass_t``,
  ``condition``; ``seed``, the seed of the spraying's random wetness scatter), timings and
  versions.
* ``run_parameters``: every varied parameter of every run as (run_id, name, value, text) —
  the queryable form for any parameter a campaign varies.
* ``events``: one row per adhesion change: ``run_id``, ``wheel``, ``time_s``, ``d_mu``
  (available μ; NULL where not measured), ``d_mu_transmitted`` (μ = F/Q as the wheel feels
  it), ``d_vs`` [m/s], ``dt_max`` [s], ``mt_first_max`` [Nm], ``mt_abs_max`` [Nm],
  ``frequency_hz``, ``vogel_mt`` [Nm], ``stress_mpa``, the grouping ``change`` ('dry->wet' /
  'wet->dry'), ``rails`` ('one' / 'both'), ``mode`` (article's mode number), the state when the
  change arrives ``amplitude_before_nm`` [Nm], ``working_point`` and ``utilisation`` [-], the
  swing's ``growth_rate`` [1/s], a vibration protection's ``trip_delay_s`` [s], the mean
  tangential force of the axle over the event's window ``traction_mean_n`` [N] and its length
  ``window_s`` [s], and the further metrics of :class:`torsim.analysis.events.Event`.
* ``run_metrics`` / ``event_metrics``: every further metric (one declared in
  :mod:`torsim.db.metrics` without a column of its own) as (run_id | event_id, name, value,
  text, unit) — a new metric needs no schema change.
* ``schema_info``: the schema version, checked on open; ``alembic_version``: the Alembic
  revision of the schema (``torsim/db/migrations``; revision ``schema<N>`` is version N).

A change of these tables is a migration (``torsim/db/migrations/versions``) and a bump of
``SCHEMA_VERSION``; ``tests/test_migrations.py`` checks that the migrations build exactly these
tables.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import JSON, DateTime, Float, ForeignKey, Integer, String, Text, UniqueConstraint
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

SCHEMA_VERSION = 4  # 3: run_metrics, event_metrics; 4: run_wheelsets (Alembic schema3, schema4)


class Base(DeclarativeBase):
    pass


class SchemaInfo(Base):
    __tablename__ = "schema_info"
    id: Mapped[int] = mapped_column(primary_key=True)
    version: Mapped[int] = mapped_column(Integer)


class Campaign(Base):
    __tablename__ = "campaigns"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    description: Mapped[str] = mapped_column(Text, default="")
    spec: Mapped[dict] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime)
    runs: Mapped[list[Run]] = relationship(back_populates="campaign", cascade="all, delete-orphan")


class Run(Base):
    __tablename__ = "runs"
    __table_args__ = (UniqueConstraint("campaign_id", "param_hash"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    campaign_id: Mapped[int] = mapped_column(
        ForeignKey("campaigns.id", ondelete="CASCADE"), index=True
    )
    case_index: Mapped[int] = mapped_column(Integer)
    param_hash: Mapped[str] = mapped_column(String(64))
    status: Mapped[str] = mapped_column(String(16))
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    params: Mapped[dict] = mapped_column(JSON)
    # 'simulated' (a campaign case) or 'measured' (an imported test ride, torsim.rides)
    origin: Mapped[str] = mapped_column(String(16), default="simulated", server_default="simulated")
    # SHA-256 of an imported file's bytes: the same file is stored once
    source_hash: Mapped[str | None] = mapped_column(String(64), nullable=True, index=True)
    speed_kmh: Mapped[float | None] = mapped_column(Float, nullable=True)
    adhesion_drop: Mapped[float | None] = mapped_column(Float, nullable=True)
    train_mass_t: Mapped[float | None] = mapped_column(Float, nullable=True)
    condition: Mapped[str | None] = mapped_column(String(200), nullable=True)
    seed: Mapped[int | None] = mapped_column(Integer, nullable=True)
    speed_end_kmh: Mapped[float | None] = mapped_column(Float, nullable=True)
    max_total_tangential_force_kn: Mapped[float | None] = mapped_column(Float, nullable=True)
    axle_torque_peak_nm: Mapped[float | None] = mapped_column(Float, nullable=True)
    controller_switches: Mapped[int | None] = mapped_column(Integer, nullable=True)
    wall_time_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    simulated_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    torsim_version: Mapped[str] = mapped_column(String(40))
    exudyn_version: Mapped[str] = mapped_column(String(40))
    finished_at: Mapped[datetime] = mapped_column(DateTime)
    campaign: Mapped[Campaign] = relationship(back_populates="runs")
    events: Mapped[list[EventRow]] = relationship(
        back_populates="run", cascade="all, delete-orphan"
    )
    parameters: Mapped[list[RunParameter]] = relationship(cascade="all, delete-orphan")
    metrics: Mapped[list[RunMetric]] = relationship(cascade="all, delete-orphan")
    wheelsets: Mapped[list[RunWheelset]] = relationship(cascade="all, delete-orphan")


class RunParameter(Base):
    __tablename__ = "run_parameters"
    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(200))
    value: Mapped[float | None] = mapped_column(Float, nullable=True)
    text: Mapped[str | None] = mapped_column(Text, nullable=True)


class EventRow(Base):
    __tablename__ = "events"
    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), index=True)
    wheel: Mapped[str] = mapped_column(String(8))
    kind: Mapped[str] = mapped_column(String(16))
    time_s: Mapped[float] = mapped_column(Float)
    d_mu: Mapped[float | None] = mapped_column(Float, nullable=True)  # NULL: not measured
    d_mu_transmitted: Mapped[float | None] = mapped_column(Float, nullable=True)
    d_vs: Mapped[float] = mapped_column(Float)
    slip_before: Mapped[float] = mapped_column(Float)
    dt_max: Mapped[float | None] = mapped_column(Float, nullable=True)
    mt_before: Mapped[float] = mapped_column(Float)
    mt_first_max: Mapped[float | None] = mapped_column(Float, nullable=True)
    mt_dynamic: Mapped[float | None] = mapped_column(Float, nullable=True)
    mt_abs_max: Mapped[float] = mapped_column(Float)
    frequency_hz: Mapped[float | None] = mapped_column(Float, nullable=True)
    vogel_mt: Mapped[float] = mapped_column(Float)
    vogel_ratio: Mapped[float | None] = mapped_column(Float, nullable=True)
    energy_mt: Mapped[float] = mapped_column(Float)
    stress_mpa: Mapped[float] = mapped_column(Float)
    change: Mapped[str | None] = mapped_column(String(16), nullable=True)
    rails: Mapped[str | None] = mapped_column(String(8), nullable=True)
    mode: Mapped[int | None] = mapped_column(Integer, nullable=True)
    amplitude_before_nm: Mapped[float | None] = mapped_column(Float, nullable=True)
    working_point: Mapped[float | None] = mapped_column(Float, nullable=True)
    utilisation: Mapped[float | None] = mapped_column(Float, nullable=True)
    growth_rate: Mapped[float | None] = mapped_column(Float, nullable=True)
    trip_delay_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    traction_mean_n: Mapped[float | None] = mapped_column(Float, nullable=True)
    window_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    run: Mapped[Run] = relationship(back_populates="events")
    metrics: Mapped[list[EventMetric]] = relationship(cascade="all, delete-orphan")


class _Metric:
    """The columns of a further metric (:mod:`torsim.db.metrics`) after its owner's key: a
    number in ``value`` or a text, and its unit. ``sort_order``: after the owner's key, as the
    migrations create them."""

    name: Mapped[str] = mapped_column(String(200), sort_order=1)
    value: Mapped[float | None] = mapped_column(Float, nullable=True, sort_order=1)
    text: Mapped[str | None] = mapped_column(Text, nullable=True, sort_order=1)
    unit: Mapped[str] = mapped_column(String(40), sort_order=1)


class RunMetric(_Metric, Base):
    """A further per-run metric."""

    __tablename__ = "run_metrics"
    __table_args__ = (UniqueConstraint("run_id", "name"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), index=True)


class EventMetric(_Metric, Base):
    """A further per-event metric."""

    __tablename__ = "event_metrics"
    __table_args__ = (UniqueConstraint("event_id", "name"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    event_id: Mapped[int] = mapped_column(ForeignKey("events.id", ondelete="CASCADE"), index=True)


class RunWheelset(Base):
    """One driven wheelset of the vehicle of a run with several (schema 4): what the run's
    per-wheelset metrics and its events' ``wheelset`` refer to — its order (0 leads), name,
    position behind wheelset 1 (``offset_m`` ≤ 0: the water reaches it −offset/V after
    wheelset 1), static wheel load and controller group. A run of one wheelset has none."""

    __tablename__ = "run_wheelsets"
    __table_args__ = (UniqueConstraint("run_id", "name"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), index=True)
    position: Mapped[int] = mapped_column(Integer)
    name: Mapped[str] = mapped_column(String(64))
    offset_m: Mapped[float] = mapped_column(Float)
    static_load_n: Mapped[float] = mapped_column(Float)
    drive: Mapped[str] = mapped_column(String(64))
