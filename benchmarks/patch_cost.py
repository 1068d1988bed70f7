"""The transient patch's cost in the coupled run (issue 34: the 20 s acceleration run at most
3× the steady law's): writes benchmarks/results/<date>-patch-cost.json and prints it.

    .venv/bin/python -m benchmarks.patch_cost [--repeats 3] [--duration 20]

br120, ``acceleration`` (20 s simulated, h = 1e-4 s) under three set-ups, interleaved (one
run of each in turn, so that a busy spell of the shared machine hits all three), medians of
``--repeats``: the steady Polach law with the compiled coupling (what a run takes by
default), the steady law with the Python coupling (``coupling="python"``: the share of the
ratio that is the coupling's language, not the patch) and the patch
(``contact.model = "transient_patch"``, default grid; the Python coupling, the compiled patch
step). Wall and CPU time (process time: less affected by the other jobs). Then one more
patch run under cProfile: where its time goes, and the patch's counters (trial steps,
commits) from the run's metadata.
"""

from __future__ import annotations

import argparse
import cProfile
import datetime
import io
import json
import platform
import pstats
import statistics
import time
from pathlib import Path

from torsim.config.parameters import load_vehicle
from torsim.config.scenario import load_scenario
from torsim.run.simulation import Simulation

ROOT = Path(__file__).parent.parent
SETUPS = {
    "steady_compiled": ([], {}),
    "steady_python": ([], {"coupling": "python"}),
    "patch": ([("contact.model", "transient_patch")], {}),
}


def timed(vehicle_set: list, options: dict, duration: float) -> dict:
    """One run's wall and CPU time [s] and what it did."""
    vehicle = load_vehicle("br120", vehicle_set)
    scenario = load_scenario("acceleration", [("duration", duration)])
    wall, cpu = time.perf_counter(), time.process_time()
    result = Simulation(vehicle, scenario, **options).run()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    summary = result.summary()
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "coupling": result.metadata["solver"]["coupling"],
        "step_reductions": result.metadata["solver"]["step_reductions"],
        "speed_end_kmh": summary["speed_end_kmh"],
        "axle_torque_peak_nm": summary["axle_torque_peak_nm"],
        "contact": result.metadata["contact"],
    }


def _relative(path: str) -> str:
    """A profiled file's path inside the package (no path of the machine in the results)."""
    parts = Path(path).parts
    return "/".join(parts[parts.index("torsim") :]) if "torsim" in parts else Path(path).name


def profile_patch(duration: float, top: int = 15) -> dict:
    """The patch run under cProfile: the ``top`` functions by own time, and the counters."""
    vehicle_set, options = SETUPS["patch"]
    profiler = cProfile.Profile()
    profiler.enable()
    run = timed(vehicle_set, options, duration)
    profiler.disable()
    text = io.StringIO()
    stats = pstats.Stats(profiler, stream=text)
    stats.sort_stats("tottime").print_stats(top)
    total = sum(v[2] for v in stats.stats.values())  # type: ignore[attr-defined]
    rows = sorted(stats.stats.items(), key=lambda kv: -kv[1][2])[:top]  # type: ignore[attr-defined]
    return {
        "run": run,
        "profiled_total_s": total,
        "top_by_own_time": [
            {
                "function": f"{_relative(path)}:{line}({name})",
                "calls": c[1],
                "own_s": c[2],
                "share": c[2] / total,
            }
            for (path, line, name), c in rows
        ],
        "text": text.getvalue(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=20.0, help="simulated [s]")
    args = parser.parse_args()
    runs: dict[str, list[dict]] = {name: [] for name in SETUPS}
    for i in range(args.repeats):  # interleaved
        for name, (vehicle_set, options) in SETUPS.items():
            runs[name].append(timed(vehicle_set, options, args.duration))
            print(f"repeat {i + 1} {name}: {runs[name][-1]['wall_s']:.1f} s wall", flush=True)
    medians = {
        name: {k: statistics.median(r[k] for r in rs) for k in ("wall_s", "cpu_s")}
        for name, rs in runs.items()
    }
    steady = medians["steady_compiled"]
    result = {
        "date": datetime.date.today().isoformat(),
        "machine": f"{platform.machine()}, {platform.python_version()}; 2 cores shared, loaded",
        "scenario": f"acceleration, br120, {args.duration:g} s simulated, h = 1e-4 s",
        "repeats": args.repeats,
        "medians": medians,
        "ratio_patch_to_steady_wall": medians["patch"]["wall_s"] / steady["wall_s"],
        "ratio_patch_to_steady_cpu": medians["patch"]["cpu_s"] / steady["cpu_s"],
        "ratio_python_coupling_to_compiled_cpu": medians["steady_python"]["cpu_s"]
        / steady["cpu_s"],
        "ratio_patch_to_steady_python_cpu": medians["patch"]["cpu_s"]
        / medians["steady_python"]["cpu_s"],
        "runs": runs,
    }
    profile = profile_patch(args.duration)
    print(profile.pop("text"))
    result["profile"] = profile
    out = ROOT / "benchmarks" / "results" / f"{result['date']}-patch-cost.json"
    out.write_text(json.dumps(result, indent=1, default=float) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k not in ("runs", "profile")}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
