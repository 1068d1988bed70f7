"""Where the time of a run goes, and what bounds it (issue 18): run on demand.

    .venv/bin/python -m benchmarks.floor [--quick]

F1  Exudyn alone: the class 120's chain with the same sensors, no user function, 20 s at 1e-4 s;
F2  F1 plus a coupling object whose Python user function returns constants (the cost of a
    Python call from Exudyn's Newton loop) and a preStep that does nothing;
F3  the 20 s acceleration run (B1) with its counts: force evaluations and Jacobian renewals
    per step (modified Newton at Exudyn's default tolerance);
F4  the step the physics needs: the acceleration run at h = 1e-4, 2e-4 and 2.5e-4 s against
    the converged explicit compiled reference (benchmarks/reference_dopri.py) over the
    first 9.5 s — the largest deviation of the total contact force, at the first slip
    breakaway (2.9 m/s: the contact's time constant J V / (r² C) ≈ 0.1 ms there) — and the
    swing-up time dt_max of the article's adhesion drop at 20 km/h;
F5  N cases in one Exudyn system with one user function serving all of them (the "vectorised
    campaign" option): wall time per case and simulated second for N = 1, 4, 16.

Medians of 3; everything in the same process, so the ratios hold on a busy machine too.
"""

from __future__ import annotations

import argparse
import statistics
import time

import exudyn as exu
import exudyn.itemInterface as eii
import numpy as np

from torsim.analysis.events import torsional_events
from torsim.config.parameters import load_vehicle
from torsim.config.scenario import load_scenario
from torsim.model.contact.patch import PolachLaw, contact_patch, resolve_condition
from torsim.run.simulation import Simulation, solver_settings


def _median(fn, repeats: int) -> float:
    return statistics.median(fn() for _ in range(repeats))


def _chain_system(veh, copies: int = 1, user: str = "none"):
    """``copies`` class-120 chains, sensors as in a run; user: 'none', 'constant' or 'polach'
    (one forceUserFunction over all copies' rotor and wheels, vehicle speed held at 20 km/h)."""
    ex = exu.SystemContainer()
    mbs = ex.AddSystem()
    speed, r = 20.0 / 3.6, veh.wheel.radius
    coupled = []
    d = veh.drivetrain
    for _ in range(copies):  # the chain as add_drivetrain builds it, without unique names
        nodes = {}
        for name, inertia in d.reflected_inertias().items():
            node = mbs.AddNode(
                eii.Node1D(referenceCoordinates=[0.0], initialVelocities=[speed / r * 1.01])
            )
            mbs.AddObject(eii.ObjectRotationalMass1D(nodeNumber=node, inertia=inertia))
            nodes[name] = node
            for var in (exu.OutputVariableType.Coordinates, exu.OutputVariableType.Coordinates_t):
                sensor = eii.SensorNode(nodeNumber=node, outputVariableType=var, storeInternal=True)
                sensor.writeToFile = False
                mbs.AddSensor(sensor)
        markers = {
            n: mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=v, coordinate=0))
            for n, v in nodes.items()
        }
        for a, b, k, damp in d.reflected_springs().values():
            mbs.AddObject(
                eii.CoordinateSpringDamper(
                    markerNumbers=[markers[a], markers[b]], stiffness=k, damping=damp
                )
            )
        coupled += [nodes[d.motor], nodes[d.right_wheel], nodes[d.left_wheel]]
    law = PolachLaw(contact_patch(veh.wheel), resolve_condition(veh.contact), veh.contact.v_min)
    force, slopes, n = law.fast_force, law.fast_slopes, len(coupled)

    calls = [0]

    def constant(mbs_, t, item, q, q_t):
        calls[0] += 1
        return [1.0e4, -5.0e3, -5.0e3] * copies

    def polach(mbs_, t, item, q, q_t):
        out = []
        for c in range(copies):
            f_r = force(q_t[3 * c + 1] * r - speed, speed, 1.0)
            f_l = force(q_t[3 * c + 2] * r - speed, speed, 1.0)
            out += [2.0e4, -f_r * r, -f_l * r]
        return out

    def jacobian(mbs_, t, item, q, q_t, f_q, f_qt):
        jac = np.zeros((n, n))
        for c in range(copies if user == "polach" else 0):
            for j in (3 * c + 1, 3 * c + 2):
                jac[j, j] = f_qt * r * r * slopes(q_t[j] * r - speed, speed, 1.0)[0]
        return jac

    if user != "none":
        mbs.AddObject(
            eii.ObjectGenericODE2(
                nodeNumbers=coupled,
                massMatrix=np.zeros((n, n)),
                forceUserFunction=constant if user == "constant" else polach,
                jacobianUserFunction=jacobian,
            )
        )
        mbs.SetPreStepUserFunction(lambda mbs_, t: True)
    mbs.Assemble()
    mbs.variables["calls"] = calls
    return ex, mbs


def _solve(mbs, duration: float, step: float, sparse: bool = False) -> float:
    settings = solver_settings(duration, step, 1e-3)
    if sparse:
        settings.linearSolver.solverType = exu.LinearSolverType.EigenSparse
    exu.config.printToConsole = False
    start = time.perf_counter()
    exu.SolveDynamic(mbs, settings, solverType=exu.DynamicSolverType.GeneralizedAlpha)
    exu.config.printToConsole = True
    return time.perf_counter() - start


def f1_f2(veh, repeats: int) -> dict:
    out, calls = {}, [0]
    for user in ("none", "constant"):

        def once(user=user):
            _, mbs = _chain_system(veh, user=user)
            wall = _solve(mbs, 20.0, 1e-4)
            calls[0] = mbs.variables["calls"][0]
            return wall

        out[user] = _median(once, repeats)
    return {
        "exudyn_alone_s": out["none"],
        "with_python_call_s": out["constant"],
        "calls": calls[0],
    }


def f3(veh, repeats: int) -> dict:
    import torsim.run.simulation as simulation

    counts = {"forces": 0, "jacobian": 0}
    original = simulation.coupling_functions

    def counted(*args, **kwargs):
        cf = original(*args, **kwargs)

        def forces(*a):
            counts["forces"] += 1
            return cf.forces(*a)

        def jacobian(*a):
            counts["jacobian"] += 1
            return cf.jacobian(*a)

        return cf._replace(forces=forces, jacobian=jacobian)

    sc = load_scenario("acceleration")
    wall = _median(lambda: Simulation(veh, sc).run().metadata["wall_time_s"], repeats)
    simulation.coupling_functions = counted
    try:
        Simulation(veh, sc).run()
    finally:
        simulation.coupling_functions = original
    steps = sc.end_time / sc.step_size
    return {
        "b1_solve_s": wall,
        "force_evaluations_per_step": counts["forces"] / steps,
        "jacobians_per_step": counts["jacobian"] / steps,
    }


def f4(veh) -> dict:
    from benchmarks.reference_dopri import dopri_run

    base = [("duration", 9.5), ("output_step", 1e-3)]
    ref = dopri_run(veh, load_scenario("acceleration", base), output_step=1e-3)
    series = ref["series"]
    out = {}
    for h in (1e-4, 2e-4, 2.5e-4):
        d = Simulation(veh, load_scenario("acceleration", [*base, ("step_size", h)])).run().data
        n = min(len(d), len(series))
        force = (d["force_right"] + d["force_left"]).to_numpy()[:n]
        dev = np.abs(force - (series[:n, 2] + series[:n, 3]))
        k = int(np.argmax(dev))
        drop = Simulation(veh, load_scenario("adhesion_step", [("step_size", h)])).run()
        (event,) = torsional_events(drop)
        out[f"{h:g}"] = {
            "force_deviation_rel": float(dev[k] / force.max()),
            "at_s": float(d["time"].iloc[k]),
            "dt_max_ms": event.dt_max * 1e3,
        }
    return out


def f5(veh, repeats: int, sizes=(1, 4, 16)) -> dict:
    out = {}
    for n in sizes:

        def once(n=n):
            _, mbs = _chain_system(veh, copies=n, user="polach")
            return _solve(mbs, 2.0, 1e-4, sparse=n > 1)

        out[str(n)] = _median(once, repeats) / n / 2.0  # per case and simulated second
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one repeat instead of three")
    args = parser.parse_args()
    repeats = 1 if args.quick else 3
    veh = load_vehicle()
    res = {"F1_F2": f1_f2(veh, repeats), "F3": f3(veh, repeats)}
    res["F4"] = f4(veh)
    res["F5_s_per_case_second"] = f5(veh, repeats)
    f12, f3r = res["F1_F2"], res["F3"]
    per_call = (f12["with_python_call_s"] - f12["exudyn_alone_s"]) / f12["calls"]
    print(f"F1 Exudyn alone, 20 s at 1e-4 s:        {f12['exudyn_alone_s']:.3f} s")
    print(f"F2 + a Python coupling call (constants): {f12['with_python_call_s']:.3f} s")
    print(
        f"   ({f12['calls'] / 2e5:.2f} calls a step: {per_call * 1e6:.2f} µs a call, "
        "the empty preStep included)"
    )
    print(
        f"F3 B1 solve {f3r['b1_solve_s']:.3f} s; {f3r['force_evaluations_per_step']:.2f} force "
        f"evaluations and {f3r['jacobians_per_step']:.3f} Jacobians a step"
    )
    floor = f12["exudyn_alone_s"] + f3r["force_evaluations_per_step"] * 2e5 * per_call
    print(f"   floor with zero-cost physics at this step: {floor:.2f} s")
    for h, v in res["F4"].items():
        print(
            f"F4 h = {h} s: force off the reference by {v['force_deviation_rel'] * 100:.2f} % "
            f"at t = {v['at_s']:.3f} s; adhesion-drop dt_max {v['dt_max_ms']:.2f} ms"
        )
    for n, v in res["F5_s_per_case_second"].items():
        print(f"F5 {n:>2} cases in one system: {v:.3f} s per case and simulated second")


if __name__ == "__main__":
    main()
