"""One run: ``Simulation(vehicle, scenario).run() -> Result``.

Four stages in three modules: the initial state (run/initial_state.py), the build and the
solve (here), the columns of the Result (run/columns.py).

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
from typing import Any

import exudyn as exu
import exudyn.itemInterface as eii
import numpy as np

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
    AdhesionCondition,
    contact_patch,
    load_condition,
    regularised_speed,
    resolve_condition,
)
from torsim.model.contact.patch_rail import PatchRail
from torsim.model.drivetrain import add_drivetrain
from torsim.model.resistance import resistance_coefficients
from torsim.model.wheelsets import Wheelsets, vehicle_wheelsets
from torsim.run import native
from torsim.run.columns import Columns
from torsim.run.coupling import (
    CreepRelaxation,
    WheelLoads,
    coupling_functions,
    coupling_layout,
)
from torsim.run.native.coupling import NativeCoupling, compilable
from torsim.run.patch_contacts import PatchContacts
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


class Simulation(Columns):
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
        self.controllers = self._make_controllers(controller)
        self.controller = self.controllers[0]  # the first group's (its type and states)
        self._make_contact(contact_law)
        self.profiles = self._make_profiles()
        self.profile = self.profiles[0]  # wheelset 1's (every wheelset's without recovery)
        self.axle_loads = axle_loads(vehicle, scenario, self.wheelsets)
        # the laws are built for the patch at wheel.load; a wheelset at another static load, or
        # load transfer, scales them per contact (coupling.WheelLoads)
        self.scaled_loads = self.axle_loads is not None or any(
            q != self.patch.load for q in self.wheelsets.loads
        )
        if self.transient_patch and self.scaled_loads:
            raise TorsimInputError(
                "the transient patch runs at the wheel's static load (wheel.load) on every "
                "contact: wheelsets at other loads and axle-load transfer are not modelled "
                "with it; expected contact.model = 'law' for this vehicle",
                key="contact.model",
            )
        ratio = self.controller.sample_time / scenario.step_size
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise TorsimInputError(
                f"control.sample_time ({self.controller.sample_time} s) must be a whole multiple "
                f"of scenario.step_size ({scenario.step_size} s)",
                key="scenario.step_size",
            )

    def _make_controllers(self, controller: Controller | None) -> list[Controller]:
        """One controller per controller group (``controller``: the one given, for one group)."""
        groups = len(self.wheelsets.groups)
        if controller is not None and groups > 1:
            raise TorsimInputError(
                f"one controller given for {groups} controller groups", key="control.kind"
            )
        if controller is not None:
            return [controller]
        return [make_controller(self.vehicle, self.scenario) for _ in range(groups)]

    def _make_contact(self, contact_law: str | ContactLawFactory | None) -> None:
        """The patch at the wheel's static load, the law on the vehicle's rail and, with
        transient creep, its relaxation."""
        vehicle = self.vehicle
        self.patch = contact_patch(vehicle.wheel)
        self.contact_law = vehicle.contact.law if contact_law is None else contact_law
        # contact.model = "transient_patch": per rail condition the patch (PatchRail) in place
        # of the law; its forces come from the patch's steps (run/patch_contacts.py)
        self.transient_patch = vehicle.contact.model == "transient_patch"
        self.default_law = self._rail(resolve_condition(vehicle.contact))
        self.creep = None  # the steady law; with transient creep its relaxation (coupling.py)
        if vehicle.contact.transient:
            require_transient(self.default_law, law_label(self.contact_law))
            length = vehicle.contact.relaxation_length or self.patch.relaxation_length
            self.creep = CreepRelaxation(length, self.patch.kalker_stiffness, vehicle.contact.v_min)

    def _make_profiles(self) -> list[AdhesionProfile]:
        """The rail as each wheelset finds it: one profile, or one per wheelset where the
        wheelsets ahead have taken away part of the water (Spraying.rolled_over_recovery)."""
        scenario = self.scenario
        recovery = scenario.spraying.rolled_over_recovery if scenario.spraying else 0.0
        return [
            AdhesionProfile(
                scenario, self.default_law, lambda name: self._rail(load_condition(name)), j
            )
            for j in range(self.wheelsets.count if recovery > 0.0 else 1)
        ]

    def _rail(self, condition: AdhesionCondition):
        """The contact law on the rail ``condition`` — or, with the transient patch, the patch
        on it (model/contact/patch_rail.py)."""
        contact = self.vehicle.contact
        if self.transient_patch:
            strips, elements = contact.patch_strips, contact.patch_elements
            return PatchRail(self.patch, condition, strips, elements, contact.v_min)
        return make_contact_law(self.contact_law, self.patch, condition, contact)

    @property
    def end_time(self) -> float:
        """Simulated time [s]: the scenario's; a run to the end of the spraying (no duration)
        lasts until the last wheelset has passed it too (the vehicle's length / V more)."""
        sc, behind = self.scenario, -min(self.wheelsets.offsets)
        if sc.duration is not None or behind <= 0.0:
            return sc.end_time
        return sc.end_time + behind / sc.initial_speed

    # ------------------------------------------------------------------ initial state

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
        if self.transient_patch:
            model.patch = self._patch_contacts(model)
            model.contact_wheels = [coupled[i] for i in layout.contacts.wheel]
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
                model.patch,
            )
        model.mbs.AddObject(
            eii.ObjectGenericODE2(
                nodeNumbers=coupled,
                massMatrix=np.diag(mass),
                forceUserFunction=model.coupling.forces,
                jacobianUserFunction=model.coupling.jacobian if self.analytic_jacobian else 0,
            )
        )

    def _patch_contacts(self, model: _Model) -> PatchContacts:
        """Every contact's transient patch at t = 0: the steady state of its wheelset's initial
        slip on the rail where it stands (unstrained from standstill)."""
        v0, r = self.scenario.initial_speed, self.vehicle.wheel.radius
        states, forces = [], []
        for j, omega0 in enumerate(model.omega0):
            for rail, c1 in self._initial_laws(j):
                state, force = rail.steady_state(omega0 * r - v0, v0, c1)
                states.append(state)
                forces.append(force)
        return PatchContacts(states, forces)

    def _compiled_coupling(self) -> bool:
        """Whether this run takes the compiled coupling (torsim/native): asked for (``coupling``
        is "auto"), every law a built-in, the extension usable (said once if not) and free."""
        # the compiled coupling has no transient patch: a run with it takes the Python coupling
        if self.coupling == "python" or self.transient_patch:
            return False
        if not native.use_compiled(compilable(self.profiles)):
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

    def _metadata(self, model: _Model, sampler: _ControlSampler, wall: float) -> dict:
        veh, sc, h = self.vehicle, self.scenario, self.scenario.step_size
        meta: dict[str, Any] = {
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
        if model.patch is not None:  # the key only with the patch: older metadata unchanged
            contact = self.vehicle.contact
            meta["contact"] |= {
                "model": contact.model,
                "patch_grid": [contact.patch_strips, contact.patch_elements],
                "patch_commits": model.patch.commits,
                "patch_recomputed": model.patch.recomputed,
            }
        return meta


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
