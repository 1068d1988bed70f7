"""The Exudyn model against the independent compiled references (benchmarks/): same equations,
different code and integrators — SDIRK2 at a fixed step (reference_numba.py) and explicit
Dormand–Prince 5(4) with step-size control (reference_dopri.py) — on the first 9.5 s of the
acceleration run: through the first passing of the adhesion maximum and the first slip cycle."""

from __future__ import annotations

import numpy as np
import pytest

from torsim.config.scenario import load_scenario
from torsim.run.simulation import Simulation

pytest.importorskip("numba")
from benchmarks.reference_dopri import dopri_run  # noqa: E402
from benchmarks.reference_numba import reference_run  # noqa: E402


@pytest.fixture(scope="module")
def early(br120):
    """torsim and the SDIRK2 reference on the first 9.5 s, computed once for this module."""
    sc = load_scenario("acceleration", [("duration", 9.5), ("output_step", 1e-3)])
    ours = Simulation(br120, sc).run()
    ref = reference_run(br120, sc, step=1e-4, output_step=1e-3)
    return sc, ours, ref


def assert_same_trajectory(t, speed, force, axle, switches, ref):
    """Sample by sample on the common time base: speed within 1e-4, total tangential force
    within 5e-3 and axle torque within 1e-2 of their maxima; the same controller switches."""
    series = ref["series"]
    n = min(len(t), len(series))
    assert n > 9000
    assert np.allclose(t[:n], series[:n, 0], atol=1e-9)
    assert np.max(np.abs(speed[:n] - series[:n, 1])) < 1e-4 * speed[:n].max()
    ref_force = series[:n, 2] + series[:n, 3]
    assert np.max(np.abs(force[:n] - ref_force)) < 5e-3 * force[:n].max()
    assert np.max(np.abs(axle[:n] - series[:n, 5])) < 1e-2 * np.abs(axle[:n]).max()
    assert switches == ref["controller_switches"]


def torsim_columns(result):
    d = result.data
    return (
        d["time"].to_numpy(),
        d["vehicle_speed"].to_numpy(),
        (d["force_right"] + d["force_left"]).to_numpy(),
        d["axle_torque"].to_numpy(),
        result.summary()["controller_switches"],
    )


def reference_columns(ref):
    s = ref["series"]
    return s[:, 0], s[:, 1], s[:, 2] + s[:, 3], s[:, 5], ref["controller_switches"]


def test_exudyn_model_matches_compiled_reference(early):
    _, ours, ref = early
    assert_same_trajectory(*torsim_columns(ours), ref)


def test_explicit_reference_matches_sdirk2_reference_and_exudyn_model(br120, early):
    """The explicit reference (converged in its tolerance) against SDIRK2 at 1e-4 s, and against
    torsim. torsim at its 1e-4 s step is 0.9 % (force) and 1.6 % (axle torque) off the converged
    trajectory at 9.5 s — the step's error on the self-excited 50 Hz swing that grows past the
    adhesion maximum — so it is compared at 5e-5 s, and its distance to the
    explicit reference must fall with the step like a 2nd-order method's (h²)."""
    sc, ours, sdirk2 = early
    dopri = dopri_run(br120, sc, output_step=1e-3)
    assert dopri["steps_rejected"] < 0.1 * dopri["steps_accepted"]
    assert_same_trajectory(*reference_columns(dopri), sdirk2)
    fine_step = 5e-5
    fine = load_scenario("acceleration", [("duration", 9.5), ("step_size", fine_step)])
    ours_fine = Simulation(br120, fine).run()
    assert_same_trajectory(*torsim_columns(ours_fine), dopri)

    def axle_distance(result):
        axle = torsim_columns(result)[3]
        n = min(len(axle), len(dopri["series"]))
        return np.max(np.abs(axle[:n] - dopri["series"][:n, 5]))

    if sc.step_size > fine_step:  # 2nd order: the distance falls with (h / h_fine)², here 4×
        ratio = axle_distance(ours) / axle_distance(ours_fine)
        assert ratio > 0.75 * (sc.step_size / fine_step) ** 2
