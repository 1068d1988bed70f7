"""Whether two source trees give the same results: full Result frames of short runs, saved by
one tree and compared with another's, bit for bit, else the largest relative difference per
column (on demand, not part of the test suite).

    .venv/bin/python -m benchmarks.identical_kernel save DIR            # this tree's frames
    PYTHONPATH=OTHER .venv/bin/python -m benchmarks.identical_kernel save DIR2
    .venv/bin/python -m benchmarks.identical_kernel compare DIR DIR2

Each case runs with the compiled coupling and with the Python one (``TORSIM_COUPLING=python``,
in a process of its own: the choice is read once per process), so a third comparison is the
compiled against the Python coupling of one tree. Relative difference of a column: the largest
|a − b| over the column's largest |b| (a column that is zero in b: the absolute difference).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

# name: (vehicle, vehicle overrides, scenario, scenario overrides); short simulated durations
CASES = {
    "acceleration": ("br120", [], "acceleration", [("scenario.duration", 3.0)]),
    "adhesion_step": ("br120", [], "adhesion_step", []),
    "wet_ride": ("br120", [], "wet_ride", [("scenario.duration", 1.5)]),
    "transient_creep": (
        "br120",
        [("contact.transient", True)],
        "adhesion_step",
        [],
    ),
    "nose_suspended": ("nose_suspended", [], "adhesion_step", []),
    "loco_acceleration": ("br120_loco", [], "acceleration", [("scenario.duration", 2.0)]),
    "loco_transient": (
        "br120_loco",
        [("contact.transient", True)],
        "acceleration",
        [("scenario.duration", 1.0)],
    ),
    "kalker": ("br120", [("contact.law", "kalker")], "adhesion_step", []),
    "fastsim": ("br120", [("contact.law", "fastsim")], "adhesion_step", []),
}
COUPLINGS = ("compiled", "python")


def _run_one(name: str, out: Path) -> None:
    import torsim

    veh, v_over, sc, s_over = CASES[name]
    vehicle = torsim.load_vehicle(veh, v_over)
    scenario = torsim.load_scenario(sc, s_over)
    result = torsim.Simulation(vehicle, scenario).run()
    frame = result.data
    meta = result.metadata
    frame.attrs = {k: meta[k] for k in ("vehicle_hash", "scenario_hash", "param_hash")}
    frame.to_pickle(out)


def save(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for coupling in COUPLINGS:
        env = dict(os.environ)
        if coupling == "python":
            env["TORSIM_COUPLING"] = "python"
        else:
            env.pop("TORSIM_COUPLING", None)
        for name in CASES:
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "benchmarks.identical_kernel",
                    "one",
                    name,
                    str(folder / f"{name}-{coupling}.pkl"),
                ],
                env=env,
                check=True,
            )


def differences(a: pd.DataFrame, b: pd.DataFrame) -> dict[str, float]:
    """Column → the largest relative difference (0.0: bit for bit)."""
    if list(a.columns) != list(b.columns) or len(a) != len(b):
        return {"(shape or columns differ)": float("inf")}
    out = {}
    for col in a.columns:
        x, y = a[col].to_numpy(), b[col].to_numpy()
        if x.dtype.kind not in "fiu":
            out[col] = 0.0 if (x == y).all() else float("inf")
            continue
        x, y = x.astype(float), y.astype(float)
        same = (x == y) | (np.isnan(x) & np.isnan(y))
        if same.all():
            out[col] = 0.0
            continue
        scale = np.nanmax(np.abs(y)) or 1.0
        out[col] = float(np.nanmax(np.abs(x - y)) / scale)
    return out


def compare(first: Path, second: Path, pairs: list[tuple[str, str]] | None = None) -> None:
    pairs = pairs or [(c, c) for c in COUPLINGS]
    for name in CASES:
        for ca, cb in pairs:
            a = pd.read_pickle(first / f"{name}-{ca}.pkl")
            b = pd.read_pickle(second / f"{name}-{cb}.pkl")
            diff = differences(a, b)
            worst = max(diff.values())
            hashes = "hashes equal" if a.attrs == b.attrs else "HASHES DIFFER"
            if worst == 0.0:
                print(
                    f"{name:18s} {ca}/{cb}: bit-identical ({len(a)} rows × {a.shape[1]}), {hashes}"
                )
                continue
            top = sorted(((v, k) for k, v in diff.items() if v > 0), reverse=True)
            shown = ", ".join(f"{k} {v:.1e}" for v, k in top[:6])
            print(
                f"{name:18s} {ca}/{cb}: max rel {worst:.2e} ({len(top)} columns): {shown}; {hashes}"
            )


if __name__ == "__main__":
    command, *args = sys.argv[1:]
    if command == "one":
        _run_one(args[0], Path(args[1]))
    elif command == "save":
        save(Path(args[0]))
    elif command == "compare":
        compare(Path(args[0]), Path(args[1]))
        if len(args) > 2 and args[2] == "--couplings":
            compare(Path(args[0]), Path(args[0]), [("compiled", "python")])
    else:
        raise SystemExit(__doc__)
