"""A drive and slip control in the loop as a co-simulation FMU (``control.kind = "fmu"``).

The article co-simulates its multibody model with a drive and slip control in a separate
environment, because "drive and slip controls usually are the secret know-how of
manufacturers". The industry's way to exchange such a control without its source is the
Functional Mock-up Interface (FMI 2.0 / 3.0, https://fmi-standard.org): a control exported as a
co-simulation FMU (a zip of a ``modelDescription.xml`` and a compiled shared library). This
controller runs one, through fmpy (https://github.com/CATIA-Systems/FMPy), behind the same
protocol as every controller (base.py): the same sampler, step halving and run-away handling.

Contract (docs/fmu.md is the manufacturer's version of it):

* At every sample t_k = k·T_c (T_c = ``communication_step``, default ``control.sample_time``)
  torsim sets the mapped inputs to the measurements at t_k, calls ``doStep(t_k, T_c)`` and reads
  the output as the torque set value, held over [t_k, t_k + T_c) (zero-order hold) — what a
  native controller's ``step(m)`` returns at t_k.
* ``start(m, torque)`` (the run's start, or a restart by a stage around it, e.g. the vibration
  protection after its release) sets the FMU's parameter start values, enters initialization
  mode at t = m.time, sets the inputs (``initial_torque`` = ``torque``) and leaves it; a restart
  first resets the FMU (``fmi2Reset`` / ``fmi3Reset``).
* ``side = "motor"``: rotor speed, motor torque, torque limit, initial torque and the set value
  are those of the motor shaft — reflected by the gear ratio i of ``drivetrain.gear_ratio``
  (speed × i, torque ÷ i; the set value read × i to the wheel side; an ideal, loss-free gear as
  everywhere in torsim). Wheel speeds, axle torque and vehicle speed are never reflected.
* The FMU is checked when the controller is built, before anything runs: a missing file, a file
  that is no FMU, an FMU without co-simulation or without a binary for this platform, a mapped
  name it does not have, a variable of the wrong causality or type, and a start value of the
  wrong type are each a TorsimInputError naming the file and the variable (the CLI: one line,
  exit code 2). An FMI call that fails during the run is a SimulationFailed carrying the FMU's
  own log messages (the run fails; a campaign stores it as the case's failure and goes on).
* One FMU instance per controller instance; the FMU file is read, checked and unpacked once
  per process (control/fmu_file.py).
"""

from __future__ import annotations

import ctypes
import math
import weakref
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator

from torsim.control.base import ControllerParams, Measurement
from torsim.control.fmu_file import (
    INTEGER_TYPES,
    KEY,
    REAL_TYPES,
    read_fmu,
    real_variable,
    start_value,
)
from torsim.errors import SimulationFailed, TorsimInputError
from torsim.files import path_base

KIND = "fmu"

# torsim's quantities an FMU input may be mapped to: unit and whether ``side`` reflects it
QUANTITIES: dict[str, tuple[str, bool, str]] = {
    "time": ("s", False, "time of the sample t_k"),
    "rotor_speed": ("rad/s", True, "angular speed of the motor's rotor"),
    "motor_torque": ("Nm", True, "actual motor air-gap torque (PT2 output)"),
    "wheel_speed_right": ("rad/s", False, "angular speed of the right wheel"),
    "wheel_speed_left": ("rad/s", False, "angular speed of the left wheel"),
    "axle_torque": ("Nm", False, "torque in the wheelset axle (drivetrain.axle)"),
    "vehicle_speed": ("m/s", False, "speed of the vehicle over the rail"),
    "torque_limit": ("Nm", True, "driver's traction set value per drive, as a torque"),
    "initial_torque": ("Nm", True, "torque set value the drive delivers at (re)start"),
}


class FmuParams(ControllerParams):
    """``[control.params.fmu]``: the FMU file and how torsim connects to it (units given)."""

    file: str = Field(
        description="the FMU file (.fmu): an absolute path, or relative to the file that gives "
        "it (the vehicle or campaign file; the working directory for --set)",
    )
    inputs: dict[str, str] = Field(
        default_factory=dict,
        description="FMU input variable → torsim quantity (docs/fmu.md); every input of the "
        "FMU must be mapped",
    )
    output: str = Field("torque_set", description="FMU output read as the torque set value [Nm]")
    side: Literal["wheel", "motor"] = Field(
        "wheel",
        description="side of rotor speed, motor torque, torque limit and set value: 'wheel' "
        "(torsim's, reflected) or 'motor' (the motor shaft, × or ÷ the gear ratio)",
    )
    start_values: dict[str, float | int | bool | str] = Field(
        default_factory=dict, description="FMU parameter → start value, set before initialization"
    )
    record: list[str] = Field(
        default_factory=list,
        description="FMU outputs or locals (real) recorded every sample as result columns, e.g. "
        "'switches' (the summary's controller switches)",
    )
    communication_step: float | None = Field(
        None, gt=0, le=1, description="doStep communication step [s]; none = control.sample_time"
    )

    @field_validator("inputs")
    @classmethod
    def _quantities(cls, value: dict[str, str]) -> dict[str, str]:
        for name, quantity in value.items():
            if quantity not in QUANTITIES:
                raise ValueError(
                    f"FMU input '{name}' is mapped to '{quantity}', which torsim does not "
                    f"measure; expected one of {list(QUANTITIES)}"
                )
        return value

    @field_validator("file")
    @classmethod
    def _absolute(cls, value: str) -> str:
        """Relative to the file being read (base.path_base), stored absolute: a stored case or
        a campaign worker finds the same file."""
        if not value.strip():
            raise ValueError("give the FMU file")
        path = Path(value).expanduser()
        if not path.is_absolute():
            path = (path_base() / path).resolve()
        return str(path)


class FmuController:
    """A co-simulation FMU as a drive controller (see module docstring)."""

    def __init__(
        self,
        params: FmuParams,
        sample_time: float,
        gear_ratio: float,
        torque_limit: float,
        instance_name: str = "torsim",
    ):
        fmu = self.fmu = read_fmu(params.file)
        self.p = params
        self.sample_time = params.communication_step or sample_time
        fmu_inputs = {name for name, v in fmu.variables.items() if v.causality == "input"}
        unmapped = sorted(fmu_inputs - set(params.inputs))
        if unmapped:
            raise TorsimInputError(
                f"{fmu.path.name}: input(s) {unmapped} are not mapped to a torsim quantity; map "
                f"each to one of {list(QUANTITIES)}",
                key=f"{KEY}.inputs",
            )
        inputs = [
            real_variable(fmu, name, f"{KEY}.inputs.{name}", ("input",), f"mapped to '{q}'")
            for name, q in params.inputs.items()
        ]
        out = real_variable(fmu, params.output, f"{KEY}.output", ("output",), "the set value")
        recorded = [
            real_variable(fmu, name, f"{KEY}.record", ("output", "local"), "recorded")
            for name in params.record
        ]
        self.starts = {name: start_value(fmu, name, v) for name, v in params.start_values.items()}
        self.state_names = tuple(params.record)
        motor = params.side == "motor"
        self.speed_factor = gear_ratio if motor else 1.0  # wheel side → the FMU's side
        self.torque_factor = 1.0 / gear_ratio if motor else 1.0
        self.limit = torque_limit  # [Nm, wheel side]; a protection stage may lower it
        self.initial = 0.0  # the set value at the last (re)start [Nm, wheel side]
        self.getters = [self._getter(q) for q in params.inputs.values()]
        n_in, n_out = len(inputs), 1 + len(recorded)
        self.in_refs = (ctypes.c_uint32 * n_in)(*(v.valueReference for v in inputs))
        self.in_values = (ctypes.c_double * n_in)()
        self.out_refs = (ctypes.c_uint32 * n_out)(*(v.valueReference for v in (out, *recorded)))
        self.out_values = (ctypes.c_double * n_out)()
        self.n_in, self.n_out = n_in, n_out
        self.messages: list[str] = []  # the FMU's log messages of the current call
        self.started = False
        self._instantiate(instance_name)

    # ---------------------------------------------------------------- instance

    def _instantiate(self, name: str) -> None:
        fmu, md = self.fmu, self.fmu.description
        common = dict(
            guid=md.guid,
            unzipDirectory=fmu.unpacked(),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        messages = self.messages

        def remember(status: int, message: bytes | str) -> None:
            text = message.decode("utf-8", "replace") if isinstance(message, bytes) else message
            if status > 0:  # warnings and worse; OK-level chatter is dropped
                messages.append(" ".join(text.split()))

        try:
            if fmu.fmi3:
                from fmpy.fmi3 import FMU3Slave

                self.slave = FMU3Slave(**common)
                self.slave.instantiate(
                    logMessage=lambda env, status, category, message: remember(status, message)
                )
                self._set_reals = self.slave.fmi3SetFloat64
                self._get_reals = self.slave.fmi3GetFloat64
                self._do_step = self._do_step3
                # doStep's four output arguments, made once (not at every sample)
                self._terminate = ctypes.c_bool()
                self._step3_outputs = (
                    ctypes.byref(ctypes.c_bool()),
                    ctypes.byref(self._terminate),
                    ctypes.byref(ctypes.c_bool()),
                    ctypes.byref(ctypes.c_double()),
                )
            else:
                from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
                from fmpy.fmi2 import defaultCallbacks as default

                self.slave = FMU2Slave(**common)
                callbacks = fmi2CallbackFunctions()
                callbacks.logger = fmi2CallbackLoggerTYPE(
                    lambda env, instance, status, category, message: remember(status, message)
                )
                callbacks.allocateMemory = default.allocateMemory
                callbacks.freeMemory = default.freeMemory
                try:  # fmpy's C proxy formats the FMU's printf-style message
                    from fmpy.logging import addLoggerProxy

                    addLoggerProxy(ctypes.byref(callbacks))
                except Exception:  # pragma: no cover - then the raw format string is kept
                    pass
                self.slave.instantiate(callbacks=callbacks)
                self._set_reals = self.slave.fmi2SetReal
                self._get_reals = self.slave.fmi2GetReal
                self._do_step = self._do_step2
        except TorsimInputError:
            raise
        except Exception as exc:
            raise TorsimInputError(
                f"{fmu.path.name} cannot be instantiated: {self._reason(exc)}", key=f"{KEY}.file"
            ) from None
        weakref.finalize(self, _free, self.slave)
        # the arguments of every sample's set and get call (FMI 3.0 also takes the number of
        # values), bound once: the instance and the buffers stay the same through a reset
        component, n_in, n_out = self.slave.component, self.n_in, self.n_out
        self._set_args: tuple = (component, self.in_refs, n_in, self.in_values)
        self._get_args: tuple = (component, self.out_refs, n_out, self.out_values)
        if fmu.fmi3:
            self._set_args += (n_in,)
            self._get_args += (n_out,)
        self._set_starts(error=TorsimInputError)

    def _set_starts(self, error: type[Exception]) -> None:
        """Set the parameters' start values (before initialization)."""
        for name, (kind, value) in self.starts.items():
            ref = [self.fmu.variables[name].valueReference]
            setter = _setter(self.slave, kind, self.fmu.fmi3)
            try:
                setter(ref, [value])
            except Exception as exc:
                message = f"{self.fmu.path.name} refused the start value {value!r}: "
                message += self._reason(exc)
                if error is TorsimInputError:
                    raise TorsimInputError(message, key=f"{KEY}.start_values.{name}") from None
                raise SimulationFailed(message) from None

    def _reason(self, exc: Exception) -> str:
        """What went wrong: the FMU's log messages of the call, else the exception's text."""
        told = "; ".join(self.messages) or " ".join(str(exc).split())
        self.messages.clear()
        return told

    # ---------------------------------------------------------------- the controller protocol

    def _getter(self, quantity: str):
        s, f = self.speed_factor, self.torque_factor
        if quantity == "time":
            return lambda m: m.time
        if quantity == "rotor_speed":
            return lambda m: m.rotor_speed * s
        if quantity == "motor_torque":
            return lambda m: m.motor_torque * f
        if quantity.startswith("wheel_speed_"):
            wheel = quantity.removeprefix("wheel_speed_")

            def wheel_speed(m: Measurement) -> float:
                return m.wheel_speeds[m.wheel_names.index(wheel)]

            return wheel_speed
        if quantity == "axle_torque":
            return lambda m: m.axle_torque
        if quantity == "vehicle_speed":
            return lambda m: m.vehicle_speed
        if quantity == "torque_limit":
            return lambda m: self.limit * f
        return lambda m: self.initial * f  # initial_torque

    def _set_inputs(self, m: Measurement) -> None:
        values = self.in_values
        for j, get in enumerate(self.getters):
            values[j] = get(m)

    def start(self, m: Measurement, torque: float) -> None:
        """(Re)initialise the FMU at t = m.time with the set value ``torque`` [Nm, wheel side]."""
        slave, self.initial = self.slave, torque
        try:
            if self.started:  # a restart: back to the instantiated state
                slave.reset()
                self._set_starts(error=SimulationFailed)
            if self.fmu.fmi3:
                slave.enterInitializationMode(startTime=m.time)
            else:
                slave.setupExperiment(startTime=m.time)
                slave.enterInitializationMode()
            self._set_inputs(m)
            self._set_reals(*self._set_args)
            slave.exitInitializationMode()  # FMI 3.0 without event mode: now in step mode
        except SimulationFailed:
            raise
        except Exception as exc:
            raise SimulationFailed(
                f"FMU {self.fmu.path.name} failed to initialise at t = {m.time:.4f} s: "
                f"{self._reason(exc)}"
            ) from None
        self.started = True

    def _do_step2(self, t: float) -> None:
        self.slave.fmi2DoStep(self.slave.component, t, self.sample_time, 1)

    def _do_step3(self, t: float) -> None:
        self.slave.fmi3DoStep(self.slave.component, t, self.sample_time, True, *self._step3_outputs)
        if self._terminate.value:
            raise RuntimeError("the FMU asked to terminate the simulation")

    def step(self, m: Measurement) -> float:
        self._set_inputs(m)
        try:
            self._set_reals(*self._set_args)
            self._do_step(m.time)
            self._get_reals(*self._get_args)
        except Exception as exc:
            raise SimulationFailed(
                f"FMU {self.fmu.path.name} failed at t = {m.time:.4f} s: {self._reason(exc)}"
            ) from None
        torque = self.out_values[0] / self.torque_factor  # to the wheel side
        if not math.isfinite(torque):
            raise SimulationFailed(
                f"FMU {self.fmu.path.name} gave a non-finite set value at t = {m.time:.4f} s"
            )
        return torque

    def state(self) -> tuple[float, ...]:
        return tuple(self.out_values[1:])

    def describe(self) -> dict:
        """Which control produced a result: the FMU's file, identity and content hash."""
        md = self.fmu.description
        return {
            "kind": KIND,
            "fmu_file": self.fmu.path.name,
            "fmu_path": str(self.fmu.path),
            "fmu_sha256": self.fmu.sha256,
            "fmi_version": md.fmiVersion,
            "guid": md.guid,  # FMI 3.0: the instantiationToken
            "model_name": md.modelName,
            "generation_tool": md.generationTool,
            "side": self.p.side,
            "communication_step_s": self.sample_time,
        }


def _setter(slave, kind: str, fmi3: bool):
    """fmpy's setter of the FMI type ``kind``."""
    if not fmi3:
        if kind in REAL_TYPES:
            return slave.setReal
        if kind in INTEGER_TYPES:
            return slave.setInteger
        return slave.setBoolean if kind == "Boolean" else slave.setString
    if kind == "Enumeration":
        return slave.setInt64
    return getattr(slave, f"set{kind}")


def _free(slave) -> None:
    """Terminate and free an FMU instance (when its controller is collected, or at exit)."""
    try:
        slave.terminate()
    except Exception:
        pass  # an instance in an error state may refuse; freeing it is what matters
    try:
        slave.freeInstance()
    except Exception:
        pass


def fmu_factory(vehicle, scenario, params: FmuParams) -> FmuController:
    """The FMU controller of this vehicle: one instance per call."""
    torque_limit = scenario.traction_force / vehicle.train.driven_axles * vehicle.wheel.radius
    return FmuController(
        params, vehicle.control.sample_time, vehicle.drivetrain.gear_ratio, torque_limit
    )
