"""The programme's rides under the three contact models, ride by ride (docs/max_torque.md, "The
contact model"): from the database of

    torsim study max-torque --programme max_torque_three_models --db DB

(the shipped programme's rides, seed 2026, the same draws under every model — common random
numbers), the largest total axle torque of each ride per model, and per speed level the median
and range of the patch's over the steady law's and over the relaxation's. Writes
benchmarks/results/<date>-patch-programme.json and prints the table.

    .venv/bin/python -m benchmarks.patch_programme --db DB
"""

from __future__ import annotations

import argparse
import datetime
import json
import sqlite3
import statistics
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS = {"steady": "steady", "transient": "relaxation", "patch": "patch"}  # block → name
LEVELS = (10.0, 20.0, 40.0, 60.0)


def ride_peaks(db: Path) -> dict[int, dict]:
    """{ride: {"speed_kmh": V, model: peak [Nm]}} of every ride stored done under all three."""
    query = (
        "select c.name, r.case_index, r.speed_kmh, r.axle_torque_peak_nm from runs r "
        "join campaigns c on c.id = r.campaign_id where r.status = 'done' "
        "and c.name like 'max_torque.s2026.%'"
    )
    rides: dict[int, dict] = {}
    with sqlite3.connect(db) as con:
        for name, ride, speed, peak in con.execute(query):
            model = MODELS.get(name.split(".")[2])
            if model is not None:
                rides.setdefault(ride, {"speed_kmh": speed})[model] = peak
    return {k: v for k, v in rides.items() if all(m in v for m in MODELS.values())}


def by_level(rides: dict[int, dict]) -> dict[str, dict]:
    levels: dict[str, dict] = {}
    for ride, row in sorted(rides.items()):
        level = min(LEVELS, key=lambda v: abs(v - row["speed_kmh"]))
        levels.setdefault(f"{level:g}", {"rides": []})["rides"].append({"ride": ride, **row})
    for level in levels.values():
        rows = level["rides"]
        level["n"] = len(rows)
        for other in ("steady", "relaxation"):
            ratio = [r["patch"] / r[other] for r in rows]
            level[f"patch_over_{other}"] = {
                "median": statistics.median(ratio),
                "min": min(ratio),
                "max": max(ratio),
            }
        level["largest_nm"] = {m: max(r[m] for r in rows) for m in MODELS.values()}
    return levels


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.patch_programme", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--db", required=True, type=Path, help="the study's SQLite database")
    args = parser.parse_args(argv)
    levels = by_level(ride_peaks(args.db))
    result = {
        "date": datetime.date.today().isoformat(),
        "programme": "max_torque_three_models (the shipped max_torque's rides, seed 2026)",
        "peak": "runs.axle_torque_peak_nm: the largest |total axle torque| of the whole ride",
        "levels": levels,
    }
    for name, level in levels.items():
        s, r, big = level["patch_over_steady"], level["patch_over_relaxation"], level["largest_nm"]
        print(
            f"{name:>3s} km/h, N = {level['n']}: patch/steady {s['median']:.2f} "
            f"({s['min']:.2f}–{s['max']:.2f}), patch/relaxation {r['median']:.2f} "
            f"({r['min']:.2f}–{r['max']:.2f}); largest [kNm]: "
            + ", ".join(f"{m} {v / 1e3:.1f}" for m, v in big.items())
        )
    out = ROOT / "benchmarks" / "results" / f"{result['date']}-patch-programme.json"
    out.write_text(json.dumps(result, indent=1) + "\n")
    print("written to", out.relative_to(ROOT))


if __name__ == "__main__":
    main()
