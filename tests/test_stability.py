"""Stability map: the wheelset mode's damping over the adhesion curve, cross-checked against
Exudyn's eigenvalue solver and against time simulations."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg

from torsim.analysis.events import oscillation_growth_rate
from torsim.analysis.stability import (
    adhesion_maximum,
    critical_slip,
    exudyn_eigenvalues,
    stability_map,
    state_matrix,
    wheelset_mode,
)
from torsim.config.parameters import load_vehicle
from torsim.config.scenario import Scenario, Step
from torsim.model.contact.patch import PolachLaw, contact_patch, resolve_condition
from torsim.model.modal import modal_analysis
from torsim.run.simulation import Simulation

from .conftest import run_cli
from .inprocess import assert_clean_error, invoke

SLIPS = np.linspace(0.005, 2.0, 160)


@pytest.fixture(scope="module")
def map20(br120):
    return stability_map(br120, [20.0], SLIPS)


def test_left_of_maximum_at_least_levitating_damping(br120, map20):
    mode = wheelset_mode(map20)
    assert mode == "mode 3"
    levitating = modal_analysis(br120.drivetrain).damping_ratios[2]
    w_max, _ = adhesion_maximum(br120, 20.0)
    g = map20[(map20["mode"] == mode) & (map20["slip_velocity"] < w_max)]
    assert len(g) > 10 and (g["damping_ratio"] >= 0.95 * levitating).all()


def test_right_of_maximum_damping_falls_and_crosses_zero(br120, map20):
    mode = wheelset_mode(map20)
    w_max, _ = adhesion_maximum(br120, 20.0)
    g = map20[map20["mode"] == mode].sort_values("slip_velocity")
    right = g[g["slip_velocity"] > w_max]
    assert right["damping_ratio"].iloc[0] > right["damping_ratio"].min()
    w_c = critical_slip(map20, mode)[20.0]
    assert w_c is not None and w_max < w_c < 0.5
    assert (g[g["slip_velocity"] > w_c + 0.02]["damping_ratio"] < 0).all()


@pytest.mark.parametrize("transient", [False, True])
def test_analytic_state_matrix_matches_exudyn(br120, transient):
    patch = contact_patch(br120.wheel)
    law = PolachLaw(patch, resolve_condition(br120.contact), br120.contact.v_min)
    sigma = patch.relaxation_length if transient else None
    for slip in (0.1, 0.4):
        a, labels = state_matrix(
            br120, law, 20 / 3.6, slip, control=False, hold_speed=True, relaxation_length=sigma
        )
        assert labels[-2:] == ["M", "dM"]
        assert ("xi:right" in labels) is transient
        ours = np.sort_complex(scipy.linalg.eigvals(a[:-2, :-2]))  # PT2 decoupled in open loop
        theirs = exudyn_eigenvalues(br120, 20 / 3.6, slip, relaxation_length=sigma)
        if transient:  # the creep coordinates' positions: two eigenvalues 0 in Exudyn
            theirs = np.delete(theirs, np.argsort(np.abs(theirs))[:2])
        assert np.allclose(ours, np.sort_complex(theirs), rtol=1e-8, atol=1e-6)


@pytest.mark.parametrize("transient", [False, True])
@pytest.mark.parametrize("slip", [0.15, 0.4])
def test_time_simulation_follows_the_map(slip, transient):
    veh = load_vehicle("br120", [("control.kind", "speed_hold"), ("contact.transient", transient)])
    frame = stability_map(veh, [20.0], np.append(SLIPS, slip), hold_speed=True)
    row = frame[(frame["mode"] == "mode 3") & np.isclose(frame["slip_velocity"], slip)]
    predicted = float(row["growth_rate"].iloc[0])
    sc = Scenario(
        duration=1.0,
        initial_speed_kmh=20.0,
        hold_speed=True,
        initial_slip=slip,
        steps=[Step(time=0.05, wheel="left", mu_factor=0.999)],
    )
    d = Simulation(veh, sc).run().data
    late = d["time"] > 0.06
    rate = oscillation_growth_rate(
        d["time"][late], d["axle_torque"][late], 50.8, amplitude_max=500.0
    )
    assert np.sign(rate) == np.sign(predicted)
    assert rate == pytest.approx(predicted, rel=0.2)


def test_cli_stability_json_and_plots(tmp_path):
    png = tmp_path / "stab.png"
    proc = run_cli(
        "stability", "--speeds", "20", "--slip-range", "0.005:1.5:120", "--json", "--plot", str(png)
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    (speed,) = data["speeds"]
    assert speed["critical_slip_ms"] > speed["adhesion_max_slip_ms"]
    assert png.stat().st_size > 20_000
    assert (tmp_path / "stab_critical.png").stat().st_size > 10_000


def test_cli_stability_bad_input():
    assert_clean_error(invoke("stability", "--slip-range", "1:0:5"), "--slip-range")
    assert_clean_error(invoke("stability", "--speeds", "0"), "--speeds")


def test_laws_without_falling_branch_never_destabilise_the_wheelset_mode(br120):
    """The mechanism needs ∂F/∂w < 0: FASTSIM (saturates) and Kalker's linear law (rises) keep
    the wheelset mode damped over the whole slip range where Polach's loses it; at vanishing
    slip all three share the initial slope, so the mode's damping agrees."""
    slips = np.concatenate([[2e-4], np.linspace(0.02, 1.5, 30)])
    maps = {
        law: stability_map(br120, [20.0], slips, contact_law=law)
        for law in ("polach", "fastsim", "kalker")
    }
    mode = wheelset_mode(maps["polach"])
    assert critical_slip(maps["polach"], mode)[20.0] is not None
    smallest = {}
    for law, frame in maps.items():
        g = frame[frame["mode"] == mode].sort_values("slip_velocity")
        smallest[law] = g["damping_ratio"].iloc[0]
        if law != "polach":
            assert critical_slip(frame, mode)[20.0] is None
            assert g["damping_ratio"].min() > 0.0
    assert smallest["fastsim"] == pytest.approx(smallest["polach"], rel=0.02)
    assert smallest["kalker"] == pytest.approx(smallest["polach"], rel=0.02)
