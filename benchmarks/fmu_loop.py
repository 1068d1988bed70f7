"""B9: a 20 s ``acceleration`` run with the control in the loop as an FMU, against the native
controller, measured in the same benchmark run, interleaved (medians of 5).

Two pairs, each the same physics:

* torsim's Schwartz slip control exported by pythonfmu (tests/fmus/build.py) against the
  native ``schwartz`` — the issue's figure (target ≤ 1.5×). pythonfmu runs the slave in Python
  inside the FMU, so each sample costs fmpy's ctypes calls plus pythonfmu's C++→Python calls;
* the C torque-ramp FMU (tests/fmus/torque_ramp.c, constant torque) against the native
  ``constant_torque`` at the same torque — the cost of the FMU interface alone, as for a
  maker's compiled FMU (needs a C compiler; left out without one).

The per-sample overhead [µs] is (FMU run − native run) / number of controller samples. On a
busy machine the whole runs' ratio is noisy; beside it, the controllers' ``step`` alone is timed
(20 000 samples of a rising rotor speed, median of 5): a load-independent account of the cost.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

from torsim.config.parameters import load_vehicle
from torsim.config.scenario import load_scenario
from torsim.run.simulation import Simulation

CONSTANT_TORQUE = 30e3  # [Nm, wheel side] under the adhesion limit from halt: no run-away


def _wall(vehicle, scenario) -> tuple[float, dict]:
    start = time.perf_counter()
    result = Simulation(vehicle, scenario).run()
    return time.perf_counter() - start, result.summary()


def _step_us(controller, repeats: int = 5, samples: int = 20_000) -> float:
    """Median wall time of one ``controller.step`` [µs] (a measurement of rising speed)."""
    from torsim.control.base import Measurement

    m = Measurement(0.0, 0.0, 0.0, wheel_speeds=[0.0, 0.0])
    walls = []
    for _ in range(repeats):
        controller.start(m, 0.0)
        start = time.perf_counter()
        for k in range(samples):
            m.time = m.rotor_speed = k * 1e-3
            controller.step(m)
        walls.append((time.perf_counter() - start) / samples * 1e6)
    return statistics.median(walls)


def b9(repeats: int = 5) -> dict:
    from tests.fmus.build import (
        RAMP_INPUTS,
        build_schwartz_fmu,
        build_torque_ramp_fmu,
        schwartz_block,
    )

    scenario = load_scenario("acceleration")
    native = load_vehicle("br120")
    samples = round(scenario.end_time / native.control.sample_time)
    with tempfile.TemporaryDirectory() as folder:
        schwartz = build_schwartz_fmu(Path(folder))
        ramp = build_torque_ramp_fmu(Path(folder))
        pairs = {
            "schwartz_pythonfmu": (
                native,
                load_vehicle(
                    "br120",
                    [
                        ("control.kind", "fmu"),
                        ("control.params.fmu", schwartz_block(schwartz, native, scenario)),
                    ],
                ),
            )
        }
        if ramp is not None:
            block = {
                "file": str(ramp),
                "inputs": RAMP_INPUTS,
                "output": "M_set",
                "start_values": {"torque": CONSTANT_TORQUE},
            }
            pairs["constant_torque_c"] = (
                load_vehicle(
                    "br120",
                    [("control.kind", "constant_torque"), ("control.torque", CONSTANT_TORQUE)],
                ),
                load_vehicle("br120", [("control.kind", "fmu"), ("control.params.fmu", block)]),
            )
        steps = {
            name: {
                "native_step_us": _step_us(Simulation(plain, scenario).controller),
                "fmu_step_us": _step_us(Simulation(looped, scenario).controller),
            }
            for name, (plain, looped) in pairs.items()
        }
        walls = {name: ([], []) for name in pairs}
        summaries = {}
        for _ in range(repeats):  # interleaved: a busy spell of the machine hits every run
            for name, (plain, looped) in pairs.items():
                a, sa = _wall(plain, scenario)
                b, sb = _wall(looped, scenario)
                walls[name][0].append(a)
                walls[name][1].append(b)
                summaries[name] = (sa, sb)
    out = {"samples": samples}
    for name, (plain, looped) in walls.items():
        sa, sb = summaries[name]
        a, b = statistics.median(plain), statistics.median(looped)
        out[name] = {
            "native_s_median": a,
            "fmu_s_median": b,
            "ratio": b / a,
            "overhead_us_per_sample": (b - a) / samples * 1e6,
            **steps[name],
            "native_s_all": plain,
            "fmu_s_all": looped,
            "same_summary": all(
                sa[k] == sb[k]
                for k in ("speed_end_kmh", "max_total_tangential_force_kn", "controller_switches")
            ),
        }
    return out


def rows(r: dict) -> list[tuple[str, str, str]]:
    """B9's lines of the results table."""
    labels = {
        "schwartz_pythonfmu": "B9 Schwartz FMU (pythonfmu) / native, 20 s",
        "constant_torque_c": "B9 C FMU / native constant torque, 20 s",
    }
    out = []
    for name, label in labels.items():
        if name in r:
            b = r[name]
            out.append(
                (
                    label,
                    f"{b['ratio']:.2f}×",
                    f"{b['fmu_s_median']:.2f} / {b['native_s_median']:.2f} s, "
                    f"{b['overhead_us_per_sample']:.0f} µs per sample; step alone "
                    f"{b['fmu_step_us']:.1f} / {b['native_step_us']:.1f} µs; same summary: "
                    f"{b['same_summary']} (target ≤ 1.5×)",
                )
            )
    return out
