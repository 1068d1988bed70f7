"""The wheelset mode's growth rate under the three contact models — the stability map's
answer for the transient patch (torsim/analysis/response_growth.py; docs/stability.md, "The
transient patch and the wheelset mode"): writes
benchmarks/results/<date>-patch-growth-<calibration>.json, prints the table and draws
docs/figures/wheelset_mode_growth.png from every calibration's result of the day.

    .venv/bin/python -m benchmarks.patch_growth [--grid 20x40] [--speeds 10,20,40,60]
        [--calibration slope|maximum]

br120 at held speed, every wheel at one slip velocity w (the stability map's operating point),
the speed loop linearised (``control=True``, as ``torsim stability map``): per speed the
growth rate Re λ [1/s] of the wheelset mode for the steady Polach law (the state matrix), the
first-order relaxation (frozen frequency on its H, beside the exact state matrix with creep
states: the method's check) and the transient patch (frozen frequency on its fitted H), over
w from 0.2 to 4 times the law's adhesion maximum; each model's critical slip (the smallest w
where Re λ crosses 0, linear between grid points) and the patch's own steady maximum.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import platform
import time
from pathlib import Path

import numpy as np

from torsim.analysis import response_growth as rg
from torsim.analysis import stability as st
from torsim.analysis.response_plots import plot_mode_growth
from torsim.config.parameters import load_vehicle
from torsim.model.contact.creep_laws import initial_reduction
from torsim.model.contact.creep_response import patch_maximum, patch_steady_slope
from torsim.model.contact.patch import adhesion_maximum, contact_patch, resolve_condition
from torsim.model.contact.transient_patch import TransientPatch

ROOT = Path(__file__).resolve().parents[1]
FACTORS = (0.2, 0.4, 0.6, 0.8, 0.9, 1.0, 1.1, 1.25, 1.5, 2.0, 3.0, 4.0)  # × the law's maximum
MODELS = ("steady", "relaxation", "patch")


def critical(slips, growth) -> float | None:
    """Smallest slip [m/s] where the growth rate crosses from < 0 to ≥ 0 (linear), else None."""
    for k in range(1, len(slips)):
        g0, g1 = growth[k - 1], growth[k]
        if g0 < 0 <= g1:
            return float(slips[k - 1] + (slips[k] - slips[k - 1]) * (-g0) / (g1 - g0))
    return None


def reduction_at_maximum(vehicle, kmh: float, strips: int, elements: int) -> float:
    """The factor on Kalker's c11 that puts the patch's steady maximum at the law's slip
    velocity of its maximum at ``kmh`` (bisection on a log scale, 0.02 … 1): the calibration
    that matches where the curves turn instead of their initial slope (docs/stability.md)."""
    v = kmh / 3.6
    patch = contact_patch(vehicle.wheel)
    law = st.vehicle_law(vehicle, None, None, patch, transient=False)
    condition = resolve_condition(vehicle.contact)
    w_max = adhesion_maximum([(law, 1.0)], v, refine=True)[0]
    low, high = math.log(0.02), 0.0  # a softer patch turns at a larger slip
    for _ in range(16):
        mid = 0.5 * (low + high)
        model = TransientPatch(patch, condition, strips, elements, math.exp(mid))
        if patch_maximum(model, v, 3.0 * w_max) > w_max:
            low = mid
        else:
            high = mid
    return math.exp(0.5 * (low + high))


def speed_map(vehicle, kmh: float, strips: int, elements: int, reduction: float) -> dict:
    v = kmh / 3.6
    patch = contact_patch(vehicle.wheel)
    law = st.vehicle_law(vehicle, None, None, patch, transient=False)
    law_t = st.vehicle_law(vehicle, None, None, patch, transient=True)
    sigma = st.relaxation_length(vehicle, patch, True)
    condition = resolve_condition(vehicle.contact)
    w_max = adhesion_maximum([(law, 1.0)], v, refine=True)[0]
    model = TransientPatch(patch, condition, strips, elements, reduction)
    w_patch = patch_maximum(model, v, 3.0 * w_max)
    rows = []
    for factor in FACTORS:
        w = factor * w_max
        point = st.operating_point(vehicle, law, v, w, hold_speed=True)
        amplitude = min(0.005, 0.05 * w)
        responses = {
            "steady": (law, rg.steady_response(point)),
            "relaxation": (law_t, rg.relaxation_response(law_t, point, sigma)),
            "patch": (
                law,
                rg.patch_response_of(vehicle, point, strips, elements, reduction, amplitude),
            ),
        }
        row: dict = {"slip_velocity_ms": w, "factor_of_law_maximum": factor}
        for name, (model_law, response) in responses.items():
            g = rg.wheelset_mode_growth(vehicle, model_law, v, w, response)
            row[name] = {
                "growth_rate_per_s": g.growth_rate,
                "frequency_hz": g.frequency_hz,
                "iterations": g.iterations,
                "re_h_n_s_per_m": response(0, g.frequency_hz).real,
            }
        a, _ = st.state_matrix(vehicle, law_t, v, w, True, hold_speed=True, relaxation_length=sigma)
        values = np.linalg.eigvals(a)
        near = complex(
            row["relaxation"]["growth_rate_per_s"], 2 * math.pi * row["relaxation"]["frequency_hz"]
        )
        exact = values[np.argmin(np.abs(values - near))]
        row["relaxation_exact_growth_rate_per_s"] = float(exact.real)
        row["steady_slope_n_s_per_m"] = float(point.slopes.reshape(-1)[0])
        row["patch_steady_slope_n_s_per_m"] = patch_steady_slope(model, w, v)
        rows.append(row)
        print(
            f"{kmh:4.0f} km/h w {w:6.3f} m/s:",
            "  ".join(f"{m} {row[m]['growth_rate_per_s']:7.2f}" for m in MODELS),
            f" (relaxation exact {exact.real:7.2f}) 1/s",
            flush=True,
        )
    slips = [r["slip_velocity_ms"] for r in rows]
    return {
        "speed_kmh": kmh,
        "law_maximum_ms": w_max,
        "patch_maximum_ms": w_patch,
        "relaxation_length_m": sigma,
        "patch_reduction": reduction,
        "critical_slip_ms": {
            m: critical(slips, [r[m]["growth_rate_per_s"] for r in rows]) for m in MODELS
        },
        "rows": rows,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.patch_growth", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--grid", default="20x40", help="the patch's strips x elements")
    parser.add_argument("--speeds", default="10,20,40,60", help="km/h, comma separated")
    parser.add_argument(
        "--calibration",
        choices=("slope", "maximum"),
        default="slope",
        help="the patch's factor on c11: Polach's initial slope (kA + kS)/2, or the one that "
        "puts its steady maximum at the law's at 20 km/h",
    )
    args = parser.parse_args(argv)
    strips, elements = (int(x) for x in args.grid.split("x"))
    vehicle = load_vehicle("br120")
    start = time.process_time()
    if args.calibration == "slope":
        reduction = initial_reduction(resolve_condition(vehicle.contact))
    else:
        reduction = reduction_at_maximum(vehicle, 20.0, strips, elements)
    print(f"the patch's factor on Kalker's c11: {reduction:.4f} ({args.calibration})")
    speeds = [
        speed_map(vehicle, float(s), strips, elements, reduction) for s in args.speeds.split(",")
    ]
    result = {
        "date": datetime.date.today().isoformat(),
        "python": platform.python_version(),
        "vehicle": "br120",
        "operating_point": st.OPERATING_POINT + "; speed held; speed loop linearised",
        "grid": {"strips": strips, "elements": elements},
        "calibration": args.calibration,
        "patch_reduction": reduction,
        "cpu_s": time.process_time() - start,
        "speeds": speeds,
    }
    print("critical slip [m/s] (growth rate crosses 0), the law's and the patch's steady maximum:")
    for s in speeds:
        crit = "  ".join(f"{m} {s['critical_slip_ms'][m] or float('nan'):.3f}" for m in MODELS)
        print(
            f"{s['speed_kmh']:4.0f} km/h: {crit}   law max {s['law_maximum_ms']:.3f}  "
            f"patch max {s['patch_maximum_ms']:.3f}"
        )
    out = ROOT / "benchmarks" / "results" / f"{result['date']}-patch-growth-{args.calibration}.json"
    out.write_text(json.dumps(result, indent=1) + "\n")
    print("written to", out.relative_to(ROOT))
    maps = {}
    for name in ("slope", "maximum"):  # the figure takes every calibration that has a result
        done = out.with_name(f"{result['date']}-patch-growth-{name}.json")
        if done.exists():
            maps[name] = json.loads(done.read_text())
    figure = plot_mode_growth(maps, ROOT / "docs" / "figures" / "wheelset_mode_growth.png", "br120")
    print("figure", figure.relative_to(ROOT))


if __name__ == "__main__":
    main()
