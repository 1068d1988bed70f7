"""Torsional-vibration metrics on synthetic signals with known answers, and the article's
adhesion-step study (T9–T11)."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from torsim.analysis.events import (
    dominant_frequency,
    energy_balance_amplitude,
    first_relative_max,
    linear_fit,
    shear_stress_mpa,
    torsional_events,
    vogel_torque,
)
from torsim.config.scenario import Scenario
from torsim.run.simulation import Result
from torsim.studies.article import adhesion_step_study

from .conftest import run_cli
from .inprocess import assert_clean_error, invoke

F, DELTA, A = 47.3, 8.0, 5e3  # synthetic torque: A e^(−δτ) sin(2π f τ) on top of M0
M0, T_EVENT, DVS, RAMP = 20e3, 0.5, 0.25, 0.05


def damped_sine(tau):
    return A * np.exp(-DELTA * tau) * np.sin(2 * math.pi * F * tau)


def synthetic_result(br120) -> Result:
    t = np.arange(0.0, 1.5, 1e-4)
    tau = np.clip(t - T_EVENT, 0.0, None)
    # slip: 0.1 m/s, after the event a ramp up by DVS over RAMP s, then it slowly falls back
    slip = 0.1 + np.where(tau < RAMP, DVS * tau / RAMP, DVS - 0.2 * (tau - RAMP))
    slip = np.where(t < T_EVENT, 0.1, slip)
    mu_av = np.where(t < T_EVENT, 0.34, 0.34 * 0.65)
    frame = pd.DataFrame(
        {
            "time": t,
            "position": 5.0 * t,
            "vehicle_speed": 5.0,
            "slip_velocity_left": slip,
            "slip_velocity_right": 0.1,
            "mu_available_left": mu_av,
            "mu_available_right": 0.34,
            "axle_torque": M0 + damped_sine(tau),
        }
    )
    scen = Scenario(duration=1.5)
    return Result(frame, {}, br120, scen, {"left": ([T_EVENT], []), "right": ([], [])}, None)


def test_dominant_frequency_of_damped_sine():
    t = np.arange(0, 1.0, 1e-4)
    assert dominant_frequency(t, damped_sine(t)) == pytest.approx(F, abs=0.2)


def test_first_relative_max_of_damped_sine():
    t = np.arange(0, 0.2, 1e-5)
    w = 2 * math.pi * F
    expected = math.atan(w / DELTA) / w  # d/dt [e^(−δt) sin ωt] = 0
    i = first_relative_max(damped_sine(t), tol=1.0)
    assert t[i] == pytest.approx(expected, abs=2e-5)


def test_event_metrics_on_synthetic_result(br120):
    (event,) = torsional_events(synthetic_result(br120))
    w = 2 * math.pi * F
    t_peak = math.atan(w / DELTA) / w
    assert event.wheel == "left" and event.time_s == pytest.approx(T_EVENT)
    assert event.d_mu == pytest.approx(0.34 * 0.65 - 0.34, rel=1e-9)
    assert event.d_vs == pytest.approx(DVS, abs=1e-3)
    assert event.slip_before == pytest.approx(0.1)
    assert event.dt_max == pytest.approx(t_peak, abs=2e-4)
    peak = M0 + A * math.exp(-DELTA * t_peak) * math.sin(w * t_peak)
    assert event.mt_first_max == pytest.approx(peak, rel=1e-3)
    assert event.mt_dynamic == pytest.approx((peak - M0) / 2, rel=1e-2)
    assert event.frequency_hz == pytest.approx(F, abs=0.3)
    j_w = br120.drivetrain.inertias["left_wheel"].inertia
    assert event.vogel_mt == pytest.approx(
        2 * math.pi * j_w * event.frequency_hz * DVS / 0.625, rel=1e-2
    )
    # Vogel's ratio against the synthetic signal's own numbers: first swing (peak − M0)/2 over
    # 2π J_W f dv_s / r at the signal's frequency F
    vogel = 2 * math.pi * j_w * F * DVS / 0.625
    assert event.vogel_ratio == pytest.approx((peak - M0) / 2 / vogel, rel=2e-2)
    # grouping and state: a drop on one rail, a 47 Hz signal is mode 3 (50.76 Hz) of the
    # class 120 chain, and the axle was at rest (constant M0) before it
    assert (event.change, event.rails, event.mode) == ("dry->wet", "one", 3)
    assert event.amplitude_before_nm == 0.0
    assert math.isnan(event.working_point)  # no contact profile: unknown, not guessed
    assert event.mt_abs_max == pytest.approx(peak, rel=1e-3)
    assert event.stress_mpa == pytest.approx(16 * peak / (math.pi * 0.2**3) / 1e6, rel=1e-3)


def test_closed_forms():
    assert vogel_torque(160.0, 50.76, 1.0, 0.625) == pytest.approx(81.6e3, rel=2e-3)
    assert shear_stress_mpa(1e4, 0.2) == pytest.approx(6.366, rel=1e-3)
    fit = linear_fit([0, 1, 2, 3], [1, 3, 5, 7])
    assert fit["slope"] == pytest.approx(2) and fit["intercept"] == pytest.approx(1)
    assert fit["r2"] == pytest.approx(1.0) and fit["n"] == 4


class LinearLaw:
    """F = k w: a contact with constant slope (negative = negative damping)."""

    def __init__(self, slope):
        self.slope = slope

    def force_array(self, w, speed, c1):
        return self.slope * np.asarray(w)


def test_energy_balance_stability_limit():
    r, omega, c = 0.625, 2 * math.pi * 50.0, 1000.0
    # the contact's damping r² k against the mode's c: stable below, unbounded growth above
    stable = LinearLaw(-0.9 * c / r**2)
    unstable = LinearLaw(-1.1 * c / r**2)
    off = LinearLaw(0.0)
    assert (
        energy_balance_amplitude(((stable, 1), (off, 1)), (0.3, 0.3), 5.0, omega, c, (0.0, 1.0), r)
        == 0.0
    )
    assert energy_balance_amplitude(
        ((unstable, 1), (off, 1)), (0.3, 0.3), 5.0, omega, c, (1.0, 0.0), r
    ) == pytest.approx(5.0)


def _amplitude_one_by_one(laws, slips, speed, omega, damping, amplitudes, radius) -> float:
    """energy_balance_amplitude as it was written before its grid was vectorised: each
    amplitude of the grid in calls of its own."""
    cos = np.cos(np.linspace(0.0, 2.0 * math.pi, 181)[:-1])

    def surplus(v_hat: float) -> float:
        e_in = 0.0
        for (lw, cc), amp, w0 in zip(laws, amplitudes, slips, strict=True):
            vj = v_hat * amp
            forces = lw.force_array(w0 + vj * cos, speed, cc)
            e_in -= np.mean(forces * vj * cos) * 2.0 * math.pi / omega
        return e_in - math.pi * damping * omega * (v_hat / (radius * omega)) ** 2

    grid = np.geomspace(1e-4, 5.0, 80)
    values = np.array([surplus(float(v)) for v in grid])
    positive = np.flatnonzero(values > 0)
    if len(positive) == 0:
        return 0.0
    k = positive[-1]
    if k == len(grid) - 1:
        return float(grid[-1])
    lo, hi = grid[k], grid[k + 1]
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if surplus(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("slip", [0.05, 0.3, 1.0])
def test_energy_balance_grid_in_one_call_is_bit_identical(br120, slip):
    """The amplitude grid evaluated in one call of each law (a 2-D array) gives exactly the
    amplitude of evaluating it amplitude by amplitude (campaign results must not change)."""
    from torsim.model.contact.patch import PolachLaw, contact_patch, load_condition

    patch = contact_patch(br120.wheel)
    law = PolachLaw(patch, load_condition(br120.contact.condition), br120.contact.v_min)
    r, omega, c = br120.wheel.radius, 2 * math.pi * 50.76, 30.0
    laws, slips, amps = ((law, 1.0), (law, 0.8)), (slip, 0.5 * slip), (1.0, 0.7)
    fast = energy_balance_amplitude(laws, slips, 20 / 3.6, omega, c, amps, r)
    assert fast > 0.0 or slip < 0.1  # left of the maximum no limit cycle, right of it one
    assert fast == _amplitude_one_by_one(laws, slips, 20 / 3.6, omega, c, amps, r)


@pytest.fixture(scope="module")
def study(br120):
    return adhesion_step_study(br120)


def test_study_linear_dmu_over_dvs(study):
    assert len(study) == 20
    fit = linear_fit(study["d_vs"], study["d_mu"].abs())
    assert fit["r2"] >= 0.95 and fit["slope"] > 0


def test_study_characteristic_swing_up_time(study):
    dt = study["dt_max"]
    assert dt.std() < 0.1 * dt.mean()
    assert ((study["frequency_hz"] - 50.8).abs() < 3.0).all()


def test_study_vogel_conservative_above_about_one_kmh(study):
    """T11 (article Section 1.1): measured torques follow Vogel only at small slip; from about
    1 km/h of slip on, Vogel's law is conservative. Simulated: from 0.5 km/h of slip change on,
    the largest swing after the drop over Vogel's prediction falls steadily with dv_s (the
    self-excited swing-up saturates while Vogel grows linearly), and it is below 1 for every
    drop with dv_s above 1.35 km/h."""
    assert (study["vogel_mt"] > 0).all()
    swing = (study["mt_abs_max"] - study["mt_before"]) / study["vogel_mt"]
    order = study["d_vs"].sort_values().index
    falling = swing.loc[order][study["d_vs"].loc[order] > 0.5 / 3.6]
    assert len(falling) >= 10 and falling.is_monotonic_decreasing
    large = study["d_vs"] > 1.35 / 3.6
    assert large.sum() >= 2 and (swing[large] < 1.0).all()
    # the first swing alone stays far below Vogel at every slip (docs/analysis.md)
    assert (study["vogel_ratio"] < 0.2).all()


def test_cli_adhesion_step_json():
    proc = run_cli("simulate", "adhesion_step", "--json", "--set", "scenario.adhesion_drop=0.5")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    (event,) = data["events"]
    assert event["wheel"] == "left" and event["d_mu"] < 0 < event["d_vs"]
    assert 47.8 < event["frequency_hz"] < 53.8


def test_cli_bad_drop():
    result = invoke("simulate", "adhesion_step", "--set", "scenario.adhesion_drop=1.7")
    assert_clean_error(result, "adhesion_drop", "less than or equal to 1")


# ------------------------------------------------------------------ figures draw what they get


@pytest.fixture
def figures(monkeypatch):
    """The figures the plots draw, kept open instead of saved."""
    from torsim.analysis import plots

    drawn = []
    monkeypatch.setattr(plots, "_save", lambda fig, path: drawn.append(fig) or path)
    yield drawn
    for fig in drawn:
        plots.plt.close(fig)


def _fit_lines(fig):
    """(x, y) of every fit line of a figure's first axes (solid lines, 20 points)."""
    lines = [ln for ln in fig.axes[0].get_lines() if ln.get_linestyle() == "-"]
    return [(ln.get_xdata(), ln.get_ydata()) for ln in lines if len(ln.get_xdata()) == 20]


def law_events() -> pd.DataFrame:
    """Four drops on a known law, |dμ| = 0.8 s/m · dv_s + 0.005 and M_t = 2e6 Nm/s · dt_max +
    1e4 Nm, and one that arrives on a swinging axle (not fitted)."""
    dv = np.array([0.05, 0.10, 0.15, 0.20])
    dt = np.array([0.018, 0.019, 0.020, 0.021])
    rows = [
        {
            "campaign": "law",
            "speed_kmh": 20.0,
            "change": "dry->wet",
            "rails": "one",
            "wheel": "left",
            "d_vs": x,
            "d_mu": -(0.8 * x + 0.005),
            "dt_max": t,
            "mt_first_max": 2e6 * t + 1e4,
            "frequency_hz": 50.8,
            "mode": 3,
            "mt_abs_max": 5e4,
            "amplitude_before_nm": 0.0,
            "utilisation": 0.99,
            "working_point": 0.8,
        }
        for x, t in zip(dv, dt, strict=True)
    ]
    rows.append({**rows[0], "d_vs": 0.4, "d_mu": -0.1, "amplitude_before_nm": 5e4})
    return pd.DataFrame(rows)


def test_campaign_figures_draw_the_report_fits(figures, tmp_path):
    """Figs. 14 and 15 draw the fits of analysis.group_report — the numbers `campaign report`
    prints — computed once by the caller, or here through analysis if not given."""
    from torsim.analysis import plots
    from torsim.analysis.events import GROUP_KEYS, group_report

    events = law_events()
    plots.plot_dmu_over_dvs(events, tmp_path / "a.png")
    plots.plot_mt_over_dtmax(events, tmp_path / "b.png")
    ((x14, y14),) = _fit_lines(figures[0])
    ((x15, y15),) = _fit_lines(figures[1])
    np.testing.assert_allclose(y14, 0.8 * x14 + 0.005, rtol=1e-9)
    np.testing.assert_allclose(x14[[0, -1]], [0.05, 0.20])  # over the fitted events only
    # Fig. 15 in ms and kNm: 2e6 Nm/s = 2 kNm/ms, 1e4 Nm = 10 kNm
    np.testing.assert_allclose(y15, 2.0 * x15 + 10.0, rtol=1e-9)
    # given the caller's report, the figure draws its fits, not a regression of its own
    groups = group_report(events, None, ("campaign", *GROUP_KEYS))
    groups[0]["d_mu_over_d_vs"] = {"slope": 2.0, "intercept": 0.0, "r2": 1.0, "n": 4}
    plots.plot_dmu_over_dvs(events, tmp_path / "c.png", groups=groups)
    ((x, y),) = _fit_lines(figures[2])
    np.testing.assert_allclose(y, 2.0 * x)
    assert "2 s/m" in figures[2].axes[0].get_legend().get_texts()[0].get_text()


def test_adhesion_step_figure_draws_the_given_events(figures, br120, tmp_path):
    """Fig. 13 draws the events the caller found; it finds none itself."""
    from torsim.analysis import plots

    result = synthetic_result(br120)
    events = torsional_events(result)
    d = result.data
    result.data = d.assign(mu_left=0.9 * d["mu_available_left"], mu_right=0.3)  # F/Q drawn too
    plots.plot_adhesion_step(result, events, tmp_path / "a.png")
    assert figures[0].axes[0].get_title() == "left wheel: adhesion change at t = 0.500 s"
    plots.plot_adhesion_step(result, [], tmp_path / "b.png")
    assert figures[1].axes[0].get_title() == "no adhesion change in this run"
