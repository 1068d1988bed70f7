"""A drive train of another topology — the nose-suspended drive, a tree — and gear stages:
modal frequencies against an independent eigen-solution of its matrices written from the file,
a simulation, the stability map and a campaign run on it."""

from __future__ import annotations

import json
import math
import sqlite3
import tomllib

import numpy as np
import pytest
import scipy.linalg

from torsim.analysis.events import torsional_events
from torsim.config.parameters import DATA_DIR, load_vehicle
from torsim.config.scenario import load_scenario
from torsim.model.modal import modal_analysis, wheelset_mode
from torsim.run.simulation import Simulation

from .conftest import run_cli
from .inprocess import assert_clean_error, invoke

NOSE = DATA_DIR / "nose_suspended.toml"


@pytest.fixture(scope="module")
def nose():
    return load_vehicle("nose_suspended")


def matrices_from_file(path):
    """(names, M, K) of the drive train, wheel side, assembled here from the TOML alone."""
    dt = tomllib.loads(path.read_text())["drivetrain"]
    ratio = {"wheel": 1.0, "motor": dt["gear_ratio"], **dt.get("stages", {})}
    names = list(dt["inertias"])
    mass = np.diag(
        [j["inertia"] * ratio[j.get("side", "wheel")] ** 2 for j in dt["inertias"].values()]
    )
    stiff = np.zeros((len(names), len(names)))
    for s in dt["springs"].values():
        a, b = (names.index(n) for n in s["between"])
        k = s["stiffness"] * ratio[s.get("side", "wheel")] ** 2
        stiff[[a, b], [a, b]] += k
        stiff[a, b] -= k
        stiff[b, a] -= k
    return names, mass, stiff


def test_the_drive_train_is_a_tree_not_a_chain(nose):
    degree = {}
    for spring in nose.drivetrain.springs.values():
        for end in spring.between:
            degree[end] = degree.get(end, 0) + 1
    assert degree["gear_wheel"] == 3  # the gear wheel branches to both wheels and the motor


def test_modal_frequencies_match_an_independent_eigen_solution(nose):
    _, mass, stiff = matrices_from_file(NOSE)
    omega2 = scipy.linalg.eigh(stiff, mass, eigvals_only=True)
    expected = np.sqrt(np.clip(omega2, 0.0, None)) / (2 * math.pi)
    ours = modal_analysis(nose.drivetrain).frequencies_hz
    assert ours[0] == 0.0 and expected[0] < 1e-3
    assert np.allclose(ours[1:], expected[1:], rtol=1e-6)


def test_wheelset_mode_is_found_by_its_shape(br120, nose):
    """The class 120's mode 3 (article Table 3, 50.76 Hz); for the nose-suspended drive the far
    wheel swinging against the rest: the mode in which the long axle section twists most."""
    modal = modal_analysis(br120.drivetrain)
    assert wheelset_mode(modal, br120.drivetrain) == 2
    modal = modal_analysis(nose.drivetrain)
    m = wheelset_mode(modal, nose.drivetrain)
    shape = dict(zip(modal.coordinates, modal.mode_shapes[m], strict=True))
    assert abs(shape["left_wheel"]) == 1.0  # normalised: the far wheel has the largest amplitude
    assert abs(shape["gear_wheel"]) < 0.2 and abs(shape["right_wheel"]) < 0.2


def test_adhesion_drop_swings_the_wheelset_mode(nose):
    sc = load_scenario("adhesion_step", [("duration", 0.4), ("adhesion_drop", 0.3)])
    result = Simulation(nose, sc).run()
    (event,) = torsional_events(result)
    modal = modal_analysis(nose.drivetrain)
    f_free = modal.frequencies_hz[wheelset_mode(modal, nose.drivetrain)]
    # on the rail the contact's damping and stiffness pull the swing below the free mode
    assert event.wheel == "left" and 0.8 * f_free < event.frequency_hz < f_free
    assert event.mode == wheelset_mode(modal, nose.drivetrain) + 1
    assert event.mt_dynamic > 0 and event.d_mu < 0
    # the axle torque is the long section's: k (φ_gear − φ_left) + d (ω_gear − ω_left)
    d = result.data
    assert np.allclose(d["axle_torque"], d["torque_axle_long"])


def test_modal_simulate_and_stability_from_the_cli():
    modal = json.loads(invoke("modal", "--vehicle", "nose_suspended", "--json").stdout)
    assert len(modal["frequencies_hz"]) == 4
    sim = invoke(
        "simulate",
        "acceleration",
        "--vehicle",
        "nose_suspended",
        "--set",
        "scenario.duration=1",
        "--json",
    )
    assert sim.exit_code == 0, sim.stderr
    assert json.loads(sim.stdout)["speed_end_kmh"] > 0
    stab = invoke(
        "stability",
        "--vehicle",
        "nose_suspended",
        "--speeds",
        "20",
        "--slip-range",
        "0.005:1.0:30",
        "--json",
    )
    assert stab.exit_code == 0, stab.stderr
    out = json.loads(stab.stdout)
    points = [p for p in out["points"] if p["mode"] == out["wheelset_mode"]]
    modal_f = modal["frequencies_hz"][int(out["wheelset_mode"].split()[1]) - 1]
    assert abs(points[0]["reference_frequency_hz"] - modal_f) < 1e-6


def test_campaign_stores_events_per_wheel(tmp_path):
    spec = tmp_path / "nose.toml"
    spec.write_text(
        'name = "nose_mini"\nscenario = "adhesion_step"\nvehicle = "nose_suspended"\n'
        'metrics = ["summary", "events"]\n[set]\n"scenario.duration" = 0.4\n'
        '[grid]\n"scenario.adhesion_drop" = [0.2, 0.4]\n'
    )
    db = tmp_path / "t.db"
    proc = run_cli("campaign", "run", str(spec), "--db", str(db), "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    con = sqlite3.connect(db)
    rows = con.execute(
        "select r.adhesion_drop, e.wheel, m.text, e.d_mu from events e "
        "join runs r on e.run_id = r.id "
        "join event_metrics m on m.event_id = e.id and m.name = 'wheel_inertia' "
        "order by r.adhesion_drop"
    ).fetchall()
    con.close()
    assert [row[:3] for row in rows] == [(0.2, "left", "left_wheel"), (0.4, "left", "left_wheel")]
    assert rows[1][3] < rows[0][3] < 0  # the larger drop is the larger fall of μ


def test_gear_stages_reflect_by_their_own_ratio(nose):
    """The same physical rotor given on the motor stage, on a stage of its own and on the wheel
    side is one drive train: the same reflected inertia and the same modes."""
    j_motor, ratio = 20.25, nose.drivetrain.gear_ratio
    variants = [
        [],
        [
            ("drivetrain.stages", {"armature": ratio}),
            ("drivetrain.inertias.rotor.side", "armature"),
        ],
        [
            ("drivetrain.inertias.rotor.side", "wheel"),
            ("drivetrain.inertias.rotor.inertia", j_motor * ratio**2),
        ],
    ]
    freqs = []
    for overrides in variants:
        veh = load_vehicle("nose_suspended", overrides)
        assert veh.drivetrain.reflected_inertias()["rotor"] == pytest.approx(j_motor * ratio**2)
        freqs.append(modal_analysis(veh.drivetrain).frequencies_hz)
    assert np.allclose(freqs[0], freqs[1]) and np.allclose(freqs[0], freqs[2])


def test_unknown_gear_stage_is_a_clean_error():
    result = invoke(
        "modal", "--vehicle", "nose_suspended", "--set", "drivetrain.inertias.rotor.side=gearbox"
    )
    assert_clean_error(result, "--set", "inertias.rotor.side", "gearbox", "drivetrain.stages")


@pytest.mark.parametrize("stage", ["motor", "wheel"])
def test_a_stage_may_not_take_a_built_in_name(tmp_path, stage):
    vehicle = tmp_path / "v.toml"
    vehicle.write_text(NOSE.read_text() + f"\n[drivetrain.stages]\n{stage} = 2.0\n")
    result = invoke("modal", "--vehicle", str(vehicle))
    assert_clean_error(result, str(vehicle), f"stages.'{stage}'", "built-in")
