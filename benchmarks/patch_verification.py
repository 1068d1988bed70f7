"""The transient patch's verification and the creep force's frequency response (docs/contact.md,
"The transient patch"): writes benchmarks/results/<date>-patch.json and
docs/figures/creep_force_response.png.

    .venv/bin/python -m benchmarks.patch_verification

(a) steady rolling against FASTSIM and Kalker's linear law; (b) a small slip oscillation in
the adhesion region against the first-order lag, with the patch's own σ_p and with torsim's
σ (Mindlin); (c) element-count convergence; (d) the independent plain-Python patch of
tests/patch_reference.py on a slip step and a 50 Hz oscillation; the cost of a step (compiled
and numpy); the frequency response of the three models (``torsim contact response``).
Timings depend on the machine's load: say so where they are quoted.
"""

from __future__ import annotations

import datetime
import json
import math
import platform
import time
from pathlib import Path

import numpy as np

from tests.patch_reference import ReferencePatch
from torsim.analysis.response_plots import plot_creep_response
from torsim.analysis.stability import relaxation_length
from torsim.config.parameters import load_vehicle
from torsim.model.contact.creep_laws import initial_reduction
from torsim.model.contact.creep_response import (
    patch_response,
    patch_steady_slope,
    relaxation_response,
    response_study,
)
from torsim.model.contact.patch import (
    AdhesionCondition,
    PolachLaw,
    contact_patch,
    fastsim_force,
    resolve_condition,
)
from torsim.model.contact.transient_patch import TransientPatch, low_frequency_relaxation_length

ROOT = Path(__file__).parent.parent
FIGURE = ROOT / "docs" / "figures" / "creep_force_response.png"
CONSTANT = AdhesionCondition("constant", mu0=0.36, k_a=1.0, k_s=1.0, polach_a=1.0, polach_b=0.0)
V20 = 20.0 / 3.6


def steady_check(patch) -> list[dict]:
    out = []
    creepages = [1e-5, 1e-4, 5e-4, 1e-3, 2e-3, 4e-3, 1e-2, 3e-2]
    for pressure, grid in (("hertz", 20), ("hertz", 40), ("parabolic", 20), ("parabolic", 40)):
        model = TransientPatch(patch, CONSTANT, strips=grid, elements=grid, pressure=pressure)
        fast = fastsim_force(patch, creepages, 0.36, grid=grid, pressure=pressure)
        for s, f_fast in zip(creepages, fast, strict=True):
            f = model.steady_force(s * V20, V20)
            out.append(
                {
                    "pressure": pressure,
                    "grid": grid,
                    "creepage": s,
                    "patch_n": f,
                    "fastsim_n": float(f_fast),
                    "kalker_linear_n": patch.kalker_stiffness * s,
                    "patch_vs_fastsim": f / f_fast - 1.0,
                }
            )
    return out


def oscillation_check(patch, cond) -> list[dict]:
    law = PolachLaw(patch, cond, v_min=1e-6)
    model = TransientPatch(patch, cond, reduction=initial_reduction(cond))
    sigma_p = low_frequency_relaxation_length(model.grid)
    out = []
    for v_kmh in (10.0, 20.0, 60.0):
        v = v_kmh / 3.6
        w0 = 2e-4 * v
        h0 = patch_steady_slope(model, w0, v)
        for name, sigma in (("patch", sigma_p), ("torsim", patch.relaxation_length)):
            for x in (0.05, 0.1, 0.2):
                freq = x * v / (2 * math.pi * sigma)
                h = patch_response(model, w0, v, freq, 0.05 * w0) / h0
                relax = relaxation_response(law, w0, v, [freq, 0.0], sigma)
                target = complex(relax[0] / relax[1])
                out.append(
                    {
                        "speed_kmh": v_kmh,
                        "sigma_from": name,
                        "sigma_m": sigma,
                        "omega_sigma_over_v": x,
                        "freq_hz": freq,
                        "patch_amplitude": abs(h),
                        "patch_phase_deg": math.degrees(math.atan2(h.imag, h.real)),
                        "relaxation_amplitude": abs(target),
                        "relaxation_phase_deg": math.degrees(math.atan2(target.imag, target.real)),
                        "relative_error": abs(h - target) / abs(target),
                    }
                )
    return out


def convergence_check(patch, cond) -> list[dict]:
    out = []
    slips = (0.002, 0.05, 0.18, 0.3, 1.0)
    history = np.where(np.arange(200) < 50, 0.2, 1.0)
    results = {}
    for strips, elements in ((20, 10), (20, 20), (20, 40), (20, 80), (40, 40), (40, 80)):
        model = TransientPatch(patch, cond, strips, elements, initial_reduction(cond))
        forces = [model.steady_force(w, V20) for w in slips]
        model.reset()
        step = model.run(0.05 * history, V20, 1e-4)
        h508 = patch_response(model, 0.18, V20, 50.8, 0.005)
        results[(strips, elements)] = (forces, step, h508)
    for (strips, elements), (forces, step, h508) in results.items():
        half = results.get((strips, 2 * elements))
        row = {
            "strips": strips,
            "elements": elements,
            "steady_n": dict(zip(map(str, slips), forces, strict=True)),
            "h_50_8_hz_at_0_18_ms": [h508.real, h508.imag],
        }
        if half is not None:
            row["halved_length_steady_change"] = max(
                abs(a / b - 1) for a, b in zip(forces, half[0], strict=True)
            )
            row["halved_length_step_change"] = float(
                np.max(np.abs(step - half[1])) / np.max(np.abs(half[1]))
            )
            row["halved_length_h_50_8_change"] = abs(h508 / half[2] - 1)
        out.append(row)
    return out


def reference_check(patch, cond) -> list[dict]:
    h = 1e-4
    t = h * np.arange(1, 201)
    cases = {
        "slip step 0.01 -> 0.4 m/s": np.where(t > 0.005, 0.4, 0.01),
        "50 Hz, 0.15 +- 0.1 m/s": 0.15 + 0.1 * np.sin(2 * np.pi * 50 * (t - 0.5 * h)),
    }
    out = []
    for strips, elements in ((8, 10), (20, 40)):
        for name, w in cases.items():
            ref = ReferencePatch(patch, PolachLaw(patch, cond), strips, elements)
            expected = np.array([ref.step(wk, V20, h) for wk in w])
            for compiled in (False, True):
                model = TransientPatch(patch, cond, strips, elements, compiled=compiled)
                got = model.run(w, V20, h)
                out.append(
                    {
                        "case": name,
                        "grid": [strips, elements],
                        "compiled": compiled,
                        "max_relative_difference": float(
                            np.max(np.abs(got - expected)) / np.max(np.abs(expected))
                        ),
                    }
                )
    return out


def cost(patch, cond) -> dict:
    out = {}
    w = 0.18 + 0.05 * np.sin(np.arange(20000) * 2 * np.pi * 50.8e-4)
    for compiled in (True, False):
        model = TransientPatch(patch, cond, compiled=compiled)
        n = len(w) if compiled else 500
        start = time.perf_counter()
        model.run(w[:n], V20, 1e-4)
        out["compiled" if compiled else "numpy"] = (time.perf_counter() - start) / n * 1e6
    return {"us_per_step_20x40_at_the_maximum": out}


def main() -> None:
    vehicle = load_vehicle("br120", [])
    patch = contact_patch(vehicle.wheel)
    cond = resolve_condition(vehicle.contact)
    started = time.perf_counter()
    law = PolachLaw(patch, cond, vehicle.contact.v_min)
    model = TransientPatch(patch, cond, reduction=initial_reduction(cond))
    sigma = relaxation_length(vehicle, patch, True)
    assert sigma is not None
    study = response_study(law, model, sigma)
    plot_creep_response(study, FIGURE, title=f"condition '{cond.name}'")
    result = {
        "date": datetime.date.today().isoformat(),
        "machine": f"{platform.node()} ({platform.processor() or platform.machine()}), loaded",
        "patch": {"a_m": patch.a, "b_m": patch.b, "load_n": patch.load},
        "sigma_torsim_m": patch.relaxation_length,
        "sigma_patch_m": low_frequency_relaxation_length(model.grid),
        "a_steady_vs_fastsim": steady_check(patch),
        "b_small_oscillation": oscillation_check(patch, cond),
        "c_convergence": convergence_check(patch, cond),
        "d_independent_reference": reference_check(patch, cond),
        "cost": cost(patch, cond),
        "response": study,
    }
    result["wall_s"] = time.perf_counter() - started
    out = ROOT / "benchmarks" / "results" / f"{result['date']}-patch.json"
    out.write_text(json.dumps(result, indent=1, default=float) + "\n")
    print(f"wrote {out} and {FIGURE} in {result['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
