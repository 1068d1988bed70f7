"""The metrics torsim stores: every per-run and per-event value, declared once with its unit.

A metric is a number (or a short text) that a case or an imported ride produces — a key of
``Simulation.summary()`` for a run, a field of :class:`torsim.analysis.events.Event` for an event —
and that the store writes into the database. Each is declared here, once, with its unit and
a one-line meaning; the store refuses a key that is not declared (:class:`UndeclaredMetric`),
so nothing a simulation computes is dropped on the way into the database without notice.
``tests/test_store.py`` checks that every ``Event`` field is declared and that the core
metrics are exactly the columns; every test that stores a campaign stores real summaries.

Two kinds:

* **core** (``column=True``): a column of ``runs`` or ``events`` (``torsim/db/models.py``),
  the values today's SQL and reports rely on. A new core column needs a schema migration
  (``torsim/db/migrations``).
* **further** (the default for :func:`declare`): a row ``(run_id | event_id, name, value,
  text, unit)`` of the long tables ``run_metrics`` / ``event_metrics``. Declaring one is all a
  new metric needs — no schema change, older databases take it as they are.

Why a long table rather than a generated column per metric: adding a metric then never
changes the schema, so a database written before the metric existed needs no migration, and
two branches that each add a metric do not produce two conflicting migrations. The price is a
join in SQL (``torsim db query``)::

    select e.run_id, e.wheel, e.time_s, m.value as my_metric
    from events e join event_metrics m on m.event_id = e.id and m.name = 'my_metric'

:meth:`torsim.db.store.Store.events` and :meth:`~torsim.db.store.Store.runs` return the further
metrics as columns beside the core ones.

A value may be a number (``bool`` and ``int`` are stored as floats; NaN and ±inf as NULL, as in
the core columns), a string (in ``text``), ``None``, a list (one row per element, named
``name.part`` with the metric's declared ``parts``, else ``name.0``, ``name.1``, …) or a dict
(one row per key, ``name.key``). Units are SI, except where the name says otherwise
(``speed_end_kmh``, ``…_kn``): those are the existing column names users' SQL relies on.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Literal

Owner = Literal["run", "event"]
_NAME = re.compile(r"[a-z][a-z0-9_]*\Z")


class UndeclaredMetric(KeyError):
    """A value to be stored under a name no metric declares (a programming error)."""

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class Metric:
    """One stored value: ``name`` (the column or the ``name`` in the long table), ``unit``
    (SI; ``"-"`` dimensionless, ``"text"`` for strings), ``meaning`` (one line)."""

    owner: Owner
    name: str
    unit: str
    meaning: str
    column: bool = False  # a core column of runs/events, else a row of run_/event_metrics
    parts: tuple[str, ...] = ()  # names of a list's elements, in order (e.g. wheels)


_DECLARED: dict[Owner, dict[str, Metric]] = {"run": {}, "event": {}}


def declare(
    owner: Owner,
    name: str,
    unit: str,
    meaning: str,
    *,
    column: bool = False,
    parts: tuple[str, ...] = (),
) -> Metric:
    """Declare the metric ``name`` of each run (``owner="run"``) or event (``"event"``).

    Declaring the same metric again is a no-op; the same name with another unit or meaning is
    a ``ValueError`` (two metrics cannot share a name in one table).
    """
    if owner not in _DECLARED:
        raise ValueError(f"metric owner must be 'run' or 'event', got {owner!r}")
    if not _NAME.match(name):
        raise ValueError(f"metric name must be lower_snake_case, got {name!r}")
    metric = Metric(owner, name, unit, meaning, column, tuple(parts))
    known = _DECLARED[owner].get(name)
    if known is not None and known != metric:
        raise ValueError(f"{owner} metric {name!r} is already declared as {known}")
    _DECLARED[owner][name] = metric
    return metric


def declared(owner: Owner) -> dict[str, Metric]:
    """The metrics of ``owner`` by name (a copy)."""
    return dict(_DECLARED[owner])


def check_declared(owner: Owner, values: dict[str, Any], source: str) -> None:
    """Raise :class:`UndeclaredMetric` for the first key of ``values`` not declared."""
    for key in values:
        if key not in _DECLARED[owner]:
            raise UndeclaredMetric(
                f"{source} has the key {key!r}, which no {owner} metric declares: declare it "
                f"(torsim.db.metrics.declare({owner!r}, {key!r}, unit, meaning)) to store it"
            )


def long_rows(owner: Owner, values: dict[str, Any], source: str) -> list[dict[str, Any]]:
    """The ``run_metrics``/``event_metrics`` rows (name, value, text, unit) of the further
    (non-column) metrics in ``values``; undeclared keys raise :class:`UndeclaredMetric`."""
    check_declared(owner, values, source)
    rows: list[dict[str, Any]] = []
    for key, value in values.items():
        metric = _DECLARED[owner][key]
        if metric.column:
            continue
        for name, item in _flatten(metric, value):
            rows.append({"name": name, "unit": metric.unit, **_value_and_text(item)})
    return rows


def column_value(value: Any) -> Any:
    """A value for a core column: non-finite floats → NULL (None)."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


def _flatten(metric: Metric, value: Any) -> list[tuple[str, Any]]:
    if isinstance(value, dict):
        return [(f"{metric.name}.{k}", v) for k, v in value.items()]
    if isinstance(value, list | tuple):
        names = metric.parts if len(metric.parts) == len(value) else range(len(value))
        return [(f"{metric.name}.{p}", v) for p, v in zip(names, value, strict=True)]
    return [(metric.name, value)]


def _value_and_text(value: Any) -> dict[str, Any]:
    if value is None:
        return {"value": None, "text": None}
    if isinstance(value, bool | int | float):
        number = float(value)
        return {"value": number if math.isfinite(number) else None, "text": None}
    return {"value": None, "text": str(value)}


# ---------------------------------------------------------------------------- run metrics
# keys of Simulation.summary() (and of an imported ride's summary); the run's own columns
# (speed_kmh, adhesion_drop, …, the case's wall time) are the case's description, not metrics.

declare("run", "speed_end_kmh", "km/h", "vehicle speed at the end of the run", column=True)
declare(
    "run",
    "max_total_tangential_force_kn",
    "kN",
    "largest tangential force of all driven axles together",
    column=True,
)
declare("run", "axle_torque_peak_nm", "Nm", "largest |axle torque| of the run", column=True)
declare("run", "controller_switches", "-", "slip controller's switches of sign", column=True)
declare(
    "run",
    "wall_time_s",
    "s",
    "wall time; the column holds the whole case's (simulation and analysis), which "
    "includes the summary's simulation-only value",
    column=True,
)
declare(
    "run",
    "slip_velocity_end_ms",
    "m/s",
    "slip velocity of each wheel at the end of the run",
    parts=("right", "left"),
)
# a vehicle of N > 1 wheelsets (Result.summary): each wheelset's, by name
declare("run", "peak_wheelset", "text", "the wheelset that carried the largest |axle torque|")
declare("run", "axle_torque_peak_by_wheelset", "Nm", "largest |axle torque| of each wheelset")
declare(
    "run", "controller_switches_by_wheelset", "-", "switches of each wheelset's controller group"
)
declare(
    "run",
    "slip_velocity_end_by_wheelset",
    "m/s",
    "slip velocity of each wheel (<wheelset>.<right|left>) at the end of the run",
)
declare(
    "run", "wheel_load_min_by_wheelset", "N", "lowest wheel load of each wheelset (load transfer)"
)
declare(
    "run",
    "step_reductions",
    "-",
    "times the solver halved its step where Newton failed (torsim/run/simulation.py)",
)

declare(
    "run",
    "controller",
    "text",
    "the controller's own description, one row per item (controller.fmu_file, "
    "controller.guid, controller.fmu_sha256, …: the FMU that produced the run, control/fmu.py)",
)

# -------------------------------------------------------------------------- event metrics
# the fields of torsim.analysis.events.Event (docs/analysis.md defines each)

for _name, _unit, _meaning in [
    ("wheel", "text", "the wheel whose rail changed"),
    ("kind", "text", "'time_step' (a scenario's step) or 'section' (a wet section)"),
    ("time_s", "s", "time of the adhesion change"),
    ("d_mu", "-", "change of the available μ at the pre-event slip (NULL: not measured)"),
    ("d_mu_transmitted", "-", "change of the transmitted μ = F/Q of the wheel"),
    ("d_vs", "m/s", "slip velocity at its first turning point after the change − before"),
    ("slip_before", "m/s", "slip velocity before the change"),
    ("dt_max", "s", "change → first relative maximum of the axle torque (swing-up time)"),
    ("mt_before", "Nm", "axle torque before the change"),
    ("mt_first_max", "Nm", "axle torque at its first maximum"),
    ("mt_dynamic", "Nm", "(first maximum − the minimum before it) / 2 of the axle torque"),
    ("mt_abs_max", "Nm", "largest |axle torque| in the window (to the next event, ≤ 1 s)"),
    ("frequency_hz", "Hz", "dominant frequency of the axle torque in the window"),
    ("vogel_mt", "Nm", "Vogel's law (article eq. 1): 2π J_W f |dv_s| / r_w"),
    ("vogel_ratio", "-", "mt_dynamic / vogel_mt"),
    ("energy_mt", "Nm", "energy-balance limit-cycle amplitude of the axle torque (0: none)"),
    ("stress_mpa", "MPa", "axle shear stress 16 |M_t|max / (π d³)"),
    ("change", "text", "'dry->wet' (dμ < 0) or 'wet->dry'"),
    ("rails", "text", "'one', or 'both' when the other rail changes at the same instant"),
    ("mode", "-", "article's mode number nearest to frequency_hz (3: wheelset torsion)"),
    ("amplitude_before_nm", "Nm", "half the peak-to-peak torque over the 20 ms before"),
    ("working_point", "-", "slip before the change / slip at the adhesion maximum"),
    ("utilisation", "-", "tangential force before the change / the adhesion maximum"),
    ("growth_rate", "1/s", "growth rate of the swing near frequency_hz in the window"),
    ("trip_delay_s", "s", "event → first trip of a vibration protection"),
    ("traction_mean_n", "N", "mean tangential force of both wheels over the window"),
    ("window_s", "s", "length of the event's window"),
]:
    declare("event", _name, _unit, _meaning, column=True)

declare(
    "event",
    "wheelset",
    "text",
    "the event's wheelset on a vehicle of several (layout.wheelsets; none stored: the one)",
)
declare(
    "event",
    "wheel_load_n",
    "N",
    "the wheelset's wheel load Q over the 20 ms before the event (axle-load transfer)",
)
declare(
    "event",
    "wheel_inertia",
    "text",
    "the drive train's inertia of the event's wheel (drivetrain.right_wheel / left_wheel)",
)
declare(
    "event",
    "speed_kmh_event",
    "km/h",
    "vehicle speed over the 20 ms before the change (the event's own speed)",
)
declare(
    "run",
    "axle_torque_rainflow",
    "-",
    "rainflow cycle counts of the axle torque per range bin (torsim/analysis/loadspectrum.py)",
)
