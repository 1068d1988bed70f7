"""torsim benchmarks B1–B7, B9 and B10 (run on demand, not part of the test suite).

    .venv/bin/pip install -e ".[bench,dask]" && .venv/bin/python -m benchmarks.run
    .venv/bin/python -m benchmarks.run --only B2,B3 [--baseline COMMIT|none]

B1  acceleration scenario, 20 s simulated, at the converged step: wall time (median of 5 runs)
    and real-time factor; beside it, in the same loop, the run with transient creep
    (``contact.transient = true``) and the former Newton policy; and against the baseline
    commit (``--baseline``, default main before issue 25, 4661e9d), each tree in a process of
    its own, runs interleaved: current / baseline (target ≤ 0.5);
B2  the same equations in two independent compiled references, each converged: explicit
    Dormand–Prince 5(4) with step-size control (benchmarks/reference_dopri.py; the ratio
    torsim / reference, target ≤ 4.5) and SDIRK2 at a fixed step (benchmarks/reference_numba.py);
    how far the results agree, and the explicit reference's tolerance halved in the same run;
B3  the adhesion_drop campaign (20 runs) with 1 and 2 workers: in-process local workers, and on
    a real Dask cluster (``dask scheduler`` and ``dask worker`` started from the command line,
    ``torsim campaign run --scheduler``): wall time, speed-up (target ≥ 1.7) and whether the
    stored results are identical, row by row, to a local run's;
B4  peak RSS of one worker running one case, and the database size after wet_intervals;
B5  Polach force per scalar call (µs), the user-function path and the plain method;
B6  campaign throughput: the whole `torsim campaign run` command on 2 workers for
    adhesion_drop and wet_intervals (the main job; target: wet_intervals within 2 minutes),
    wall time (median of 3) and cases per minute, against the baseline commit in the same run,
    interleaved (target: throughput ≥ 1.8× the baseline's, issue 25);
B7  the whole locomotive: the acceleration scenario, 20 s, on br120_loco (four wheelsets, four
    controllers, axle-load transfer) against the one-wheelset br120 run, interleaved, median of
    5 each: the ratio 4-wheelset / 1-wheelset (target ≤ 4.5, issue 22); in the same loop both
    with the Python coupling (``coupling="python"``): the compiled coupling's speed-up for one
    and for four wheelsets (issue 25: the same); each also in CPU time (less affected by the
    other sessions on a shared machine);

B9  a 20 s acceleration run with the control in the loop as an FMU against the native one, in
    the same run, interleaved (benchmarks/fmu_loop.py; target ≤ 1.5×);
B10 the shipped max_torque test-ride programme on br120_loco and br120, 4 rides per contact
    model, whole ``torsim study max-torque`` on 2 workers: seconds of run time per simulated
    second per worker, rides per hour, the extrapolation to 1000 rides per model; against its
    own baseline commit (``--b10-baseline``, default 90a31d7), and a profile of the costliest
    wet ride beside B7's case (benchmarks/b10_programme.py; target ≤ 0.29 s/s, issue 35).

Timings are medians, ratios are taken within the same run. Results are printed as a table and
written to benchmarks/results/<date>.json (``--only``: <date>-B2-B3.json) with a description of
the machine. The baseline is checked out into a temporary git worktree and removed afterwards
(benchmarks/trees.py); each campaign run goes into a fresh temporary database.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from datetime import UTC, datetime
from pathlib import Path

from benchmarks import b10_programme, fmu_loop
from benchmarks.machine import machine
from benchmarks.trees import AccelerationRunner, Tree, baseline_tree, current_tree
from torsim.campaigns.spec import load_campaign
from torsim.config.parameters import load_vehicle
from torsim.config.scenario import load_scenario
from torsim.model.contact.patch import PolachLaw, contact_patch, load_condition
from torsim.run.simulation import Simulation

RESULTS = Path(__file__).parent / "results"
ALL = ("B1", "B2", "B3", "B4", "B5", "B6", "B7", "B9", "B10")
BASELINE = "4661e9d"  # main before issue 25 (the compiled coupling)


def _timed_run(veh, sc, **options) -> tuple[float, dict]:
    """(wall time of the whole ``Simulation(...).run()`` [s], the result's summary)."""
    start = time.perf_counter()
    result = Simulation(veh, sc, **options).run()
    return time.perf_counter() - start, result.summary()


def b1(repeats: int = 5) -> dict:
    """The whole run (set-up, Exudyn's solve, post-processing) and, measured alongside, the
    baseline: the same model with a fresh Jacobian every Newton step (the former policy)."""
    veh, sc = load_vehicle(), load_scenario("acceleration")
    transient = load_vehicle("br120", [("contact.transient", True)])
    walls, solves, base, creep = [], [], [], []
    for _ in range(repeats):  # interleaved, so that a busy spell of the machine hits all
        wall, summary = _timed_run(veh, sc)
        walls.append(wall)
        solves.append(summary["wall_time_s"])
        base.append(_timed_run(veh, sc, jacobian_every_step=True)[0])
        creep_wall, creep_summary = _timed_run(transient, sc)
        creep.append(creep_wall)
    wall = statistics.median(walls)
    # converged accuracy, shown in the same run: the step-halving test's comparison
    _, fine = _timed_run(veh, load_scenario("acceleration", [("step_size", sc.step_size / 2)]))
    return {
        "wall_s_median": wall,
        "wall_s_all": walls,
        "solve_s_median": statistics.median(solves),
        "real_time_factor": sc.end_time / wall,
        "baseline_jacobian_every_step_s_median": statistics.median(base),
        "speed_up_over_baseline": statistics.median(base) / wall,
        "transient_creep": {  # the same run with contact.transient = true (issue 14)
            "wall_s_median": statistics.median(creep),
            "wall_s_all": creep,
            "ratio_to_steady": statistics.median(creep) / wall,
            "speed_end_kmh": creep_summary["speed_end_kmh"],
            "max_total_tangential_force_kn": creep_summary["max_total_tangential_force_kn"],
            "controller_switches": creep_summary["controller_switches"],
            "axle_torque_peak_nm": creep_summary["axle_torque_peak_nm"],
        },
        "step_s": sc.step_size,
        "speed_end_kmh": summary["speed_end_kmh"],
        "axle_torque_peak_nm": summary["axle_torque_peak_nm"],
        "max_total_tangential_force_kn": summary["max_total_tangential_force_kn"],
        "controller_switches": summary["controller_switches"],
        "step_halving": {
            "speed_end_rel": _rel(summary["speed_end_kmh"], fine["speed_end_kmh"]),
            "axle_torque_peak_rel": _rel(
                summary["axle_torque_peak_nm"], fine["axle_torque_peak_nm"]
            ),
        },
    }


def b1_against(trees: list[Tree], repeats: int = 5) -> dict:
    """B1 of each tree in a process of its own, the runs interleaved (benchmarks/trees.py)."""
    runners = [AccelerationRunner(tree) for tree in trees]
    runs: list[list[dict]] = [[] for _ in trees]
    try:
        for _ in range(repeats):
            for runner, done in zip(runners, runs, strict=True):
                done.append(runner.run())
    finally:
        for runner in runners:
            runner.close()
    out = {}
    for tree, runner, done in zip(trees, runners, runs, strict=True):
        walls = [r["wall_s"] for r in done]
        out[tree.label] = {
            "torsim_file": runner.torsim_file,
            "wall_s_median": statistics.median(walls),
            "wall_s_all": walls,
            **{k: v for k, v in done[0].items() if k != "wall_s"},
        }
    current, baseline = (out[t.label]["wall_s_median"] for t in trees)
    out["ratio_current_over_baseline"] = current / baseline
    out["target"] = "ratio <= 0.5"
    return out


def _rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


def _peak_ensemble(run, perturbations) -> dict:
    """The peak axle torque over runs whose traction set value differs by 1e-4 relative steps:
    the acceleration run's peak is set by one event of a switching sequence that such a
    perturbation reorders (±5 %), so single peaks are compared as a distribution."""
    peaks = [
        run(load_scenario("acceleration", [("traction_force", 300e3 * (1 + p))]))
        for p in perturbations
    ]
    return {"median_nm": statistics.median(peaks), "min_nm": min(peaks), "max_nm": max(peaks)}


def _torsim_b1(repeats: int = 5) -> dict:
    """B1's figures when B1 itself is not run (``--only B2``)."""
    veh, sc = load_vehicle(), load_scenario("acceleration")
    runs = [_timed_run(veh, sc) for _ in range(repeats)]
    return {"wall_s_median": statistics.median(w for w, _ in runs), **runs[0][1]}


def _early_diff(a, b, column) -> float:
    """Largest difference of an output column over the common samples, relative to b's
    largest magnitude; column 2 stands for the total tangential force (F_R + F_L)."""
    n = min(len(a), len(b))
    if column == 2:
        a, b = a[:n, 2] + a[:n, 3], b[:n, 2] + b[:n, 3]
    else:
        a, b = a[:n, column], b[:n, column]
    return float(abs(a - b).max() / abs(b).max())


def _torsim_series(veh, sc):
    """torsim's output in the references' columns (t, V, F_R, F_L, -, axle torque)."""
    import numpy as np

    d = Simulation(veh, sc).run().data
    cols = ("time", "vehicle_speed", "force_right", "force_left", "time", "axle_torque")
    return np.column_stack([d[c].to_numpy() for c in cols])


def b2(torsim_b1: dict | None = None, repeats: int = 5) -> dict:
    from benchmarks.reference_dopri import TOL, dopri_run
    from benchmarks.reference_numba import reference_run

    veh, sc = load_vehicle(), load_scenario("acceleration")
    short = load_scenario("acceleration", [("duration", 0.01)])
    reference_run(veh, short)  # JIT compile (or load numba's cache) before any timing
    dopri_run(veh, short)
    if torsim_b1 is None:
        torsim_b1 = _torsim_b1(1)  # its summary; the timing is interleaved below
    explicit, sdirk2, torsim_walls = [], [], []
    for _ in range(repeats):  # interleaved, torsim too: the ratio on a shared machine
        explicit.append(dopri_run(veh, sc))
        sdirk2.append(reference_run(veh, sc, step=1e-4))
        torsim_walls.append(_timed_run(veh, sc)[0])
    torsim_wall = statistics.median(torsim_walls)
    ref, ref2 = explicit[0], sdirk2[0]
    wall = statistics.median(r["wall_time_s"] for r in explicit)
    wall2 = statistics.median(r["wall_time_s"] for r in sdirk2)
    # convergence, in this run: the explicit reference at half its tolerance, SDIRK2 at h/2
    half = dopri_run(veh, sc, tol=TOL / 2)
    fine2 = reference_run(veh, sc, step=5e-5)
    early = load_scenario("acceleration", [("duration", 9.5)])
    early_ref = dopri_run(veh, early)["series"]
    early_half = dopri_run(veh, early, tol=TOL / 2)["series"]
    early_sdirk2 = reference_run(veh, early, step=1e-4)["series"]
    early_torsim = _torsim_series(veh, early)
    perturbations = [k * 1e-4 for k in range(-4, 5)]
    ensembles = {
        "torsim": _peak_ensemble(
            lambda s: _timed_run(veh, s)[1]["axle_torque_peak_nm"], perturbations
        ),
        "explicit": _peak_ensemble(
            lambda s: dopri_run(veh, s)["axle_torque_peak_nm"], perturbations
        ),
        "sdirk2": _peak_ensemble(
            lambda s: reference_run(veh, s, step=1e-4)["axle_torque_peak_nm"], perturbations
        ),
    }

    def agreement(run: dict, early_series) -> dict:
        return {
            "speed_end_rel": _rel(run["speed_end_kmh"], ref["speed_end_kmh"]),
            "max_force_rel": _rel(
                run["max_total_tangential_force_kn"], ref["max_total_tangential_force_kn"]
            ),
            "controller_switches": [run["controller_switches"], ref["controller_switches"]],
            "first_9_5_s_force_max_diff_rel": _early_diff(early_series, early_ref, 2),
            "first_9_5_s_axle_torque_max_diff_rel": _early_diff(early_series, early_ref, 5),
        }

    return {
        "torsim_wall_s_median": torsim_wall,
        "torsim_wall_s_all": torsim_walls,
        "explicit": {
            "method": "Dormand–Prince 5(4), PI step control, each 1 ms controller period "
            "integrated on its own",
            "tol": TOL,
            "wall_s_median": wall,
            "wall_s_all": [r["wall_time_s"] for r in explicit],
            "steps_accepted": ref["steps_accepted"],
            "steps_rejected": ref["steps_rejected"],
            "evaluations": ref["evaluations"],
            "speed_end_kmh": ref["speed_end_kmh"],
            "max_total_tangential_force_kn": ref["max_total_tangential_force_kn"],
            "controller_switches": ref["controller_switches"],
            "axle_torque_peak_nm": ref["axle_torque_peak_nm"],
            "convergence_tol_halved": {
                "speed_end_rel": _rel(half["speed_end_kmh"], ref["speed_end_kmh"]),
                "max_force_rel": _rel(
                    half["max_total_tangential_force_kn"], ref["max_total_tangential_force_kn"]
                ),
                "controller_switches": [half["controller_switches"], ref["controller_switches"]],
                "first_9_5_s_force_max_diff_rel": _early_diff(early_half, early_ref, 2),
                "first_9_5_s_axle_torque_max_diff_rel": _early_diff(early_half, early_ref, 5),
            },
        },
        "sdirk2": {
            "method": "SDIRK2 (Alexander), fixed step 1e-4 s, Newton with analytic Jacobian",
            "wall_s_median": wall2,
            "wall_s_all": [r["wall_time_s"] for r in sdirk2],
            "speed_end_kmh": ref2["speed_end_kmh"],
            "convergence_step_halved": {
                "speed_end_rel": _rel(ref2["speed_end_kmh"], fine2["speed_end_kmh"]),
                "axle_torque_peak_rel": _rel(
                    ref2["axle_torque_peak_nm"], fine2["axle_torque_peak_nm"]
                ),
            },
        },
        "ratio_torsim_over_explicit": torsim_wall / wall,
        "ratio_torsim_over_sdirk2": torsim_wall / wall2,
        "target": "ratio_torsim_over_explicit <= 4.5",
        "ratio_note": "torsim: whole run() incl. set-up and post-processing, interleaved with "
        "the references' runs; references: their integration loop only (compiled before timing)",
        "agreement_with_explicit": {
            "torsim": agreement(torsim_b1, early_torsim),
            "sdirk2": agreement(ref2, early_sdirk2),
        },
        "axle_torque_peak_ensemble": {
            "traction_perturbations": perturbations,
            **ensembles,
            "torsim_over_explicit_median_rel": _rel(
                ensembles["torsim"]["median_nm"], ensembles["explicit"]["median_nm"]
            ),
            "sdirk2_over_explicit_median_rel": _rel(
                ensembles["sdirk2"]["median_nm"], ensembles["explicit"]["median_nm"]
            ),
        },
    }


def _campaign_cmd(name: str, db: Path, workers: int, *extra: str) -> list[str]:
    return [
        sys.executable,
        *("-m", "torsim.cli.main", "campaign", "run", name),
        *("--db", str(db), "--workers", str(workers), *extra),
    ]


def _stored(db: Path) -> int:
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        return con.execute("select count(*) from runs where status = 'done'").fetchone()[0]
    finally:
        con.close()


def _campaign_wall(name: str, workers: int, tree: Tree, *extra: str) -> tuple[float, Path]:
    """The whole ``torsim campaign run`` command of ``tree`` into a fresh database."""
    db = Path(tempfile.mkdtemp()) / "bench.db"
    start = time.perf_counter()
    subprocess.run(
        _campaign_cmd(name, db, workers, *extra),
        check=True,
        capture_output=True,
        env=tree.env(),
        cwd=tree.root,
    )
    return time.perf_counter() - start, db


def _runner_wall(workers: int | None = None, scheduler: str | None = None) -> float:
    """The campaign runner alone (in this process, fresh database): what scales with cores."""
    from torsim.campaigns.runner import run_campaign
    from torsim.db.store import Store

    store = Store(str(Path(tempfile.mkdtemp()) / "bench.db"))
    start = time.perf_counter()
    report = run_campaign(
        load_campaign("adhesion_drop"), store, workers=workers, scheduler=scheduler
    )
    assert report.done == 20, report
    return time.perf_counter() - start


def b3(repeats: int = 3) -> dict:
    from benchmarks.cluster import Cluster, differences

    tree = current_tree()
    one = [_runner_wall(1) for _ in range(repeats)]
    two = [_runner_wall(2) for _ in range(repeats)]
    cli1 = [_campaign_wall("adhesion_drop", 1, tree)[0] for _ in range(repeats)]
    cli2 = [_campaign_wall("adhesion_drop", 2, tree)[0] for _ in range(repeats)]
    m1, m2 = statistics.median(one), statistics.median(two)
    c1, c2 = statistics.median(cli1), statistics.median(cli2)
    _, local_db = _campaign_wall("adhesion_drop", 2, tree)
    warm = ("torsim.campaigns.runner", "torsim.run.simulation", "torsim.analysis.events")
    runner: dict[int, list[float]] = {1: [], 2: []}
    cli: dict[int, list[float]] = {1: [], 2: []}
    dbs: dict[int, list[Path]] = {1: [], 2: []}
    with Cluster() as cluster:
        for _ in range(repeats):  # 1 and 2 workers interleaved: the second one killed, restarted
            for workers in (1, 2):
                cluster.set_workers(workers, warm)
                runner[workers].append(_runner_wall(scheduler=cluster.address))
                wall, db = _campaign_wall("adhesion_drop", 1, tree, "--scheduler", cluster.address)
                cli[workers].append(wall)
                dbs[workers].append(db)
    dask: dict[int, dict] = {}
    for workers in (1, 2):
        diffs = [d for db in dbs[workers] for d in differences(local_db, db)]
        dask[workers] = {
            "runner_wall_s_median": statistics.median(runner[workers]),
            "runner_wall_s_all": runner[workers],
            "cli_wall_s_median": statistics.median(cli[workers]),
            "cli_wall_s_all": cli[workers],
            "stored_runs": [_stored(db) for db in dbs[workers]],
            "identical_to_local": not diffs,
            "differences": diffs[:10],
        }
    return {
        "runs": 20,
        "wall_s_1_worker": m1,
        "wall_s_2_workers": m2,
        "speed_up": m1 / m2,
        "cli_wall_s_1_worker": c1,
        "cli_wall_s_2_workers": c2,
        "cli_speed_up": c1 / c2,
        "dask_cluster": {
            "address": "tcp://127.0.0.1 (dask scheduler; dask worker --nworkers 1 --nthreads 1)",
            "1_worker": dask[1],
            "2_workers": dask[2],
            "speed_up": dask[1]["runner_wall_s_median"] / dask[2]["runner_wall_s_median"],
            "cli_speed_up": dask[1]["cli_wall_s_median"] / dask[2]["cli_wall_s_median"],
            "identical_to_local": dask[1]["identical_to_local"] and dask[2]["identical_to_local"],
        },
        "note": "runner: run_campaign in-process (local processes, or a client of the cluster); "
        "cli: whole `torsim campaign run` command including interpreter start and imports; "
        "identical: runs, run_parameters and events row by row against a local 2-worker run, "
        "all columns but ids, wall times and timestamps; on the cluster 1 and 2 workers "
        "interleaved, workers warmed by importing torsim",
    }


def b4() -> dict:
    code = (
        "from torsim.campaigns.runner import run_case;"
        "from torsim.campaigns.spec import load_campaign, expand_cases;"
        "from torsim.campaigns.runner import _payload;"
        "s = load_campaign('acceleration'); c = expand_cases(s)[1];"
        "r = run_case(_payload(c, s)); assert r['status'] == 'done', r;"
        "print([int(x.split()[1]) for x in open('/proc/self/status') if x.startswith('VmHWM')][0])"
    )
    # VmHWM, the peak RSS of this process's own memory map: getrusage's ru_maxrss survives
    # fork + exec on Linux and reported the benchmark parent's size (942 MB after B1–B3)
    rss_kb = int(
        subprocess.run(
            [sys.executable, "-c", code], check=True, capture_output=True, text=True
        ).stdout.split()[-1]
    )
    wall, db = _campaign_wall("wet_intervals", 2, current_tree())
    size = sum(p.stat().st_size for p in db.parent.glob(db.name + "*"))
    return {
        "worker_peak_rss_mb": rss_kb / 1024,
        "case": "acceleration, 500 t, 20 s",
        "wet_intervals_db_mb": size / 2**20,
        "wet_intervals_wall_s": wall,
    }


def b5(number: int = 200_000) -> dict:
    veh = load_vehicle()
    law = PolachLaw(contact_patch(veh.wheel), load_condition("article"))
    fast = min(timeit.repeat(lambda: law.fast_force(0.1, 5.0, 1.0), number=number, repeat=5))
    plain = min(timeit.repeat(lambda: law.force(0.1, 5.0, 1.0), number=number, repeat=5))
    empty = min(timeit.repeat(lambda: None, number=number, repeat=5))
    return {
        "fast_force_us": fast / number * 1e6,
        "force_us": plain / number * 1e6,
        "lambda_overhead_us": empty / number * 1e6,
    }


def b6(trees: list[Tree], repeats: int = 3) -> dict:
    """Each tree's whole command, interleaved run by run; each counts its own stored cases
    (a baseline runs its own builtin definition of the campaign)."""
    out = {}
    for name in ("adhesion_drop", "wet_intervals"):
        walls: dict[str, list[float]] = {t.label: [] for t in trees}
        cases: dict[str, int] = {}
        for _ in range(repeats):
            for tree in trees:
                wall, db = _campaign_wall(name, 2, tree)
                walls[tree.label].append(wall)
                cases[tree.label] = _stored(db)
        out[name] = {}
        for tree in trees:
            wall = statistics.median(walls[tree.label])
            out[name][tree.label] = {
                "cases": cases[tree.label],
                "wall_s_median": wall,
                "wall_s_all": walls[tree.label],
                "cases_per_minute": 60.0 * cases[tree.label] / wall,
            }
        if len(trees) == 2:
            now, then = (out[name][t.label]["cases_per_minute"] for t in trees)
            out[name]["throughput_current_over_baseline"] = now / then
    out["trees"] = {t.label: str(t.root) for t in trees}
    out["note"] = "whole command on 2 workers, fresh database, interpreter start included"
    out["target"] = "throughput_current_over_baseline >= 1.8"
    return out


def b7(repeats: int = 5) -> dict:
    """A 20 s run of the four-wheelset locomotive against the one-wheelset vehicle, and both
    with the Python coupling, the four interleaved in one loop (a busy spell of the shared
    machine hits all). Beside the wall time, each run's CPU time (this process, all its
    threads): on the shared machine it varies less than the wall time, which also counts the
    time the other sessions take the cores."""
    sc = load_scenario("acceleration")
    single, loco = load_vehicle("br120"), load_vehicle("br120_loco")
    walls: dict[str, list[float]] = {k: [] for k in ("one", "four", "one_py", "four_py")}
    cpus: dict[str, list[float]] = {k: [] for k in walls}
    summary: dict = {}
    runs = (("one", single, "auto"), ("one_py", single, "python"))
    runs += (("four", loco, "auto"), ("four_py", loco, "python"))
    for _ in range(repeats):
        for key, veh, coupling in runs:
            cpu = time.process_time()
            wall, result = _timed_run(veh, sc, coupling=coupling)
            cpus[key].append(time.process_time() - cpu)
            walls[key].append(wall)
            if key == "four":
                summary = result
    wall, cpu = ({k: statistics.median(v) for k, v in d.items()} for d in (walls, cpus))
    return {
        "one_wheelset_s_median": wall["one"],
        "four_wheelsets_s_median": wall["four"],
        "one_wheelset_s_all": walls["one"],
        "four_wheelsets_s_all": walls["four"],
        "ratio_four_over_one": wall["four"] / wall["one"],
        "cpu": {
            "one_wheelset_s_median": cpu["one"],
            "four_wheelsets_s_median": cpu["four"],
            "ratio_four_over_one": cpu["four"] / cpu["one"],
            "speed_up_one_wheelset": cpu["one_py"] / cpu["one"],
            "speed_up_four_wheelsets": cpu["four_py"] / cpu["four"],
        },
        "python_coupling": {
            "one_wheelset_s_median": wall["one_py"],
            "four_wheelsets_s_median": wall["four_py"],
            "one_wheelset_s_all": walls["one_py"],
            "four_wheelsets_s_all": walls["four_py"],
            "speed_up_one_wheelset": wall["one_py"] / wall["one"],
            "speed_up_four_wheelsets": wall["four_py"] / wall["four"],
            "target": "speed_up_four_wheelsets the same as speed_up_one_wheelset (issue 25)",
        },
        "speed_end_kmh": summary["speed_end_kmh"],
        "axle_torque_peak_by_wheelset": summary["axle_torque_peak_by_wheelset"],
    }


def _parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.run", description=__doc__.split("\n")[0]
    )
    parser.add_argument("names", nargs="*", help="benchmarks to run (as --only)")
    parser.add_argument("--only", default="", help="comma-separated benchmarks, e.g. B2,B3")
    parser.add_argument(
        "--baseline",
        default=BASELINE,
        help=f"commit whose B1 and B6 are measured in the same run (default {BASELINE}; "
        "'none': skip)",
    )
    parser.add_argument(
        "--b10-baseline",
        default=b10_programme.BASELINE,
        help=f"B10's baseline commit (default {b10_programme.BASELINE}; 'none': skip)",
    )
    args = parser.parse_args(argv)
    names = [n.strip().upper() for n in [*args.names, *args.only.split(",")] if n.strip()]
    unknown = sorted(set(names) - set(ALL))
    if unknown:
        parser.error(
            f"--only: unknown benchmark(s) {', '.join(unknown)}; expected {', '.join(ALL)}"
        )
    args.selected = [n for n in ALL if n in names] if names else list(ALL)
    return args


def main(argv: list[str] | None = None) -> None:
    args = _parse(argv)
    print("torsim benchmarks on", machine()["cpu"], "—", ", ".join(args.selected), flush=True)
    results = {"machine": machine(), "date": datetime.now(UTC).isoformat()}
    wants_baseline = args.baseline.lower() != "none" and {"B1", "B6"} & set(args.selected)
    with contextlib.ExitStack() as stack:
        trees = [current_tree()]
        if wants_baseline:
            base = stack.enter_context(baseline_tree(args.baseline))
            if (b10_programme._native_dir(base.root) / "_coupling.cpp").exists():
                # a baseline with a compiled coupling runs it (a bare checkout has no build)
                results["baseline_coupling"] = b10_programme.ensure_compiled(base)
            trees.append(base)
        results["trees"] = {t.label: t.check_import() for t in trees}
        print("trees:", json.dumps(results["trees"]), flush=True)
        for name in args.selected:
            if name == "B1":
                results["B1"] = b1()
                if len(trees) == 2:
                    results["B1"]["against_baseline"] = b1_against(trees)
            elif name == "B2":
                results["B2"] = b2(results.get("B1"))
            elif name == "B6":
                results["B6"] = b6(trees)
            elif name == "B10":
                results["B10"] = b10_programme.b10(args.b10_baseline)
            else:
                results[name] = {"B3": b3, "B4": b4, "B5": b5, "B7": b7, "B9": fmu_loop.b9}[name]()
            print(name, json.dumps(results[name]), flush=True)
    RESULTS.mkdir(exist_ok=True)
    suffix = "" if args.selected == list(ALL) else "-" + "-".join(args.selected)
    path = RESULTS / f"{datetime.now(UTC):%Y-%m-%d}{suffix}.json"
    path.write_text(json.dumps(results, indent=2))
    for row in _rows(results, trees):
        print(f"{row[0]:44s} {row[1]:>16s}   {row[2]}")
    print("written to", path)


def _rows(r: dict, trees: list[Tree]) -> list[tuple[str, str, str]]:
    rows = []
    if "B1" in r:
        b = r["B1"]
        rows.append(
            (
                "B1 acceleration 20 s (median of 5)",
                f"{b['wall_s_median']:.2f} s",
                f"real-time factor {b['real_time_factor']:.1f}; "
                f"{b['speed_up_over_baseline']:.2f}× the per-step-Jacobian policy "
                f"({b['baseline_jacobian_every_step_s_median']:.2f} s)",
            )
        )
        if "against_baseline" in b:
            a = b["against_baseline"]
            now, then = (a[t.label]["wall_s_median"] for t in trees)
            rows.append(
                (
                    f"B1 against {trees[1].label}",
                    f"{now:.2f} / {then:.2f} s",
                    f"current / baseline = {a['ratio_current_over_baseline']:.2f} (target ≤ 0.5)",
                )
            )
        t = b["transient_creep"]
        rows.append(
            (
                "B1 same run, transient creep",
                f"{t['wall_s_median']:.2f} s",
                f"{t['ratio_to_steady']:.2f}× the steady law; v(20 s) {t['speed_end_kmh']:.1f} "
                f"km/h, {t['max_total_tangential_force_kn']:.1f} kN, "
                f"{t['controller_switches']} switches",
            )
        )
    if "B2" in r:
        b = r["B2"]
        a = b["agreement_with_explicit"]["torsim"]
        ens = b["axle_torque_peak_ensemble"]
        rows.append(
            (
                "B2 explicit compiled reference (median of 5)",
                f"{b['explicit']['wall_s_median']:.3f} s",
                f"torsim / reference = {b['ratio_torsim_over_explicit']:.1f} (target ≤ 4.5); "
                f"v(20 s) {100 * a['speed_end_rel']:.3f} %, max force "
                f"{100 * a['max_force_rel']:.4f} %, switches {a['controller_switches']}, "
                f"axle torque first 9.5 s {100 * a['first_9_5_s_axle_torque_max_diff_rel']:.1f} "
                f"%, peak medians {100 * ens['torsim_over_explicit_median_rel']:.1f} % apart",
            )
        )
        rows.append(
            (
                "B2 SDIRK2 compiled reference (median of 5)",
                f"{b['sdirk2']['wall_s_median']:.3f} s",
                f"torsim / reference = {b['ratio_torsim_over_sdirk2']:.1f}",
            )
        )
    if "B3" in r:
        b = r["B3"]
        d = b["dask_cluster"]
        rows.append(
            (
                "B3 adhesion_drop runner, 1 → 2 workers",
                f"{b['wall_s_1_worker']:.1f} → {b['wall_s_2_workers']:.1f} s",
                f"speed-up {b['speed_up']:.2f} (whole command {b['cli_speed_up']:.2f})",
            )
        )
        rows.append(
            (
                "B3 same on a Dask cluster, 1 → 2 workers",
                f"{d['1_worker']['runner_wall_s_median']:.1f} → "
                f"{d['2_workers']['runner_wall_s_median']:.1f} s",
                f"speed-up {d['speed_up']:.2f} (whole command {d['cli_speed_up']:.2f}); "
                f"identical to the local run: {d['identical_to_local']}",
            )
        )
    if "B4" in r:
        rows.append(
            (
                "B4 one worker peak RSS",
                f"{r['B4']['worker_peak_rss_mb']:.0f} MB",
                f"wet_intervals DB {r['B4']['wet_intervals_db_mb']:.2f} MB",
            )
        )
    if "B5" in r:
        rows.append(
            (
                "B5 Polach force per scalar call",
                f"{r['B5']['fast_force_us']:.2f} µs",
                f"plain method {r['B5']['force_us']:.2f} µs",
            )
        )
    if "B7" in r:
        b = r["B7"]
        rows.append(
            (
                "B7 br120_loco 20 s (4 wheelsets), median of 5",
                f"{b['four_wheelsets_s_median']:.2f} s",
                f"1 wheelset {b['one_wheelset_s_median']:.2f} s: "
                f"{b['ratio_four_over_one']:.2f}× (target ≤ 4.5)",
            )
        )
        p, c = b["python_coupling"], b["cpu"]
        rows.append(
            (
                "B7 compiled coupling's speed-up, 1 / 4 ws",
                f"{p['speed_up_one_wheelset']:.2f}× / {p['speed_up_four_wheelsets']:.2f}×",
                f"Python coupling {p['one_wheelset_s_median']:.2f} s / "
                f"{p['four_wheelsets_s_median']:.2f} s (target: the same)",
            )
        )
        rows.append(
            (
                "B7 in CPU time: 4 / 1 ws; speed-up 1 / 4 ws",
                f"{c['ratio_four_over_one']:.2f}×",
                f"{c['four_wheelsets_s_median']:.2f} s / {c['one_wheelset_s_median']:.2f} s; "
                f"{c['speed_up_one_wheelset']:.2f}× / {c['speed_up_four_wheelsets']:.2f}×",
            )
        )
    if "B6" in r:
        for name in ("wet_intervals", "adhesion_drop"):
            b = r["B6"][name]
            now = b[trees[0].label]
            text = f"{now['cases_per_minute']:.0f} cases/min"
            if "throughput_current_over_baseline" in b:
                then = b[trees[1].label]
                text += (
                    f"; baseline {then['wall_s_median']:.1f} s, {then['cases_per_minute']:.0f} "
                    f"cases/min: {b['throughput_current_over_baseline']:.2f}× (target ≥ 1.8)"
                )
            rows.append(
                (f"B6 {name}, whole command, 2 workers", f"{now['wall_s_median']:.1f} s", text)
            )
    if "B9" in r:
        rows += fmu_loop.rows(r["B9"])
    if "B10" in r:
        rows += b10_programme.rows(r["B10"])
    return rows


if __name__ == "__main__":
    main()
