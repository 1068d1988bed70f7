"""The one small protocol every controller follows, and the registry that picks one by name.

A controller is sampled every ``sample_time`` seconds inside Exudyn's preStep user function
(the article's co-simulation, in one process). It sees a :class:`Measurement` and returns the
motor torque set value M_set [Nm, wheel side]. Between samples M_set is held (zero-order hold).

To plug in your own: pass any object with ``sample_time``, ``state_names``, ``start``, ``step``
and ``state`` to ``Simulation(..., controller=obj)``, or register a factory under a name for
``control.kind`` (in this process only), or declare it as an entry point of the group
``torsim.controllers`` in an installed package, which every process finds
(:mod:`torsim.plugins`)::

    class MyParams(pydantic.BaseModel):          # the controller's own parameters
        gain: float = pydantic.Field(1.0, gt=0)

    register_controller("mine", lambda vehicle, scenario, params: Mine(params.gain), MyParams)

A kind registered with a parameter model owns the block ``[control.params.<kind>]`` of the
vehicle file: the block is validated by that model when the vehicle is loaded (unknown keys and
out-of-range values are errors naming ``control.params.<kind>.<key>``), its defaults are filled
in (so ``--set control.params.<kind>.<key>=...`` always finds the key), and the factory receives
the validated model as its third argument. Kinds without a model get ``(vehicle, scenario)``.
The built-ins are registered explicitly in ``torsim/control/__init__.py``.

A controller may expose ``limit`` [Nm], the largest set value it gives (Schwartz: the driver's
traction set value, with its anti-windup); a stage around it (control/protection.py) lowers that
limit while it cuts the torque, so that the controller keeps working beneath the cut.

A controller may also have ``describe() -> dict``: its own account of itself (which control
produced a result: an FMU's file, GUID and SHA-256, control/fmu.py), written into the run's
metadata (``controller_details``) and its summary (``controller``), so a stored result names it.
A stage around a controller includes the inner one's description.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from pydantic import BaseModel, ConfigDict, ValidationError

from torsim.config.layout import WHEELS
from torsim.errors import TorsimInputError
from torsim.plugins.registry import CONTROLLER_REGISTRY


class ControllerParams(BaseModel):
    """The base of a built-in controller's ``[control.params.<kind>]`` model: unknown keys
    refused and finite numbers only, as in every input model (config/strict.py); unlike
    there, values are coerced to the field's type (a TOML array to a tuple)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


@dataclass(slots=True)
class Measurement:
    """What the drive control can measure at a sample instant (wheel-side units).

    The simulation fills one Measurement per run and updates it in place at every sample (no
    allocation per sample): a controller that keeps values must copy them, not the lists.
    """

    time: float  # [s]
    rotor_speed: float  # rotor angular speed reflected to the wheel side [rad/s]
    motor_torque: float  # actual motor torque (PT2 output), wheel side [Nm]
    wheel_speeds: list[float] = field(default_factory=list)  # [rad/s], order of wheel_names
    spring_torques: list[float] = field(default_factory=list)  # [Nm], order of spring_names
    axle_torque: float = 0.0  # torque in the wheelset axle (drivetrain.axle) [Nm]
    vehicle_speed: float = 0.0  # speed of the vehicle over the rail [m/s]
    wheel_names: tuple[str, ...] = WHEELS
    spring_names: tuple[str, ...] = ()


@runtime_checkable
class Controller(Protocol):
    """The protocol a controller follows: sets the motor torque from measurements.

    Attributes
    ----------
    sample_time : float
        Sample period [s], a whole multiple of the scenario's step size.
    state_names : tuple of str
        Names of the values :meth:`state` returns (columns of the Result).

    Notes
    -----
    :meth:`step` runs inside Exudyn's preStep at every sample; its set value M_set [Nm, wheel
    side] is held until the next sample (zero-order hold).
    """

    sample_time: float  # [s]
    state_names: tuple[str, ...]  # names of the values ``state()`` returns, for the Result

    def start(self, m: Measurement, torque: float) -> None:
        """Initialise at the first sample; ``torque`` is the initial set value [Nm]."""

    def step(self, m: Measurement) -> float:
        """One sample: return the new torque set value M_set [Nm, wheel side]."""

    def state(self) -> tuple[float, ...]:
        """Internal state after the last step (same order as ``state_names``)."""


@dataclass(frozen=True)
class _Entry:
    factory: Callable
    params: type[BaseModel] | None


def register_controller(
    kind: str, factory: Callable, params: type[BaseModel] | None = None
) -> None:
    """Make ``control.kind = kind`` build a controller by ``factory``.

    Parameters
    ----------
    kind : str
        The name a vehicle file's ``control.kind`` (or ``--set control.kind=...``) uses.
    factory : callable
        ``factory(vehicle, scenario)`` or, with ``params``, ``factory(vehicle, scenario,
        params)`` returning a :class:`Controller` (``sample_time`` [s], ``step`` returning
        the motor torque set value M_set [Nm, wheel side]).
    params : type of pydantic.BaseModel, optional
        The model of the block ``[control.params.<kind>]`` the controller owns: validated when
        the vehicle is loaded, its defaults filled in, passed to the factory.

    Notes
    -----
    A controller registered by this call exists in this process only: a campaign on more than
    one worker or on Dask refuses it. Provide it from an installed package as an entry point
    of the group ``torsim.controllers`` (the factory, or a tuple ``(factory, params)``) to
    have every process find it (:mod:`torsim.plugins`).
    """
    CONTROLLER_REGISTRY.register(kind, (factory, params))


def open_block(kind: str) -> bool:
    """Whether the block ``[control.params.<kind>]`` has required keys (the FMU's file): such a
    block is not filled with defaults, so ``--set`` and a campaign may build it key by key
    (config/parameters.py ``set_dotted``); other blocks' keys exist and are overridden."""
    entry = _lookup(kind)
    if entry is None or entry.params is None:
        return False
    return any(f.is_required() for f in entry.params.model_fields.values())


def _entry(obj: Any) -> _Entry:
    """A registry entry from what a controller is registered or declared as: a factory or a
    tuple (factory, parameter model)."""
    if isinstance(obj, tuple):
        return _Entry(*obj)
    return _Entry(obj, None)


def _lookup(kind: str) -> _Entry | None:
    """The entry registered as ``kind``, else the built-in or an installed package's entry
    point (imported now, once), else None."""
    obj = CONTROLLER_REGISTRY.lookup(kind)
    return None if obj is None else _entry(obj)


def registered_in_script(kind: str) -> bool:
    """Whether ``kind`` was registered by a call in this process — neither built in nor from
    an entry point — which other processes do not know."""
    return CONTROLLER_REGISTRY.in_script(kind)


def controller_kinds() -> list[str]:
    """The known controller names: registered, built in, declared by installed plug-ins."""
    return CONTROLLER_REGISTRY.names()


def build_controller(kind: str, vehicle, scenario) -> Controller:
    """The controller registered as ``kind`` for this vehicle and scenario (a wrapper builds
    the controller it wraps this way)."""
    entry = _lookup(kind)
    if entry is None:
        raise TorsimInputError(
            f"unknown controller '{kind}'; expected one of {controller_kinds()}",
            key="control.kind",
        )
    if entry.params is None:
        return entry.factory(vehicle, scenario)
    block = vehicle.control.params.get(kind, {})
    try:
        params = entry.params.model_validate(block)
    except ValidationError as exc:
        # at call time: config.parameters builds its defaults at import, which imports this
        from torsim.config.parameters import describe_validation_error

        raise TorsimInputError(
            describe_validation_error(exc), key=f"control.params.{kind}"
        ) from None
    return entry.factory(vehicle, scenario, params)


def make_controller(vehicle, scenario) -> Controller:
    """The controller named by ``vehicle.control.kind``."""
    return build_controller(vehicle.control.kind, vehicle, scenario)
