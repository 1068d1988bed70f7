"""The torsional-vibration protection (torsim/control/protection.py) and the controller
extension point it uses: parameter blocks owned by a controller, measurements of wheel speeds
and spring torques."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import BaseModel, Field

from torsim.analysis.events import band_envelope, torsional_events
from torsim.config.parameters import load_vehicle
from torsim.config.scenario import Scenario, load_scenario
from torsim.control import Measurement, ProtectionParams, base, register_controller
from torsim.control.protection import VibrationProtection
from torsim.control.slip import ConstantTorque
from torsim.errors import TorsimInputError
from torsim.run.simulation import Simulation

PROTECTED = ("control.kind", "vibration_protection")
KEY = "control.params.vibration_protection"
F_WHEELSET = 50.76  # [Hz] the wheelset mode (article Table 3)


def protected(*settings):
    return load_vehicle("br120", [PROTECTED, *((f"{KEY}.{k}", v) for k, v in settings)])


@pytest.mark.parametrize(
    ("key", "value", "needle"),
    [
        ("reduction", 1.5, "vibration_protection.reduction"),
        ("threshold_nm", -1.0, "vibration_protection.threshold_nm"),
        ("threshold_nm", math.nan, "finite"),
        ("band_hz", [60.0, 40.0], "band_hz"),
        ("signal", "rotor_speed", "vibration_protection.signal"),
        ("inner", "nobody", "vibration_protection.inner"),
    ],
)
def test_parameters_are_validated(key, value, needle):
    with pytest.raises(TorsimInputError, match=needle):
        veh = protected((key, value))
        Simulation(veh, Scenario(duration=0.1, initial_speed_kmh=20.0, hold_speed=True))


def test_unknown_key_and_block_and_nyquist():
    with pytest.raises(TorsimInputError, match="no key 'bogus'"):
        protected(("bogus", 1.0))
    with pytest.raises(TorsimInputError, match="no controller owns the block"):
        load_vehicle("br120", [("control.params", {"nobody": {"a": 1}})])
    veh = protected(("band_hz", [40.0, 600.0]))
    with pytest.raises(TorsimInputError, match="Nyquist"):
        Simulation(veh, Scenario(duration=0.1, initial_speed_kmh=20.0, hold_speed=True))


class _Probe(BaseModel):
    """Parameters of the example controller: its constant set value."""

    torque_nm: float = Field(ge=0)


class _Recorder:
    """An example controller with its own parameter block, which reads every wheel speed and
    the axle torque (what issue 15 asks a new controller to be able to do)."""

    state_names = ("seen_time", "seen_axle_torque", "seen_speed_difference")

    def __init__(self, torque: float, sample_time: float):
        self.torque, self.sample_time = torque, sample_time
        self.seen = (0.0, 0.0, 0.0)

    def start(self, m, torque):
        self.step(m)

    def step(self, m):
        self.seen = (m.time, m.axle_torque, m.wheel_speeds[0] - m.wheel_speeds[1])
        return self.torque

    def state(self):
        return self.seen


def test_a_new_controller_owns_its_parameters_and_measures_the_axle(monkeypatch):
    monkeypatch.setattr(base, "_REGISTRY", dict(base._REGISTRY))  # undone after the test
    register_controller(
        "recorder",
        lambda veh, sc, p: _Recorder(p.torque_nm, veh.control.sample_time),
        params=_Probe,
    )
    veh = load_vehicle(
        "br120",
        [("control.kind", "recorder"), ("control.params", {"recorder": {"torque_nm": 3e4}})],
    )
    sc = Scenario(duration=0.1, initial_speed_kmh=20.0, hold_speed=True, initial_utilisation=0.5)
    d = Simulation(veh, sc).run().data
    # each sample's measurement against the post-processed state at the sample's instant
    t = d["time"].to_numpy()
    sample = d.drop_duplicates("seen_time").iloc[1:]
    at = sample["seen_time"].to_numpy()
    assert len(at) > 90
    assert np.allclose(sample["seen_axle_torque"], np.interp(at, t, d["axle_torque"]), atol=1e-6)
    difference = np.interp(at, t, d["wheel_speed_right"] - d["wheel_speed_left"])
    assert np.allclose(sample["seen_speed_difference"], difference, atol=1e-12)
    assert sample["seen_axle_torque"].std() > 1e3  # the torque swings: the check is not trivial
    with pytest.raises(TorsimInputError, match="recorder.torque_nm"):
        load_vehicle("br120", [("control.params", {"recorder": {"torque_nm": -1.0}})])
    with pytest.raises(TorsimInputError, match="control.params.recorder"):  # required, not given
        Simulation(load_vehicle("br120", [("control.kind", "recorder")]), sc)


def _stage(**settings) -> VibrationProtection:
    params = ProtectionParams(**settings)
    inner = ConstantTorque(30e3, 1e-3)
    return VibrationProtection(inner, params, gain=1.0, use_axle_torque=True)


def _feed(stage, signal, t):
    m = Measurement(0.0, 0.0, 0.0, axle_torque=float(signal[0]))
    stage.start(m, 30e3)
    out = []
    for tk, x in zip(t, signal, strict=True):
        m.time, m.axle_torque = float(tk), float(x)
        out.append((stage.step(m), *stage.state()))
    return np.array(out)


def test_detector_measures_the_amplitude_at_the_mode_and_rejects_the_21_hz_mode():
    t = np.arange(0.0, 0.5, 1e-3)
    static = 20e3
    at_mode = _feed(_stage(threshold_nm=1e9), static + 5e3 * np.sin(2 * np.pi * F_WHEELSET * t), t)
    # the band-pass's steady amplitude at its centre is 1: the envelope is the amplitude
    assert at_mode[-200:, 2].max() == pytest.approx(5e3, rel=0.03)
    assert at_mode[-200:, 2].min() == pytest.approx(5e3, rel=0.06)
    # the 21 Hz mode (rotor against the wheelset) at the same amplitude: |H| of the resonator
    # with Q = f0/B ≈ 3, 1/√(1 + Q² (f/f0 − f0/f)²) ≈ 0.16
    rigid = _feed(_stage(threshold_nm=1e9), static + 5e3 * np.sin(2 * np.pi * 21.3 * t), t)
    q = math.sqrt(43.0 * 60.0) / 17.0
    f0 = math.sqrt(43.0 * 60.0)
    gain = 1.0 / math.sqrt(1.0 + q**2 * (21.3 / f0 - f0 / 21.3) ** 2)
    assert rigid[-200:, 2].max() < 1.3 * gain * 5e3
    assert at_mode[:, 0].min() == 30e3  # no trip: the set value passes


def test_trip_hold_and_release_follow_the_parameters():
    t = np.arange(0.0, 1.5, 1e-3)
    burst = np.where(t < 0.2, 8e3 * np.sin(2 * np.pi * F_WHEELSET * t), 0.0)
    out = _feed(
        _stage(
            threshold_nm=5e3, reduction=0.4, hold_time=0.1, release_time=0.3, envelope_time=0.02
        ),
        burst,
        t,
    )
    torque, factor, envelope, trips = out.T
    tripped = np.flatnonzero(factor < 1.0)
    assert trips[-1] == 1
    assert torque[tripped[0]] == pytest.approx(0.6 * 30e3)
    # released when the envelope has been below half the threshold for 0.1 s, then 0.3 s ramp
    below = np.flatnonzero((t > 0.2) & (envelope < 2.5e3))[0]
    ramp_start = below + 100
    assert factor[ramp_start - 1] == pytest.approx(0.6)
    assert factor[ramp_start + 150] == pytest.approx(0.8, abs=0.005)
    assert factor[ramp_start + 302] == 1.0
    assert np.all(torque[ramp_start + 302 :] == 30e3)


def test_detector_lag_on_a_growing_swing():
    """The detector's own lag: a swing at the wheelset mode growing as A e^(σt) passes 10 kNm at
    a known time. Through the resonator H(z) it comes out as A |H(e^((σ + jΩ)T))| e^(σt) (an
    exponential is an eigenfunction of a linear filter), the energy operator reads that amplitude
    one sample late, so the trip lags by −ln|H| / σ + T — about the resonator's group delay
    1/(π B) = 19 ms at B = 17 Hz."""
    t = np.arange(0.0, 1.0, 1e-3)
    for sigma in (5.0, 20.0):
        start = 1e3 * math.exp(-sigma * 0.4)  # crosses 10 kNm at 0.46 s (σ = 5) / 0.52 s
        swing = start * np.exp(sigma * t) * np.sin(2 * np.pi * F_WHEELSET * t)
        stage = _stage(threshold_nm=10e3)
        out = _feed(stage, 20e3 + swing, t)
        crossing = math.log(10e3 / start) / sigma
        trip = t[np.flatnonzero(out[:, 3] > 0)[0]]
        z = np.exp(complex(sigma, 2 * np.pi * F_WHEELSET) * 1e-3)
        h = stage.b0 * (1 - z**-2) / (1 + stage.a1 / z + stage.a2 / z**2)
        expected = -math.log(abs(h)) / sigma + 1e-3
        print(
            f"σ = {sigma:g} 1/s: trip {(trip - crossing) * 1e3:.1f} ms after the crossing, "
            f"expected {expected * 1e3:.1f} ms"
        )
        assert trip - crossing == pytest.approx(expected, abs=1.5e-3)
        assert 0.010 < trip - crossing < 0.025


def test_switched_off_it_is_the_schwartz_control():
    sc = load_scenario("adhesion_step", [("duration", 0.45)])
    plain = Simulation(load_vehicle("br120"), sc).run().data
    off = Simulation(protected(("enabled", False)), sc).run().data
    assert np.array_equal(plain["m_set"].to_numpy(), off["m_set"].to_numpy())
    assert off["detected_amplitude_nm"].max() > 5e3  # it watches the swing, and does not act


def test_detection_delay_and_the_peak_it_saves():
    """The delay from the adhesion change to the torque reduction (docs/open_questions.md):
    the article's 35 % drop at 20 km/h, the default threshold of 10 kNm."""
    sc = load_scenario("adhesion_step", [("duration", 0.75)])
    free = Simulation(protected(("enabled", False)), sc).run()
    guarded = Simulation(protected(), sc).run()
    (e_free,) = torsional_events(free)
    (e_guard,) = torsional_events(guarded)
    delay = e_guard.trip_delay_s
    # the swing grows from the change on; the detector trips once it passes the threshold.
    # The true amplitude, independently: zero-phase band envelope of the axle torque
    d = free.data
    after = d["time"] >= 0.25
    t = d["time"][after].to_numpy()
    envelope = band_envelope(t, d["axle_torque"][after], F_WHEELSET)
    crossing = t[np.argmax(envelope > 10e3)] - 0.25
    print(f"delay {delay * 1e3:.1f} ms; offline envelope crosses 10 kNm at {crossing * 1e3:.1f} ms")
    assert 0.05 < delay < 0.4
    assert abs(delay - crossing) < 0.03
    assert e_free.trip_delay_s == pytest.approx(delay, abs=1e-3)  # the same detection, off
    assert e_guard.mt_abs_max < 0.7 * e_free.mt_abs_max


def _true_trip(data, threshold):
    """Every trip happened while the wheelset really swung: the zero-phase band envelope of
    the axle torque within 25 ms before the trip reached 80 % of the threshold."""
    t = data["time"].to_numpy()
    envelope = band_envelope(t, data["axle_torque"], F_WHEELSET)
    trips = data["protection_trips"].to_numpy()
    for i in np.flatnonzero(np.diff(trips) > 0) + 1:
        near = (t > t[i] - 0.025) & (t <= t[i])
        if envelope[near].max() < 0.8 * threshold:
            return False
    return True


def test_no_false_trips_on_dry_rail():
    veh = protected()
    # a dry test ride under the adhesion limit (the driver asks for 200 kN, the rail carries
    # 256 kN): the drive runs at its torque limit, nothing swings, nothing trips
    ride = Scenario(
        duration=2.0,
        initial_speed_kmh=20.0,
        hold_speed=True,
        traction_force=200e3,
        initial_utilisation=0.5,
        output_step=2e-4,
    )
    d = Simulation(veh, ride).run().data
    assert d["protection_trips"].iloc[-1] == 0
    assert d["detected_amplitude_nm"].max() < 0.01 * 10e3
    # the same ride at the adhesion limit (300 kN asked): the slip control passes the maximum
    # and the wheelset swings up by itself (unprotected: 84 kNm peak within 3 s) — the trip
    # there is a true one: the wheelset really swings past the threshold
    at_limit = load_scenario("wet_ride", [("duration", 2.5), ("spraying", None)])
    d = Simulation(veh, at_limit).run().data
    assert d["protection_trips"].iloc[-1] >= 1
    assert _true_trip(d, 10e3)
    assert d["axle_torque"].abs().max() < 45e3


def test_protection_campaign_and_study(tmp_path):
    """The built-in programme expands to the wet_intervals rides × 4 settings; the study reads
    a small campaign of the same name from the database and reports the peak it saves."""
    import json

    from typer.testing import CliRunner

    from torsim.campaigns.runner import run_campaign
    from torsim.campaigns.spec import CampaignSpec, expand_cases, load_campaign
    from torsim.cli.main import app
    from torsim.db.store import Store
    from torsim.studies.article import protection_setting, protection_table

    cases = expand_cases(load_campaign("protection"))
    labels = [protection_setting(c.params) for c in cases]
    assert len(cases) == 128 and sorted(set(labels)) == ["10 kNm", "20 kNm", "40 kNm", "off"]
    assert all(c.vehicle["control"]["kind"] == "vibration_protection" for c in cases)
    spec = CampaignSpec.model_validate(
        {
            "name": "protection",
            "scenario": "adhesion_step",
            "set": {"vehicle.control.kind": "vibration_protection", "scenario.duration": 0.75},
            "grid": {
                "vehicle.control.params.vibration_protection": [
                    {"enabled": False},
                    {"threshold_nm": 10e3},
                ]
            },
        }
    )
    db = str(tmp_path / "p.db")
    assert run_campaign(spec, Store(db), workers=1).done == 2
    table = protection_table(Store(db)).set_index("setting")
    assert table.loc["off", "peak_reduction"] == 0.0
    assert table.loc["10 kNm", "peak_reduction"] > 0.3
    assert np.isfinite(table.loc["10 kNm", "traction_lost"])
    assert table.loc["10 kNm", "trips"] == 1 and table.loc["off", "trips"] == 1  # detected
    out = tmp_path / "figs"
    res = CliRunner().invoke(
        app, ["study", "protection", "--db", db, "--no-run", "--json", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    assert len(json.loads(res.stdout)["rows"]) == 2
    assert (out / "protection.png").stat().st_size > 20_000
