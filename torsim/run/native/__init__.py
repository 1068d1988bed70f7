"""The optional compiled coupling: contact forces, resistance, PT2 torques, their analytic
Jacobian and the preStep gate in C++ (``_coupling.cpp``), called by Exudyn's Newton loop without
Python; and the controller sample's per-wheelset work (sensors, PT2 set values, load factors),
one extension call each per sample for all wheelsets.

Why it is fast (docs/performance.md): at the converged step Exudyn calls the coupling's force
function ~3.1 times a step and renews its Jacobian in 10–26 % of the steps, and a call into
Python costs ~1.7 µs before any physics. Exudyn's user-function slots are pybind11
``std::function`` arguments, and pybind11 2.x (>= 2.10, < 3) hands a *stateless* pybind11-bound
function of exactly the slot's C++ signature to the solver as the raw function pointer — no
Python in between: the force slot's ``std::vector<double>(const MainSystem&, double, int,
std::vector<double>, std::vector<double>)`` and the Jacobian slot's ``py::object(const
MainSystem&, double, int, std::vector<double>, std::vector<double>, double, double)`` (a numpy
array filled in C++). pybind11 3 no longer does (the solve then fails with "incompatible
function arguments"), hence the build requirement ``pybind11>=2.10,<3``.

Whether it is used: :func:`status` checks once per process, cheaply, before the first run —
the extension imports, its slot functions called from Python refuse (TypeError: so Exudyn
cannot be calling them through Python), and a tiny Exudyn system solved with the compiled force
and Jacobian gives the solution the same system gives with Python functions (a Jacobian every
step; both compiled functions must have been called). If any of that fails — the extension was
not built (no compiler at install time), cannot be loaded, or the installed Exudyn/pybind11 no
longer pass the functions through — torsim runs its Python coupling and says so once (a
warning).
``TORSIM_COUPLING=python`` in the environment chooses the Python coupling without a word (the
benchmarks compare both this way). A contact law of one's own always runs the Python coupling
(:func:`torsim.run.native.coupling.law_spec` knows only the built-ins).
"""

from __future__ import annotations

import math
import os
import threading
import warnings

ENV = "TORSIM_COUPLING"  # "python": always the Python coupling; anything else: compiled if it can

# what torsim calls in the extension beyond configure/release (a build from older sources lacks
# some: then the Python coupling runs, and the warning says to reinstall)
REQUIRED = (
    "coupling_forces",
    "coupling_jacobian",
    "gate_pre_step",
    "probe_jacobian",
    "measure",
    "set_values",
    "set_wheelset_loads",
    "control_sample",
)

_status: tuple[bool, str] | None = None
_said = False


def _probe(module) -> str | None:
    """None if Exudyn calls ``module.probe_force`` and ``module.probe_jacobian`` directly,
    else why not."""
    import exudyn as exu
    import exudyn.itemInterface as eii
    import numpy as np

    for call in (
        lambda: module.probe_force(None, 0.0, 0, [0.0], [0.0]),
        lambda: module.probe_jacobian(None, 0.0, 0, [0.0], [0.0], 1.0, 1.0),
    ):
        try:
            call()
        except TypeError:
            pass
        else:  # pragma: no cover - a build that registered MainSystem would be called via Python
            return "its slot function is callable from Python (it would not bypass Python)"

    def solve(force, jacobian) -> float:
        ex = exu.SystemContainer()
        mbs = ex.AddSystem()
        node = mbs.AddNode(eii.Node1D(referenceCoordinates=[0.0], initialCoordinates=[1.0]))
        mbs.AddObject(
            eii.ObjectGenericODE2(
                nodeNumbers=[node],
                massMatrix=np.eye(1),
                forceUserFunction=force,
                jacobianUserFunction=jacobian,
            )
        )
        mbs.Assemble()
        s = exu.SimulationSettings()
        s.timeIntegration.endTime, s.timeIntegration.numberOfSteps = 0.02, 20
        s.timeIntegration.verboseMode = 0
        s.timeIntegration.newton.modifiedNewtonJacUpdatePerStep = True  # a Jacobian each step
        s.solution.file.write = False
        exu.SolveDynamic(mbs, s, solverType=exu.DynamicSolverType.GeneralizedAlpha)
        return float(mbs.systemData.GetODE2Coordinates()[0])

    printing = exu.config.printToConsole
    exu.config.printToConsole = False
    try:
        calls, jacobians = module.probe_count(), module.probe_jacobian_count()
        compiled = solve(module.probe_force, module.probe_jacobian)
    except Exception as exc:  # noqa: BLE001 - e.g. "incompatible function arguments"
        return f"Exudyn did not accept the compiled function ({str(exc).strip()[:120]})"
    finally:
        exu.config.printToConsole = printing
    python = solve(
        lambda mbs, t, item, q, q_t: [-1000.0 * q[0] - 10.0 * q_t[0]],
        lambda mbs, t, item, q, q_t, f_q, f_qt: [[1000.0 * f_q + 10.0 * f_qt]],
    )
    used = module.probe_count() > calls and module.probe_jacobian_count() > jacobians
    if not used or compiled != python:
        return "Exudyn's solve with the compiled functions did not use them"
    return None


def status() -> tuple[bool, str]:
    """(True, "compiled") if the compiled coupling can serve runs in this process, else
    (False, why not). Checked once per process; the first negative answer is said once."""
    global _status
    if _status is None:
        try:
            from torsim.run.native import _coupling
        except ImportError as exc:
            why = "not built" if "cannot import name" in str(exc) else f"not loadable: {exc}"
            _status = (False, f"its compiled coupling is {why}")
        else:
            missing = [name for name in REQUIRED if not hasattr(_coupling, name)]
            reason: str | None = None
            if missing:  # an extension built from older sources (an editable install, pulled)
                reason = f"its compiled coupling is out of date (no {missing[0]})"
            else:
                reason = _probe(_coupling)
            _status = (True, "compiled") if reason is None else (False, reason)
    return _status


def use_compiled(laws_compilable: bool) -> bool:
    """Whether a run whose laws are (not) all built-ins runs the compiled coupling; says once
    per process why not, where the compiled coupling is wanted but unavailable."""
    global _said
    if os.environ.get(ENV, "").lower() == "python" or not laws_compilable:
        return False
    ok, reason = status()
    if not ok and not _said:
        _said = True
        # one line, without a source line beneath it (the place in torsim says nothing)
        warnings.warn_explicit(
            f"torsim runs its Python coupling: {reason} (same results, ~2x the run time; "
            "reinstall torsim with a C++ compiler to build it)",
            RuntimeWarning,
            "torsim",
            0,
        )
    return ok


def module():
    """The extension module (only after :func:`status` said it is usable)."""
    from torsim.run.native import _coupling

    return _coupling


NO_HOLD = math.inf  # the extension's "no held speed" (any non-finite value)


_slot = threading.Lock()  # the extension holds one run's configuration: one compiled run at a time


def claim() -> bool:
    """Take the extension for one run (False if another run of this process holds it: a
    thread of a threaded Dask worker; that run takes the Python coupling)."""
    return _slot.acquire(blocking=False)


def release() -> None:
    """Give the extension back after the run (its configuration and callbacks dropped)."""
    if _slot.locked():
        module().release()
        _slot.release()
