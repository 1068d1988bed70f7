"""B10's profile of one programme ride (benchmarks/b10_programme.py runs it): where a ride's
time goes, in this process and this checkout.

* ``profile_ride``: a ride run as a worker runs it (``Simulation.run``, the events, the
  summary), its CPU time by stage, and Exudyn's solver counters and timers — ``exudyn.
  SolveDynamic`` wrapped (``solver_counters``) so that the solver it keeps in
  ``mbs.sys['dynamicSolver']`` is read after the solve: ``it.newtonStepsCount``,
  ``it.newtonJacobiCount``, ``it.rejectedModifiedNewtonSteps``, the ``timer`` buckets
  (``show.computationTime`` on); optionally the same run under cProfile (the Python called
  from the preStep: the controllers, the axle-load balance, the records; the analysis);
* ``profile``: every br120_loco ride of B10's programme run with counters, the costliest per
  simulated second (run and analysis, CPU) under cProfile, beside the same ride without water
  and B7's case (the 20 s acceleration run of br120_loco);
* ``worker_start_up``: what a ride needs imported, from a fresh interpreter
  (``python -X importtime``);
* ``jacobian_policies``: one ride under other settings of Exudyn's modified Newton (an
  experiment for the remedy "fewer Jacobian renewals"; torsim's own runs are not changed).
"""

from __future__ import annotations

import contextlib
import cProfile
import pstats
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

from benchmarks.trees import Tree


@contextlib.contextmanager
def solver_counters(newton: dict | None = None):
    """Exudyn's solver statistics of every solve inside: ``exudyn.SolveDynamic`` wrapped so
    that it keeps its timers on (``show.computationTime``) and hands back the solver that it
    stores in ``mbs.sys['dynamicSolver']``; ``newton``: settings of
    ``timeIntegration.newton`` to try instead of torsim's (an experiment, not torsim's run)."""
    import exudyn

    original, solves = exudyn.SolveDynamic, []

    def counted(mbs, settings, *args, **kwargs):
        settings.show.computationTime = True
        for key, value in (newton or {}).items():
            setattr(settings.timeIntegration.newton, key, value)
        try:
            return original(mbs, settings, *args, **kwargs)
        finally:
            solves.append(_statistics(mbs.sys["dynamicSolver"]))

    exudyn.SolveDynamic = counted
    try:
        yield solves
    finally:
        exudyn.SolveDynamic = original


def _statistics(solver) -> dict:
    it, timer = solver.it, solver.timer
    counters = {
        k: getattr(it, k)
        for k in (
            "currentStepIndex",
            "newtonStepsCount",
            "newtonJacobiCount",
            "rejectedModifiedNewtonSteps",
            "discontinuousIterationsCount",
            "rejectedAutomaticStepSizeSteps",
        )
    }
    timers = {
        k: getattr(timer, k)
        for k in (
            "total",
            "ODE2RHS",
            "totalJacobian",
            "factorization",
            "newtonIncrement",
            "integrationFormula",
            "massMatrix",
            "postNewton",
            "writeSolution",
            "python",
            "overhead",
        )
    }
    return {"counters": counters, "timers_s": timers}


def ride_case(name: str, programme_path: str | None, model: str | None, ride: int | None):
    """(vehicle, scenario) of a programme's ride, or of the acceleration run of ``name``."""
    import torsim

    if programme_path is None:
        return torsim.load_vehicle(name), torsim.load_scenario("acceleration")
    from torsim.campaigns.spec import expand_cases
    from torsim.studies.programme import load_programme

    prog = load_programme(programme_path)
    (case,) = expand_cases(prog.block_spec(model, ride, ride + 1))
    return torsim.Vehicle.model_validate(case.vehicle), torsim.Scenario.model_validate(
        case.scenario
    )


def _worker_run(vehicle, scenario) -> dict:
    """What a worker does with a case (torsim.campaigns.runner.run_case), stage by stage:
    wall and CPU time of the run (set-up, Exudyn's solve, collecting) and of the analysis."""
    import torsim

    cpu0, wall0 = time.process_time(), time.perf_counter()
    simulation = torsim.Simulation(vehicle, scenario)
    result = simulation.run()
    cpu1, wall1 = time.process_time(), time.perf_counter()
    events = torsim.torsional_events(result)
    summary = result.summary()
    cpu2, wall2 = time.process_time(), time.perf_counter()
    solver = result.metadata["solver"]
    return {
        "simulated_s": simulation.end_time,  # until the last wheelset has passed the water
        "steps_nominal": solver["steps"],
        "step_reductions": solver["step_reductions"],
        "solve_wall_s": result.metadata["wall_time_s"],
        "run_wall_s": wall1 - wall0,
        "run_cpu_s": cpu1 - cpu0,
        "analysis_wall_s": wall2 - wall1,
        "analysis_cpu_s": cpu2 - cpu1,
        "events": len(events),
        "controller_switches": summary["controller_switches"],
        "samples": len(result.data),
    }


# cProfile's functions grouped by the part of a ride they belong to (file, function name)
PARTS = {
    "controller sample (preStep → Python)": ("run/sampler.py", "take_sample"),
    "  controllers' step": ("control/", "step"),
    "  axle-load balance": ("model/axle_loads.py", None),
    "set-up (build, steady state)": ("run/simulation.py", "_build"),
    "collect (frame, forces recomputed)": ("run/columns.py", "_collect"),
    "events (analysis)": ("analysis/events.py", "torsional_events"),
}


def _profiled(vehicle, scenario) -> dict:
    """The same run under cProfile: cumulative time per part (PARTS), the solve's total and
    the top functions by own time. Absolute times include cProfile's overhead per Python call,
    so only their shares are compared."""
    import torsim

    profile = cProfile.Profile()
    profile.enable()
    result = torsim.Simulation(vehicle, scenario).run()
    torsim.torsional_events(result)
    profile.disable()
    stats = pstats.Stats(profile)
    total = sum(v[2] for v in stats.stats.values())  # own time of everything
    parts: dict[str, float] = {}
    solve = 0.0
    for (file, _, func), (_, _, _, cumulative, _) in stats.stats.items():
        if func == "SolveDynamic" and file.endswith("solver.py"):
            solve = max(solve, cumulative)
        for part, (where, name) in PARTS.items():
            if where in file and (name is None or func == name):
                parts[part] = parts.get(part, 0.0) + cumulative
    own = sorted(
        ((v[2], f"{Path(k[0]).name}:{k[2]}", v[0]) for k, v in stats.stats.items()), reverse=True
    )
    ours = sorted(
        (
            (v[3], f"{Path(k[0]).parent.name}/{Path(k[0]).name}:{k[2]}", v[0])
            for k, v in stats.stats.items()
            if "torsim" in k[0] and "benchmarks" not in k[0]
        ),
        reverse=True,
    )
    return {
        "profiled_total_s": total,
        "top_torsim_cumulative": [{"function": f, "cum_s": s, "calls": n} for s, f, n in ours[:20]],
        "solve_cumulative_s": solve,
        "parts_cumulative_s": parts,
        "top_own_time": [{"function": f, "own_s": s, "calls": n} for s, f, n in own[:15]],
    }


def profile_ride(
    label: str, vehicle, scenario, with_cprofile: bool = True, newton: dict | None = None
) -> dict:
    with solver_counters(newton) as solves:
        run = _worker_run(vehicle, scenario)
    out = {"case": label, **run, **solves[-1]}
    c, steps = out["counters"], max(out["counters"]["currentStepIndex"], 1)
    out["per_step"] = {
        "newton_iterations": c["newtonStepsCount"] / steps,
        "jacobian_renewals": c["newtonJacobiCount"] / steps,
        "rejected_modified_newton": c["rejectedModifiedNewtonSteps"] / steps,
        "steps_over_nominal": steps / out["steps_nominal"],
    }
    t = out["timers_s"]
    out["per_simulated_s"] = {
        "run_cpu_s": out["run_cpu_s"] / out["simulated_s"],
        "run_and_analysis_cpu_s": (out["run_cpu_s"] + out["analysis_cpu_s"]) / out["simulated_s"],
        "solver_total_s": t["total"] / out["simulated_s"],
        "steps": steps / out["simulated_s"],
        "newton_iterations": c["newtonStepsCount"] / out["simulated_s"],
        "jacobian_renewals": c["newtonJacobiCount"] / out["simulated_s"],
    }
    if with_cprofile:
        out["profile"] = _profiled(vehicle, scenario)
    return out


# Jacobian policies to try on one ride (remedy "fewer Jacobian renewals"): torsim renews the
# Jacobian after one modified-Newton iteration that does not contract (solver_settings)
NEWTON_POLICIES = {
    "torsim (renew after 1 failing iteration)": {},
    "renew after 2": {"maxModifiedNewtonIterations": 2},
    "renew after 3": {"maxModifiedNewtonIterations": 3},
}


def jacobian_policies(vehicle, scenario) -> dict:
    """The ride under each of NEWTON_POLICIES: counters, CPU, and how far its results move
    (peak axle torque, controller switches, the events' largest total torque)."""
    out = {}
    for name, newton in NEWTON_POLICIES.items():
        print(f"B10 Jacobian policy: {name} …", flush=True)
        with solver_counters(newton) as solves:
            import torsim

            cpu = time.process_time()
            result = torsim.Simulation(vehicle, scenario).run()
            cpu = time.process_time() - cpu
            events = torsim.torsional_events(result)
        summary, c = result.summary(), solves[-1]["counters"]
        out[name] = {
            "run_cpu_s": cpu,
            "newton_per_step": c["newtonStepsCount"] / c["currentStepIndex"],
            "jacobians_per_step": c["newtonJacobiCount"] / c["currentStepIndex"],
            "step_reductions": result.metadata["solver"]["step_reductions"],
            "axle_torque_peak_nm": summary["axle_torque_peak_nm"],
            "controller_switches": summary["controller_switches"],
            "events": len(events),
        }
    return out


# output steps to try on one ride (remedy "the collected output"): the wet_ride scenario's is
# 2e-4 s; Exudyn's solve is the same, what is written, collected and analysed is not
OUTPUT_STEPS = (2e-4, 5e-4, 1e-3)


def output_steps(vehicle, scenario) -> dict:
    """The ride at each of OUTPUT_STEPS: CPU of the run and of the events analysis, and how
    far the events move (largest |M_t| and largest dynamic swing over the events [Nm])."""
    import torsim

    out = {}
    for step in OUTPUT_STEPS:
        print(f"B10 output step {step:g} s …", flush=True)
        sc = torsim.Scenario.model_validate({**scenario.model_dump(), "output_step": step})
        cpu0 = time.process_time()
        result = torsim.Simulation(vehicle, sc).run()
        cpu1 = time.process_time()
        events = torsim.torsional_events(result)
        cpu2 = time.process_time()
        out[f"{step:g}"] = {
            "run_cpu_s": cpu1 - cpu0,
            "analysis_cpu_s": cpu2 - cpu1,
            "events": len(events),
            "largest_abs_mt_nm": max((e.mt_abs_max for e in events), default=None),
            "largest_dynamic_mt_nm": max((e.mt_dynamic for e in events), default=None),
        }
    return out


# what the command's process and a worker import for a ride (the worker: only _warm_up's part,
# forked from the command's process), each with what it imports first itself [s]
START_UP_MODULES = (
    "numpy",
    "pandas",
    "scipy",
    "exudyn",
    "pydantic",
    "sqlalchemy",
    "torsim.campaigns.runner",
    "torsim.run.simulation",
    "torsim.studies.maxtorque",
    "scipy.signal",
    "torsim.analysis.events",
)
START_UP = (
    "import torsim.campaigns.runner as r, torsim.run.simulation, torsim.studies.maxtorque,"
    " torsim.db.store;"
    " r._warm_up()"
)


def worker_start_up(tree: Tree) -> dict:
    """What a ride needs imported, from a fresh interpreter: wall and CPU time (best of 3,
    the interpreter's own start subtracted) and ``python -X importtime``'s cumulative time of
    each of START_UP_MODULES where it is first imported [s] (nested: they overlap)."""
    env = tree.env()

    def timed(code: str) -> tuple[float, float]:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], env=env, cwd=tree.root, check=True)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)

    bare = [min(x) for x in zip(*(timed("pass") for _ in range(3)), strict=True)]
    whole = [min(x) for x in zip(*(timed(START_UP) for _ in range(3)), strict=True)]
    err = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", START_UP],
        env=env,
        cwd=tree.root,
        capture_output=True,
        text=True,
        check=True,
    ).stderr
    modules: dict[str, float] = {}
    for line in err.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+(\d+) \| *(\S+)$", line)
        if m and m.group(3) in START_UP_MODULES and m.group(3) not in modules:
            modules[m.group(3)] = int(m.group(2)) / 1e6
    return {
        "code": START_UP,
        "interpreter_wall_s": bare[0],
        "imports_wall_s": whole[0] - bare[0],
        "imports_cpu_s": whole[1] - bare[1],
        "importtime_cumulative_s": modules,
    }


def profile(result: dict, tree: Tree) -> dict:
    """Solver counters and CPU time of every br120_loco ride of this tree's programme run
    (one after another in this process: CPU time, not the workers' wall time, which the
    machine's other load stretches); the costliest per simulated second (run and analysis)
    also under cProfile, beside the same ride without water and B7's case."""
    mine = result["br120_loco"][tree.label]
    every = []
    for r in (r for r in mine["runs"] if r["status"] == "done"):
        veh, sc = ride_case("br120_loco", mine["programme"], r["model"], r["ride"])
        label = f"max_torque ride {r['ride']} ({r['model']}, {r['speed_kmh']:.1f} km/h)"
        print(f"B10 profile: counters of {label} …", flush=True)
        every.append(
            {**profile_ride(label, veh, sc, False), "ride": r["ride"], "model": r["model"]}
        )
    worst = max(every, key=lambda c: c["per_simulated_s"]["run_and_analysis_cpu_s"])
    label = worst["case"]
    veh, sc = ride_case("br120_loco", mine["programme"], worst["model"], worst["ride"])
    print(f"B10 profile: {label} under cProfile, dry, and the acceleration run …", flush=True)
    ride = profile_ride(label, veh, sc)
    # the same ride without water: as long, at the same adhesion limit (the dry factor, the
    # traction demand, the held speed), no wet section passing any wheel
    import torsim

    dry_scenario = torsim.Scenario.model_validate(
        {**sc.model_dump(), "spraying": None, "duration": ride["simulated_s"]}
    )
    dry = profile_ride(label.replace("ride", "ride dry", 1), veh, dry_scenario, False)
    acceleration = profile_ride(
        "acceleration 20 s (B7)", *ride_case("br120_loco", None, None, None)
    )
    return {
        "every_ride": every,
        "ride": ride,
        "dry": dry,
        "acceleration": acceleration,
        "ratio_ride_over_acceleration": {
            key: ride["per_simulated_s"][key] / acceleration["per_simulated_s"][key]
            for key in ride["per_simulated_s"]
        },
        "worker_start_up": worker_start_up(tree),
    }
