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

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from pydantic import BaseModel, ValidationError
from pydantic_core import PydanticCustomError

from torsim.errors import TorsimInputError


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
    wheel_names: tuple[str, ...] = ("right", "left")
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


_REGISTRY: dict[str, _Entry] = {}
# the folder a relative file name in a controller's block is read from (an FMU file): the folder
# of the vehicle or campaign file being read; None = the working directory (--set, the API)
_PATH_BASE: ContextVar[Path | None] = ContextVar("torsim_path_base", default=None)


@contextmanager
def files_relative_to(folder: Path | str) -> Iterator[None]:
    """Within the block, relative file names in controller parameter blocks are read from
    ``folder`` (the folder of the TOML file that gives them)."""
    token = _PATH_BASE.set(Path(folder).resolve())
    try:
        yield
    finally:
        _PATH_BASE.reset(token)


def path_base() -> Path:
    """The folder relative file names are read from now (see :func:`files_relative_to`)."""
    return _PATH_BASE.get() or Path.cwd()


_BUILTIN: set[str] = set()  # filled by torsim/control/__init__.py after its registrations
_FROM_PLUGIN: set[str] = set()  # kinds loaded from entry points
PARAMS_ERROR = "controller_params"  # pydantic error type of a bad [control.params.<kind>] block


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
    _REGISTRY[kind] = _Entry(factory, params)


def open_block(kind: str) -> bool:
    """Whether the block ``[control.params.<kind>]`` has required keys (the FMU's file): such a
    block is not filled with defaults, so ``--set`` and a campaign may build it key by key
    (model/parameters.py ``set_dotted``); other blocks' keys exist and are overridden."""
    entry = _REGISTRY.get(kind)
    if entry is None or entry.params is None:
        return False
    return any(f.is_required() for f in entry.params.model_fields.values())


def _entry(obj: Any) -> _Entry:
    """A registry entry from what a controller entry point names: a factory or a tuple
    (factory, parameter model)."""
    if isinstance(obj, tuple):
        return _Entry(*obj)
    return _Entry(obj, None)


def _lookup(kind: str) -> _Entry | None:
    """The entry registered as ``kind``, else the one an installed package's entry point
    declares (loaded now, once), else None."""
    if kind not in _REGISTRY:
        from torsim import plugins

        obj = plugins.load(plugins.CONTROLLERS, kind)
        if obj is not None:
            _REGISTRY[kind] = _entry(obj)
            _FROM_PLUGIN.add(kind)
    return _REGISTRY.get(kind)


def registered_in_script(kind: str) -> bool:
    """Whether ``kind`` was registered by a call in this process — neither built in nor from
    an entry point — which other processes do not know."""
    return kind in _REGISTRY and kind not in _BUILTIN and kind not in _FROM_PLUGIN


def controller_kinds() -> list[str]:
    """The known controller names: registered, and declared by installed plug-ins."""
    from torsim import plugins

    return sorted(set(_REGISTRY) | set(plugins.names(plugins.CONTROLLERS)))


def controller_params(blocks: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Every registered kind's parameter block, validated, and with its defaults filled in
    where it is not given and has defaults for every key (``control.params``). A bad block
    raises a pydantic error naming ``<kind>.<key>``."""
    for kind in blocks:  # a plug-in's block names it: load it to validate the block
        _lookup(kind)
    unknown = sorted(k for k in blocks if k not in _REGISTRY or _REGISTRY[k].params is None)
    if unknown:
        owners = sorted(k for k, e in _REGISTRY.items() if e.params is not None)
        raise PydanticCustomError(
            PARAMS_ERROR, f"no controller owns the block(s) {unknown}; expected one of {owners}"
        )
    out = {}
    for kind, entry in sorted(_REGISTRY.items()):
        if entry.params is None:
            continue
        if kind not in blocks:  # filled with its defaults, if it has them all
            # not a plug-in's: whether it has been loaded in this process (a run looked it up)
            # must not change a vehicle's tree and so its parameter hash; its defaults apply
            # when the controller is built
            if kind in _FROM_PLUGIN:
                continue
            try:
                out[kind] = entry.params().model_dump(mode="json")
            except ValidationError:
                pass  # a block with required keys: checked when the controller is built
            continue
        try:
            out[kind] = entry.params.model_validate(blocks[kind]).model_dump(mode="json")
        except ValidationError as exc:
            from torsim.config.parameters import describe_validation_error

            detail = describe_validation_error(exc).replace("; ", f"; {kind}.")
            raise PydanticCustomError(PARAMS_ERROR, f"{kind}.{detail}") from None
    return out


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
        from torsim.config.parameters import describe_validation_error

        raise TorsimInputError(
            describe_validation_error(exc), key=f"control.params.{kind}"
        ) from None
    return entry.factory(vehicle, scenario, params)


def make_controller(vehicle, scenario) -> Controller:
    """The controller named by ``vehicle.control.kind``."""
    return build_controller(vehicle.control.kind, vehicle, scenario)
