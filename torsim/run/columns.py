"""The columns of a run's Result: Exudyn's sensor series and the controllers' records turned
into the wide frame (one row per output sample, SI units, ``force_right.ws3`` …), the contact
forces recomputed per sample from the laws the run used, and the run's metadata.
:class:`Columns` holds these methods of :class:`~torsim.run.simulation.Simulation`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from torsim.config.scenario import AdhesionProfile
from torsim.control.base import Controller
from torsim.errors import SimulationFailed
from torsim.model.contact.scaling import load_scaling
from torsim.model.resistance import resistance_force
from torsim.run.coupling import CreepRelaxation
from torsim.run.initial_state import InitialState
from torsim.run.result import Result
from torsim.run.sampler import (
    RUNAWAY_SLIP,
    SIDES,
    _ControlSampler,
    _Model,
)


class Columns(InitialState):
    """The column assembly of a :class:`~torsim.run.simulation.Simulation` (a base class of
    it: its methods read the Simulation's attributes)."""

    # what it reads beyond the initial state's, set by Simulation.__init__
    controllers: list[Controller]
    creep: CreepRelaxation | None
    profile: AdhesionProfile
    _metadata: Callable[..., dict]  # the run's metadata (Simulation._metadata)

    def _collect(self, model: _Model, sampler: _ControlSampler, wall: float) -> Result:
        """The Result: the time series of the sensors, the contact forces recomputed from them
        by the same laws (vectorised), the controllers' record, and the metadata."""
        ws = self.wheelsets
        frame = self._state_frame(model, self._load_series(model, sampler))
        t_out = frame["time"].to_numpy()
        columns = {}
        for j in range(ws.count):
            rec = np.array(sampler.records[j])
            tail = ws.suffix(j)
            # each output sample gets the controller sample in force at its time; a sample
            # instant k·T_s and Exudyn's accumulated time of the same instant may differ by
            # rounding
            idx = np.searchsorted(rec[:, 0], t_out + sampler.tol, side="right") - 1
            idx = np.clip(idx, 0, len(rec) - 1)
            columns[f"motor_torque{tail}"] = model.motors[j].torque_array(t_out, *rec[idx, :4].T)
            columns[f"m_set{tail}"] = rec[idx, 1]
            ctrl = self.controllers[ws.group_of(j)]
            for i, name in enumerate(ctrl.state_names):
                columns[f"{name}{tail}"] = rec[idx, 4 + i]
        frame = pd.concat([frame, pd.DataFrame(columns, index=frame.index)], axis=1)
        frame["resistance"] = (
            [resistance_force(s, *model.resistance) for s in frame["vehicle_speed"]]
            if not self.scenario.hold_speed
            else 0.0
        )
        self._check(frame)
        metadata = self._metadata(model, sampler, wall)
        changes = {side: self.profile.changes(k) for k, side in enumerate(SIDES)}
        return Result(
            frame, metadata, self.vehicle, self.scenario, changes, self.profile, ws, self.profiles
        )

    def _load_series(self, model: _Model, sampler: _ControlSampler) -> np.ndarray | None:
        """Q [N] per output sample (rows) and wheelset (columns), None at the static load."""
        if not self.scaled_loads:
            return None
        stored = np.asarray(model.mbs.GetSensorStoredData(next(iter(model.sensors.values()))))
        t_out = stored[:, 0]
        if not sampler.load_records:  # static loads other than the laws': constant
            return np.tile(np.asarray(self.wheelsets.loads, dtype=float), (len(t_out), 1))
        rec = np.array(sampler.load_records)
        idx = np.searchsorted(rec[:, 0], t_out + sampler.tol, side="right") - 1
        return rec[np.clip(idx, 0, len(rec) - 1), 1:]

    def _state_frame(self, model: _Model, loads: np.ndarray | None = None) -> pd.DataFrame:
        """Time, vehicle, and per wheelset the wheel, slip, creepage, force, μ and
        spring-torque columns (suffixed by the wheelset's name for N > 1)."""
        ws, v0 = self.wheelsets, self.scenario.initial_speed

        def series(key, tag):
            return model.mbs.GetSensorStoredData(model.sensors[(key, tag)])

        t_out = series(f"node:{ws.prefix(0)}{ws.drivetrains[0].motor}", "q")[:, 0]
        data = {"time": t_out}
        if model.vehicle_node is not None:
            data["position"] = series("vehicle", "q")[:, 1]
            data["vehicle_speed"] = series("vehicle", "v")[:, 1]
        else:
            data["position"] = v0 * t_out
            data["vehicle_speed"] = np.full_like(t_out, v0)
        for j in range(ws.count):
            load = None if loads is None else loads[:, j]
            data |= self._wheelset_columns(model, j, series, data, load)
        return pd.DataFrame(data)

    def _wheelset_columns(self, model: _Model, j: int, series, data: dict, load=None) -> dict:
        """Wheelset j's columns: rotor and wheel speeds, slip, creepage, force, μ per wheel,
        spring torques; its track position is x + offset (the water reaches it there); with
        ``load`` (Q [N] per sample) its wheel load and the laws scaled to it."""
        veh, ws = self.vehicle, self.wheelsets
        dtp, prefix, tail = ws.drivetrains[j], ws.prefix(j), ws.suffix(j)
        r, v_min = veh.wheel.radius, veh.contact.v_min
        q = {k: series(f"node:{prefix}{k}", "q")[:, 1] for k in model.drivetrains[j].nodes}
        v = {k: series(f"node:{prefix}{k}", "v")[:, 1] for k in model.drivetrains[j].nodes}
        out = {f"rotor_speed{tail}": v[dtp.motor]}
        t_out, speed = data["time"], data["vehicle_speed"]
        x = data["position"] + ws.offsets[j] if j else data["position"]
        wheels = zip(SIDES, (dtp.right_wheel, dtp.left_wheel), strict=True)
        for wheel, (side, wname) in enumerate(wheels):
            out[f"wheel_speed_{side}{tail}"] = v[wname]
            slip = v[wname] * r - speed
            out[f"slip_velocity_{side}{tail}"] = slip
            if self.creep is None:
                creepage = slip / np.sqrt(speed**2 + v_min**2)
            else:
                creepage = series(f"creep_{side}{tail}", "v")[:, 1]
            out[f"creepage_{side}{tail}"] = creepage
            slide = creepage * np.sqrt(speed**2 + v_min**2)  # the patch's slip
            if model.patch is not None:  # the transient patch: its committed forces
                force = self._patch_forces(model, 2 * j + wheel, t_out)
                out[f"force_{side}{tail}"] = force
                out[f"mu_{side}{tail}"] = force / self.patch.load
            elif load is None:
                force = self._forces_array(j, wheel, t_out, x, slide, creepage)
                out[f"force_{side}{tail}"] = force
                out[f"mu_{side}{tail}"] = force / self.patch.load
            else:  # λ F(κ s, w): coupling.WheelLoads
                factor, kappa = load_scaling(load, self.patch.load)
                scaled = creepage * kappa
                force = factor * self._forces_array(j, wheel, t_out, x, slide, scaled)
                out[f"force_{side}{tail}"] = force
                out[f"mu_{side}{tail}"] = force / load
            out[f"mu_available_{side}{tail}"] = self._mu_available(j, wheel, t_out, x, slip)
        for sname, (a, b, k, d) in dtp.reflected_springs().items():
            out[f"torque_{sname}{tail}"] = k * (q[a] - q[b]) + d * (v[a] - v[b])
        out[f"axle_torque{tail}"] = out[f"torque_{dtp.axle}{tail}"]
        if load is not None:
            out[f"wheel_load{tail}"] = load
        return out

    def _patch_forces(self, model: _Model, contact: int, t: np.ndarray) -> np.ndarray:
        """Contact ``contact``'s force [N] at the output times t [s] with the transient patch:
        the force of the accepted step ending at each (run/patch_contacts.py, no law to
        recompute it from)."""
        assert model.patch is not None
        times, forces = model.patch.history()
        tol = 1e-6 * self.scenario.step_size
        idx = np.searchsorted(times, t + tol, side="right") - 1
        return forces[np.clip(idx, 0, len(times) - 1), contact]

    def _forces_array(self, wheelset, wheel, t, x, slip, creepage) -> np.ndarray:
        """Contact force per sample, the same laws as the user function (vectorised path)."""
        laws, index, c1 = self._profile_of(wheelset).lookup_arrays(wheel, t, x)
        out = np.empty_like(slip)
        for i in np.unique(index):
            sel = index == i
            out[sel] = laws[i].creep_force_array(creepage[sel], slip[sel], c1[sel])
        return out

    def _mu_available(self, wheelset, wheel, t, x, slip) -> np.ndarray:
        """μ0·C1·C3(|w|): the dynamic adhesion coefficient the rail offers (Fig. 13, top)."""
        laws, index, c1 = self._profile_of(wheelset).lookup_arrays(wheel, t, x)
        out = np.empty_like(slip)
        for i in np.unique(index):
            sel = index == i
            out[sel] = laws[i].mu_array(slip[sel], c1[sel])
        return out

    @staticmethod
    def _check(frame: pd.DataFrame) -> None:
        # column by column: one 2-D copy of the whole frame cost ~30 ms per wet_intervals case
        numeric = frame.select_dtypes("number").columns
        bad = [c for c in numeric if not np.isfinite(frame[c].to_numpy()).all()]
        if bad:
            raise SimulationFailed(f"state became non-finite ({', '.join(map(str, bad))})")
        for column in frame.columns:
            if column.startswith("slip_velocity_"):
                w = frame[column].abs().max()
                if w > RUNAWAY_SLIP:
                    side, _, wheelset = column.removeprefix("slip_velocity_").partition(".")
                    wheel = f"{side} wheel" + (f" of {wheelset}" if wheelset else "")
                    raise SimulationFailed(f"{wheel} ran away: slip velocity {w:.1f} m/s")
