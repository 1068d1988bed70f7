"""The whole vehicle on one simulation path (issue 22): N driven wheelsets on one vehicle node,
the water reaching each wheelset in turn, control per group. The single-wheelset vehicle is
the case N = 1 (its results are those of tests/test_simulation.py and test_reference.py)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from tests.conftest import run_cli
from torsim.analysis.events import Event, torsional_events
from torsim.analysis.wheelset_report import peak_by_speed
from torsim.campaigns.spec import expand_cases, load_campaign
from torsim.config.parameters import load_vehicle
from torsim.config.scenario import load_scenario, wetness_factor
from torsim.control.base import Measurement
from torsim.db.store import Store
from torsim.model.modal import modal_analysis, vehicle_modes, wheelset_mode
from torsim.model.wheelsets import Wheelsets
from torsim.run.coupling import coupling_functions, coupling_layout
from torsim.run.simulation import Simulation, group_measurement

# the class 120's wheelset positions relative to wheelset 1 [m]: bogie wheelbase 2.9 m,
# pivot distance 10.3 m (docs/locomotive.md); here only distances that differ matter
OFFSETS = (0.0, -2.9, -10.3, -13.2)


def test_contact_table_is_flat_and_in_coupling_order():
    held = coupling_layout(OFFSETS, hold_speed=True, transient=True)
    assert held.size == 4 * 3 + 8 and held.vehicle == -1 and held.rotors == (0, 3, 6, 9)
    table = held.contacts
    assert table.wheelset == (0, 0, 1, 1, 2, 2, 3, 3)
    assert table.side == (0, 1) * 4
    assert table.wheel == (1, 2, 4, 5, 7, 8, 10, 11)
    assert table.creep == tuple(range(12, 20))
    assert table.offset == (0.0, 0.0, -2.9, -2.9, -10.3, -10.3, -13.2, -13.2)
    single = coupling_layout((0.0,), hold_speed=False, transient=False)  # today's [R, r, l, x]
    assert single.size == 4 and single.vehicle == 3 and single.contacts.creep == (-1, -1)


@pytest.mark.parametrize(
    ("scenario", "overrides"),
    [
        ("adhesion_step", [("duration", 0.5)]),  # adhesion drops by time on every wheelset
        ("acceleration", [("duration", 1.5)]),  # the vehicle node carries 4 axles' train share
    ],
)
def test_four_identical_wheelsets_each_carry_the_single_wheelset_torque(br120, scenario, overrides):
    """The consistency case: four identical wheelsets, no load transfer, every adhesion change
    reached by all at once (by time) — each wheelset's axle torque is the single run's."""
    sc = load_scenario(scenario, overrides)
    one = Simulation(br120, sc).run()
    four = Simulation(br120, sc, wheelsets=Wheelsets.uniform(br120, OFFSETS)).run()
    reference = one.data["axle_torque"].to_numpy()
    scale = np.abs(reference).max()
    assert scale > 1e3
    for j in range(4):
        torque = four.wheelset(j).data["axle_torque"].to_numpy()
        assert np.max(np.abs(torque - reference)) <= 1e-6 * scale, f"wheelset {j + 1}"
    speed = four.data["vehicle_speed"].to_numpy()
    assert np.allclose(speed, one.data["vehicle_speed"].to_numpy(), rtol=1e-9, atol=1e-12)
    assert [w["name"] for w in four.summary()["wheelsets"]] == ["ws1", "ws2", "ws3", "ws4"]


def test_water_reaches_each_wheelset_at_its_distance_over_the_speed(br120):
    """Sprayed 3 m ahead of wheelset 1: each wheelset's first event (the wet section's start)
    comes (3 m − offset) / V after the spraying starts, within one controller period."""
    sc = load_scenario(
        "wet_ride",
        [
            ("duration", 3.3),
            ("spraying.count", 1),
            ("spraying.start_time", 0.1),
            ("spraying.nozzle_ahead", 3.0),
        ],
    )
    four = Simulation(br120, sc, wheelsets=Wheelsets.uniform(br120, OFFSETS)).run()
    speed, t_s = sc.initial_speed, br120.control.sample_time
    firsts = []
    for j, offset in enumerate(OFFSETS):
        events = torsional_events(four.wheelset(j))
        assert events, f"wheelset {j + 1} met no water"
        first = min(e.time_s for e in events)
        assert first == pytest.approx(0.1 + (3.0 - offset) / speed, abs=t_s)
        firsts.append(first)
    for j in range(1, 4):  # the delays between wheelsets: their distance / V
        assert firsts[j] - firsts[0] == pytest.approx(-OFFSETS[j] / speed, abs=t_s)


def test_a_group_acts_on_its_fastest_motor():
    slow = Measurement(0.0, 10.0, 0.0)
    fast = Measurement(0.0, 10.5, 0.0)
    assert group_measurement([slow, fast]) is fast
    assert group_measurement([slow]) is slow


def test_a_bogie_group_gives_both_motors_one_set_value(br120):
    sc = load_scenario("adhesion_step", [("duration", 0.4), ("adhesion_drop_wheel", "left")])
    ws = Wheelsets.uniform(br120, (0.0, -2.9), groups=((0, 1),))
    res = Simulation(br120, sc, wheelsets=ws).run()
    d = res.data
    assert np.array_equal(d["m_set.ws1"].to_numpy(), d["m_set.ws2"].to_numpy())
    assert np.array_equal(d["switches.ws1"].to_numpy(), d["switches.ws2"].to_numpy())


def test_nozzle_inside_the_vehicle_is_refused():
    proc = run_cli("simulate", "wet_ride", "--set", "scenario.spraying.nozzle_ahead=-2.0")
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.strip().splitlines() if line]
    assert len(lines) == 1 and "spraying.nozzle_ahead" in lines[0]
    assert "inside the vehicle" in lines[0] and "wet_ride.toml" in lines[0]


def test_the_shipped_locomotive_without_load_transfer_is_four_single_wheelsets(br120):
    """br120_loco is br120's drive train four times: with load transfer off, each wheelset's
    axle torque is the single-wheelset run's (adhesion dropping by time on all of them)."""
    sc = load_scenario("adhesion_step", [("duration", 0.5)])
    loco = load_vehicle("br120_loco", [("layout.load_transfer.model", "off")])
    four = Simulation(loco, sc).run()
    reference = Simulation(br120, sc).run().data["axle_torque"].to_numpy()
    for j in range(4):
        torque = four.wheelset(j).data["axle_torque"].to_numpy()
        assert np.max(np.abs(torque - reference)) <= 1e-6 * np.abs(reference).max()


def test_at_the_adhesion_limit_the_most_unloaded_wheelset_slips_first(br120):
    """A torque ramp on all four motors to 110 % of the static adhesion maximum, at a held
    10 km/h: traction unloads the leading wheelset of each bogie and the front bogie, so ws1
    (the most unloaded) slips first, ws3 (the rear bogie's leading one) second."""
    sc = load_scenario(
        "adhesion_step",
        [("duration", 1.5), ("adhesion_drop", None), ("initial_utilisation", 0.0)]
        + [("initial_speed_kmh", 10.0)],
    )
    m_max = Simulation(br120, sc)._adhesion_maximum()[1] * br120.wheel.radius
    loco = load_vehicle(
        "br120_loco",
        [("control.kind", "open_loop"), ("control.table", [[0.0, 0.0], [1.5, 1.1 * m_max]])],
    )
    d = Simulation(loco, sc).run().data
    names = ["ws1", "ws2", "ws3", "ws4"]
    onset = {}
    for name in names:
        slip = d[f"slip_velocity_right.{name}"].to_numpy()
        if (slip > 0.5).any():
            onset[name] = int(np.argmax(slip > 0.5))
    order = sorted(onset, key=onset.get)
    assert order[:2] == ["ws1", "ws3"]
    k = onset["ws1"] - 100  # just before it slipped: the lowest load of the four
    loads = {name: d[f"wheel_load.{name}"].iloc[k] for name in names}
    assert min(loads, key=loads.get) == "ws1"
    assert sum(loads.values()) == pytest.approx(4 * 103.0e3, rel=1e-9)  # load only moves


def test_modal_of_the_locomotive_finds_each_wheelsets_torsion_mode_by_shape(br120):
    """Four identical drive trains give four-fold eigenfrequencies (any basis of the
    eigenspace mixes the wheelsets): localised by shape, each wheelset owns one mode of each
    frequency, and its torsion mode is the single wheelset's (50.76 Hz, 81 % axle energy)."""
    loco = load_vehicle("br120_loco")
    modes = vehicle_modes(loco)
    single = modal_analysis(br120.drivetrain)
    assert len(modes) == 4 * len(single.frequencies_hz)
    torsion = [m for m in modes if m.wheelset_torsion]
    assert sorted(m.wheelset for m in torsion) == ["ws1", "ws2", "ws3", "ws4"]
    f_single = single.frequencies_hz[wheelset_mode(single, br120.drivetrain)]
    for m in torsion:
        assert m.frequency_hz == pytest.approx(f_single, rel=1e-6)
        assert m.share == pytest.approx(1.0, abs=1e-9)  # all in its own drive train
        assert m.axle_energy_share == pytest.approx(0.81, abs=0.01)
    proc = run_cli("modal", "--vehicle", "br120_loco", "--json")
    assert proc.returncode == 0
    listed = json.loads(proc.stdout)["modes"]
    assert sum(m["wheelset_torsion"] for m in listed) == 4


def test_a_vehicle_run_stores_its_wheelsets_and_events_per_wheelset(tmp_path):
    store = Store(str(tmp_path / "loco.db"))
    cid = store.campaign_id("loco", spec={"name": "loco"})
    layout = [
        {"position": j, "name": f"ws{j + 1}", "offset_m": -2.8 * j, "static_load_n": 103e3}
        | {"drive": f"ws{j + 1}"}
        for j in range(2)
    ]
    events = [
        {f.name: 1.0 for f in dataclasses.fields(Event)}
        | {"wheel": "left", "kind": "section", "change": "dry->wet", "rails": "one", "mode": 3}
        | {"wheelset": name, "wheel_load_n": 95e3, "wheel_inertia": "left_wheel"}
        for name in ("ws1", "ws2")
    ]
    result = {
        "case_index": 0,
        "param_hash": "h" * 64,
        "params": {"scenario.initial_speed_kmh": 20.0},
        "status": "done",
        "summary": {"speed_end_kmh": 20.0, "peak_wheelset": "ws2", "wheelsets": layout},
        "events": events,
        "torsim_version": "t",
        "exudyn_version": "e",
    }
    assert store.add_result(cid, result)
    stored = store.wheelsets("loco")
    assert stored["name"].tolist() == ["ws1", "ws2"]
    assert stored["offset_m"].tolist() == [0.0, -2.8]
    assert store.events("loco")["wheelset"].tolist() == ["ws1", "ws2"]
    assert store.runs("loco")["peak_wheelset"].tolist() == ["ws2"]


def test_the_report_names_the_wheelset_with_the_highest_torque_per_speed():
    events = pd.DataFrame(
        {
            "run_id": [1, 1, 1, 2, 2],
            "speed_kmh": [10.0, 10.0, 10.0, 20.0, 20.0],
            "wheelset": ["ws1", "ws2", "ws1", "ws1", "ws2"],
            "wheel": ["left"] * 5,
            "change": ["dry->wet", "dry->wet", "wet->dry", "dry->wet", "dry->wet"],
            "time_s": [0.3, 1.3, 7.5, 0.3, 0.8],
            "mt_abs_max": [50e3, 70e3, 60e3, 40e3, 30e3],
            "amplitude_before_nm": [10.0, 5e3, 2e4, 10.0, 10.0],
            "wheel_load_n": [90e3, 110e3, 92e3, 90e3, 110e3],
            "utilisation": [0.98, 0.99, 0.9, 0.98, 0.99],
            "working_point": [0.7, 0.8, 5.0, 0.7, 0.8],
        }
    )
    peaks = peak_by_speed(events)
    assert [p["wheelset"] for p in peaks] == ["ws2", "ws1"]
    assert peaks[0]["superposed"] and peaks[0]["first_water"]  # ws2's first drop, swinging
    assert peaks[1]["load_ratio"] == pytest.approx(0.9) and not peaks[1]["superposed"]
    assert peaks[0]["peak_by_wheelset_nm"] == {"ws1": 60e3, "ws2": 70e3}
    # among the events the laws are about (at the limit, at rest): ws1's first drop at 10 km/h
    assert peaks[0]["selected"]["wheelset"] == "ws1"
    assert peaks[0]["selected"]["peak_by_wheelset_nm"] == {"ws1": 50e3}
    assert peaks[1]["selected"]["wheelset"] == "ws1"  # 40 kNm against ws2's 30 kNm


def test_rolled_over_rail_recovers_per_wheelset_when_asked(br120):
    """Spraying.rolled_over_recovery ρ (default 0, off): the wheelset behind n others finds
    the wet rail's loss of adhesion reduced to (1 − ρ)^n of it; at 0 all find the same rail."""
    base = [
        ("duration", 3.0),
        ("spraying.start_time", None),
        ("spraying.start", 1.0),
        ("spraying.wet_length", 40.0),
        ("spraying.count", 1),
    ]
    loss = 1.0 - wetness_factor(1.0)
    for recovery in (0.0, 0.5):
        sc = load_scenario("wet_ride", [*base, ("spraying.rolled_over_recovery", recovery)])
        run = Simulation(br120, sc, wheelsets=Wheelsets.uniform(br120, OFFSETS)).run()
        for j in range(4):  # at 3 s every wheelset is on the wet section (x > 1 + 13.2 m)
            d = run.wheelset(j).data
            law, c1 = run.wheelset(j).profile.lookup(1, 3.0, d["position"].iloc[-1])
            expected = 1.0 - loss * (1.0 - recovery) ** j
            assert c1 == pytest.approx(expected, rel=1e-12)
            slip = d["slip_velocity_left"].iloc[-1]
            assert d["mu_available_left"].iloc[-1] == pytest.approx(law.mu(slip, expected))
        # the coupling's forces use each wheelset's rail: evaluated at one state for all
        x, v = 16.0, sc.initial_speed
        layout = coupling_layout(OFFSETS, hold_speed=False, transient=False)
        profiles = Simulation(br120, sc, wheelsets=Wheelsets.uniform(br120, OFFSETS)).profiles
        functions = coupling_functions(
            br120.wheel.radius, profiles, [lambda t: 0.0] * 4, (0.0, 0.0, 0.0), layout
        )
        q, q_t = [0.0] * layout.size, [(v + 0.1) / br120.wheel.radius] * layout.size
        q[layout.vehicle], q_t[layout.vehicle] = x, v
        functions.forces(None, 1.0, 0, q, q_t)
        for j in range(4):
            law, c1 = profiles[j if recovery else 0].lookup(1, 1.0, x + OFFSETS[j])
            left = functions.contact_forces[2 * j + 1]
            assert c1 == pytest.approx(1.0 - loss * (1.0 - recovery) ** j, rel=1e-12)
            assert left == pytest.approx(law.fast_force(0.1, v, c1), rel=1e-9)


def test_loco_wet_intervals_is_the_wet_intervals_programme_on_the_locomotive():
    spec = load_campaign("loco_wet_intervals")
    cases = expand_cases(spec)
    assert spec.vehicle == "br120_loco" and len(cases) == 64  # 4 wheelsets under test x 16
    speeds = {c.scenario["initial_speed_kmh"] for c in cases}
    assert speeds == {10.0, 20.0, 40.0, 60.0}
    levels = {c.scenario["spraying"]["wetness"]["left"] for c in cases}
    assert levels == {0.25, 0.5, 0.75, 1.0}
    assert all(c.scenario["spraying"]["nozzle_ahead"] == 0.5 for c in cases)
    assert all(len(c.vehicle["layout"]["wheelsets"]) == 4 for c in cases)


def test_simulate_out_writes_each_wheelsets_figures(tmp_path):
    proc = run_cli(
        "simulate", "adhesion_step", "--vehicle", "br120_loco",
        "--set", "scenario.duration=0.4", "--out", str(tmp_path),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    for name in ("ws1", "ws4"):
        assert (tmp_path / f"{name}_fig13_adhesion_step.png").stat().st_size > 1000
