"""Time-domain simulation: the article's acceleration run (T5–T8), closed-form limits,
step-halving convergence, controllers and bad input."""

from __future__ import annotations

import json
import math
import subprocess

import numpy as np
import pandas as pd
import pytest
from scipy import signal

from torsim.analysis.events import torsional_events
from torsim.config.parameters import load_vehicle
from torsim.config.scenario import Scenario, load_scenario
from torsim.control.base import Measurement
from torsim.control.motor import PT2Motor, damping_ratio, natural_frequency
from torsim.control.slip import ConstantTorque, OpenLoop, SchwartzSlipControl
from torsim.model.resistance import G, resistance_coefficients
from torsim.run.simulation import Simulation

from .conftest import installed_script, rigid_constant_torque_vehicle, run_cli
from .inprocess import assert_clean_error, invoke


@pytest.fixture(scope="session")
def acceleration_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("acceleration")
    proc = run_cli("simulate", "acceleration", "--json", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), out


def test_acceleration_targets(acceleration_run):
    summary, _ = acceleration_run
    assert 27.0 <= summary["speed_end_kmh"] <= 33.0  # T5: ≈ 30 km/h after 20 s
    assert 260.0 <= summary["max_total_tangential_force_kn"] <= 300.0  # T8: ≈ 280 kN
    assert summary["controller_switches"] >= 10  # T7: cycling around the maximum
    assert all(abs(w) < 3.0 for w in summary["slip_velocity_end_ms"])  # T6: no run-away


def test_acceleration_time_history(acceleration_run):
    _, out = acceleration_run
    d = pd.read_parquet(out / "timeseries.parquet")
    late = d[d["time"] > 15.0]
    # T7: the controller still cycles at the end — switches keep coming, torque never stuck at 0
    assert late["switches"].iloc[-1] - late["switches"].iloc[0] >= 2
    assert (late["m_set"] > 0.5 * late["m_set"].max()).mean() > 0.9
    # T6: rotor (as translational speed) at or above the vehicle speed after the start
    moving = d[d["time"] > 1.0]
    r = 0.625
    assert (moving["rotor_speed"] * r >= moving["vehicle_speed"] - 0.05).mean() > 0.99
    # T8: later force maxima lower than the first (1 s windows of the locomotive total)
    total = (d["force_right"] + d["force_left"]) * 4
    first = total[d["time"] < 10].max()
    last = total[d["time"] > 17].max()
    assert last < first


def test_acceleration_figures(acceleration_run):
    _, out = acceleration_run
    for name in ("fig10_speeds.png", "fig11_mu_over_slip.png", "fig12_forces.png"):
        path = out / name
        assert path.stat().st_size > 20_000, name
        assert path.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("grade", [0.0, 0.01])
def test_constant_torque_rigid_limit(br120, grade):
    torque = 30e3
    veh = rigid_constant_torque_vehicle(torque)
    v0, duration = 10 / 3.6, 1.0
    sc = Scenario(duration=duration, initial_speed_kmh=v0 * 3.6, grade=grade, output_step=1e-3)
    d = Simulation(veh, sc).run().data
    r = veh.wheel.radius
    m_q = veh.train.mass_per_axle
    m_eff = m_q + sum(veh.drivetrain.reflected_inertias().values()) / r**2
    f_grade = m_q * G * math.sin(math.atan(grade))
    # PT2 step response: ∫(1 − h) dt = T_I, so the torque impulse by T is M (T − T_I)
    v_end = v0 + (torque * (duration - veh.motor.t_i) / r - f_grade * duration) / m_eff
    assert d["vehicle_speed"].iloc[-1] == pytest.approx(v_end, rel=5e-3)
    dv = d["vehicle_speed"].iloc[-1] - v0
    assert dv == pytest.approx(v_end - v0, rel=5e-3)


def test_step_halving_convergence():
    """v(20 s) changes < 0.1 %, peak axle torque < 1 % when the step is halved (1e-4 → 5e-5 s)."""
    veh = load_vehicle("br120")
    results = []
    for h in (1e-4, 5e-5):
        sc = load_scenario("acceleration", [("step_size", h), ("output_step", 1e-3)])
        d = Simulation(veh, sc).run().data
        results.append((d["vehicle_speed"].iloc[-1], d["axle_torque"].abs().max()))
    (v1, m1), (v2, m2) = results
    assert abs(v2 - v1) / v2 < 1e-3
    assert abs(m2 - m1) / m2 < 1e-2


def test_analytic_jacobian_gives_the_numerical_result(br120):
    sc = load_scenario("adhesion_step", [("duration", 0.4)])
    a = Simulation(br120, sc, analytic_jacobian=True).run().data
    b = Simulation(br120, sc, analytic_jacobian=False).run().data
    assert np.allclose(a["axle_torque"], b["axle_torque"], rtol=1e-6, atol=1.0)
    assert np.allclose(a["slip_velocity_left"], b["slip_velocity_left"], rtol=1e-6, atol=1e-6)


def test_jacobian_kept_over_steps_gives_the_per_step_result(br120):
    """The Newton policy (Jacobian renewed on demand) converges to the same solution as a fresh
    Jacobian every step: both to the residual tolerance, on a drop and on the start from halt."""
    for name, duration in (("adhesion_step", 0.4), ("acceleration", 2.0)):
        sc = load_scenario(name, [("duration", duration)])
        a = Simulation(br120, sc).run().data
        b = Simulation(br120, sc, jacobian_every_step=True).run().data
        scale = b["axle_torque"].abs().max()
        assert np.max(np.abs(a["axle_torque"] - b["axle_torque"])) < 1e-5 * scale
        assert np.allclose(a["vehicle_speed"], b["vehicle_speed"], rtol=1e-7, atol=1e-7)
        assert np.allclose(a["motor_torque"], b["motor_torque"], rtol=1e-6, atol=1e-3 * scale)


def test_recorded_motor_torque_is_the_pt2_response(br120):
    """The motor torque column (replayed vectorised) is the PT2's exact response to the
    recorded set values: re-simulated with scipy's lsim over the zero-order-hold input."""
    sc = load_scenario("acceleration", [("duration", 0.5), ("output_step", 1e-4)])
    d = Simulation(br120, sc).run().data
    num, den = [1.0], [br120.motor.t_i * br120.motor.t_ers, br120.motor.t_i, 1.0]
    t = d["time"].to_numpy()
    m0 = d["motor_torque"].iloc[0]
    # steady start: M(0) = M_set(0) with M'(0) = 0, so the state starts at the DC point
    _, ref, _ = signal.lsim((num, den), d["m_set"].to_numpy() - m0, t, interp=False)
    assert np.allclose(d["motor_torque"], ref + m0, atol=1e-6 * d["motor_torque"].abs().max())


def test_pt2_exact_against_scipy(br120):
    assert damping_ratio(br120.motor) == pytest.approx(1 / math.sqrt(2))  # D of eq. 8
    assert natural_frequency(br120.motor) == pytest.approx(188.56, rel=1e-4)
    motor = PT2Motor(br120.motor, 0.0)
    motor.set_value(0.0, 1000.0)
    t = np.linspace(0, 0.05, 51)
    mine = np.array([motor.torque(x) for x in t])
    num, den = [1.0], [br120.motor.t_i * br120.motor.t_ers, br120.motor.t_i, 1.0]
    _, ref = signal.step((num, den), T=t)
    assert np.allclose(mine, 1000.0 * ref, atol=1e-6)
    # a new set value mid-way keeps M and M' continuous
    m_before, rate_before = motor.state(0.01)
    motor.set_value(0.01, -500.0)
    m_after, rate_after = motor.state(0.01)
    assert m_after == pytest.approx(m_before) and rate_after == pytest.approx(rate_before)


def schwartz(**kw) -> SchwartzSlipControl:
    """The class 120 controller (Table 2, wheel side) with the test's changes."""
    args = dict(
        radius=0.625,
        k_p=13.3e3,
        delta_a=0.275,
        delta_m_wheel=482.0,
        torque_limit=46875.0,
        sample_time=1e-3,
        accel_filter_time=0.2,
    )
    return SchwartzSlipControl(**{**args, **kw})


def test_schwartz_ramp_while_adhering():
    ctrl = schwartz()
    ctrl.start(Measurement(0.0, 0.0, 0.0), 0.0)
    a_vehicle, torques = 0.3, []
    for k in range(1, 2001):  # 2 s with the wheel following the vehicle exactly
        t = k * 1e-3
        torques.append(ctrl.step(Measurement(t, a_vehicle * t / 0.625, 0.0)))
    ramp = (torques[-1] - torques[-1001]) / 1.0
    assert ramp == pytest.approx(13.3e3 * 0.275 / 0.625, rel=0.02)  # k_P Δa / r
    assert ctrl.branch == 1 and ctrl.switches == 0


def test_schwartz_switches_on_slip_and_back():
    ctrl = schwartz(torque_filter_time=0.0)
    ctrl.start(Measurement(0.0, 10.0, 20e3), 20e3)
    omega = 10.0
    for k in range(1, 400):  # the wheel spins up fast: past the maximum
        omega += 2.0 * 1e-3
        ctrl.step(Measurement(k * 1e-3, omega, 0.0))
    assert ctrl.branch == 0 and ctrl.switches == 1
    for k in range(400, 800):  # the wheel decelerates back onto the stable side
        omega -= 2.0 * 1e-3
        ctrl.step(Measurement(k * 1e-3, omega, 0.0))
    assert ctrl.branch == 1 and ctrl.switches == 2


def test_open_loop_table():
    ctrl = OpenLoop([(0.0, 0.0), (1.0, 1000.0), (2.0, 1000.0)], 1e-3)
    values = [ctrl.step(Measurement(t, 0.0, 0.0)) for t in (-1.0, 0.25, 1.5, 3.0)]
    assert values == [0.0, 250.0, 1000.0, 1000.0]


def test_user_controller(br120):
    class Ramp:
        sample_time = 1e-3
        state_names = ("calls",)

        def __init__(self):
            self.calls = 0

        def start(self, m, torque):
            pass

        def step(self, m):
            self.calls += 1
            return 20e3 * m.time

        def state(self):
            return (float(self.calls),)

    sc = Scenario(duration=0.2, initial_speed_kmh=20.0, hold_speed=True)
    d = Simulation(br120, sc, controller=Ramp()).run().data
    assert d["calls"].iloc[-1] == pytest.approx(200, abs=1)
    assert d["m_set"].iloc[-1] == pytest.approx(20e3 * 0.199, rel=1e-2)


@pytest.mark.parametrize(
    "args,needles",
    [
        (["--set", "scenario.duration=-1"], ["duration", "greater than 0"]),
        (["--set", "scenario.durration=5"], ["durration", "--set"]),
        (["--set", "control.kind=pid"], ["pid", "schwartz"]),
        (["--set", "drivetrain.springs.axle.stiffness=1"], ["axle"]),
    ],
)
def test_bad_simulate_input(args, needles):
    assert_clean_error(invoke("simulate", "acceleration", *args), *needles)


def test_bad_scenario_file(tmp_path):
    path = tmp_path / "ride.toml"
    path.write_text("name = 'x'\nduration = 1.0\nspeeed_kmh = 20\n")
    assert_clean_error(invoke("simulate", str(path)), str(path), "speeed_kmh", "unknown key")
    assert_clean_error(invoke("simulate", "no_such_ride"), "no_such_ride", "acceleration")


def test_vectorised_adhesion_lookup_equals_the_scalar_one(br120):
    """Post-processing's lookup over arrays gives each sample the law and C1 that the user
    function's scalar lookup gives: sections (adjacent and apart, one per wheel), steps, and
    samples exactly on a boundary or step time."""
    sc = Scenario(
        duration=1.0,
        sections=[
            {"start": 2.0, "end": 3.0, "condition": "wet", "mu_factor": 0.8},
            {"start": 3.0, "end": 4.5, "wheel": "left", "mu_factor": 0.5},
            {"start": 6.0, "end": 7.0, "wheel": "right", "condition": "dry"},
        ],
        steps=[{"time": 0.3, "wheel": "both", "mu_factor": 0.7}, {"time": 0.6, "mu_factor": 0.5}],
    )
    profile = Simulation(br120, sc).profile
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(0.0, 8.0, 400), [2.0, 3.0, 4.5, 6.0, 7.0]])
    t = np.concatenate([rng.uniform(0.0, 1.0, 400), [0.3, 0.6, 0.0, 0.3, 0.6]])
    for wheel, n_laws in ((0, 3), (1, 2)):  # right: article, wet, dry; left: article, wet
        laws, index, c1 = profile.lookup_arrays(wheel, t, x)
        for i in range(x.size):
            law, factor = profile.lookup(wheel, t[i], x[i])
            assert laws[index[i]] is law
            assert c1[i] == pytest.approx(factor, rel=1e-15)
        assert len({id(laws[i]) for i in index}) == n_laws


# ---------------------------------------------------------------- starting from halt (issue 14)


def momentum_balance_speed(vehicle, torque: float, t: float) -> float:
    """Closed-form v(t) [m/s] of an open-loop start from halt at constant wheel torque [Nm].

    The axle's share of the train with the rotating inertias reflected to the rim,
    m_eff = m + ΣJ/r², pulled by F = M/r against rolling resistance R = m g k_roll and air
    c V²:  m_eff dV/dt = F − R − c V²  ⇒  V(t) = √((F − R)/c) · tanh(√((F − R) c) · t' / m_eff),
    with t' = t − T_I: the PT2 motor's torque impulse falls short of the step by M·T_I.
    """
    m = vehicle.train.mass_per_axle
    r = vehicle.wheel.radius
    m_eff = m + sum(vehicle.drivetrain.reflected_inertias().values()) / r**2
    f_roll, c_air, _ = resistance_coefficients(vehicle.train)
    drive = torque / r - f_roll
    return math.sqrt(drive / c_air) * math.tanh(
        math.sqrt(drive * c_air) * (t - vehicle.motor.t_i) / m_eff
    )


@pytest.mark.parametrize("transient", [False, True])
@pytest.mark.parametrize("torque", [10e3, 20e3, 30e3, 35e3])
def test_open_loop_start_from_halt_follows_the_momentum_balance(torque, transient):
    """Full open-loop torque on a standing train, 10 s at the default step: every start runs
    (the step is reduced where Newton fails, at the adhesion limit at standstill) and lands on
    the momentum balance."""
    veh = load_vehicle(
        "br120",
        [
            ("control.kind", "constant_torque"),
            ("control.torque", torque),
            ("contact.transient", transient),
        ],
    )
    sc = load_scenario("acceleration", [("duration", 10.0), ("output_step", 1e-2)])
    result = Simulation(veh, sc).run()
    v_end = result.data["vehicle_speed"].iloc[-1]
    assert v_end == pytest.approx(momentum_balance_speed(veh, torque, 10.0), rel=5e-3)
    assert result.metadata["solver"]["step_reductions"] >= 0
    assert result.metadata["contact"]["transient"] is transient


def test_wind_up_spreads_over_both_wheels_by_rolling():
    """At standstill the axle is statically indeterminate: the contacts are far stiffer than
    the axle, so the directly driven (right) wheel carries nearly all the torque. Rolling
    spreads it: F_R − F_L decays over the rolled distance with the length
    L = σ + r² C/(2 k_axle) (docs/contact.md) — on this set ~0.26 m, i.e. the first ~2 s of
    a start, not a time constant. Checked on a 10 kNm start (linear range of the contact)."""
    veh = load_vehicle("br120", [("control.kind", "constant_torque"), ("control.torque", 10e3)])
    d = Simulation(veh, load_scenario("acceleration", [("duration", 5.0)])).run().data
    patch = Simulation(veh, load_scenario("acceleration")).patch
    r, k_axle = veh.wheel.radius, veh.drivetrain.springs["wheelset_axle"].stiffness
    slope = 0.5 * (0.72 + 0.36) * patch.kalker_stiffness  # Polach's initial slope, article rail
    length = r**2 * slope / (2 * k_axle)
    x = d["position"].to_numpy()
    split = ((d["force_right"] - d["force_left"]) / (d["force_right"] + d["force_left"])).to_numpy()
    sel = (x > 0.2) & (x < 1.0)
    fitted = -1.0 / np.polyfit(x[sel], np.log(np.abs(split[sel])), 1)[0]
    assert fitted == pytest.approx(length, rel=0.25)
    assert split[np.searchsorted(x, 0.02)] > 0.5  # right wheel carries most at the start
    assert abs(split[np.searchsorted(x, 1.2)]) < 0.01


def test_torque_above_the_rail_limit_runs_away_as_physics():
    """60 kNm exceeds what both wheels can carry (2 μ Q ≈ 74 kN ≈ 46 kNm at standstill): the
    run ends as a run-away naming the wheel, the time and the slip; exit code of a failed run,
    one line, no traceback: the installed script, whose exit status this is about."""
    args = [
        "simulate",
        "acceleration",
        "--set",
        "control.kind=constant_torque",
        "--set",
        "control.torque=60000",
        "--set",
        "scenario.duration=10",
    ]
    proc = subprocess.run([installed_script(), *args], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    (line,) = [x for x in proc.stderr.splitlines() if x.strip()]
    assert line.startswith("torsim: simulation failed: ")
    assert "wheel ran away at t = " in line and "slip velocity" in line
    assert "right" in line or "left" in line
    assert "solver" not in line


def test_step_is_reduced_where_newton_fails_and_samples_stay_on_their_grid():
    """The steady law at standstill, 30 kNm: Newton fails at the adhesion limit at the nominal
    step (the contact's slope ∝ 1/v_min). The run goes on with reduced steps, counts them, and
    the controller is still sampled exactly on its 1 ms grid; the result agrees with a run at a
    quarter of the step, where no reduction is needed."""
    veh = load_vehicle("br120", [("control.kind", "constant_torque"), ("control.torque", 30e3)])

    class Recording(ConstantTorque):
        def __init__(self):
            super().__init__(30e3, 1e-3)
            self.times = []

        def step(self, m):
            self.times.append(m.time)
            return super().step(m)

    runs = []
    for h in (1e-4, 2.5e-5):
        sc = load_scenario("acceleration", [("duration", 1.0), ("step_size", h)])
        ctrl = Recording()
        runs.append((Simulation(veh, sc, controller=ctrl).run(), ctrl.times))
    (coarse, times), (fine, _) = runs
    assert coarse.metadata["solver"]["step_reductions"] > 0
    assert fine.metadata["solver"]["step_reductions"] == 0
    k = np.arange(len(times))
    assert len(times) == 1000 and np.allclose(times, k * 1e-3, rtol=0, atol=1e-12)
    v1, v2 = coarse.data["vehicle_speed"].iloc[-1], fine.data["vehicle_speed"].iloc[-1]
    assert v1 == pytest.approx(v2, rel=2e-3)


def test_transient_creep_steady_state_is_the_steady_law():
    """Held speed, constant torque at 97 % of the adhesion maximum, started in steady state:
    with transient creep the state stays where the steady law puts it — creepage w/V_reg,
    forces equal to the steady law's — to the solver's tolerance."""
    results = {}
    for transient in (False, True):
        veh = load_vehicle(
            "br120", [("control.kind", "constant_torque"), ("contact.transient", transient)]
        )
        sc = Scenario(
            duration=0.2, initial_speed_kmh=20.0, hold_speed=True, initial_utilisation=0.97
        )
        sim = Simulation(veh, sc)
        sim.controller.torque = sim.initial_torque()
        results[transient] = sim.run().data
    a, b = results[False], results[True]
    assert np.allclose(b["creepage_right"], a["creepage_right"], rtol=1e-6)
    assert np.allclose(b["force_left"], a["force_left"], rtol=1e-6)
    assert np.ptp(b["force_right"]) < 1e-6 * b["force_right"].mean()


def test_transient_analytic_jacobian_gives_the_numerical_result():
    veh = load_vehicle("br120", [("contact.transient", True)])
    for name, duration in (("adhesion_step", 0.4), ("acceleration", 0.5)):
        sc = load_scenario(name, [("duration", duration)])
        a = Simulation(veh, sc, analytic_jacobian=True).run().data
        b = Simulation(veh, sc, analytic_jacobian=False).run().data
        scale = b["axle_torque"].abs().max()
        assert np.max(np.abs(a["axle_torque"] - b["axle_torque"])) < 1e-5 * scale
        assert np.allclose(a["creepage_left"], b["creepage_left"], rtol=1e-5, atol=1e-9)


def test_start_from_halt_campaign_fails_only_for_physical_reasons(tmp_path):
    """The built-in campaign, cut to its corners (to keep the suite fast): below the rail's
    limit a start is done; above it, failed as a named wheel's run-away — never a solver
    message. The full campaign: ``torsim campaign run start_from_halt``."""
    import sqlite3
    import tomllib

    from torsim.campaigns.spec import campaign_path

    spec = tomllib.loads(campaign_path("start_from_halt").read_text())
    torques = spec["grid"]["vehicle.control.torque"]
    assert min(torques) == 10e3 and max(torques) == 60e3
    assert set(spec["grid"]["vehicle.contact.condition"]) == {"article", "dry", "wet"}
    lines = campaign_path("start_from_halt").read_text().split("[grid]")[0]
    lines = lines.replace('"scenario.duration" = 3.0', '"scenario.duration" = 2.0')
    path = tmp_path / "corners.toml"
    path.write_text(
        lines + '[grid]\n"vehicle.control.torque" = [10.0e3, 60.0e3]\n'
        '"vehicle.contact.condition" = ["article", "wet"]\n'
        '"vehicle.contact.transient" = [false, true]\n'
    )
    db = tmp_path / "runs.db"
    proc = run_cli("campaign", "run", str(path), "--db", f"sqlite:///{db}", "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    with sqlite3.connect(db) as con:
        rows = con.execute("select status, error, params from runs").fetchall()
    assert len(rows) == 8
    for status, error, params in rows:
        torque = json.loads(params)["vehicle.control.torque"]
        if torque < 20e3:
            assert status == "done", error
        else:  # 60 kNm exceeds 2 μ0 Q r on both rails
            assert status == "failed"
            assert "wheel ran away at t = " in error and "solver" not in error, error


@pytest.mark.parametrize("drop", [0.35, 1.0])
def test_transient_creep_hardly_changes_the_adhesion_drop_swing_up(drop):
    """The article's Section 4 case at 20 km/h: transient creep (σ/V = 2.5 ms, an eighth of the
    50.8 Hz period) changes dt_max by < 3 % and the axle torque at the first maximum by < 3 % of
    the pre-event torque (docs/contact.md: as a fraction of M_t itself the change grows for large
    drops, because M_t itself falls towards zero)."""
    events = {}
    for transient in (False, True):
        veh = load_vehicle("br120", [("contact.transient", transient)])
        sc = load_scenario("adhesion_step", [("adhesion_drop", drop), ("duration", 0.45)])
        events[transient] = torsional_events(Simulation(veh, sc).run())[0]
    steady, relaxed = events[False], events[True]
    assert relaxed.dt_max == pytest.approx(steady.dt_max, rel=0.03)
    assert abs(relaxed.mt_first_max - steady.mt_first_max) < 0.03 * steady.mt_before
    swing = steady.mt_first_max - steady.mt_before
    assert relaxed.mt_first_max - relaxed.mt_before == pytest.approx(swing, rel=0.03)


def test_the_state_check_names_the_non_finite_column_and_a_runaway_wheel():
    """Simulation._check (after every solve): the non-finite columns named, text columns
    ignored; a wheel beyond the runaway slip named with its side."""
    from torsim.errors import SimulationFailed

    frame = pd.DataFrame(
        {
            "time": np.arange(4.0),
            "axle_torque": [1.0, np.inf, 2.0, 3.0],
            "motor_torque": [1.0, 2.0, np.nan, 3.0],
            "phase": list("abcd"),
            "slip_velocity_left": np.zeros(4),
        }
    )
    with pytest.raises(SimulationFailed, match=r"non-finite \(axle_torque, motor_torque\)"):
        Simulation._check(frame)
    frame[["axle_torque", "motor_torque"]] = 1.0
    Simulation._check(frame)  # finite, no runaway: passes
    frame.loc[2, "slip_velocity_left"] = -1e3
    with pytest.raises(SimulationFailed, match="left wheel ran away"):
        Simulation._check(frame)
