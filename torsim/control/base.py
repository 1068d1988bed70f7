"""The one small protocol every controller follows, and the registry that picks one by name.

A controller is sampled every ``sample_time`` seconds inside Exudyn's preStep user function
(the article's co-simulation, in one process). It sees a :class:`Measurement` and returns the
motor torque set value M_set [Nm, wheel side]. Between samples M_set is held (zero-order hold).
To plug in your own, pass any object with ``sample_time``, ``start`` and ``step`` to
``Simulation(..., controller=obj)`` or register a factory under a name for ``control.kind``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from torsim.errors import TorsimInputError


@dataclass
class Measurement:
    """What the drive control can measure at a sample instant (wheel-side units)."""

    time: float  # [s]
    rotor_speed: float  # rotor angular speed reflected to the wheel side [rad/s]
    motor_torque: float  # actual motor torque (PT2 output), wheel side [Nm]


@runtime_checkable
class Controller(Protocol):
    """Sets the motor torque from measurements, sampled at ``sample_time``."""

    sample_time: float  # [s]
    state_names: tuple[str, ...]  # names of the values ``state()`` returns, for the Result

    def start(self, m: Measurement, torque: float) -> None:
        """Initialise at the first sample; ``torque`` is the initial set value [Nm]."""

    def step(self, m: Measurement) -> float:
        """One sample: return the new torque set value M_set [Nm, wheel side]."""

    def state(self) -> tuple[float, ...]:
        """Internal state after the last step (same order as ``state_names``)."""


_REGISTRY: dict[str, Callable] = {}


def register_controller(kind: str, factory: Callable) -> None:
    """Make ``control.kind = kind`` build ``factory(vehicle, scenario)``."""
    _REGISTRY[kind] = factory


def make_controller(vehicle, scenario) -> Controller:
    """The controller named by ``vehicle.control.kind``."""
    import torsim.control.slip  # noqa: F401  (registers the built-in controllers)

    kind = vehicle.control.kind
    if kind not in _REGISTRY:
        raise TorsimInputError(
            f"unknown controller '{kind}'; expected one of {sorted(_REGISTRY)}",
            key="control.kind",
        )
    return _REGISTRY[kind](vehicle, scenario)
