"""The three contact models in the coupled run (docs/contact.md, "The coupled patch"): the
patch's grid study and the article's adhesion drop under each model; writes
benchmarks/results/<date>-patch-models.json and prints the tables.

    .venv/bin/python -m benchmarks.patch_models [--speeds 20,10,40] [--no-grid]

* **grid**: ``adhesion_step`` at 20 km/h, 70 % drop at 0.25 s, 0.5 s simulated, with the
  patch at 10 × 20, 20 × 40 and 40 × 80 (strips × elements): the first maximum of the total
  axle torque M_t and the peak |M_t| of the run, each grid's against the finest; the default
  (config/parameters.py, PATCH_STRIPS/PATCH_ELEMENTS) is the cheapest within 0.5 % on both.
* **models**: ``adhesion_step`` (1 s, 70 % drop at 0.25 s) at each speed under the steady
  Polach law, the relaxation (``contact.transient = true``) and the patch
  (``contact.model = "transient_patch"``, its default grid): per model the first maximum
  (total M_t there and the dynamic torque, M_t there − M_t before the drop), dt_max, the
  growth rate of the wheelset mode after the drop and the peak |M_t| of the run (the peak
  total axle torque) — all from ``torsional_events`` and ``Result.summary`` (the growth rate:
  ``event_growth_rate``, a log-linear fit of the Hilbert envelope of the 4th-order band-passed
  M_t around the wheelset mode, 0.1 s after the drop to 0.1 s before the window's end, in the
  linear range: below 30 % of the largest envelope where the swing grows more than 30-fold).

Each model's initial state is its own: the drive at 97 % of *its* adhesion maximum (the
patch's steady maximum is higher than Polach's and at about half the slip). Wall times are
the machine's at the time (2 shared cores, loaded by other jobs): they are quoted only in
benchmarks/patch_cost.py's interleaved medians.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import platform
import time
from pathlib import Path

from torsim.analysis.events import torsional_events
from torsim.config.parameters import load_vehicle
from torsim.config.scenario import load_scenario
from torsim.run.simulation import Simulation

ROOT = Path(__file__).parent.parent
MODELS = {
    "steady": [],
    "relaxation": [("contact.transient", True)],
    "patch": [("contact.model", "transient_patch")],
}
GRIDS = [(10, 20), (20, 40), (40, 80)]
DROP = [("adhesion_drop", 0.7)]


def drop_numbers(vehicle_set: list, speed_kmh: float, duration: float = 1.0) -> dict:
    """The adhesion drop's numbers of one run (module docstring) [Nm, s, 1/s]."""
    scenario = load_scenario(
        "adhesion_step", [*DROP, ("initial_speed_kmh", speed_kmh), ("duration", duration)]
    )
    wall = time.perf_counter()
    result = Simulation(load_vehicle("br120", vehicle_set), scenario).run()
    wall = time.perf_counter() - wall
    event = torsional_events(result)[0]
    return {
        "first_max_total_nm": event.mt_first_max,
        "first_max_dynamic_nm": event.mt_first_max - event.mt_before,
        "mt_before_nm": event.mt_before,
        "dt_max_s": event.dt_max,
        "growth_rate_1_s": event.growth_rate,
        "frequency_hz": event.frequency_hz,
        "peak_total_nm": result.summary()["axle_torque_peak_nm"],
        "initial_slip_m_s": float(result.data["slip_velocity_right"].iloc[0]),
        "coupling": result.metadata["solver"]["coupling"],
        "wall_s": wall,
    }


def grid_study() -> list[dict]:
    rows = []
    for strips, elements in GRIDS:
        grid = [("contact.patch_strips", strips), ("contact.patch_elements", elements)]
        numbers = drop_numbers(MODELS["patch"] + grid, 20.0, duration=0.5)
        rows.append({"strips": strips, "elements": elements, **numbers})
    finest = rows[-1]
    for row in rows:
        for key in ("first_max_total_nm", "peak_total_nm"):
            row[f"{key}_vs_finest"] = row[key] / finest[key] - 1.0
    return rows


def _fmt(x: float, scale: float = 1.0, digits: int = 2) -> str:
    return "—" if not math.isfinite(x) else f"{x / scale:.{digits}f}"


def print_models(table: dict) -> None:
    print(
        "| V [km/h] | model | first max M_t total [kNm] | dynamic [kNm] | dt_max [ms] "
        "| growth rate [1/s] | peak |M_t| [kNm] |"
    )
    print("|---|---|---|---|---|---|---|")
    for speed, models in table.items():
        for name, n in models.items():
            print(
                f"| {speed} | {name} | {_fmt(n['first_max_total_nm'], 1e3)} "
                f"| {_fmt(n['first_max_dynamic_nm'], 1e3)} | {_fmt(n['dt_max_s'], 1e-3, 1)} "
                f"| {_fmt(n['growth_rate_1_s'], 1, 1)} | {_fmt(n['peak_total_nm'], 1e3, 1)} |"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speeds", default="20", help="km/h, comma-separated")
    parser.add_argument("--no-grid", action="store_true", help="skip the grid study")
    args = parser.parse_args()
    wall = time.perf_counter()
    result: dict = {
        "date": datetime.date.today().isoformat(),
        "machine": f"{platform.machine()}, {platform.python_version()}; shared, loaded",
        "scenario": "adhesion_step, 70 % drop of the left wheel at 0.25 s, br120",
    }
    if not args.no_grid:
        result["grid"] = grid_study()
        for row in result["grid"]:
            print(
                f"grid {row['strips']} x {row['elements']}: first max "
                f"{row['first_max_total_nm']:.1f} Nm ({row['first_max_total_nm_vs_finest']:+.2%})"
                f", peak {row['peak_total_nm']:.1f} Nm ({row['peak_total_nm_vs_finest']:+.2%})"
                f", {row['wall_s']:.0f} s"
            )
    table: dict = {}
    for speed in [float(s) for s in args.speeds.split(",")]:
        table[f"{speed:g}"] = {name: drop_numbers(s, speed) for name, s in MODELS.items()}
        print_models({f"{speed:g}": table[f"{speed:g}"]})
    result["models"] = table
    result["wall_s"] = time.perf_counter() - wall
    out = ROOT / "benchmarks" / "results" / f"{result['date']}-patch-models.json"
    if out.exists():  # a second invocation (other speeds, --no-grid) adds to the day's file
        old = json.loads(out.read_text())
        old["models"] = {**old.get("models", {}), **table}
        result = {**old, **{k: v for k, v in result.items() if k != "models"}}
    out.write_text(json.dumps(result, indent=1, default=float) + "\n")
    print(f"wrote {out} in {result['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
