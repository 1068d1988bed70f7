"""torsim benchmarks B1–B6 (run on demand, not part of the test suite).

    .venv/bin/pip install -e ".[bench,dask]" && .venv/bin/python -m benchmarks.run

B1  acceleration scenario, 20 s simulated, at the converged step: wall time (median of 5 runs)
    and real-time factor; beside it, in the same loop, the run with transient creep
    (``contact.transient = true``) and the former Newton policy;
B2  the same equations in an independent compiled reference (benchmarks/reference_numba.py),
    each at its own converged step: the ratio torsim / reference and how far the results agree;
B3  the adhesion_drop campaign (20 runs) with 1 and 2 workers: wall time and speed-up;
B4  peak RSS of one worker running one case, and the database size after wet_intervals;
B5  Polach force per scalar call (µs), the user-function path and the plain method;
B6  campaign throughput: the whole `torsim campaign run` command on 2 workers for
    adhesion_drop and wet_intervals (the main job; target: wet_intervals within 2 minutes),
    wall time (median of 3) and cases per minute.

Timings are medians, ratios are taken within the same run. Results are printed as a table and
written to benchmarks/results/<date>.json with a description of the machine.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from datetime import UTC, datetime
from pathlib import Path

import exudyn

import torsim
from torsim.campaigns.spec import expand_cases, load_campaign
from torsim.model.contact import PolachLaw, contact_patch, load_condition
from torsim.model.parameters import load_vehicle
from torsim.scenario import load_scenario
from torsim.simulation import Simulation

RESULTS = Path(__file__).parent / "results"


def machine() -> dict:
    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu or platform.processor(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "torsim": torsim.__version__,
        "exudyn": exudyn.config.Version(),
    }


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
        "step_halving": {
            "speed_end_rel": _rel(summary["speed_end_kmh"], fine["speed_end_kmh"]),
            "axle_torque_peak_rel": _rel(
                summary["axle_torque_peak_nm"], fine["axle_torque_peak_nm"]
            ),
        },
    }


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


def b2(torsim_b1: dict, repeats: int = 5) -> dict:
    from benchmarks.reference_numba import reference_run

    veh, sc = load_vehicle(), load_scenario("acceleration")
    reference_run(veh, load_scenario("acceleration", [("duration", 0.01)]))  # JIT compile
    runs = [reference_run(veh, sc, step=1e-4) for _ in range(repeats)]
    fine = reference_run(veh, sc, step=5e-5)
    wall = statistics.median(r["wall_time_s"] for r in runs)
    ref = runs[0]
    perturbations = [k * 1e-4 for k in range(-4, 5)]
    ours = _peak_ensemble(lambda s: _timed_run(veh, s)[1]["axle_torque_peak_nm"], perturbations)
    theirs = _peak_ensemble(
        lambda s: reference_run(veh, s, step=1e-4)["axle_torque_peak_nm"], perturbations
    )
    # before the switching sequences part (the window of tests/test_reference.py): the same
    # trajectory, compared sample by sample
    early = load_scenario("acceleration", [("duration", 9.5)])
    ours_axle = Simulation(veh, early).run().data["axle_torque"].to_numpy()
    ref_axle = reference_run(veh, early, step=1e-4)["series"][:, 5]
    n = min(len(ours_axle), len(ref_axle))
    early_diff = max(abs(a - b) for a, b in zip(ours_axle[:n], ref_axle[:n], strict=True))
    early_diff /= max(abs(ref_axle[:n]))
    return {
        "reference_wall_s_median": wall,
        "reference_step_s": 1e-4,
        "reference_method": "SDIRK2 (Alexander), fixed step, Newton with analytic Jacobian",
        "ratio_torsim_over_reference": torsim_b1["wall_s_median"] / wall,
        "ratio_note": "torsim: whole run() incl. set-up and post-processing; reference: its "
        "integration loop only",
        "reference_convergence": {
            "speed_end_rel": _rel(ref["speed_end_kmh"], fine["speed_end_kmh"]),
            "axle_torque_peak_rel": _rel(ref["axle_torque_peak_nm"], fine["axle_torque_peak_nm"]),
        },
        "agreement": {
            "speed_end_rel": _rel(torsim_b1["speed_end_kmh"], ref["speed_end_kmh"]),
            "max_force_rel": _rel(
                torsim_b1["max_total_tangential_force_kn"], ref["max_total_tangential_force_kn"]
            ),
            "axle_torque_peak_rel": _rel(
                torsim_b1["axle_torque_peak_nm"], ref["axle_torque_peak_nm"]
            ),
            "axle_torque_peak_median_rel": _rel(ours["median_nm"], theirs["median_nm"]),
            "axle_torque_first_9_5_s_max_diff_rel": float(early_diff),
        },
        "axle_torque_peak_ensemble": {
            "traction_perturbations": perturbations,
            "torsim": ours,
            "reference": theirs,
        },
        "reference_speed_end_kmh": ref["speed_end_kmh"],
        "reference_axle_torque_peak_nm": ref["axle_torque_peak_nm"],
    }


def _campaign_wall(name: str, workers: int) -> tuple[float, Path]:
    db = Path(tempfile.mkdtemp()) / "bench.db"
    start = time.perf_counter()
    subprocess.run(
        [
            sys.executable,
            "-m",
            "torsim.cli.main",
            "campaign",
            "run",
            name,
            "--db",
            str(db),
            "--workers",
            str(workers),
        ],
        check=True,
        capture_output=True,
    )
    return time.perf_counter() - start, db


def _runner_wall(workers: int) -> float:
    """The campaign runner alone (in this process, fresh database): what scales with cores."""
    from torsim.campaigns.runner import run_campaign
    from torsim.campaigns.spec import load_campaign
    from torsim.db.store import Store

    store = Store(str(Path(tempfile.mkdtemp()) / "bench.db"))
    start = time.perf_counter()
    report = run_campaign(load_campaign("adhesion_drop"), store, workers=workers)
    assert report.done == 20, report
    return time.perf_counter() - start


def b3(repeats: int = 3) -> dict:
    one = [_runner_wall(1) for _ in range(repeats)]
    two = [_runner_wall(2) for _ in range(repeats)]
    cli1 = [_campaign_wall("adhesion_drop", 1)[0] for _ in range(repeats)]
    cli2 = [_campaign_wall("adhesion_drop", 2)[0] for _ in range(repeats)]
    m1, m2 = statistics.median(one), statistics.median(two)
    c1, c2 = statistics.median(cli1), statistics.median(cli2)
    return {
        "runs": 20,
        "wall_s_1_worker": m1,
        "wall_s_2_workers": m2,
        "speed_up": m1 / m2,
        "cli_wall_s_1_worker": c1,
        "cli_wall_s_2_workers": c2,
        "cli_speed_up": c1 / c2,
        "note": "runner: run_campaign in-process; cli: whole `torsim campaign run` command "
        "including interpreter start and imports (~1.5 s fixed)",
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
    wall, db = _campaign_wall("wet_intervals", 2)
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


def b6(repeats: int = 3) -> dict:
    out = {}
    for name in ("adhesion_drop", "wet_intervals"):
        walls = [_campaign_wall(name, 2)[0] for _ in range(repeats)]
        wall = statistics.median(walls)
        cases = len(expand_cases(load_campaign(name)))
        out[name] = {
            "cases": cases,
            "wall_s_median": wall,
            "wall_s_all": walls,
            "cases_per_minute": 60.0 * cases / wall,
        }
    out["note"] = "whole command on 2 workers, fresh database, interpreter start included"
    return out


def main() -> None:
    print("torsim benchmarks on", machine()["cpu"], flush=True)
    results = {"machine": machine(), "date": datetime.now(UTC).isoformat()}
    results["B1"] = b1()
    print("B1", json.dumps(results["B1"]), flush=True)
    if sys.argv[1:] == ["B1"]:  # python -m benchmarks.run B1: the acceleration runs only
        return
    results["B2"] = b2(results["B1"])
    print("B2", json.dumps(results["B2"]), flush=True)
    results["B3"] = b3()
    print("B3", json.dumps(results["B3"]), flush=True)
    results["B4"] = b4()
    print("B4", json.dumps(results["B4"]), flush=True)
    results["B5"] = b5()
    print("B5", json.dumps(results["B5"]), flush=True)
    results["B6"] = b6()
    print("B6", json.dumps(results["B6"]), flush=True)
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"{datetime.now(UTC):%Y-%m-%d}.json"
    path.write_text(json.dumps(results, indent=2))
    r = results
    agree = r["B2"]["agreement"]
    rows = [
        (
            "B1 acceleration 20 s (median of 5)",
            f"{r['B1']['wall_s_median']:.2f} s",
            f"real-time factor {r['B1']['real_time_factor']:.1f}; "
            f"{r['B1']['speed_up_over_baseline']:.2f}× the per-step-Jacobian baseline "
            f"({r['B1']['baseline_jacobian_every_step_s_median']:.2f} s)",
        ),
        (
            "B1 same run, transient creep",
            f"{r['B1']['transient_creep']['wall_s_median']:.2f} s",
            f"{r['B1']['transient_creep']['ratio_to_steady']:.2f}× the steady law; "
            f"v(20 s) {r['B1']['transient_creep']['speed_end_kmh']:.1f} km/h, "
            f"{r['B1']['transient_creep']['max_total_tangential_force_kn']:.1f} kN, "
            f"{r['B1']['transient_creep']['controller_switches']} switches",
        ),
        (
            "B2 compiled reference (median of 5)",
            f"{r['B2']['reference_wall_s_median']:.2f} s",
            f"torsim / reference = {r['B2']['ratio_torsim_over_reference']:.1f}; axle torque "
            f"first 9.5 s within {100 * agree['axle_torque_first_9_5_s_max_diff_rel']:.1f} %, "
            f"20 s peak medians {100 * agree['axle_torque_peak_median_rel']:.1f} % apart",
        ),
        (
            "B3 adhesion_drop runner, 1 → 2 workers",
            f"{r['B3']['wall_s_1_worker']:.1f} → {r['B3']['wall_s_2_workers']:.1f} s",
            f"speed-up {r['B3']['speed_up']:.2f} (whole command {r['B3']['cli_speed_up']:.2f})",
        ),
        (
            "B4 one worker peak RSS",
            f"{r['B4']['worker_peak_rss_mb']:.0f} MB",
            f"wet_intervals DB {r['B4']['wet_intervals_db_mb']:.2f} MB",
        ),
        (
            "B5 Polach force per scalar call",
            f"{r['B5']['fast_force_us']:.2f} µs",
            f"plain method {r['B5']['force_us']:.2f} µs",
        ),
        (
            "B6 wet_intervals, whole command, 2 workers",
            f"{r['B6']['wet_intervals']['wall_s_median']:.1f} s",
            f"{r['B6']['wet_intervals']['cases_per_minute']:.0f} cases/min; adhesion_drop "
            f"{r['B6']['adhesion_drop']['cases_per_minute']:.0f} cases/min",
        ),
    ]
    for row in rows:
        print(f"{row[0]:40s} {row[1]:>16s}   {row[2]}")
    print("written to", path)


if __name__ == "__main__":
    main()
