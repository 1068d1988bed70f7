"""The compiled controller sample: the built-in controllers and the axle-load balance of a run
as the arguments of ``_coupling.configure_control``, and their final state back into the
Python objects after the solve.

What is compiled (``_coupling.cpp``, ``control_sample``): for a run whose every controller
group has a built-in controller of exactly one of the classes below, the whole controller
sample — the rotor speeds (taken back to t_k over a lag), the run-away check, the axle-load
balance and the contacts' load factors, each group's step on its fastest rotor
(``group_measurement``), the PT2s' new set values and the records — in one call, without
Python. Why: at 1000 samples a second the sample's Python cost 13 % of a programme ride's CPU,
the load balance 43 % of that (docs/performance.md). Every other controller — a user's, a
subclass, the FMU, the vibration protection — keeps the Python sample (sampler.py), whose
results the compiled one reproduces bit for bit (tests/test_native_control.py).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from torsim.control.slip import ConstantTorque, SchwartzSlipControl, SpeedHold
from torsim.model.axle_loads import AxleLoads
from torsim.model.resistance import V_EPS

SCHWARTZ, SPEED_HOLD, CONSTANT_TORQUE = 0, 1, 2  # the extension's ControllerKind
ENV = "TORSIM_CONTROL"  # "python": the Python sample always (the benchmarks compare both)


def wanted() -> bool:
    """False where ``TORSIM_CONTROL=python`` asks for the Python controller sample."""
    return os.environ.get(ENV, "").lower() != "python"


def controller_spec(controller) -> tuple[int, list[float]] | None:
    """(kind, numbers) of a built-in controller object after its ``start`` (parameters and
    state, in the order ``configure_control`` reads them), None for any other — also for a
    built-in whose ``step`` or ``state`` was replaced on the object."""
    if any(name in getattr(controller, "__dict__", {}) for name in ("step", "state")):
        return None
    kind = type(controller)
    if kind is SchwartzSlipControl:
        c = controller
        return SCHWARTZ, [
            *(c.r, c.k_p, c.delta_a, c.delta_m, c.limit, c.sample_time),
            *(c.alpha, c.beta, c.accel_limit, float(c.branch), c.speed_set, c.accel),
            *(c.accel_stored, c.peak, c.prev_speed, c.smooth),
        ]
    if kind is SpeedHold:
        return SPEED_HOLD, [controller.k_p, controller.torque0, controller.speed_set]
    if kind is ConstantTorque:
        return CONSTANT_TORQUE, [controller.torque]
    return None


def control_specs(controllers: Sequence, groups: Sequence[Sequence[int]]) -> list[tuple] | None:
    """Per group (kind, its motors, numbers), None unless every group's controller is a
    built-in."""
    if not wanted():
        return None
    specs = [controller_spec(c) for c in controllers]
    if any(s is None for s in specs):
        return None
    return [(s[0], list(m), s[1]) for s, m in zip(specs, groups, strict=True) if s is not None]


def load_spec(transfer: AxleLoads | None, q0: float) -> tuple | None:
    """``AxleLoads.sample_loads``' constants for the extension (None: no load transfer);
    ``q0`` the laws' static load [N]."""
    if transfer is None:
        return None
    f_roll, c_air, f_grade = transfer.per_axle
    return (
        transfer.matrix.ravel().tolist(),
        list(transfer._static),
        list(transfer._drawbar_gain),
        list(transfer._accel_gain),
        [f_roll, c_air, f_grade, V_EPS, float(transfer.axles)]
        + [transfer._mass, transfer._share, q0],
    )


def restore(controllers: Sequence, states: Sequence[tuple]) -> None:
    """Each built-in controller's state at the end of the solve, as its own steps left it."""
    for c, (branch, speed_set, accel, stored, peak, prev, smooth, switches) in zip(
        controllers, states, strict=True
    ):
        if type(c) is SchwartzSlipControl:
            c.branch, c.speed_set, c.accel, c.accel_stored = int(branch), speed_set, accel, stored
            c.peak, c.prev_speed, c.smooth, c.switches = peak, prev, smooth, int(switches)
