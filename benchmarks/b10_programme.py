"""B10: the test-ride programme's cost, and where one wet ride's time goes (issue 35).

    .venv/bin/python -m benchmarks.b10_programme [--rides 4] [--baseline 90a31d7|none]
        [--vehicles br120_loco,br120] [--repeats 1] [--no-profile]
    .venv/bin/python -m benchmarks.run --only B10

The programme: the shipped max_torque programme (torsim/campaigns/programmes/max_torque.toml)
copied with ``vehicle`` set to each of ``--vehicles`` and without its reference campaign (the
benchmark measures the rides), run by each tree's whole ``torsim study max-torque`` command
with ``--rides N`` (N rides per contact model, steady and transient) on 2 workers into a fresh
temporary SQLite database; this checkout and the baseline commit (benchmarks/trees.py)
interleaved, command by command. From the database: each ride's run time (the worker's
``run_case``: simulation and analysis, ``runs.wall_time_s``) and simulated time
(``runs.simulated_s``); from the command: its wall time and the CPU time of it and its workers.

Figures: **seconds of run time per simulated second per worker** (Σ run time / Σ simulated
time), rides per hour (rides / the command's wall time), run time per ride, and the
extrapolation to 1000 rides per contact model on 2 workers — an extrapolation from the
measured N, stated as such: the programme's speed levels are a cycle of four, so N a multiple
of 4 samples every level equally, as 1000 rides do. The baseline's rides are the same rides
(same draws): their run times are compared ride by ride, and whether the stored results are
identical (peak axle torque, v at the end, switches).

The profile (benchmarks/b10_profile.py; this checkout, in this process): every br120_loco ride
of the programme once more with Exudyn's solver counters and timers, the costliest per
simulated second (CPU: the workers' wall clocks measure the machine's other load) under
cProfile, beside the same ride without water and B7's case, the 20 s acceleration run of
br120_loco; the start-up of a worker (``python -X importtime``). ``--experiments``: the 20 km/h
rides under other Jacobian-renewal settings and output steps (two remedies tried).

Results go to benchmarks/results/<date>-B10.json and are printed as a table.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import resource
import shutil
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from datetime import UTC, datetime
from pathlib import Path

from benchmarks.b10_profile import jacobian_policies, output_steps, profile, ride_case
from benchmarks.trees import CURRENT_ROOT, Tree, baseline_tree, current_tree

RESULTS = Path(__file__).parent / "results"
BASELINE = "90a31d7"  # main when issue 35 was filed
VEHICLES = ("br120_loco", "br120")
RIDES = 4  # per contact model: one ride per speed level of the programme's cycle
WORKERS = 2
EXTRAPOLATED_RIDES = 1000  # per contact model


# ------------------------------------------------------------------ the programme, whole command


def _native_dir(root: Path) -> Path:
    """The compiled coupling's package in a tree: torsim/run/native (the house layout) or
    torsim/native (a baseline before it)."""
    new = root / "torsim" / "run" / "native"
    return new if new.is_dir() else root / "torsim" / "native"


def ensure_compiled(tree: Tree) -> str:
    """The tree's compiled coupling, built if missing (a baseline worktree is a bare checkout:
    without it the baseline would run the Python coupling). Where the extension's sources and
    setup.py are the same as this checkout's, this checkout's build is copied (the same
    compiler and flags: the same binary); else ``pip wheel`` builds the tree (its own build
    requirements, pyproject.toml, in pip's isolated build environment) and the extension is
    taken from the wheel. Returns the tree's ``torsim.native.status()`` as its processes see
    it."""
    native, ours = _native_dir(tree.root), _native_dir(CURRENT_ROOT)
    if not list(native.glob("_coupling*.so")):
        package = native.relative_to(tree.root).as_posix()  # torsim/native or torsim/run/native
        # the tree's sources beside this checkout's (each in its own layout's package)
        sources = (
            (native / "_coupling.cpp", ours / "_coupling.cpp"),
            (tree.root / "setup.py", CURRENT_ROOT / "setup.py"),
        )
        same = all(a.exists() and a.read_bytes() == b.read_bytes() for a, b in sources)
        built = list(ours.glob("_coupling*.so"))
        if same and built:
            shutil.copy2(built[0], native / built[0].name)
        else:  # pip builds a wheel with the tree's own build requirements, isolated
            folder = Path(tempfile.mkdtemp(prefix="torsim-wheel-"))
            build = [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(folder)]
            subprocess.run([*build, str(tree.root)], check=True, capture_output=True)
            with zipfile.ZipFile(next(folder.glob("*.whl"))) as wheel:
                for name in wheel.namelist():
                    if name.startswith(f"{package}/_coupling") and name.endswith(".so"):
                        (native / Path(name).name).write_bytes(wheel.read(name))
            shutil.rmtree(folder, ignore_errors=True)
    module = native.relative_to(tree.root).as_posix().replace("/", ".")
    probe = [sys.executable, "-c", f"import {module} as n; print(n.status())"]
    where = {"env": tree.env(), "cwd": tree.root, "check": True}
    return subprocess.run(probe, capture_output=True, text=True, **where).stdout.strip()


def programme_file(tree: Tree, vehicle: str, folder: Path) -> Path:
    """The tree's shipped max_torque programme with ``vehicle`` and no reference campaign."""
    shipped = next(tree.root.glob("torsim/**/programmes/max_torque.toml"))
    text = shipped.read_text(encoding="utf-8")
    text = re.sub(r'(?m)^vehicle = ".*"$', f'vehicle = "{vehicle}"', text)
    text = re.sub(r"(?m)^reference = .*$", "", text)
    path = folder / f"b10_{vehicle}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def run_command(tree: Tree, vehicle: str, rides: int, workers: int) -> dict:
    """The tree's whole ``torsim study max-torque`` for ``vehicle`` into a fresh database:
    wall and CPU time of the command (its workers included) and the stored rides."""
    folder = Path(tempfile.mkdtemp(prefix="torsim-b10-"))
    programme, db = programme_file(tree, vehicle, folder), folder / "b10.db"
    command = [sys.executable, "-m", "torsim.cli.main", "study", "max-torque"]
    command += ["--programme", str(programme), "--rides", str(rides), "--db", str(db)]
    command += ["--workers", str(workers), "--bootstrap", "50", "--json"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(command, env=tree.env(), cwd=tree.root, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    runs = stored_rides(db)
    if not runs:
        raise SystemExit(f"{tree.label}, {vehicle}: no ride stored:\n{done.stderr[-2000:]}")
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "exit_code": done.returncode,  # the study's analysis of N rides may refuse; rides stay
        "programme": str(programme),
        "db": str(db),
        "runs": runs,
    }


def stored_rides(db: Path) -> list[dict]:
    """Every stored ride: contact model (from the block's name), ride, status, run time [s],
    simulated time [s], speed level [km/h] and what is compared with the baseline."""
    if not db.exists():
        return []
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        rows = con.execute(
            "select c.name, r.case_index, r.status, r.wall_time_s, r.simulated_s, r.speed_kmh,"
            " r.axle_torque_peak_nm, r.speed_end_kmh, r.controller_switches"
            " from runs r join campaigns c on c.id = r.campaign_id"
        ).fetchall()
    finally:
        con.close()
    out = []
    for name, index, status, wall, simulated, kmh, peak, v_end, switches in rows:
        model, first = name.split(".")[2], int(name.split(".")[3][1:].split("-")[0])
        out.append(
            {
                "model": model,
                "ride": first + index,
                "status": status,
                "run_s": wall,
                "stored_simulated_s": simulated,  # the scenario's end time (see simulated_time)
                "speed_kmh": kmh,
                "result": [peak, v_end, switches],
            }
        )
    return sorted(out, key=lambda r: (r["model"], r["ride"]))


def simulated_time(programme_path: str, commands: list[dict]) -> None:
    """Each ride's simulated time [s] as Exudyn integrates it (``Simulation.end_time``: until
    the *last* wheelset has passed the spraying) and its run time per simulated second, into
    the rides of ``commands``. The database's ``runs.simulated_s`` is the scenario's end time
    (the first wheelset's): for br120_loco it leaves out the vehicle's length / V."""
    import torsim

    end: dict[tuple[str, int], float] = {}
    for command in commands:
        for r in command["runs"]:
            key = (r["model"], r["ride"])
            if key not in end:
                end[key] = torsim.Simulation(*ride_case("", programme_path, *key)).end_time
            r["simulated_s"] = end[key]
            r["cost_per_simulated_s"] = r["run_s"] / end[key] if r["run_s"] else None


def summarise(command: dict, workers: int) -> dict:
    """The figures of one command: rates overall and per contact model, the extrapolation."""
    runs = [r for r in command["runs"] if r["status"] == "done"]
    run_s = sum(r["run_s"] for r in runs)
    simulated = sum(r["simulated_s"] for r in runs)
    per_model = {}
    for model in sorted({r["model"] for r in runs}):
        mine = [r for r in runs if r["model"] == model]
        m_run, m_sim = sum(r["run_s"] for r in mine), sum(r["simulated_s"] for r in mine)
        costs = [r["cost_per_simulated_s"] for r in mine]
        per_model[model] = {
            "rides": len(mine),
            "simulated_s": m_sim,
            "run_s": m_run,
            "run_s_per_ride_mean": m_run / len(mine),
            "s_per_simulated_s_per_worker": m_run / m_sim,
            "cost_per_simulated_s_range": [min(costs), max(costs)],
        }
    # 1000 rides per model: each model's mean run time per ride over the N measured, the
    # work shared perfectly by the workers; and from the command's wall time per ride (its
    # start-up and the idle tail of each block included, as they were for N)
    work = sum(EXTRAPOLATED_RIDES * m["run_s_per_ride_mean"] for m in per_model.values())
    return {
        "rides": len(runs),
        "failed": len(command["runs"]) - len(runs),
        "simulated_s": simulated,
        "stored_simulated_s": sum(r["stored_simulated_s"] for r in runs),
        "run_s": run_s,
        "s_per_simulated_s_per_worker": run_s / simulated,
        "run_s_per_ride_mean": run_s / len(runs),
        "wall_s": command["wall_s"],
        "cpu_s": command["cpu_s"],
        "cpu_s_per_simulated_s": command["cpu_s"] / simulated,
        "rides_per_hour": 3600.0 * len(runs) / command["wall_s"],
        "worker_busy_fraction": run_s / (workers * command["wall_s"]),
        "per_model": per_model,
        "extrapolated_1000_rides_per_model_h": {
            "from_run_time": work / workers / 3600.0,
            "from_cpu_time": len(per_model)
            * EXTRAPOLATED_RIDES
            * command["cpu_s"]
            / len(runs)
            / workers
            / 3600.0,
            "from_command_wall": len(per_model)
            * EXTRAPOLATED_RIDES
            * command["wall_s"]
            / len(runs)
            / 3600.0,
            "basis": f"the measured N = {len(runs) // max(len(per_model), 1)} rides per model "
            f"on {workers} workers: from_run_time = 1000 × the mean run time per ride of each "
            "model / workers (perfect load balance, no start-up); from_cpu_time = the "
            "command's CPU time per ride (workers, start-up and analysis included) × 1000 rides "
            "per model / workers: the machine to ourselves; from_command_wall = the command's "
            "wall time per ride × 1000 rides per model",
        },
    }


def against(current: dict, baseline: dict) -> dict:
    """Ride by ride, the same rides of the two trees: run-time ratios and identical results;
    the commands' CPU-time ratio (less disturbed by the machine's other load)."""
    then = {(r["model"], r["ride"]): r for r in baseline["runs"]}
    ratios, different = [], []
    for r in current["runs"]:
        b = then.get((r["model"], r["ride"]))
        if b is None or r["status"] != "done" or b["status"] != "done":
            continue
        ratios.append(r["run_s"] / b["run_s"])
        if r["result"] != b["result"]:
            different.append({"model": r["model"], "ride": r["ride"], "now": r["result"]})
            different[-1]["baseline"] = b["result"]
    return {
        "cpu_time_ratio": current["cpu_s"] / baseline["cpu_s"],
        "run_time_ratio_median": statistics.median(ratios) if ratios else None,
        "run_time_ratios": ratios,
        "identical_results": not different,
        "different": different,
    }


def programme(trees: list[Tree], vehicles=VEHICLES, rides=RIDES, workers=WORKERS, repeats=1):
    """Each vehicle's programme in each tree, interleaved command by command."""
    commands: dict[str, dict[str, list[dict]]] = {v: {t.label: [] for t in trees} for v in vehicles}
    for _ in range(repeats):
        for vehicle in vehicles:
            for tree in trees:
                print(f"B10 {vehicle}, {tree.label}: {rides} rides per model …", flush=True)
                commands[vehicle][tree.label].append(run_command(tree, vehicle, rides, workers))
    out: dict = {"rides_per_model": rides, "workers": workers, "repeats": repeats}
    for vehicle in vehicles:
        mine = commands[vehicle]
        simulated_time(mine[trees[0].label][0]["programme"], [c for v in mine.values() for c in v])
        out[vehicle] = {}
        for tree in trees:
            done = commands[vehicle][tree.label]
            summaries = [summarise(c, workers) for c in done]
            best = min(range(len(done)), key=lambda i: summaries[i]["run_s"])  # least disturbed
            out[vehicle][tree.label] = {
                **summaries[best],
                "s_per_simulated_s_per_worker_all": [
                    s["s_per_simulated_s_per_worker"] for s in summaries
                ],
                "exit_code": done[best]["exit_code"],
                "runs": done[best]["runs"],
                "programme": done[best]["programme"],
            }
        if len(trees) == 2:
            now, then = (out[vehicle][t.label] for t in trees)
            out[vehicle]["against_baseline"] = against(now, then)
    out["trees"] = [t.label for t in trees]
    return out


def experiments(rides=(("steady", 1), ("transient", 1))) -> dict:
    """Two remedies tried on br120_loco's programme rides ``rides`` (model, ride; the steady
    20 km/h ride renews its Jacobian most often, 0.52 a step, 2026-12-22): other Jacobian
    renewal settings (``jacobian_policies``) and coarser output (``output_steps``, the first
    ride only)."""
    programme_path = programme_file(current_tree(), "br120_loco", Path(tempfile.mkdtemp()))
    cases = {f"{m} ride {r}": ride_case("", str(programme_path), m, r) for m, r in rides}
    first = next(iter(cases))
    return {
        "jacobian_policies": {name: jacobian_policies(*case) for name, case in cases.items()},
        "output_steps": {first: output_steps(*cases[first])},
    }


def b10(
    baseline: str = BASELINE,
    rides: int = RIDES,
    vehicles=VEHICLES,
    repeats: int = 1,
    with_profile: bool = True,
    keep=lambda partial: None,
) -> dict:
    """B10: this checkout against ``baseline`` ('none': alone), then the profile;
    ``keep(result)`` is called with the programme's numbers before the profile runs."""
    with contextlib.ExitStack() as stack:
        trees = [current_tree()]
        if baseline.lower() != "none":
            trees.append(stack.enter_context(baseline_tree(baseline)))
        imports = {t.label: t.check_import() for t in trees}
        coupling = {t.label: ensure_compiled(t) for t in trees}
        print("B10 coupling:", json.dumps(coupling), flush=True)
        out = programme(trees, vehicles, rides, WORKERS, repeats)
        out |= {"torsim_file": imports, "coupling": coupling, "load_average": [list(_load())]}
        keep(out)
        if with_profile and "br120_loco" in vehicles:
            out["profile"] = profile(out, trees[0])
        out["load_average"].append(list(_load()))
    return _without_paths(out)


def rows(r: dict) -> list[tuple[str, str, str]]:
    out = []
    for vehicle in [v for v in VEHICLES if v in r]:
        for label in r["trees"]:
            s = r[vehicle][label]
            x = s["extrapolated_1000_rides_per_model_h"]
            models = "; ".join(
                f"{m} {p['s_per_simulated_s_per_worker']:.3f}" for m, p in s["per_model"].items()
            )
            out.append(
                (
                    f"B10 {vehicle} programme, {label.split()[0]}",
                    f"{s['cpu_s_per_simulated_s']:.3f} s/s CPU",
                    f"CPU per simulated s, whole command; run time per simulated s per worker "
                    f"{s['s_per_simulated_s_per_worker']:.3f} ({models}); {s['rides']} rides, "
                    f"{s['simulated_s']:.1f} s simulated, {s['rides_per_hour']:.0f} rides/h; "
                    f"1000 rides per model on 2 workers ≈ {x['from_cpu_time']:.2f} h from CPU, "
                    f"{x['from_run_time']:.2f} h from run time, {x['from_command_wall']:.2f} h "
                    f"from wall (extrapolated from N = {r['rides_per_model']})",
                )
            )
        if "against_baseline" in r[vehicle]:
            a = r[vehicle]["against_baseline"]
            out.append(
                (
                    f"B10 {vehicle}: current / baseline per ride",
                    f"{a['cpu_time_ratio']:.2f} CPU",
                    f"run time per ride, median of the ratios {a['run_time_ratio_median']:.2f}; "
                    f"identical results: {a['identical_results']}",
                )
            )
    if "profile" in r:
        p = r["profile"]
        every = p["every_ride"]

        def span(get) -> str:
            values = [get(c) for c in every]
            return f"{min(values):.3g}–{max(values):.3g}"

        out.append(
            (
                f"B10 profile: every br120_loco ride ({len(every)})",
                span(lambda c: c["per_simulated_s"]["run_and_analysis_cpu_s"]) + " s/s",
                "CPU per simulated s, run and analysis; run alone "
                + span(lambda c: c["per_simulated_s"]["run_cpu_s"])
                + "; Newton it./step "
                + span(lambda c: c["per_step"]["newton_iterations"])
                + ", Jacobians/step "
                + span(lambda c: c["per_step"]["jacobian_renewals"])
                + f", step reductions {sum(c['step_reductions'] for c in every)} in all",
            )
        )
        for case in (p["ride"], p["dry"], p["acceleration"]):
            ps, st = case["per_simulated_s"], case["per_step"]
            out.append(
                (
                    f"B10 profile: {case['case']}",
                    f"{ps['run_cpu_s']:.3f} s/s CPU",
                    f"run; with the events analysis {ps['run_and_analysis_cpu_s']:.3f} s/s; "
                    f"{st['newton_iterations']:.2f} Newton it./step, "
                    f"{st['jacobian_renewals']:.3f} Jacobians/step, "
                    f"{case['step_reductions']} step reductions, "
                    f"{case['counters']['currentStepIndex']} steps",
                )
            )
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.b10_programme", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--rides", type=int, default=RIDES, help="rides per contact model")
    parser.add_argument("--baseline", default=BASELINE, help="commit, or 'none'")
    parser.add_argument("--vehicles", default=",".join(VEHICLES))
    parser.add_argument("--repeats", type=int, default=1, help="commands per vehicle and tree")
    parser.add_argument("--no-profile", action="store_true", help="skip the profile")
    parser.add_argument(
        "--experiments",
        action="store_true",
        help="also: br120_loco's 20 km/h rides under other Jacobian-renewal settings and "
        "output steps",
    )
    args = parser.parse_args(argv)
    if args.rides < 1 or args.repeats < 1:
        parser.error("--rides and --repeats must be at least 1")
    from benchmarks.machine import machine

    results: dict = {"machine": machine(), "date": datetime.now(UTC).isoformat()}
    vehicles = tuple(v.strip() for v in args.vehicles.split(",") if v.strip())

    def keep(partial: dict) -> None:  # the programme's numbers kept if the profile fails
        _write({**results, "B10": partial})

    results["B10"] = b10(
        args.baseline, args.rides, vehicles, args.repeats, not args.no_profile, keep
    )
    if args.experiments:
        results["B10"]["experiments"] = experiments()
    path = _write(results)
    for row in rows(results["B10"]):
        print(f"{row[0]:44s} {row[1]:>16s}   {row[2]}")
    print("written to", path)


def _write(results: dict) -> Path:
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"{datetime.now(UTC):%Y-%m-%d}-B10.json"
    path.write_text(json.dumps(_without_paths(results), indent=2))
    return path


def _without_paths(value, key: str = ""):
    """``value`` with this machine's paths cut to what names the file: a programme copy
    (``programme``) and each tree's torsim/__init__.py (``torsim_file``, checked in-process
    to lie in the tree's root)."""
    if key == "torsim_file" and isinstance(value, dict):
        return {k: "/".join(Path(v).parts[-2:]) for k, v in value.items()}
    if key == "programme" and isinstance(value, str):
        return Path(value).name
    if isinstance(value, dict):
        return {k: _without_paths(v, k) for k, v in value.items()}
    if isinstance(value, list):
        return [_without_paths(v) for v in value]
    return value


def _load() -> tuple[float, float, float]:
    return os.getloadavg()


if __name__ == "__main__":
    main()
