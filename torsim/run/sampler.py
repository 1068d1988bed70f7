"""What happens between Exudyn's steps: the sensors the drive control reads, the Exudyn
model's handles, and the preStep user function that samples every controller group, sets the
motors' set values and updates the wheel loads (torsim/run/simulation.py builds and solves).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, TypedDict

import exudyn as exu

from torsim.config.layout import WHEELS
from torsim.control.base import Measurement
from torsim.control.motor import PT2Motor
from torsim.errors import SimulationFailed
from torsim.model.contact.scaling import creepage_factor, load_factor
from torsim.model.drivetrain import DriveTrainHandles
from torsim.run.coupling import CouplingFunctions, WheelLoads
from torsim.run.native.control import control_specs, load_spec, restore

if TYPE_CHECKING:  # for the annotations only
    from torsim.config.parameters import Vehicle
    from torsim.config.scenario import Scenario
    from torsim.control.base import Controller
    from torsim.model.axle_loads import AxleLoads
    from torsim.model.wheelsets import Wheelsets
    from torsim.run.native.coupling import NativeCoupling
    from torsim.run.patch_contacts import PatchContacts

RUNAWAY_SLIP = 20.0  # [m/s] a wheel slipping faster than this has run away: the run failed
START_OF_STEP = exu.ConfigurationType.StartOfStep
SIDES = WHEELS  # the two wheels of a wheelset, in coupling order


class _Sensors:
    """What the drive control measures, read at each controller sample from the state Exudyn
    holds at the start of the step: the rotor's and every wheel's speed, every spring's torque
    (the axle's among them) and the vehicle speed. One Measurement per run, updated in place;
    two calls into Exudyn per sample (views of all coordinates and velocities, no copies).
    ``bind`` after ``mbs.Assemble()`` (the coordinate indices exist from then on).
    After a step reduction the sample grid may lie a fraction δ of h (< h) before the step's
    start: the rotor speed is then taken back to t_k with its acceleration (an error of
    O(δ² ω'')); the wheel speeds and spring torques are those at the step's start (an error of
    O(δ ω') — small beside the 1 ms sample). With the compiled coupling the extension's
    ``measure`` does ``fill``'s work for every wheelset (configured from ``bind``'s indices)."""

    def __init__(self, nodes: dict, drivetrain, vehicle_node, v0: float):
        self.nodes, self.vehicle_node, self.v0 = nodes, vehicle_node, v0
        self.springs_by_name = drivetrain.reflected_springs()
        self.rotor_name = drivetrain.motor
        self.wheel_names = (drivetrain.right_wheel, drivetrain.left_wheel)
        self.names = tuple(self.springs_by_name)
        self.axle = self.names.index(drivetrain.axle)
        self.rotor, self.vehicle = 0, -1
        self.wheels: tuple[int, ...] = ()
        self.springs: tuple[tuple[int, int, float, float], ...] = ()

    def bind(self, mbs) -> None:
        index = {name: mbs.GetNodeODE2Index(node) for name, node in self.nodes.items()}
        self.rotor = index[self.rotor_name]
        self.vehicle = -1 if self.vehicle_node is None else mbs.GetNodeODE2Index(self.vehicle_node)
        self.wheels = tuple(index[w] for w in self.wheel_names)
        self.springs = tuple(
            (index[a], index[b], float(k), float(d)) for a, b, k, d in self.springs_by_name.values()
        )

    def initial(self, omega0: float, torque: float, angles: dict) -> Measurement:
        """The measurement at t = 0: the steady state the run starts from."""
        torques = [k * (angles[a] - angles[b]) for a, b, k, _ in self.springs_by_name.values()]
        return Measurement(
            0.0,
            omega0,
            torque,
            wheel_speeds=[omega0, omega0],
            spring_torques=[float(x) for x in torques],
            axle_torque=float(torques[self.axle]),
            vehicle_speed=self.v0,
            spring_names=self.names,
        )

    def fill(self, m: Measurement, t, motor_torque, lag, q: list, v: list, accel) -> float:
        """Fill ``m`` in place for the sample at ``t`` [s], ``lag`` [s] before the step's start,
        from the state read once for all wheelsets (``_python_sample``): q, v as lists of
        floats, ``accel`` the accelerations' view (None unless ``lag`` > 0); return the vehicle
        speed [m/s]."""
        rotor_speed = v[self.rotor]
        if lag > 0.0:
            rotor_speed -= lag * float(accel[self.rotor])
        m.time, m.rotor_speed, m.motor_torque = t, rotor_speed, motor_torque
        wheels, speeds = self.wheels, m.wheel_speeds
        speeds[0], speeds[1] = v[wheels[0]], v[wheels[1]]
        torques = m.spring_torques  # in place: the controller holds the list
        torques[:] = [k * (q[a] - q[b]) + d * (v[a] - v[b]) for a, b, k, d in self.springs]
        m.axle_torque = torques[self.axle]
        m.vehicle_speed = self.v0 if self.vehicle < 0 else v[self.vehicle]
        return m.vehicle_speed


@dataclass
class _Model:
    """The Exudyn system of one run (``Simulation._build``) and what the later stages need;
    the lists hold one entry per wheelset."""

    ex: exu.SystemContainer  # owns the system: keep it alive while mbs is used
    mbs: exu.MainSystem
    drivetrains: list[DriveTrainHandles]
    motors: list[PT2Motor]
    m0: float  # initial motor torque of every motor [Nm, wheel side]
    angles: list[dict]  # initial angles [rad] by inertia name
    omega0: list[float]  # initial common angular speed of each drive train [rad/s]
    resistance: tuple = (0.0, 0.0, 0.0)  # (F_roll [N], c_air [N s²/m²], F_grade [N]), N axles
    vehicle_node: object = None  # None with a held speed (load vehicle)
    creep_nodes: list = field(default_factory=list)  # transient creep: one per contact
    coupling: CouplingFunctions | None = None
    native: NativeCoupling | None = None  # the compiled coupling (torsim/native), None: Python's
    sensors: dict = field(default_factory=dict)  # (key, "q"|"v") -> sensor number
    wheel_loads: WheelLoads | None = None  # None: every contact at the laws' static load
    initial_loads: list = field(default_factory=list)  # Q per wheelset at t = 0 [N]
    vehicle_index: int = -1  # ODE2 index of the vehicle coordinate (-1: held speed)
    patch: PatchContacts | None = None  # contact.model = "transient_patch": the patch states
    contact_wheels: list = field(default_factory=list)  # each contact's wheel node (patch)


def group_measurement(measurements: list[Measurement]) -> Measurement:
    """The measurement a controller group acts on: that of its fastest-turning motor.

    Why the fastest: a slipping wheelset turns its motor faster than the vehicle's speed
    needs, and a group inverter that drives two motors with one set value must protect the
    worst axle — the one slipping most. Taking the highest rotor speed (and that wheelset's
    wheel speeds and axle torque) makes Schwartz's slip detection and the vibration protection
    of the group see the first wheelset to leave adhesion, as the single-axle controller sees
    its own; the other axle of the group follows the common set value. (A mean speed would
    hide a slipping axle behind an adhering one by half its slip.) With one motor per group it
    is that motor's measurement.
    """
    if len(measurements) == 1:
        return measurements[0]
    return max(measurements, key=lambda m: m.rotor_speed)


class _Run(Protocol):
    """What the control loop reads of its run (a :class:`~torsim.run.simulation.Simulation`)."""

    vehicle: Vehicle
    scenario: Scenario
    wheelsets: Wheelsets
    controllers: list[Controller]
    controller: Controller
    axle_loads: AxleLoads | None

    def _patch_loads(self) -> list[float]: ...

    def _per_contact(self, per_wheelset) -> list[float]: ...


def _load_update(sim: _Run, model: _Model, records: list):
    """``update(t_k, V, a)`` of the wheel loads at a controller sample (axle_loads.py: from the
    last force evaluation, held over the sample), None without load transfer."""
    transfer, loads = sim.axle_loads, model.wheel_loads
    if transfer is None or loads is None:
        return None
    patch = sim._patch_loads()
    native, coupling = model.native, model.coupling
    records.append((0.0, *model.initial_loads))
    q0 = patch[0]
    if any(p != q0 for p in patch):  # one patch load for every contact (Simulation's)
        raise ValueError("the load update assumes one static load Q_0 for every contact")

    if native is not None:
        # the compiled forces' last evaluation; λ, κ of each contact computed in the extension
        # (set_wheelset_loads: the same operations as below, libm's pow for κ)
        contact_forces, set_wheelset_loads = native.contact_forces, native.ext.set_wheelset_loads

        def update_compiled(t_k: float, speed: float, accel: float) -> None:
            q = transfer.sample_loads(contact_forces(), accel, speed)
            if not set_wheelset_loads(q, q0):  # a wheel off the rail: WheelLoads.set raises
                loads.set(sim._per_contact(q), patch)
            records.append((t_k, *q))

        return update_compiled

    assert coupling is not None  # built by Simulation._add_coupling before the sampler
    last = coupling.contact_forces
    # λ = Q / Q_0 and κ = λ^(−1/3) once per wheelset (its two contacts share Q and Q_0: the
    # same values WheelLoads.set gives each), written into its lists in place
    factor, creep_factor = loads.factor, loads.creep_factor

    def update(t_k: float, speed: float, accel: float) -> None:
        q = transfer.sample_loads(last, accel, speed)
        k = 0
        for q_j in q:
            lam = load_factor(q_j, q0)
            if not lam > 0.0:  # a wheel off the rail: WheelLoads.set raises, naming it
                loads.set(sim._per_contact(q), patch)
            kappa = creepage_factor(lam)
            factor[k] = factor[k + 1] = lam
            creep_factor[k] = creep_factor[k + 1] = kappa
            k += 2
        records.append((t_k, *q))

    return update


def _compiled_control(sim: _Run, model: _Model) -> tuple | None:
    """``configure_control``'s arguments where every group's controller is a built-in and the
    load balance is torsim's (torsim/run/native/control.py), else None."""
    groups = control_specs(sim.controllers, sim.wheelsets.groups)
    if groups is None or (sim.axle_loads is not None and model.wheel_loads is None):
        return None
    patch = sim._patch_loads() if sim.axle_loads is not None else [0.0]
    return groups, load_spec(sim.axle_loads, patch[0])


def _python_sample(model: _Model, sensors: list[_Sensors], meas: list[Measurement], r: float):
    """(read, set_values) of a controller sample with the Python coupling.

    ``read(t_k, lag, with_accel)`` fills every wheelset's Measurement from Exudyn's state at
    the step's start (``_Sensors.fill``, each PT2Motor's torque at t_k) and returns (V [m/s],
    the vehicle's acceleration [m/s²] if ``with_accel`` (else 0), None or (wheelset, side,
    slip [m/s]) of the first wheel slipping faster than RUNAWAY_SLIP). ``set_values(t_k,
    M_set per motor)`` gives each PT2Motor its new set value and returns the new coefficients
    (c_cos, c_sin) of every motor as one flat list (control/motor.py)."""
    assert model.coupling is not None  # built by Simulation._add_coupling
    motors, invalidate = model.motors, model.coupling.invalidate
    reading = list(zip(sensors, meas, motors, strict=True))
    wheel_speeds = [m.wheel_speeds for m in meas]
    system: Any = model.mbs.systemData  # its stubs: lists; copy=False gives numpy views
    vehicle = model.vehicle_index

    def read(t_k: float, lag: float, with_accel: bool):
        # Exudyn's state once for all wheelsets as lists (indexed as Python floats: the same
        # values and operations as on numpy's views, faster), for every _Sensors.fill
        q = system.GetODE2Coordinates(START_OF_STEP, copy=False).tolist()
        v = system.GetODE2Coordinates_t(START_OF_STEP, copy=False).tolist()
        accel = None
        if lag > 0.0 or with_accel:
            accel = system.GetODE2Coordinates_tt(START_OF_STEP, copy=False)
        speed = 0.0
        for measure, m, motor in reading:
            speed = measure.fill(m, t_k, motor.torque(t_k), lag, q, v, accel)
        a_vehicle = float(accel[vehicle]) if accel is not None and vehicle >= 0 else 0.0
        for j, (right, left) in enumerate(wheel_speeds):
            if abs(right * r - speed) > RUNAWAY_SLIP or abs(left * r - speed) > RUNAWAY_SLIP:
                for side, omega in enumerate((right, left)):
                    slip = omega * r - speed
                    if abs(slip) > RUNAWAY_SLIP:
                        return speed, a_vehicle, (j, side, slip)
        return speed, a_vehicle, None

    def set_values(t_k: float, values: list[float]) -> list[float]:
        out: list[float] = []
        for motor, value in zip(motors, values, strict=True):
            motor.set_value(t_k, value)
            out += (motor.c_cos, motor.c_sin)
        invalidate()  # the coupling's cache: the new torques from the next step on
        return out

    return read, set_values


def _compiled_sample(model: _Model):
    """``_python_sample``'s (read, set_values) in the compiled coupling (_coupling.cpp,
    ``measure`` and ``set_values``): one call each for all wheelsets, the same values.

    ``measure`` reads Exudyn's state views (no copy) and writes each Measurement in place as
    ``_Sensors.fill`` does (configured by ``_ControlSampler.install``); the PT2s' state (M, M')
    at t_k is evaluated once for the measurement and the next set value (PT2Motor.state's M is
    PT2Motor.torque's bit for bit); the Python PT2Motor objects take the compiled PT2s' final
    state after the solve (``_ControlSampler.freeze``)."""
    assert model.native is not None
    ext, system = model.native.ext, model.mbs.systemData
    measure = ext.measure

    def read(t_k: float, lag: float, with_accel: bool):
        accel = None
        if lag > 0.0 or with_accel:
            accel = system.GetODE2Coordinates_tt(START_OF_STEP, copy=False)
        return measure(
            t_k,
            lag,
            system.GetODE2Coordinates(START_OF_STEP, copy=False),
            system.GetODE2Coordinates_t(START_OF_STEP, copy=False),
            accel,
        )

    return read, ext.set_values


def _compiled_control_sample(model: _Model, state: _GateState, tol: float, labels, off_rail):
    """``take_sample`` of a run whose every controller is a built-in, in the compiled coupling
    (torsim/run/native/control.py): the whole sample in one extension call
    (``control_sample``), the records kept there until ``_ControlSampler.freeze``;
    ``off_rail(Q per wheelset)`` raises for a wheel off the rail (``_load_update``'s
    ``WheelLoads.set``)."""
    assert model.native is not None
    control, system = model.native.ext.control_sample, model.mbs.systemData
    with_accel = model.wheel_loads is not None  # the load balance needs the acceleration

    def take_sample(t_k: float, t0: float) -> bool:
        lag = t0 - t_k if t0 - t_k > tol else 0.0
        accel = None
        if lag > 0.0 or with_accel:
            accel = system.GetODE2Coordinates_tt(START_OF_STEP, copy=False)
        velocities = system.GetODE2Coordinates_t(START_OF_STEP, copy=False)
        out = control(t_k, lag, velocities, accel)
        if out is None:
            return True
        if isinstance(out, list):  # Q per wheelset, one not > 0
            off_rail(out)
        j, side, slip = out  # stop: reported as a run-away by Simulation._solve
        state["runaway"] = (f"{labels[j]}{SIDES[side]}", t0, slip)
        return False

    return take_sample


class _GateState(TypedDict):
    """The step bookkeeping of the Python preStep (the compiled gate keeps the same counts)."""

    sample: int  # index k of the next sample t_k = k T_s
    t0: float  # start of the last step tried [s]
    t_end: float  # end of the last step tried [s]
    reductions: int  # steps retried with a smaller step (Newton failures)
    runaway: tuple[str, float, float] | None  # (wheel, time [s], slip [m/s]) of a run-away


def _patch_commit(model: _Model, radius: float, held_speed: float):
    """``commit(t0)`` of the transient patch's states at the start t0 [s] of a new step (the
    accepted end of the last: run/patch_contacts.py), from each contact's slip velocity
    w = ω r − V [m/s] in Exudyn's start-of-step state; None without the patch."""
    patch = model.patch
    if patch is None:
        return None
    system: Any = model.mbs.systemData
    wheels = [model.mbs.GetNodeODE2Index(node) for node in model.contact_wheels]
    vehicle = model.vehicle_index

    def commit(t0: float) -> None:
        v = system.GetODE2Coordinates_t(START_OF_STEP, copy=False).tolist()
        speed = held_speed if vehicle < 0 else v[vehicle]
        patch.commit(t0, [v[i] * radius - speed for i in wheels], speed)

    return commit


def _python_pre_step(state: _GateState, take_sample, t_s: float, tol: float, progress, commit=None):
    """The Python preStep user function: the step bookkeeping of every step (the compiled gate,
    torsim/native, does the same in C++) and ``take_sample`` at each sample t_k = k T_s;
    ``commit(t0)``, if given, at each step that starts after an accepted one (the patch)."""
    next_report = [0.1]

    def pre_step(mbs_, t):
        # t is the end of the step about to be tried. Ending before the last try's end, it
        # is a retry from the same start (the last try failed); else the last try succeeded
        # and its end is this step's start. (No call into Exudyn: 0.4 µs a step saved.)
        if t <= state["t_end"]:
            state["reductions"] += 1
        else:
            state["t0"] = state["t_end"]
            if commit is not None:
                commit(state["t0"])
        state["t_end"] = t
        t0 = state["t0"]
        t_k = state["sample"] * t_s
        if t0 >= t_k - tol:
            state["sample"] += 1
            if not take_sample(t_k, t0):
                return False
        if progress is not None and t >= next_report[0]:
            next_report[0] += 0.1
            progress(t)
        return True

    return pre_step


def _start_sensors(model: _Model, ws, initial_speed: float) -> tuple[list, list]:
    """Per wheelset its sensors, bound to the system, and their first measurement."""
    sensors, meas = [], []
    for j in range(ws.count):
        measure = _Sensors(
            model.drivetrains[j].nodes, ws.drivetrains[j], model.vehicle_node, initial_speed
        )
        measure.bind(model.mbs)
        sensors.append(measure)
        meas.append(measure.initial(model.omega0[j], model.m0, model.angles[j]))
    return sensors, meas


class _ControlSampler:
    """The preStep user function: each controller group sampled on its own time grid
    t_k = k T_s (zero-order hold), by time — at the first step that starts at or after t_k.

    On the nominal step grid that step starts at t_k exactly; after a step reduction the grid
    may be offset by a fraction of h, and the rotor speed is then taken back to t_k with its
    acceleration (``_Sensors.fill``). A step that Exudyn retries with half the step after a
    Newton failure starts at the same time: it is counted (``reductions``), and the sample is
    not taken twice. At a sample every wheelset is measured, every group's controller gets its
    :func:`group_measurement` and its set value goes to every motor of the group. Each sample
    is recorded per wheelset (time, M_set, the PT2's coefficients, the group controller's state)
    for the Result; a wheel slipping faster than RUNAWAY_SLIP stops the solve (``runaway``:
    wheel, time [s], slip [m/s]), and so does a controller that raises SimulationFailed in its
    step (``error``: an FMU whose doStep failed, control/fmu.py; raised after the solve).
    """

    def __init__(self, sim: _Run, model: _Model, progress=None):
        sc, veh, ws = sim.scenario, sim.vehicle, sim.wheelsets
        self.tol = 1e-6 * sc.step_size  # [s] two instants closer than this are one
        self.records: list[list[tuple]] = [[] for _ in range(ws.count)]
        self.load_records: list[tuple] = []  # (t_k, Q per wheelset [N]) with load transfer
        update_loads = _load_update(sim, model, self.load_records)
        sensors, meas = _start_sensors(model, ws, sc.initial_speed)
        controllers = sim.controllers
        for g, members in enumerate(ws.groups):
            controllers[g].start(group_measurement([meas[j] for j in members]), model.m0)
        state: _GateState = {
            "sample": 0,
            "t0": 0.0,
            "t_end": 0.0,
            "reductions": 0,
            "runaway": None,
        }
        self._state, self.t_s = state, sim.controller.sample_time
        self.native, self._motors = model.native, model.motors
        self._controllers = controllers
        # the compiled controller sample's configuration (None: the Python sample)
        self._control = _compiled_control(sim, model) if model.native is not None else None
        self.error: BaseException | None = None
        self._frozen: dict | None = None
        assert model.coupling is not None  # built by Simulation._add_coupling
        t_s, tol, r = sim.controller.sample_time, self.tol, veh.wheel.radius
        take_sample = self._sample_function(sim, model, sensors, meas, update_loads)
        # the compiled sensors' configuration (installed with the gate, after the coupling's)
        self._sensor_config = (
            [(m, s.rotor, s.wheels, s.springs, s.axle) for s, m in zip(sensors, meas, strict=True)],
            model.vehicle_index,
            sc.initial_speed,
            r,
            RUNAWAY_SLIP,
        )
        self.take_sample, self.progress = take_sample, progress
        commit = _patch_commit(model, r, sc.initial_speed)
        self.pre_step = _python_pre_step(state, take_sample, t_s, tol, progress, commit)

    def _sample_function(self, sim: _Run, model: _Model, sensors, meas, update_loads):
        """``take_sample(t_k, t0) -> bool``: the controllers' sample at t_k [s] (read the
        sensors, update the loads, step every group's controller, set the motors, record)."""
        ws, records, state = sim.wheelsets, self.records, self._state
        tol, r = self.tol, sim.vehicle.wheel.radius
        controllers = sim.controllers
        # built once, not per sample: per group its controller, its members' motor indices
        # and their measurements (a group of one acts on its own: no group_measurement call)
        groups = [
            (controllers[g], members, len(members) == 1, [meas[j] for j in members])
            for g, members in enumerate(ws.groups)
        ]
        labels = [f"{ws.names[j]} " if not ws.single else "" for j in range(ws.count)]
        if self._control is not None:
            patch = sim._patch_loads()
            loads = model.wheel_loads

            def off_rail(q: list[float]) -> None:
                assert loads is not None
                loads.set(sim._per_contact(q), patch)

            return _compiled_control_sample(model, state, tol, labels, off_rail)
        if model.native is None:
            read, set_values = _python_sample(model, sensors, meas, r)
        else:
            read, set_values = _compiled_sample(model)
        with_accel = update_loads is not None  # the load update needs the acceleration
        values: list[float] = [0.0] * ws.count  # M_set per motor at this sample [Nm]
        states: list[tuple] = [()] * ws.count  # its group controller's state
        per_motor = list(enumerate(records))

        def take_sample(t_k: float, t0: float) -> bool:
            """The controllers' sample at t_k [s], in the step starting at t0 [s]; False stops
            the solve (a wheel ran away)."""
            lag = t0 - t_k if t0 - t_k > tol else 0.0
            speed, accel, runaway = read(t_k, lag, with_accel)
            if update_loads is not None:
                update_loads(t_k, speed, accel)
            for ctrl, members, one, measured in groups:
                try:
                    m_set = ctrl.step(measured[0] if one else group_measurement(measured))
                except SimulationFailed as exc:  # an FMU's failed step: raised by _solve
                    self.error = exc
                    return False
                ctrl_state = ctrl.state()
                for j in members:
                    values[j], states[j] = m_set, ctrl_state
            coefs = set_values(t_k, values)  # (c_cos, c_sin) of each motor, flat
            for j, rec in per_motor:
                rec.append((t_k, values[j], coefs[2 * j], coefs[2 * j + 1], *states[j]))
            if runaway is not None:  # stop: reported as a run-away by Simulation._solve
                j, side, slip = runaway
                state["runaway"] = (f"{labels[j]}{SIDES[side]}", t0, slip)
                return False
            return True

        return take_sample

    def on_sample(self, t_k: float, t0: float) -> bool:
        """The compiled gate's call at a sample (it keeps ``pre_step``'s bookkeeping in C++).
        An exception must not cross Exudyn's C++: it is kept, the solve stopped, and it is
        raised after the solve (Ctrl-C included)."""
        try:
            return self.take_sample(t_k, t0)
        except BaseException as exc:  # noqa: BLE001 - re-raised by Simulation._solve
            self.error = exc
            return False

    def install(self, mbs) -> None:
        """Make this sampler Exudyn's preStep: the Python function, or the compiled gate that
        keeps the step bookkeeping in C++ and calls the controllers only at their samples."""
        if self.native is None:
            mbs.SetPreStepUserFunction(self.pre_step)
            return
        ext = self.native.ext
        ext.configure_sensors(*self._sensor_config)
        if self._control is not None:
            ext.configure_control(*self._control)
        ext.configure_gate(self.t_s, self.tol, self.on_sample, self.progress)
        mbs.SetPreStepUserFunction(ext.gate_pre_step)

    def _gate(self) -> Mapping[str, Any]:
        if self.native is None or self._frozen is not None:
            return self._frozen or self._state
        return self.native.ext.gate_state()

    def freeze(self) -> None:
        """Keep the compiled gate's counts and give the Python PT2 motors the compiled PT2s'
        final state (before the extension is released)."""
        self._frozen = dict(self._gate())
        if self.native is not None and self._control is not None:
            records, loads, states = self.native.ext.control_results()
            self.records[:] = records  # arrays of rows, as columns.py reads the lists
            self.load_records.extend(loads.tolist())
            restore(self._controllers, states)
        if self.native is not None:
            for motor, (t0, m_set, c_cos, c_sin) in zip(
                self._motors, self.native.ext.motor_states(), strict=True
            ):
                motor.t0, motor.m_set, motor.c_cos, motor.c_sin = t0, m_set, c_cos, c_sin

    @property
    def reductions(self) -> int:
        """Steps Exudyn retried with a smaller step after a Newton failure."""
        return self._gate()["reductions"]

    @property
    def t0(self) -> float:
        """Start of the last step tried [s]."""
        return self._gate()["t0"]

    @property
    def runaway(self) -> tuple | None:
        return self._state["runaway"]
