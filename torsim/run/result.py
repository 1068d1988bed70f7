"""The Result of a run: its time series, labelled per wheelset, and its summary.

One ``Result`` per run (``Simulation.run``). With N > 1 wheelsets every per-wheelset column
carries the suffix ``.<wheelset>``; :meth:`Result.wheelset` gives one wheelset under today's
single-wheelset column names (the N = 1 export), so every analysis of one wheelset applies per
wheelset (docs/vehicle_simulation.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import pandas as pd

from torsim.analysis.loadspectrum import rainflow_spectrum
from torsim.config.parameters import Vehicle
from torsim.config.scenario import AdhesionProfile, Scenario
from torsim.model.wheelsets import Wheelsets


@dataclass
class Result:
    """Time series and metadata of one run (cf. python-control's TimeResponseData).

    With N > 1 wheelsets every per-wheelset column carries the suffix ``.<wheelset>``
    (``axle_torque.ws1``, ``force_right.ws3``, ``m_set.ws2`` — the set value of that wheelset's
    controller group); ``time``, ``position`` (wheelset 1's track position), ``vehicle_speed``
    and ``resistance`` are the vehicle's. :meth:`wheelset` gives one wheelset's series under
    today's single-wheelset column names, so every analysis of a single wheelset applies per
    wheelset. A one-wheelset vehicle's columns are today's (N = 1 export).

    Made by :meth:`Simulation.run`, or from a measured ride (:func:`torsim.import_ride`, then
    ``scenario`` is None). Pass it to :func:`torsim.torsional_events` for its events.

    Attributes
    ----------
    data : pandas.DataFrame
        One row per output sample, SI units: ``time`` [s], ``vehicle_speed`` [m/s],
        ``position`` [m], ``wheel_speed_right``/``_left`` [rad/s], ``slip_velocity_*`` [m/s],
        ``creepage_*`` [-], ``mu_*`` [-] (F/Q), ``force_*`` [N], ``axle_torque`` [Nm] (the
        torque in the wheelset axle), ``torque_<spring>`` [Nm], ``m_set`` and ``motor_torque``
        [Nm, wheel side], and the controller's state; ``COLUMNS_DOC`` lists them.
    metadata : dict
        Versions, parameter hashes, solver settings and counters (``metadata["solver"]
        ["step_reductions"]``), wall time [s].
    vehicle : Vehicle
        The vehicle that ran.
    scenario : Scenario or None
        The scenario that ran; None for a measured ride.
    adhesion_changes : dict
        Wheel → (times [s], positions [m]) of its adhesion changes, for the analysis.
    profile : AdhesionProfile or None
        The contact laws and C1 per wheel, for the analysis (None for a measured ride).
    wheelsets : Wheelsets or None
        The vehicle's driven wheelsets; None for the single wheelset (N = 1).
    profiles : list of AdhesionProfile
        One per wheelset where the rail differs between them (the rolled-over rail).
    """

    data: pd.DataFrame  # one row per output sample; columns in SI, see ``columns_doc``
    metadata: dict
    vehicle: Vehicle
    scenario: Scenario | None  # None for a measured ride (torsim.rides.measured)
    adhesion_changes: dict = field(default_factory=dict)  # wheel → (times [s], positions [m])
    profile: AdhesionProfile | None = None  # the contact laws and C1 per wheel, for analysis
    wheelsets: Wheelsets | None = None  # None: the single wheelset (N = 1)
    profiles: list = field(default_factory=list)  # per wheelset where the rail differs

    @property
    def wheelset_names(self) -> tuple[str, ...]:
        return ("ws1",) if self.wheelsets is None else self.wheelsets.names

    def wheelset(self, which: int | str) -> Result:
        """Wheelset ``which`` (index or name) as a single-wheelset Result: its columns under
        today's names, ``position`` its own track position (x + offset), the vehicle's columns
        as they are. For N = 1 the Result itself."""
        ws = self.wheelsets
        if ws is None or ws.single:
            return self
        j = which if isinstance(which, int) else ws.names.index(which)
        tail = ws.suffix(j)
        columns = {c: c[: -len(tail)] for c in self.data.columns if c.endswith(tail)}
        data = self.data[list(VEHICLE_COLUMNS & set(self.data.columns)) + list(columns)]
        data = data.rename(columns=columns)
        data["position"] = self.data["position"] + ws.offsets[j]
        data = data[[c for c in _single_order(self.data.columns, tail) if c in data.columns]]
        meta = {**self.metadata, "wheelset": ws.names[j]}
        profile = self.profiles[j] if len(self.profiles) > 1 else self.profile
        return Result(data, meta, self.vehicle, self.scenario, self.adhesion_changes, profile)

    def summary(self) -> dict:
        """The headline numbers of the run (``torsim simulate --json``). With N > 1 wheelsets
        the scalars are the vehicle's — the tangential force summed over the wheelsets and
        scaled to the train's driven axles, the largest axle torque of any wheelset, the
        switches of all controller groups, wheelset 1's end slips — and the ``…_by_wheelset``
        entries give each wheelset's, ``peak_wheelset`` the one that carried the peak."""
        d, n_axles = self.data, self.vehicle.train.driven_axles
        names, ws = self.wheelset_names, self.wheelsets
        if ws is None or len(names) == 1:  # None: the single wheelset
            return self._summary_of(self, d["force_right"] + d["force_left"], n_axles)
        views = {name: self.wheelset(j) for j, name in enumerate(names)}
        total = sum(v.data["force_right"] + v.data["force_left"] for v in views.values())
        out = self._summary_of(views[names[0]], total, n_axles / len(names))
        peaks = {n: float(v.data["axle_torque"].abs().max()) for n, v in views.items()}
        switches = {n: _switches(v.data) for n, v in views.items()}
        groups = [members[0] for members in ws.groups]
        out["controller_switches"] = sum(switches[names[j]] for j in groups)
        out["axle_torque_peak_nm"] = max(peaks.values())
        out["peak_wheelset"] = max(peaks, key=peaks.__getitem__)
        out["axle_torque_peak_by_wheelset"] = peaks
        out["controller_switches_by_wheelset"] = switches
        out["slip_velocity_end_by_wheelset"] = {
            f"{n}.{side}": float(v.data[f"slip_velocity_{side}"].iloc[-1])
            for n, v in views.items()
            for side in ("right", "left")
        }
        out["wheelsets"] = [  # the vehicle's wheelsets (stored in run_wheelsets)
            {
                "position": j,
                "name": name,
                "offset_m": float(ws.offsets[j]),
                "static_load_n": float(ws.loads[j]),
                "drive": ws.group_name(ws.group_of(j)),
            }
            for j, name in enumerate(names)
        ]
        if "wheel_load" in views[names[0]].data:
            out["wheel_load_min_by_wheelset"] = {
                n: float(v.data["wheel_load"].min()) for n, v in views.items()
            }
        return out

    def _summary_of(self, one: Result, total, scale: float) -> dict:
        """The summary's keys from the single-wheelset view ``one`` and the total force."""
        d = one.data
        controller = self.metadata.get("controller_details")
        details = {} if controller is None else {"controller": controller}  # e.g. the FMU
        return {
            "speed_end_kmh": float(self.data["vehicle_speed"].iloc[-1] * 3.6),
            "max_total_tangential_force_kn": float((total * scale).max() / 1e3),
            "controller_switches": _switches(d),
            "slip_velocity_end_ms": [
                float(d["slip_velocity_right"].iloc[-1]),
                float(d["slip_velocity_left"].iloc[-1]),
            ],
            "axle_torque_peak_nm": float(d["axle_torque"].abs().max()),
            "step_reductions": self.metadata["solver"]["step_reductions"],
            "axle_torque_rainflow": rainflow_spectrum(d["axle_torque"].to_numpy()),
            "wall_time_s": self.metadata["wall_time_s"],
            **details,
        }


def _switches(d: pd.DataFrame) -> int:
    return int(d["switches"].iloc[-1]) if "switches" in d else 0


VEHICLE_COLUMNS = frozenset({"time", "position", "vehicle_speed", "resistance"})


def _single_order(columns, tail: str) -> list[str]:
    """The column order of a single-wheelset Result from a multi-wheelset frame's order."""
    out = []
    for c in columns:
        if c in VEHICLE_COLUMNS:
            out.append(c)
        elif c.endswith(tail):
            out.append(c[: -len(tail)])
    return out


COLUMNS_DOC = {
    "time": "s",
    "vehicle_speed": "m/s",
    "position": "m",
    "rotor_speed": "rad/s (wheel side)",
    "wheel_speed_right": "rad/s",
    "wheel_speed_left": "rad/s",
    "slip_velocity_right": "m/s",
    "slip_velocity_left": "m/s",
    "creepage_right": "-",
    "creepage_left": "-",
    "mu_right": "F/Q",
    "mu_left": "F/Q",
    "force_right": "N",
    "force_left": "N",
    "torque_<spring>": "Nm",
    "axle_torque": "Nm",
    "m_set": "Nm (wheel side)",
    "motor_torque": "Nm (wheel side)",
}
