"""Measured rides: import of torsim-made test rides (MDF 4, CSV, Parquet), their events against
the simulated run's, storing once, clean errors, and the Polach fit.

The test rides are made by torsim (``torsim.rides.synthetic``): a simulated run resampled to a
measurement system's 2 kHz (``scipy.signal.resample_poly``, anti-aliased), with Gaussian sensor
noise and a zero offset of the torque bridge that the channel map takes off:

* axle torque σ = 100 Nm (0.1 % of a 100 kNm range), offset +0.8 kNm, stored in kNm;
* wheel speeds σ = 2e-3 rad/s (1.25 mm/s at the tread), stored in rpm;
* vehicle speed σ = 0.01 m/s (radar), stored in km/h; motor torque σ = 20 Nm, motor side.

Tolerances, from the noise after the import's filters (150 Hz on torque and wheel speeds:
σ × √(150/1000) ≈ 40 Nm and 0.5 mm/s; 2 Hz on the vehicle speed: 0.45 mm/s) and the 2 kHz
sample period (0.5 ms); the largest deviation seen over 8 noise seeds in brackets:

* event time (spraying): one sample of each record, 0.5 + 0.2 ms [0.3 ms];
* dt_max: 3 ms — the event's sample plus the noise on the parabola-refined time of a flat first
  maximum [1.8 ms]; found from the slip: plus the onset's up to 3 ms [1.6 ms];
* M_t (first maximum, largest |M_t|): 300 Nm + 0.5 % — ~5 σ of the filtered noise and the
  2 kHz sampling of a 51 Hz peak (≤ 0.3 %) [151 Nm];
* dv_s: 4 mm/s, ~5 σ of the filtered slip noise and one sample of the turning point [1.9 mm/s];
* dμ (left wheel, transmitted μ): 4e-3 — means over 20 ms of F_L = (M_t − J ω̇)/r, whose noise
  is ~3e-4, plus the 20 ms window moving with the turning point by a sample [2.1e-3].
"""

from __future__ import annotations

import json
import math
import sqlite3

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from torsim.analysis.events import torsional_events
from torsim.cli.main import app
from torsim.config.parameters import load_vehicle
from torsim.config.scenario import load_scenario
from torsim.db.store import Store
from torsim.model.contact.patch import PolachLaw, contact_patch, load_condition, resolve_condition
from torsim.rides.fit import fit_polach
from torsim.rides.importer import analyse_ride, import_ride
from torsim.rides.synthetic import (
    CHANNEL_MAP,
    NOISE,
    SPRAYING_MAP,
    TORQUE_OFFSET_KNM,
    channel_map_text,
    synthetic_ride,
    write_ride,
)
from torsim.run.simulation import Simulation

from .conftest import assert_clean_error, run_cli

pytest.importorskip("asammdf")

RATE = 2000.0  # [Hz] the measurement system
TOL = {"time": 0.7e-3, "dt_max": 3e-3, "mt": 300.0, "mt_rel": 5e-3, "d_vs": 4e-3, "d_mu": 4e-3}
MAP, SPRAYING = CHANNEL_MAP, SPRAYING_MAP


@pytest.fixture(scope="module")
def br120_module():
    return load_vehicle("br120")


@pytest.fixture(scope="module")
def wet_ride(br120_module):
    """One wet section at 20 km/h: one dry→wet and one wet→dry change."""
    scenario = load_scenario("wet_ride", [("spraying.count", 1)])
    return Simulation(br120_module, scenario).run()


@pytest.fixture(scope="module")
def adhesion_step(br120_module):
    return Simulation(br120_module, load_scenario("adhesion_step")).run()


@pytest.fixture(scope="module")
def files(tmp_path_factory, wet_ride, adhesion_step):
    """The test rides as MDF 4, CSV and Parquet, with their channel maps."""
    folder = tmp_path_factory.mktemp("rides")
    wet = synthetic_ride(wet_ride, RATE)
    write_ride(wet, folder / "wet.mf4")
    wet.to_csv(folder / "wet.csv", index=False)
    # Parquet in other units: time in ms, torque in Nm with the offset, wheels at the tread
    radius = wet_ride.vehicle.wheel.radius
    other = wet.assign(
        t=wet["t"] * 1e3,
        MT_axle=wet["MT_axle"] * 1e3,
        n_R=wet["n_R"] * 2 * math.pi / 60 * radius * 3.6,
        n_L=wet["n_L"] * 2 * math.pi / 60 * radius,
    )
    other.to_parquet(folder / "wet.parquet")
    wet_map = channel_map_text(wet_ride, wet)
    (folder / "wet.toml").write_text(wet_map)
    (folder / "wet_parquet.toml").write_text(
        wet_map.replace('time = "t"', 'time = "t"\ntime_unit = "ms"')
        .replace('unit = "kNm"\noffset = -0.8', 'unit = "Nm"\noffset = -800.0')
        .replace('name = "n_R"\nunit = "rpm"', 'name = "n_R"\nunit = "km/h"')
        .replace('name = "n_L"\nunit = "rpm"', 'name = "n_L"\nunit = "m/s"')
    )
    step = synthetic_ride(adhesion_step, RATE, seed=2)
    step.to_csv(folder / "step.csv", index=False)
    write_ride(step, folder / "step.mf4")
    (folder / "step.toml").write_text(MAP)
    return folder


def reference(result) -> list[tuple]:
    """(event, transmitted dμ) of the simulated run: the measured kind of dμ, from the
    simulation's own contact force (an independent result for the reconstructed one)."""
    return [(e, e.d_mu_transmitted) for e in torsional_events(result)]


def assert_events_match(measured, simulated, time_tol, dt_tol):
    assert len(measured) == len(simulated)
    for e, d_mu in simulated:
        (m,) = [m for m in measured if m.wheel == e.wheel and abs(m.time_s - e.time_s) < 0.01]
        assert abs(m.time_s - e.time_s) <= time_tol, (m.time_s, e.time_s)
        assert m.dt_max == pytest.approx(e.dt_max, abs=dt_tol)
        for key in ("mt_first_max", "mt_abs_max"):
            ref = getattr(e, key)
            assert getattr(m, key) == pytest.approx(ref, abs=TOL["mt"] + TOL["mt_rel"] * abs(ref))
        assert m.d_vs == pytest.approx(e.d_vs, abs=TOL["d_vs"])
        assert m.frequency_hz == pytest.approx(e.frequency_hz, abs=0.1)
        if hasattr(e, "change"):  # the kind of change, where events carry it
            assert m.change == e.change
        assert math.isnan(m.d_mu)  # the rail's available μ is not measured
        if e.wheel == "left":
            assert m.d_mu_transmitted == pytest.approx(d_mu, abs=TOL["d_mu"])
        else:  # the right wheel's force needs the drive's dynamics: not measured
            assert math.isnan(m.d_mu_transmitted)


@pytest.mark.parametrize("name", ["wet.mf4", "wet.csv", "wet.parquet"])
def test_imported_events_match_the_simulated_run(files, wet_ride, br120_module, name):
    channels = files / ("wet_parquet.toml" if name.endswith("parquet") else "wet.toml")
    result, events, criterion, series, _ = analyse_ride(files / name, channels, br120_module)
    assert criterion == "spraying" and series.rate_hz == pytest.approx(RATE)
    assert {e.kind for e in events} == {"section"}
    # the offset is taken off: the torque before the first event is the simulated one
    before = result.data["time"] < 0.2
    sim_before = wet_ride.data["time"] < 0.2
    assert result.data["axle_torque"][before].mean() == pytest.approx(
        wet_ride.data["axle_torque"][sim_before].mean(), abs=20.0
    )
    assert_events_match(events, reference(wet_ride), TOL["time"], TOL["dt_max"])


@pytest.mark.parametrize("name", ["step.csv", "step.mf4"])
def test_adhesion_change_found_from_the_slip(files, adhesion_step, br120_module, name):
    """No spraying signal: the left wheel's μ step at 0.25 s is found from the slip, its onset
    up to 3 ms early (zero-phase filters), never late by more than a sample."""
    _, events, criterion, _, _ = analyse_ride(files / name, files / "step.toml", br120_module)
    assert criterion == "slip"
    ((sim, _),) = simulated = reference(adhesion_step)
    (event,) = events
    assert event.wheel == "left" and event.kind == "slip"
    assert -3e-3 <= event.time_s - sim.time_s <= 0.5e-3
    assert_events_match(events, simulated, 3e-3, TOL["dt_max"] + 3e-3)


def test_import_stores_once_with_origin_and_hash(files, tmp_path, wet_ride):
    db = tmp_path / "rides.db"
    args = ("ride", "import", str(files / "wet.mf4"), "--campaign", "measured_ride")
    first = run_cli(*args, "--channels", str(files / "wet.toml"), "--db", str(db), "--json")
    assert first.returncode == 0, first.stderr
    stored = json.loads(first.stdout)
    simulated = torsional_events(wet_ride)
    right = sum(e.wheel == "right" for e in simulated)
    assert stored["stored"] and len(stored["events"]) == len(simulated)
    # the same content under another name and campaign is the same ride
    copy = tmp_path / "copy.mf4"
    copy.write_bytes((files / "wet.mf4").read_bytes())
    again = run_cli(
        "ride", "import", str(copy), "--campaign", "other", "--channels", str(files / "wet.toml"),
        "--db", str(db), "--json",
    )  # fmt: skip
    assert again.returncode == 0, again.stderr
    found = json.loads(again.stdout)
    assert not found["stored"] and found["campaign"] == "measured_ride"
    assert found["run_id"] == stored["run_id"]
    with sqlite3.connect(db) as conn:
        runs = conn.execute("select origin, source_hash, speed_kmh, status from runs").fetchall()
        n_events = conn.execute("select count(*) from events").fetchone()[0]
        nulls = conn.execute(
            "select count(*) from events where d_mu_transmitted is null"
        ).fetchone()[0]
        available = conn.execute("select count(*) from events where d_mu is not null").fetchone()
    assert available[0] == 0  # the rail's available μ is not measured
    assert len(runs) == 1 and n_events == len(simulated)
    assert nulls == right  # right wheel: dμ not measured
    origin, digest, speed, status = runs[0]
    assert origin == "measured" and status == "done" and len(digest) == 64
    assert speed == pytest.approx(20.0, abs=0.05)


def test_import_refuses_a_simulated_campaign(files, tmp_path, br120_module):
    db = str(tmp_path / "mixed.db")
    store = Store(db)
    cid = store.campaign_id("sim")
    store.add_result(
        cid,
        {"case_index": 0, "param_hash": "x", "params": {}, "status": "done",
         "torsim_version": "0", "exudyn_version": "0"},
    )  # fmt: skip
    with pytest.raises(ValueError, match="holds simulated runs"):
        import_ride(files / "wet.csv", files / "wet.toml", "sim", br120_module, db)
    assert len(store.runs("sim")) == 1


def dump(db) -> list[str]:
    """The database's content as SQL (its file's bytes move with SQLite's WAL checkpoints)."""
    with sqlite3.connect(db) as conn:
        return list(conn.iterdump())


def _broken(files, tmp_path, case):
    """(file, channel map) of a broken import and what its message must name."""
    wet = pd.read_csv(files / "wet.csv")
    base = MAP + SPRAYING
    if case == "missing channel":
        (tmp_path / "m.toml").write_text(base.replace('"n_L"', '"n_links"'))
        return files / "wet.csv", tmp_path / "m.toml", ("channels.wheel_speed_left", "n_links")
    if case == "unit not allowed":
        (tmp_path / "m.toml").write_text(base.replace('unit = "kNm"', 'unit = "km/h"'))
        return files / "wet.csv", tmp_path / "m.toml", ("channels.axle_torque.unit", "km/h")
    if case == "unit not the file's":
        (tmp_path / "m.toml").write_text(base.replace('"kNm"\noffset = -0.8', '"Nm"'))
        return files / "wet.mf4", tmp_path / "m.toml", ("channels.axle_torque", "MT_axle", "kNm")
    if case == "time not monotonic":
        wet.loc[[100, 101], "t"] = wet.loc[[101, 100], "t"].to_numpy()
        wet.to_csv(tmp_path / "bad.csv", index=False)
        return (
            tmp_path / "bad.csv",
            files / "wet.toml",
            ("time column 't'", "not strictly increasing", "row 102"),
        )
    if case == "no number":
        wet["n_R"] = wet["n_R"].astype(object)
        wet.loc[5, "n_R"] = "overflow"
        wet.to_csv(tmp_path / "bad.csv", index=False)
        return tmp_path / "bad.csv", files / "wet.toml", ("channels.wheel_speed_right", "row 6")
    raise AssertionError(case)


@pytest.mark.parametrize(
    "case",
    ["missing channel", "unit not allowed", "unit not the file's", "time not monotonic",
     "no number"],
)  # fmt: skip
def test_broken_ride_is_a_clean_error_and_stores_nothing(files, tmp_path, br120_module, case):
    """In-process through the CLI app (CliRunner: the same command, ~3 s less per case than a
    subprocess on this machine); exit code 2, one line, the database unchanged."""
    db = tmp_path / "rides.db"
    import_ride(files / "step.csv", files / "step.toml", "m", br120_module, str(db))
    stored = dump(db)
    path, channels, needles = _broken(files, tmp_path, case)
    args = ["ride", "import", str(path), "--campaign", "m", "--channels", str(channels)]
    proc = CliRunner().invoke(app, [*args, "--db", str(db)])
    proc.returncode = proc.exit_code  # the fields assert_clean_error reads
    assert_clean_error(proc, *needles)
    with sqlite3.connect(db) as conn:
        assert conn.execute("select count(*) from runs").fetchone()[0] == 1
    assert dump(db) == stored


# ----------------------------------------------------------------------------- Polach fit


def noisy_characteristic(patch, condition, seed, sigma_mu=0.002, speed=10.0):
    """Polach's F(w) at ``speed`` [m/s], w = 0 … 4 m/s, with noise σ = sigma_mu · Q."""
    w = np.linspace(0.0, 4.0, 400)
    v = np.full_like(w, speed)
    exact = PolachLaw(patch, condition, 0.1).force_array(w, v)
    rng = np.random.default_rng(seed)
    return w, v, exact, exact + rng.normal(0.0, sigma_mu * patch.load, w.size)


@pytest.mark.parametrize("name", ["article", "wet"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_polach_fit_recovers_the_parameters(br120, name, seed):
    """Each parameter within its 99 % interval (Bonferroni over five: jointly ≥ 95 %), the
    reported 95 % interval about ±2 σ, and the refitted curve within 2 % of the original for
    w ≥ 0.02 m/s."""
    patch, truth = contact_patch(br120.wheel), load_condition(name)
    w, v, exact, noisy = noisy_characteristic(patch, truth, seed)
    fit = fit_polach(w, v, noisy, patch, 0.1)
    assert fit.residual_rms == pytest.approx(0.002, rel=0.15)  # the noise, nothing left over
    for key, value in fit.values.items():
        assert abs(value - getattr(truth, key)) <= 2.59 * fit.std[key], key
        lo, hi = fit.ci95[key]
        assert (hi - lo) / 2 == pytest.approx(1.97 * fit.std[key], rel=0.01)
    refit = PolachLaw(patch, fit.condition(), 0.1).force_array(w, v)
    sel = w >= 0.02
    assert np.max(np.abs(refit[sel] / exact[sel] - 1.0)) < 0.02


def test_fit_adhesion_cli_writes_a_usable_condition(br120, tmp_path):
    """A slow slip sweep of the left wheel (0 → 3 m/s in 15 s at 36 km/h) on the article's
    rail, written as a ride file with torque and wheel-speed noise; the fitted TOML works as a
    vehicle's contact.condition. The vehicle speed is noise-free here: its error is an error of
    the slip itself, which least squares does not model — 1 mm/s of it is ~1 kN in the creep
    region (docs/rides.md); with the radar's 0.01 m/s it biases k_A and k_S by many σ."""
    patch, truth = contact_patch(br120.wheel), load_condition("article")
    law = PolachLaw(patch, truth, br120.contact.v_min)
    r, j_left = br120.wheel.radius, br120.drivetrain.reflected_inertias()["left_wheel"]
    t = np.arange(0.0, 15.0, 1.0 / RATE)
    speed = np.full_like(t, 10.0)
    slip = 3.0 * t / 15.0
    omega = (speed + slip) / r
    # the left wheel: J ω̇ = M_t − F r, so the axle torque carries F r + J ω̇
    torque = law.force_array(slip, speed) * r + j_left * (3.0 / 15.0) / r
    rng = np.random.default_rng(4)
    frame = pd.DataFrame(
        {
            "t": t,
            "MT_axle": (torque + rng.normal(0, NOISE["torque"], t.size)) / 1e3 + TORQUE_OFFSET_KNM,
            "n_R": omega * 60 / (2 * math.pi),
            "n_L": (omega + rng.normal(0, NOISE["omega"], t.size)) * 60 / (2 * math.pi),
            "v_radar": speed * 3.6,
            "M_mot": 0.0,
        }
    )
    frame.to_csv(tmp_path / "sweep.csv", index=False)
    (tmp_path / "map.toml").write_text(MAP)
    out = tmp_path / "measured_rail.toml"
    proc = CliRunner().invoke(
        app,
        ["ride", "fit-adhesion", str(tmp_path / "sweep.csv"), "--channels",
         str(tmp_path / "map.toml"), "--out", str(out), "--from", "0.1", "--to", "14.9", "--json"],
    )  # fmt: skip
    assert proc.exit_code == 0, proc.stderr
    report = json.loads(proc.stdout)
    fitted = load_condition(str(out))
    for key in report["values"]:  # within the 99 % interval (Bonferroni over five)
        assert abs(report["values"][key] - getattr(truth, key)) <= 2.58 * report["std"][key]
        assert getattr(fitted, key) == pytest.approx(report["values"][key], rel=1e-12)
    vehicle = load_vehicle("br120", [("contact.condition", str(out))])
    refit = PolachLaw(patch, resolve_condition(vehicle.contact), br120.contact.v_min)
    w = np.linspace(0.02, 3.0, 300)
    v = np.full_like(w, 10.0)
    assert np.max(np.abs(refit.force_array(w, v) / law.force_array(w, v) - 1.0)) < 0.02


def test_fit_adhesion_bad_option_is_a_clean_error(tmp_path):
    (tmp_path / "map.toml").write_text(MAP)
    args = ["ride", "fit-adhesion", str(tmp_path / "none.csv"), "--channels"]
    proc = CliRunner().invoke(app, [*args, str(tmp_path / "map.toml"), "--stride", "0"])
    proc.returncode = proc.exit_code
    assert_clean_error(proc, "--stride", "must be > 0")
    proc = CliRunner().invoke(app, [*args, str(tmp_path / "map.toml")])
    proc.returncode = proc.exit_code
    assert_clean_error(proc, "none.csv", "file not found")


def test_motor_current_reads_as_motor_torque(files, tmp_path, br120_module, wet_ride):
    """A current channel with a torque constant gives the motor torque channel's values."""
    from torsim.rides.channels import load_channel_map
    from torsim.rides.reader import read_ride

    k_t = 9.5  # [Nm/A] motor shaft
    wet = pd.read_csv(files / "wet.csv")
    wet.assign(I_mot=wet["M_mot"] / k_t * 1e-3).to_csv(tmp_path / "i.csv", index=False)
    current = MAP.replace(
        '[channels.motor_torque]\nname = "M_mot"\nunit = "Nm"\nside = "motor"',
        f'[channels.motor_current]\nname = "I_mot"\nunit = "kA"\ntorque_constant = {k_t}',
    )
    assert "motor_current" in current
    (tmp_path / "i.toml").write_text(current)
    radius, gear = br120_module.wheel.radius, br120_module.drivetrain.gear_ratio
    by_current = read_ride(tmp_path / "i.csv", load_channel_map(tmp_path / "i.toml"), radius, gear)
    by_torque = read_ride(files / "wet.csv", load_channel_map(files / "wet.toml"), radius, gear)
    np.testing.assert_allclose(
        by_current.data["motor_torque"], by_torque.data["motor_torque"], rtol=1e-9, atol=1e-6
    )
    # on the wheel side (× gear ratio): the simulated motor torque over the first 0.5 s
    measured = by_torque.data[by_torque.data["time"] < 0.5]["motor_torque"].mean()
    simulated = wet_ride.data[wet_ride.data["time"] < 0.5]["motor_torque"].mean()
    assert measured == pytest.approx(simulated, abs=20.0)
