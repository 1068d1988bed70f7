"""A maker's control in the loop as a co-simulation FMU (issue #24, torsim/control/fmu.py).

The FMUs are built from source once per test session (tests/fmus/build.py): torsim's own
Schwartz slip control exported by pythonfmu, which must reproduce the native controller, and a
torque-ramp control written in C and compiled here (skipped without a C compiler), which shows
what torsim feeds in and the path of a compiled FMU. The bad FMUs each end as one line and exit
code 2 before anything runs; an FMU that fails during a run fails that run, with its message.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from torsim.config.parameters import load_vehicle
from torsim.config.scenario import Scenario, load_scenario
from torsim.errors import SimulationFailed, TorsimInputError
from torsim.run.simulation import Simulation

from .fmus.build import (
    RAMP_INPUTS,
    build_schwartz_fmu,
    build_torque_ramp_fmu,
    description_only_fmu,
    schwartz_block,
)
from .inprocess import assert_clean_error, invoke

# a start close to the adhesion maximum: the slip control switches within 2.5 s (3 switches)
SHORT = [("duration", 2.5), ("initial_speed_kmh", 10.0), ("initial_utilisation", 0.99)]
HELD = Scenario(duration=0.2, initial_speed_kmh=20.0, hold_speed=True, initial_utilisation=0.5)


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="session")
def schwartz_fmu(fmus):
    return build_schwartz_fmu(fmus)


@pytest.fixture(scope="session")
def ramp_fmu(fmus):
    fmu = build_torque_ramp_fmu(fmus)
    if fmu is None:
        pytest.skip("no C compiler on this machine (cc, gcc or clang): the C FMU is not built")
    return fmu


@pytest.fixture(scope="session")
def ramp_fmu3(fmus, ramp_fmu):
    return build_torque_ramp_fmu(fmus, fmi3=True)


@pytest.fixture(params=["FMI 2.0", "FMI 3.0"])
def any_ramp_fmu(request):
    """The C FMU in either FMI version."""
    return request.getfixturevalue("ramp_fmu" if request.param == "FMI 2.0" else "ramp_fmu3")


def _ramp_block(fmu, **extra) -> dict:
    return {"file": str(fmu), "inputs": dict(RAMP_INPUTS), "output": "M_set", **extra}


def test_the_schwartz_fmu_reproduces_the_native_controller(schwartz_fmu):
    native_vehicle = load_vehicle("br120")
    scenario = load_scenario("acceleration", SHORT)
    block = schwartz_block(schwartz_fmu, native_vehicle, scenario)
    fmu_vehicle = load_vehicle(
        "br120", [("control.kind", "fmu"), ("control.params", {"fmu": block})]
    )
    native, looped = Simulation(native_vehicle, scenario).run(), Simulation(fmu_vehicle, scenario)
    looped = looped.run()
    # the output step is the sample time: every row is one controller sample's set value
    assert scenario.output_step == native_vehicle.control.sample_time
    n, f = native.data["m_set"].to_numpy(), looped.data["m_set"].to_numpy()
    assert len(n) == len(f) > 2400 and np.ptp(n) > 4e3  # the set value moves
    np.testing.assert_allclose(f, n, rtol=1e-9, atol=0.0)
    for column in ("branch", "speed_set", "torque_peak", "switches"):  # the recorded state
        np.testing.assert_allclose(looped.data[column], native.data[column], rtol=1e-9)
    a, b = native.summary(), looped.summary()
    assert a["controller_switches"] == b["controller_switches"] >= 3
    for key in ("speed_end_kmh", "max_total_tangential_force_kn", "axle_torque_peak_nm"):
        assert b[key] == pytest.approx(a[key], rel=1e-9)
    named = looped.metadata["controller_details"]
    assert named["fmu_file"] == "TorsimSchwartz.fmu" and named["fmi_version"] == "2.0"
    assert len(named["fmu_sha256"]) == 64 and named["guid"]
    assert b["controller"] == named and "controller" not in a  # the summary names it too


def test_a_compiled_fmu_sees_what_torsim_measures_on_the_motor_side(any_ramp_fmu):
    """The C FMU copies every input to an output: each sample's inputs against the state at the
    sample's instant, reflected to the motor shaft by the gear ratio (side = 'motor'), and its
    set value M_set = torque + ramp_rate·t reflected back to the wheel side."""
    record = [f"seen_{n}" for n in RAMP_INPUTS]
    block = _ramp_block(
        any_ramp_fmu,
        side="motor",
        start_values={"torque": 2000.0, "ramp_rate": 1e4},
        record=record,
    )
    veh = load_vehicle("br120", [("control.kind", "fmu"), ("control.params", {"fmu": block})])
    i = veh.drivetrain.gear_ratio
    result = Simulation(veh, HELD).run()
    d, t = result.data, result.data["time"].to_numpy()
    version = "3.0" if any_ramp_fmu.stem.endswith("3") else "2.0"
    assert result.metadata["controller_details"]["fmi_version"] == version
    sample = d.drop_duplicates("seen_t_sample").iloc[1:]
    at = sample["seen_t_sample"].to_numpy()
    assert len(at) > 150
    np.testing.assert_allclose(sample["m_set"], i * (2000.0 + 1e4 * at), rtol=1e-12)
    expected = {
        "seen_omega_rotor": i * d["rotor_speed"],
        "seen_M_motor": d["motor_torque"] / i,
        "seen_omega_wheel_r": d["wheel_speed_right"],
        "seen_omega_wheel_l": d["wheel_speed_left"],
        "seen_M_axle": d["axle_torque"],
        "seen_v_vehicle": d["vehicle_speed"],
    }
    for column, series in expected.items():
        np.testing.assert_allclose(sample[column], np.interp(at, t, series), rtol=1e-6, atol=1e-6)
    limit = HELD.traction_force / veh.train.driven_axles * veh.wheel.radius / i
    assert sample["seen_M_limit"].to_numpy() == pytest.approx(limit, rel=1e-12)
    assert sample["seen_M_axle"].std() > 100.0  # the torque changes: the check is not trivial


def test_a_relative_fmu_file_is_read_from_the_vehicle_file_folder(ramp_fmu, tmp_path):
    (tmp_path / "control").mkdir()
    (tmp_path / "control" / "ramp.fmu").write_bytes(ramp_fmu.read_bytes())
    text = (load_vehicle.__globals__["DATA_DIR"] / "br120.toml").read_text()
    text = text.replace('kind = "schwartz"', 'kind = "fmu"')
    inputs = ", ".join(f'{k} = "{v}"' for k, v in RAMP_INPUTS.items())
    text += '\n[control.params.fmu]\nfile = "control/ramp.fmu"\noutput = "M_set"\n'
    text += f"inputs = {{ {inputs} }}\n"
    (tmp_path / "veh.toml").write_text(text)
    veh = load_vehicle(str(tmp_path / "veh.toml"))
    assert veh.control.kind == "fmu"
    assert veh.control.params["fmu"]["file"] == str(tmp_path / "control" / "ramp.fmu")


# ------------------------------------------------------------------ bad FMUs: one line, exit 2

ME_ONLY = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="plant" guid="{1}">
  <ModelExchange modelIdentifier="plant"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="output"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure/>
</fmiModelDescription>
"""
INTEGER_INPUT = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="ctrl" guid="{2}">
  <CoSimulation modelIdentifier="ctrl"/>
  <ModelVariables>
    <ScalarVariable name="speed" valueReference="0" causality="input"><Integer start="0"/>
    </ScalarVariable>
    <ScalarVariable name="torque_set" valueReference="1" causality="output" initial="exact">
      <Real start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="2"/></Outputs></ModelStructure>
</fmiModelDescription>
"""


def _simulate(fmu, *sets: str):
    args = ["simulate", "acceleration", "--json", "--set", "control.kind=fmu"]
    args += ["--set", f"control.params.fmu.file={fmu}"]
    for item in sets:
        args += ["--set", item]
    return invoke(*args)


def _ramp_sets(*extra: str) -> list[str]:
    return [f"control.params.fmu.inputs.{k}={v}" for k, v in RAMP_INPUTS.items()] + [
        "control.params.fmu.output=M_set",
        *extra,
    ]


def test_missing_and_non_fmu_files_are_refused(tmp_path):
    assert_clean_error(
        _simulate(tmp_path / "nowhere.fmu"), "control.params.fmu.file", "nowhere.fmu", "not exist"
    )
    text = tmp_path / "notes.fmu"
    text.write_text("no zip at all")
    assert_clean_error(_simulate(text), "control.params.fmu.file", "notes.fmu", "is no FMU")


def test_a_model_exchange_only_fmu_is_refused(tmp_path):
    fmu = description_only_fmu(tmp_path / "plant.fmu", ME_ONLY)
    assert_clean_error(_simulate(fmu), "control.params.fmu.file", "plant.fmu", "model-exchange")


def test_mapped_names_causality_and_types_are_checked_before_running(ramp_fmu, tmp_path):
    line = assert_clean_error(
        _simulate(ramp_fmu, *_ramp_sets("control.params.fmu.inputs.nope=rotor_speed")),
        "control.params.fmu.inputs.nope",
        "torque_ramp.fmu has no variable 'nope'",
    )
    assert "omega_rotor" in line  # the names it does have
    assert_clean_error(  # an output mapped as an input
        _simulate(ramp_fmu, *_ramp_sets("control.params.fmu.inputs.M_set=axle_torque")),
        "control.params.fmu.inputs.M_set",
        "causality 'output'; expected input",
    )
    assert_clean_error(  # an input read as the set value
        _simulate(ramp_fmu, *_ramp_sets("control.params.fmu.output=omega_rotor")),
        "control.params.fmu.output",
        "'omega_rotor' has causality 'input'; expected output",
    )
    assert_clean_error(  # an FMU input left unconnected
        _simulate(ramp_fmu, "control.params.fmu.inputs.omega_rotor=rotor_speed"),
        "control.params.fmu.inputs",
        "are not mapped",
    )
    assert_clean_error(
        _simulate(ramp_fmu, *_ramp_sets("control.params.fmu.inputs.M_axle=axle_twist")),
        "fmu.inputs",
        "'M_axle' is mapped to 'axle_twist', which torsim does not measure",
    )
    assert_clean_error(
        _simulate(ramp_fmu, *_ramp_sets('control.params.fmu.start_values.torque="high"')),
        "control.params.fmu.start_values.torque",
        "type Real",
    )
    assert_clean_error(
        _simulate(ramp_fmu, *_ramp_sets("control.params.fmu.start_values.M_set=1.0")),
        "control.params.fmu.start_values.M_set",
        "needs a fixed or tunable parameter",
    )
    typed = description_only_fmu(tmp_path / "ctrl.fmu", INTEGER_INPUT)
    assert_clean_error(
        _simulate(typed, "control.params.fmu.inputs.speed=rotor_speed"),
        "control.params.fmu.inputs.speed",
        "ctrl.fmu: variable 'speed' is of type Integer; expected Real",
    )


def test_an_fmu_failing_in_its_step_fails_the_run_with_its_message(any_ramp_fmu):
    block = _ramp_block(any_ramp_fmu, start_values={"torque": 1e4, "fail_time": 0.05})
    veh = load_vehicle("br120", [("control.kind", "fmu"), ("control.params", {"fmu": block})])
    with pytest.raises(SimulationFailed) as failed:
        Simulation(veh, HELD).run()
    message = str(failed.value)
    assert message == (
        f"FMU {any_ramp_fmu.name} failed at t = 0.0500 s: torque sensor plausibility check "
        "failed at t = 0.05 s"
    )
    fail = "control.params.fmu.start_values.fail_time=0.05"
    result = _simulate(any_ramp_fmu, *_ramp_sets(fail))
    assert result.exit_code == 1 and "Traceback" not in result.stderr
    assert result.stderr.strip() == f"torsim: simulation failed: {message}"


def test_a_campaign_stores_an_fmu_failure_and_goes_on(ramp_fmu, tmp_path):
    campaign = tmp_path / "ramp.toml"
    inputs = ", ".join(f'{k} = "{v}"' for k, v in RAMP_INPUTS.items())
    block = f"inputs = {{ {inputs} }}, start_values = {{ torque = 1e4, fail_time = -1.0 }}"
    campaign.write_text(
        f"""name = "fmu_failure"
scenario = "adhesion_step"
metrics = ["summary"]
[set]
"scenario.duration" = 0.1
"vehicle.control.kind" = "fmu"
"vehicle.control.params.fmu" = {{ file = "{ramp_fmu.name}", output = "M_set", {block} }}
[grid]
"vehicle.control.params.fmu.start_values.fail_time" = [-1.0, 0.05]
"""
    )
    (tmp_path / ramp_fmu.name).write_bytes(ramp_fmu.read_bytes())  # relative to the campaign
    db = tmp_path / "c.db"
    run = invoke("campaign", "run", campaign, "--db", db, "--workers", "1")
    assert run.exit_code == 0, run.stderr
    query = "select case_index, status, error from runs order by case_index"
    rows = json.loads(invoke("db", "query", query, "--db", db, "--format", "json").stdout)
    assert [r["status"] for r in rows] == ["done", "failed"]
    assert rows[1]["error"] == (
        "SimulationFailed: FMU torque_ramp.fmu failed at t = 0.0500 s: torque sensor "
        "plausibility check failed at t = 0.05 s"
    )


def test_a_campaign_varies_the_fmu_parameters_and_stores_which_fmu_ran(schwartz_fmu, tmp_path):
    """Two speeds × two values of the FMU's k_p: each stored run names the FMU."""
    vehicle, scenario = load_vehicle("br120"), load_scenario("acceleration")
    block = schwartz_block(schwartz_fmu, vehicle, scenario)
    block["file"] = schwartz_fmu.name  # relative to the campaign file
    (tmp_path / schwartz_fmu.name).write_bytes(schwartz_fmu.read_bytes())
    table = json.dumps(block).replace('": ', '" = ')  # JSON objects as TOML inline tables
    campaign = tmp_path / "fmu_kp.toml"
    campaign.write_text(
        f"""name = "fmu_kp"
scenario = "acceleration"
metrics = ["summary"]
[set]
"scenario.duration" = 0.2
"vehicle.control.kind" = "fmu"
"vehicle.control.params.fmu" = {table}
[grid]
"scenario.initial_speed_kmh" = [10.0, 20.0]
"vehicle.control.params.fmu.start_values.k_p" = [10.0e3, 13.3e3]
"""
    )
    db = tmp_path / "c.db"
    run = invoke("campaign", "run", campaign, "--db", db, "--workers", "1")
    assert run.exit_code == 0, run.stderr
    query = (
        "select r.case_index, r.status, r.speed_kmh, m.text as fmu_file, h.text as sha256"
        " from runs r join run_metrics m on m.run_id = r.id and m.name = 'controller.fmu_file'"
        " join run_metrics h on h.run_id = r.id and h.name = 'controller.fmu_sha256'"
        " order by r.case_index"
    )
    rows = json.loads(invoke("db", "query", query, "--db", db, "--format", "json").stdout)
    assert [r["status"] for r in rows] == ["done"] * 4
    assert {r["fmu_file"] for r in rows} == {"TorsimSchwartz.fmu"}
    import hashlib

    assert {r["sha256"] for r in rows} == {hashlib.sha256(schwartz_fmu.read_bytes()).hexdigest()}
    k_p = "select r.case_index, p.value from runs r join run_parameters p on p.run_id = r.id"
    k_p += " where p.name = 'vehicle.control.params.fmu.start_values.k_p' order by 1"
    values = json.loads(invoke("db", "query", k_p, "--db", db, "--format", "json").stdout)
    assert [v["value"] for v in values] == [10.0e3, 13.3e3, 10.0e3, 13.3e3]


def test_the_fmu_block_requires_its_file():
    with pytest.raises(TorsimInputError, match="control.params: fmu.file: required key is missing"):
        load_vehicle("br120", [("control.params.fmu.output", "M_set")])


def test_the_protection_restarts_the_fmu_as_it_restarts_the_native_control(schwartz_fmu):
    """The vibration protection around the FMU: it lowers the FMU's torque-limit input while it
    cuts and, at the release, restarts it (fmi2Reset, initialised anew from the delivered set
    value) — the same set values as around the native Schwartz control."""
    scenario = load_scenario("adhesion_step", [("duration", 1.35)])
    plain = load_vehicle("br120", [("control.kind", "vibration_protection")])
    block = schwartz_block(schwartz_fmu, plain, scenario)
    looped = load_vehicle(
        "br120",
        [
            ("control.kind", "vibration_protection"),
            ("control.params.vibration_protection.inner", "fmu"),
            ("control.params.fmu", block),
        ],
    )
    native, fmu = (Simulation(v, scenario).run() for v in (plain, looped))
    factor = native.data["protection_factor"].to_numpy()
    assert factor.min() < 1.0 and factor[-1] == 1.0  # it cut and released: a restart happened
    np.testing.assert_allclose(fmu.data["m_set"], native.data["m_set"], rtol=1e-9, atol=0.0)
    assert fmu.metadata["controller_details"]["inner_fmu_file"] == "TorsimSchwartz.fmu"
