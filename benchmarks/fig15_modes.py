"""Why Fig. 15's two clusters sit where they do: a modal decomposition of the axle torque after
the first adhesion drop of two wet_intervals rides (20 km/h, the left rail at wetness 0.5; once
the left rail alone, once with the right rail at 0.25 at the same instant). Run on demand:

    .venv/bin/python -m benchmarks.fig15_modes

In the 120 ms after the drop M_t(t) is fitted by least squares with a constant, a linear trend
(the slip control's ramp) and one damped oscillation per drive-train mode at its
eigenfrequency (torsim.model.modal: mode 2 at 21.3 Hz, the drive against the wheelset; mode 3
at 50.8 Hz, the wheels against each other over the axle), each mode's decay rate found on a
grid. Printed and written to benchmarks/results/fig15-modes.json: each mode's amplitude, the
fit's residual, the measured dt_max, the first maxima of the fit and of trend + mode 2 alone.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
from scipy.signal import argrelmax

RESULT = Path(__file__).parent / "results" / "fig15-modes.json"
SETS = [
    ("initial_speed_kmh", 20.0),
    ("spraying.start_time", 0.25),
    ("spraying.wet_length", 20.0),
    ("spraying.dry_length", 10.0),
    ("spraying.count", 1),
    ("spraying.scatter", 0.1),
    ("spraying.seed", 2021),
]  # fmt: skip  (wet_intervals' [set], one interval)
WINDOW = 0.12  # [s] after the drop


def _fit(t, y, f2, f3):
    """Least squares of y(t) by 1, t and a damped cos/sin pair at f2 and f3 [Hz], the decay
    rates on a grid: (coefficients, decays, residual rms, design of the best fit)."""

    def design(d2, d3):
        cols = [np.ones_like(t), t]
        for f, d in ((f2, d2), (f3, d3)):
            e, om = np.exp(-d * t), 2 * np.pi * f
            cols += [e * np.cos(om * t), e * np.sin(om * t)]
        return np.column_stack(cols)

    best = None
    for d2, d3 in itertools.product(np.linspace(-10, 40, 26), np.linspace(-10, 60, 36)):
        a = design(d2, d3)
        c, *_ = np.linalg.lstsq(a, y, rcond=None)
        r = float(np.sqrt(np.mean((a @ c - y) ** 2)))
        if best is None or r < best[2]:
            best = (c, (d2, d3), r, a)
    return best


def analyse(wetness: dict) -> dict:
    from torsim.analysis.events import torsional_events
    from torsim.config.parameters import load_vehicle
    from torsim.config.scenario import load_scenario
    from torsim.model.modal import modal_analysis
    from torsim.run.simulation import Simulation

    vehicle = load_vehicle("br120")
    f = modal_analysis(vehicle.drivetrain).frequencies_hz
    f2, f3 = float(f[1]), float(f[2])
    result = Simulation(
        vehicle, load_scenario("wet_ride", [*SETS, ("spraying.wetness", wetness)])
    ).run()
    event = torsional_events(result)[0]
    t, m = result.data["time"].to_numpy(), result.data["axle_torque"].to_numpy()
    w = (t >= event.time_s) & (t < event.time_s + WINDOW)
    tt, y = t[w] - event.time_s, m[w]
    c, (d2, d3), rms, a = _fit(tt, y, f2, f3)
    full, mode2 = a @ c, a[:, :4] @ c[:4]
    return {
        "wetness": wetness,
        "rails": event.rails,
        "dt_max_ms": event.dt_max * 1e3,
        "mt_before_nm": event.mt_before,
        "mt_first_max_nm": event.mt_first_max,
        "mode2_hz": f2,
        "mode2_period_ms": 1e3 / f2,
        "mode3_hz": f3,
        "mode3_period_ms": 1e3 / f3,
        "mode2_amplitude_nm": float(np.hypot(c[2], c[3])),
        "mode3_amplitude_nm": float(np.hypot(c[4], c[5])),
        "decay_1_s": [float(d2), float(d3)],
        "trend_nm_s": float(c[1]),
        "residual_rms_nm": rms,
        "window_ptp_nm": float(np.ptp(y)),
        "fit_first_maxima_ms": [float(x) for x in tt[argrelmax(full)[0]][:3] * 1e3],
        "trend_and_mode2_first_maximum_ms": float(tt[argrelmax(mode2)[0]][0] * 1e3),
    }


def main() -> None:
    out = {
        "one rail": analyse({"left": 0.5}),
        "both rails": analyse({"left": 0.5, "right": 0.25}),
    }
    RESULT.write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    for name, r in out.items():
        print(
            f"{name}: dt_max {r['dt_max_ms']:.1f} ms; mode 2 ({r['mode2_hz']:.1f} Hz) "
            f"{r['mode2_amplitude_nm']:.0f} Nm, mode 3 ({r['mode3_hz']:.1f} Hz) "
            f"{r['mode3_amplitude_nm']:.0f} Nm; fit's maxima {r['fit_first_maxima_ms']} ms; "
            f"trend + mode 2 alone {r['trend_and_mode2_first_maximum_ms']:.1f} ms "
            f"(residual {r['residual_rms_nm']:.0f} Nm of {r['window_ptp_nm']:.0f} Nm)"
        )
    print(f"-> {RESULT}")


if __name__ == "__main__":
    main()
