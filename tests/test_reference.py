"""The Exudyn model against the independent compiled reference (benchmarks/reference_numba.py):
same equations, different code and integrator (SDIRK2), on the first 9.5 s of the acceleration
run — through the first passing of the adhesion maximum and the first slip cycle."""

from __future__ import annotations

import numpy as np
import pytest

from torsim.scenario import load_scenario
from torsim.simulation import Simulation

pytest.importorskip("numba")
from benchmarks.reference_numba import reference_run  # noqa: E402


def test_exudyn_model_matches_compiled_reference(br120):
    sc = load_scenario("acceleration", [("duration", 9.5), ("output_step", 1e-3)])
    ours = Simulation(br120, sc).run()
    ref = reference_run(br120, sc, step=1e-4, output_step=1e-3)
    d, series = ours.data, ref["series"]
    n = min(len(d), len(series))
    assert np.allclose(d["time"].to_numpy()[:n], series[:n, 0], atol=1e-9)
    speed = d["vehicle_speed"].to_numpy()[:n]
    assert np.max(np.abs(speed - series[:n, 1])) < 1e-4 * speed.max()
    force = (d["force_right"] + d["force_left"]).to_numpy()[:n]
    assert np.max(np.abs(force - (series[:n, 2] + series[:n, 3]))) < 5e-3 * force.max()
    axle = d["axle_torque"].to_numpy()[:n]
    assert np.max(np.abs(axle - series[:n, 5])) < 1e-2 * np.abs(axle).max()
    assert ours.summary()["controller_switches"] == ref["controller_switches"]
