"""One run: ``Simulation(vehicle, scenario).run() -> Result``.

The Exudyn model of a vehicle with N driven wheelsets (all coordinates ODE2, wheel side; a
vehicle file without ``[layout]`` is N = 1 on the same path, torsim/model/wheelsets.py,
docs/vehicle_simulation.md):

* per wheelset its drive train (``model/drivetrain.py``): one Node1D + ObjectRotationalMass1D
  per inertia, CoordinateSpringDampers between them (item names prefixed by the wheelset's);
* per wheelset its PT2 motor (``control/motor.py``), solved exactly per controller sample
  (zero-order hold of the set value) and applied to its rotor as a smooth function of time;
* the vehicle: one Node1D (position x [m] of wheelset 1) with N axles' share of the train as
  a 1D mass — unless the scenario holds the speed (a load vehicle, see below);
* the coupling: one ``ObjectGenericODE2`` with a zero mass matrix over [rotor, directly,
  indirectly driven wheel] per wheelset and the vehicle, whose ``forceUserFunction`` gives the
  motor torques on the rotors, the 2N contact forces on wheels and vehicle (each contact's
  rail looked up at its own position x + offset) and the train resistance, and whose
  ``jacobianUserFunction`` gives their analytic derivative (``coupling.py``, a flat contact
  table), so the stiff contact (slope ∝ 1/V) is in the implicit solver's Newton Jacobian;
* with transient creep (``contact.transient``, docs/contact.md): one creep coordinate per
  contact in the coupling object whose velocity is that contact's creepage (``coupling.py``);
* with axle-load transfer: each contact's law scaled to its load, the loads updated per
  controller sample from the last forces (``axle_loads.py``, ``coupling.WheelLoads``);
* one controller per controller group in ``preStep``, sampled by time on its own grid
  (zero-order hold), acting on its group's fastest motor (``group_measurement``).

Solver: Exudyn's generalized-α (implicit; spectral radius 0.9) at the scenario's step
(default 1e-4 s), modified Newton with the analytic Jacobian renewed on demand (see
``solver_settings``). Where Newton fails — a wheel passing the adhesion limit at standstill,
where the steady law's slope ∝ 1/v_min — the step is halved and retried and, after 10 steps that
converge, doubled again until it is back at the nominal one; ``Result.metadata["solver"]
["step_reductions"]`` counts the retries. A run fails only if the step would fall below
h/1024, or for a physical reason: a wheel running away (slip > 20 m/s; the message names the
wheel, the time and the slip) or a non-finite state.

Why implicit: the contact is stiff at low speed (eigenvalue ≈ −2.3e4/V 1/s on a wheel), which an
explicit method could only follow with h ≈ 1e-5 s near standstill, and the 307 Hz mode needs ~30
steps per period for accuracy. The step-halving convergence test keeps this choice honest
(tests/test_simulation.py): halving 1e-4 s changes v(20 s) of the acceleration run by 0.004 %
and its peak axle torque by 0.3 %.

The peak axle torque of a slip-controlled start is a fragile number: it is set by one torsional
event in a switching sequence of the slip control, and which event is the largest changes with
any small perturbation. Measured: changing the traction set value in steps of 1e-4 relative
(up to ±5e-4) moves the peak between 44.1 and 49.0 kNm (v(20 s) by up to 0.2 %); halving the
step once more (5e-5 → 2.5e-5 s) moves it by 1.6 %. Treat a single run's peak as ±5 % and
compare peaks over perturbed runs (benchmarks/, B2, does so); v(20 s), the force maxima and the
torsional events of a single adhesion change (analysis.py) are well conditioned.

Load vehicle (``hold_speed``): the vehicle node is left out and V is prescribed constant
(x = x0 + V t) — an ideal speed controller of a braking load vehicle behind the locomotive,
as on torsional test rides. The tangential forces then act on the drive train only.
"""

from __future__ import annotations

import time

import exudyn as exu
import exudyn.itemInterface as eii
import numpy as np
import pandas as pd
from scipy.optimize import brentq

import torsim
from torsim.config.parameters import Vehicle, stable_hash
from torsim.config.scenario import AdhesionProfile, Scenario
from torsim.control.base import Controller, make_controller
from torsim.control.motor import PT2Motor
from torsim.errors import SimulationFailed, TorsimInputError
from torsim.model.axle_loads import axle_loads
from torsim.model.contact.laws import (
    ContactLawFactory,
    law_label,
    make_contact_law,
    require_transient,
)
from torsim.model.contact.patch import (
    ADHESION_SEARCH_END,
    adhesion_maximum,
    contact_patch,
    load_condition,
    regularised_speed,
    resolve_condition,
)
from torsim.model.drivetrain import add_drivetrain, chain_matrices
from torsim.model.resistance import resistance_coefficients, resistance_force
from torsim.model.wheelsets import Wheelsets, vehicle_wheelsets
from torsim.run import native
from torsim.run.coupling import (
    CreepRelaxation,
    ScaledLaw,
    WheelLoads,
    coupling_functions,
    coupling_layout,
)
from torsim.run.native.coupling import NativeCoupling, compilable
from torsim.run.result import COLUMNS_DOC, Result
from torsim.run.sampler import (
    RUNAWAY_SLIP,
    SIDES,
    _ControlSampler,
    _Model,
    group_measurement,
)

__all__ = [
    "COLUMNS_DOC",
    "RUNAWAY_SLIP",
    "Result",
    "Simulation",
    "SimulationFailed",
    "group_measurement",
    "solver_settings",
]

SPECTRAL_RADIUS = 0.9
MIN_STEP_FRACTION = 2.0**-10  # smallest step the step reduction may reach, × the nominal step


class Simulation:
    """One vehicle on one scenario, solved in Exudyn: ``Simulation(vehicle, scenario).run()``.

    The Exudyn model (every driven wheelset's drive train and PT2 motor, the vehicle mass, the
    contact with an analytic Jacobian, one controller per controller group sampled in
    preStep) and the solver are described in the module :mod:`torsim.run.simulation`; the
    equations are the article's (docs/contact.md, docs/vehicle_simulation.md).

    Parameters
    ----------
    vehicle : Vehicle
        Drive train [kg m², N m/rad], wheel [m], contact, motor, control and train
        (:func:`torsim.load_vehicle`); with a ``layout`` the whole vehicle.
    scenario : Scenario
        What happens in the run: speed [km/h], traction set value [N], adhesion changes,
        duration and step size [s] (:func:`torsim.load_scenario`).
    controller : Controller, optional
        A controller object instead of the one ``vehicle.control.kind`` names (its
        ``sample_time`` [s] a whole multiple of ``scenario.step_size``); only for a vehicle
        of one controller group.
    analytic_jacobian : bool, default True
        False: Exudyn differentiates the coupling numerically (for comparison).
    jacobian_every_step : bool, default False
        True: renew the Jacobian at every step, the former Newton policy (benchmarks).
    contact_law : str or callable, optional
        A registered law's name, or a factory ``(patch, condition, contact) -> law``,
        instead of the vehicle's ``contact.law``; one law is built per rail condition.
    wheelsets : Wheelsets, optional
        The driven wheelsets (torsim/model/wheelsets.py) instead of the vehicle's (its
        ``layout``, else the one wheelset).
    coupling : {"auto", "python"}, default "auto"
        "auto" runs the compiled coupling (torsim/native) where it can, "python" always the
        Python one (the same results, bit for bit).

    Raises
    ------
    TorsimInputError
        Bad input, e.g. a controller sample time that is no whole multiple of the step.

    Examples
    --------
    >>> import torsim
    >>> vehicle = torsim.load_vehicle("br120")
    >>> scenario = torsim.load_scenario("adhesion_step", [("scenario.duration", 0.4)])
    >>> result = torsim.Simulation(vehicle, scenario).run()
    >>> round(result.data["time"].iloc[-1], 3)
    0.4
    """

    def __init__(
        self,
        vehicle: Vehicle,
        scenario: Scenario,
        controller: Controller | None = None,
        analytic_jacobian: bool = True,
        jacobian_every_step: bool = False,
        contact_law: str | ContactLawFactory | None = None,
        wheelsets: Wheelsets | None = None,
        coupling: str = "auto",
    ):
        # parameters: see the class docstring
        if coupling not in ("auto", "python"):
            raise ValueError(f"coupling must be 'auto' or 'python', got {coupling!r}")
        self.coupling, self._claimed = coupling, False
        self.vehicle, self.scenario = vehicle, scenario
        self.wheelsets = wheelsets or vehicle_wheelsets(vehicle)
        self.analytic_jacobian = analytic_jacobian  # False: Exudyn differentiates numerically
        self.jacobian_every_step = jacobian_every_step  # True: the former policy (benchmarks)
        groups = len(self.wheelsets.groups)
        if controller is not None and groups > 1:
            raise TorsimInputError(
                f"one controller given for {groups} controller groups", key="control.kind"
            )
        self.controllers = (
            [controller]
            if controller is not None
            else [make_controller(vehicle, scenario) for _ in range(groups)]
        )
        self.controller = self.controllers[0]  # the first group's (its type and states)
        self.patch = contact_patch(vehicle.wheel)
        self.contact_law = vehicle.contact.law if contact_law is None else contact_law
        self.default_law = make_contact_law(
            self.contact_law, self.patch, resolve_condition(vehicle.contact), vehicle.contact
        )
        self.creep = None  # the steady law; with transient creep its relaxation (coupling.py)
        if vehicle.contact.transient:
            require_transient(self.default_law, law_label(self.contact_law))
            length = vehicle.contact.relaxation_length or self.patch.relaxation_length
            self.creep = CreepRelaxation(length, self.patch.kalker_stiffness, vehicle.contact.v_min)
        recovery = scenario.spraying.rolled_over_recovery if scenario.spraying else 0.0
        # the rail as each wheelset finds it: one profile, or one per wheelset where the
        # wheelsets ahead have taken away part of the water (Spraying.rolled_over_recovery)
        self.profiles = [
            AdhesionProfile(
                scenario,
                self.default_law,
                lambda name: make_contact_law(
                    self.contact_law, self.patch, load_condition(name), vehicle.contact
                ),
                rolled_over=j,
            )
            for j in range(self.wheelsets.count if recovery > 0.0 else 1)
        ]
        self.profile = self.profiles[0]  # wheelset 1's (every wheelset's without recovery)
        self.axle_loads = axle_loads(vehicle, scenario, self.wheelsets)
        # the laws are built for the patch at wheel.load; a wheelset at another static load, or
        # load transfer, scales them per contact (coupling.WheelLoads)
        self.scaled_loads = self.axle_loads is not None or any(
            q != self.patch.load for q in self.wheelsets.loads
        )
        ratio = self.controller.sample_time / scenario.step_size
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise TorsimInputError(
                f"control.sample_time ({self.controller.sample_time} s) must be a whole multiple "
                f"of scenario.step_size ({scenario.step_size} s)",
                key="scenario.step_size",
            )

    @property
    def end_time(self) -> float:
        """Simulated time [s]: the scenario's; a run to the end of the spraying (no duration)
        lasts until the last wheelset has passed it too (the vehicle's length / V more)."""
        sc, behind = self.scenario, -min(self.wheelsets.offsets)
        if sc.duration is not None or behind <= 0.0:
            return sc.end_time
        return sc.end_time + behind / sc.initial_speed

    # ------------------------------------------------------------------ initial state

    def _initial_laws(self, wheelset: int = 0):
        """(contact law, C1) of each wheel of ``wheelset`` where it stands at t = 0."""
        profile = self._profile_of(wheelset)
        return [profile.lookup(k, 0.0, 0.0 + self.wheelsets.offsets[wheelset]) for k in (0, 1)]

    def _profile_of(self, wheelset: int) -> AdhesionProfile:
        """The adhesion profile of ``wheelset`` (the rail as it finds it)."""
        return self.profiles[wheelset if len(self.profiles) > 1 else 0]

    def _adhesion_maximum(self) -> tuple[float, float]:
        """(common slip velocity [m/s], total force of both wheels [N]) at the adhesion maximum
        of the starting rail and speed (both wheels at one slip: a statically twisted axle);
        with a law that has none (Kalker's linear law), the largest force up to 5 m/s."""
        return adhesion_maximum(self._initial_laws(), self.scenario.initial_speed)

    def _initial_slip(self) -> float | None:
        """The scenario's given steady slip velocity at t = 0 [m/s] (``initial_slip``, or
        ``initial_working_point`` × the slip at the adhesion maximum), None if not given."""
        if self.scenario.initial_working_point is not None:
            w_max = self._adhesion_maximum()[0]
            if w_max >= ADHESION_SEARCH_END:  # Kalker's linear law: no maximum to refer to
                raise TorsimInputError(
                    f"the contact law '{law_label(self.contact_law)}' has no adhesion maximum "
                    f"below {ADHESION_SEARCH_END:g} m/s to refer the working point to; give "
                    "scenario.initial_slip instead",
                    key="scenario.initial_working_point",
                )
            return self.scenario.initial_working_point * w_max
        return self.scenario.initial_slip

    def initial_torque(self) -> float:
        """Initial motor torque [Nm] (of every motor): initial_utilisation × the adhesion
        maximum at V0 where wheelset 1 stands, or × the driver's traction set value where that
        is lower (the drive cannot ask for more)."""
        r, v0 = self.vehicle.wheel.radius, self.scenario.initial_speed
        w0 = self._initial_slip()
        if w0 is not None:
            return sum(law.force(w0, v0, c1) for law, c1 in self._initial_laws()) * r
        u = self.scenario.initial_utilisation
        if u == 0.0:
            return 0.0
        limit = self.scenario.traction_force / self.vehicle.train.driven_axles
        if self.scaled_loads:
            return u * self._vehicle_adhesion_maximum(limit) * r
        return u * min(self._adhesion_maximum()[1], limit) * r

    def _vehicle_adhesion_maximum(self, limit: float) -> float:
        """The largest tangential force per wheelset [N] that every wheelset carries steadily
        at its own load where it stands at t = 0 — set by the wheelset the traction unloads
        most. With load transfer the loads follow that force: the fixed point
        F = min_j F_max,j(Q_j(F)), found by iteration (Q moves by ≲ 20 % of F's share, so each
        step shrinks the error ~5-fold; 30 steps), at most ``limit`` [N] (the driver's set
        value per axle; a law without a maximum, Kalker's, gives that)."""
        v0, ws = self.scenario.initial_speed, self.wheelsets
        force = min(self._adhesion_maximum()[1], limit)
        for _ in range(30):
            loads = self._initial_loads(force * self.vehicle.wheel.radius)
            maxima = []
            for j in range(ws.count):
                lam = loads[j] / self.patch.load
                laws = [(ScaledLaw(law, lam), c1) for law, c1 in self._initial_laws(j)]
                maxima.append(adhesion_maximum(laws, v0)[1])
            force, previous = min(*maxima, limit), force
            if abs(force - previous) <= 1e-9 * force:
                break
        return force

    def _steady_state(self, torque: float, wheelset: int = 0):
        """Angles [rad], common speed [rad/s] and wheel forces [N] carrying ``torque`` steadily
        in ``wheelset``'s drive train, on the rail where it stands at t = 0.

        Both wheels turn at one speed (a static axle twist), so their slip — and, on equal rail,
        their forces — are equal; the slip is solved from F_R + F_L = torque / r.
        """
        v0, r = self.scenario.initial_speed, self.vehicle.wheel.radius
        dtp = self.wheelsets.drivetrains[wheelset]
        laws = self._initial_laws(wheelset)
        if self.scaled_loads:  # the wheelset's own load at t = 0 (coupling.WheelLoads)
            factor = self._initial_loads(torque)[wheelset] / self.patch.load
            laws = [(ScaledLaw(law, factor), c1) for law, c1 in laws]

        def residual(w):
            return sum(law.force(w, v0, c1) for law, c1 in laws) * r - torque

        slip = self._initial_slip()  # a given point, either side of the maximum
        if slip is None and torque <= 0:
            slip = 0.0
        elif slip is None:
            w_max = adhesion_maximum(laws, v0)[0]
            if residual(w_max) < 0:
                raise TorsimInputError(
                    "initial torque exceeds the adhesion maximum",
                    key="scenario.initial_utilisation",
                )
            slip = brentq(residual, 0.0, w_max, xtol=1e-14) if w_max > 0 else 0.0
        forces = [law.force(slip, v0, c1) for law, c1 in laws]
        names, _, stiff, _ = chain_matrices(dtp)
        tau = np.zeros(len(names))
        tau[names.index(dtp.motor)] += torque
        tau[names.index(dtp.right_wheel)] -= forces[0] * r
        tau[names.index(dtp.left_wheel)] -= forces[1] * r
        angles = np.linalg.lstsq(stiff, tau, rcond=None)[0]
        angles -= angles[names.index(dtp.left_wheel)]
        return dict(zip(names, angles, strict=True)), (v0 + slip) / r, forces

    def _initial_loads(self, torque: float) -> np.ndarray:
        """Wheel load Q per wheelset at t = 0 [N]: static, or with load transfer that of the
        steady start, every wheelset carrying ``torque`` / r and the vehicle accelerating by
        the force surplus (0 with a held speed)."""
        ws, loads = self.wheelsets, np.asarray(self.wheelsets.loads, dtype=float)
        if self.axle_loads is None:
            return loads
        sc, veh = self.scenario, self.vehicle
        traction = np.full(ws.count, torque / veh.wheel.radius)
        v0, acceleration = sc.initial_speed, 0.0
        if not sc.hold_speed:
            per_axle = resistance_coefficients(veh.train, sc.grade)
            surplus = traction.sum() - resistance_force(v0, *per_axle) * ws.count
            acceleration = surplus / (veh.train.mass_per_axle * ws.count)
        return self.axle_loads.loads(traction, acceleration, v0)

    # ------------------------------------------------------------------ run: build, solve, collect

    def run(self, progress=None) -> Result:
        """Solve the scenario and return its :class:`Result`.

        Parameters
        ----------
        progress : callable, optional
            ``progress(t_sim)`` is called every ~0.1 s of simulated time [s].

        Returns
        -------
        Result
            The time series [SI] and metadata of the run.

        Raises
        ------
        SimulationFailed
            The solver failed, the state became non-finite, a wheel ran away (slip above
            20 m/s) or a controller failed in its step (an FMU).

        Notes
        -----
        Three stages: ``_build`` makes the Exudyn system in its initial steady state,
        ``_solve`` integrates it with the controllers sampled in preStep, ``_collect`` turns
        the sensors and the controllers' records into the Result.
        """
        self._claimed, sampler = False, None
        try:
            model = self._build()
            sampler = _ControlSampler(self, model, progress)
            wall = self._solve(model, sampler)
        finally:
            if self._claimed:  # the compiled coupling's slot is free again
                if sampler is not None:
                    sampler.freeze()
                native.release()
                self._claimed = False
        return self._collect(model, sampler, wall)

    def _build(self) -> _Model:
        """The Exudyn system at t = 0: every wheelset's drive train in its steady state, the
        vehicle, creep coordinates, the coupling object and the sensors, assembled."""
        veh, sc, ws = self.vehicle, self.scenario, self.wheelsets
        m0 = self.initial_torque()
        ex = exu.SystemContainer()
        mbs = ex.AddSystem()
        model = _Model(ex, mbs, [], [], m0, [], [])
        for j in range(ws.count):
            angles, omega0, _ = self._steady_state(m0, j)
            handles = add_drivetrain(mbs, ws.drivetrains[j], ws.prefix(j))
            for name, node in handles.nodes.items():
                mbs.SetNodeParameter(node, "initialCoordinates", [float(angles[name])])
                mbs.SetNodeParameter(node, "initialVelocities", [float(omega0)])
            model.drivetrains.append(handles)
            model.motors.append(PT2Motor(veh.motor, m0))
            model.angles.append(angles)
            model.omega0.append(omega0)
        per_axle = resistance_coefficients(veh.train, sc.grade)
        model.resistance = tuple(c * ws.count for c in per_axle)
        if self.scaled_loads:
            model.initial_loads = [float(q) for q in self._initial_loads(m0)]
            model.wheel_loads = WheelLoads(2 * ws.count)
            model.wheel_loads.set(self._per_contact(model.initial_loads), self._patch_loads())
        if not sc.hold_speed:
            model.vehicle_node = mbs.AddNode(
                eii.Node1D(
                    name="vehicle", referenceCoordinates=[0.0], initialVelocities=[sc.initial_speed]
                )
            )
            mbs.AddObject(
                eii.ObjectRotationalMass1D(
                    name="train",
                    nodeNumber=model.vehicle_node,
                    inertia=veh.train.mass_per_axle * ws.count,
                )
            )
        if self.creep is not None:  # the creepage states: velocities of the creep coordinates
            v0, r = sc.initial_speed, veh.wheel.radius
            for j in range(ws.count):
                xi0 = (model.omega0[j] * r - v0) / regularised_speed(v0, veh.contact.v_min)
                for side in SIDES:  # steady: w/V_reg
                    model.creep_nodes.append(
                        mbs.AddNode(
                            eii.Node1D(
                                name=f"creep_{side}{ws.suffix(j)}",
                                referenceCoordinates=[0.0],
                                initialVelocities=[xi0],
                            )
                        )
                    )
        self._add_coupling(model)
        self._add_sensors(model)
        mbs.Assemble()
        if model.vehicle_node is not None:
            model.vehicle_index = mbs.GetNodeODE2Index(model.vehicle_node)
        return model

    @staticmethod
    def _per_contact(per_wheelset) -> list[float]:
        """A value per wheelset repeated for its two contacts (the contact table's order)."""
        return [float(v) for v in per_wheelset for _ in SIDES]

    def _patch_loads(self) -> list[float]:
        """Q_0 per contact [N]: the load the contact laws are built for (``wheel.load``)."""
        return [self.patch.load] * (2 * self.wheelsets.count)

    def _add_coupling(self, model: _Model) -> None:
        """The coupling object over [rotor, directly, indirectly driven wheel] per wheelset,
        (vehicle), (one creep coordinate per contact) with its force and Jacobian user
        functions (coupling.py)."""
        veh, sc, ws = self.vehicle, self.scenario, self.wheelsets
        coupled: list[object] = []  # Exudyn node indices
        for dtp, handles in zip(ws.drivetrains, model.drivetrains, strict=True):
            nodes = handles.nodes
            coupled += [nodes[dtp.motor], nodes[dtp.right_wheel], nodes[dtp.left_wheel]]
        if model.vehicle_node is not None:
            coupled.append(model.vehicle_node)
        mass = [0.0] * len(coupled)
        if self.creep is not None:
            coupled += model.creep_nodes
            mass += [self.creep.scale * self.creep.length] * len(model.creep_nodes)
        layout = coupling_layout(ws.offsets, bool(sc.hold_speed), self.creep is not None)
        hold = sc.initial_speed if sc.hold_speed else None
        if self._compiled_coupling():
            model.native = NativeCoupling(
                veh.wheel.radius,
                self.profiles,
                model.motors,
                model.resistance,
                layout,
                hold,
                self.creep,
                model.wheel_loads,
            )
            model.coupling = model.native.functions
        else:
            model.coupling = coupling_functions(
                veh.wheel.radius,
                self.profiles,
                [motor.torque for motor in model.motors],
                model.resistance,
                layout,
                hold,
                self.creep,
                model.wheel_loads,
            )
        model.mbs.AddObject(
            eii.ObjectGenericODE2(
                nodeNumbers=coupled,
                massMatrix=np.diag(mass),
                forceUserFunction=model.coupling.forces,
                jacobianUserFunction=model.coupling.jacobian if self.analytic_jacobian else 0,
            )
        )

    def _compiled_coupling(self) -> bool:
        """Whether this run takes the compiled coupling (torsim/native): asked for (``coupling``
        is "auto"), every law a built-in, the extension usable (said once if not) and free."""
        if self.coupling == "python" or not native.use_compiled(compilable(self.profiles)):
            return False
        self._claimed = native.claim()
        return self._claimed

    def _add_sensors(self, model: _Model) -> None:
        """Coordinate and velocity sensors of every node, stored internally (no files)."""
        ws = self.wheelsets
        keys: dict[str, object] = {}  # sensor key -> Exudyn node index
        for j, handles in enumerate(model.drivetrains):
            keys |= {f"node:{ws.prefix(j)}{k}": v for k, v in handles.nodes.items()}
        if model.vehicle_node is not None:
            keys["vehicle"] = model.vehicle_node
        creep_keys = [f"creep_{side}{ws.suffix(j)}" for j in range(ws.count) for side in SIDES]
        for key, node in zip(creep_keys, model.creep_nodes, strict=False):
            keys[key] = node
        coords, coords_t = exu.OutputVariableType.Coordinates, exu.OutputVariableType.Coordinates_t
        for key, node in keys.items():
            for var, tag in ((coords, "q"), (coords_t, "v")):
                model.sensors[(key, tag)] = model.mbs.AddSensor(
                    eii.SensorNode(
                        nodeNumber=node,
                        outputVariableType=var,
                        storeInternal=True,
                        writeToFile=False,
                    )
                )

    def _solve(self, model: _Model, sampler: _ControlSampler) -> float:
        """Integrate to the end time; return the wall time of Exudyn's solve [s]. Raises
        SimulationFailed with the reason: a wheel that ran away, or the solver giving up."""
        sc, h = self.scenario, self.scenario.step_size
        if model.native is not None:
            model.native.install()
        sampler.install(model.mbs)
        settings = solver_settings(self.end_time, h, sc.output_step or h, self.jacobian_every_step)
        exu.config.printToConsole = False  # Exudyn's per-run warnings
        wall = time.perf_counter()
        try:
            ok = exu.SolveDynamic(
                model.mbs, settings, solverType=exu.DynamicSolverType.GeneralizedAlpha
            )
        except Exception as exc:  # Exudyn raises on Newton failure or user-function errors
            ok, error = False, str(exc).strip()
        else:
            error = "Newton failed at the smallest step"
        finally:
            exu.config.printToConsole = True
        wall = time.perf_counter() - wall
        if sampler.error is not None:  # raised in a controller, under the compiled gate
            raise sampler.error
        if sampler.runaway is not None:
            side, t_run, slip = sampler.runaway
            raise SimulationFailed(
                f"{side} wheel ran away at t = {t_run:.3f} s: slip velocity {slip:.1f} m/s "
                f"(above {RUNAWAY_SLIP:.0f} m/s; the torque exceeds what the rail can carry)"
            )
        if not ok:
            raise SimulationFailed(
                f"solver stopped at t = {sampler.t0:.4f} s after {sampler.reductions} step "
                f"reductions down to {h * MIN_STEP_FRACTION:.1e} s: {error}"
            )
        return wall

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
            if load is None:
                force = self._forces_array(j, wheel, t_out, x, slide, creepage)
                out[f"force_{side}{tail}"] = force
                out[f"mu_{side}{tail}"] = force / self.patch.load
            else:  # λ F(κ s, w): coupling.WheelLoads
                factor = load / self.patch.load
                scaled = creepage * factor ** (-1.0 / 3.0)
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

    def _metadata(self, model: _Model, sampler: _ControlSampler, wall: float) -> dict:
        veh, sc, h = self.vehicle, self.scenario, self.scenario.step_size
        return {
            "torsim_version": torsim.__version__,
            "exudyn_version": exu.config.Version(),
            "vehicle_hash": veh.param_hash(),
            "scenario_hash": stable_hash(sc.model_dump(mode="json")),
            "param_hash": stable_hash(
                {"vehicle": veh.model_dump(mode="json"), "scenario": sc.model_dump(mode="json")}
            ),
            "solver": {
                "type": "GeneralizedAlpha",
                "spectral_radius": SPECTRAL_RADIUS,
                "pt2": "exact per controller sample (zero-order hold)",
                "coupling": "python" if model.native is None else "compiled",
                "step_size": h,
                "output_step": sc.output_step or h,
                "steps": int(round(self.end_time / h)),
                "step_reductions": sampler.reductions,
            },
            "contact": {
                "law": law_label(self.contact_law),
                "transient": self.creep is not None,
                "relaxation_length_m": None if self.creep is None else self.creep.length,
            },
            "controller": type(self.controller).__name__,
            # a controller's own account of itself (an FMU: file, GUID, SHA-256), if it has one
            "controller_details": _describe(self.controller),
            "sample_time": self.controller.sample_time,
            "initial_torque": model.m0,
            "wall_time_s": wall,
            "units": COLUMNS_DOC,
        }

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


def _describe(controller) -> dict | None:
    """``controller.describe()`` (optional in the controller protocol), else None."""
    describe = getattr(controller, "describe", None)
    return describe() if callable(describe) else None


def solver_settings(
    duration: float, step: float, output_step: float, jacobian_every_step: bool = False
) -> exu.SimulationSettings:
    """Exudyn settings: generalized-α at a fixed step, no files, sensors sampled internally."""
    s = exu.SimulationSettings()
    ti = s.timeIntegration
    ti.endTime = duration
    ti.numberOfSteps = int(round(duration / step))
    ti.verboseMode = 0
    ti.generalizedAlpha.spectralRadius = SPECTRAL_RADIUS
    # Where Newton fails (a stiff moment: a wheel passing the adhesion limit at standstill),
    # Exudyn retries the step with half the size, down to MIN_STEP_FRACTION × h, and doubles it
    # again after 10 steps that converge until it is back at h. The controller's samples are
    # taken by time (Simulation.run), so they keep their own grid.
    ti.adaptiveStep = True
    ti.minimumStepSize = step * MIN_STEP_FRACTION
    # Modified Newton with the (analytic) Jacobian kept over steps; Exudyn renews it when an
    # iteration does not contract enough. Measured on the acceleration run (benchmarks, B1):
    # nearly every step then converges in two iterations (3 residual evaluations) and the
    # Jacobian is renewed in ~10 % of the steps — 25 % less time than renewing it every step
    # (2.3 residual + 1 Jacobian evaluations, one assembly and factorisation per step). The
    # tolerance is Exudyn's default either way (residual reduced by 1e-8).
    ti.newton.modifiedNewtonJacUpdatePerStep = jacobian_every_step
    if not jacobian_every_step:
        ti.newton.maxModifiedNewtonIterations = 1  # renew after one iteration that fails
    s.solution.file.write = False
    s.solution.sensors.writePeriod = output_step
    s.show.computationTime = False
    return s
