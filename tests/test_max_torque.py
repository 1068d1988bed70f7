"""``torsim study max-torque``: the programme, the study's numbers, resume, bad input, and the
contact model as an axis (studies/programme.py, torsim/studies/maxtorque.py, docs/max_torque.md).

The programme here is small and fast: 16 rides per contact model at 60 km/h, one short wet
section each (≈ 1 s simulated per ride), no reference campaign.
"""

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.inprocess import assert_clean_error, invoke

BR120 = Path(__file__).resolve().parents[1] / "torsim" / "config" / "data" / "br120.toml"

PROGRAMME = """
name = "tiny"
scenario = "wet_ride"
vehicle = "{vehicle}"
rides = 16
seed = 5
[set]
"scenario.spraying.count" = 1
"scenario.spraying.wetness" = {{ left = 1.0, right = 0.0 }}
[draws]
"scenario.initial_speed_kmh" = {{ dist = "cycle", values = [60.0], scatter = 0.05 }}
"scenario.spraying.start_time" = {{ dist = "uniform", low = 0.1, high = 0.3 }}
"scenario.spraying.wet_length" = {{ dist = "uniform", low = {wet_low}, high = 6.0 }}
"scenario.spraying.dry_length" = {{ dist = "normal", mean = 4.0, sd = {sd}, low = 3.0, high = 5.0 }}
"scenario.spraying.wetness.left" = {{ dist = "uniform", low = 0.5, high = 1.0 }}
[draws."scenario.spraying.wetness.right"]
dist = "uniform"
low = 0.3
high = 0.7
times = "scenario.spraying.wetness.left"
probability = 0.5
"""


def _programme(tmp_path: Path, vehicle: Path = BR120, wet_low: float = 4.0, sd: float = 0.5):
    path = tmp_path / "tiny.toml"
    path.write_text(PROGRAMME.format(vehicle=vehicle, wet_low=wet_low, sd=sd), encoding="utf-8")
    return path


def _study(prog, db, *extra):
    result = invoke(
        "study",
        "max-torque",
        "--programme",
        prog,
        "--db",
        db,
        "--workers",
        "2",
        "--bootstrap",
        "200",
        "--json",
        *extra,
    )
    assert result.exit_code == 0, (result.stdout, result.stderr, result.exception)
    return json.loads(result.stdout)


def _count_runs(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as conn:
            return conn.execute("select count(*) from runs").fetchone()[0]
    except sqlite3.OperationalError:  # the schema is being created
        return 0


@pytest.fixture(scope="module")
def first_study(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("maxtorque")
    prog, db = _programme(tmp), tmp / "a.db"
    return prog, db, _study(prog, db, "--out", tmp / "report"), tmp


def test_study_gives_return_levels_per_contact_model(first_study):
    _, _, numbers, tmp = first_study
    assert set(numbers["models"]) == {"steady", "transient"}
    for model in ("steady", "transient"):
        group = numbers["models"][model]["groups"]["60"]
        assert group["rides"] == 16
        rl = group["total"]["gev"]["return_level"]
        assert rl["low"] <= rl["estimate"] <= rl["high"]
        # the 1000-ride level is not below what the 16 rides themselves reached
        assert rl["high"] >= group["total"]["largest"]
        # dynamic is the swing: below the total, which holds the static level
        assert group["dynamic"]["largest"] < group["total"]["largest"]
        ver = numbers["models"][model]["verification"]
        assert ver["press_fit"]["torques"]["return_level"]["slip_safety"] > 0
        assert ver["sections"]["body"]["limit"] is None  # br120 gives no limit: none invented
    rides = [r for r in numbers["rides"] if r["model"] == "steady"]
    # the draws are stored per ride, a table drawn by member as one value
    assert all("scenario.spraying.wetness" in r["params"] for r in rides)
    assert 0 < sum(r["params"]["scenario.spraying.wetness"]["right"] > 0 for r in rides) < 16
    html = (tmp / "report" / "max_torque.html").read_text(encoding="utf-8")
    assert html.count("data:image/png;base64,") >= 4 and "no permissible stress given" in html
    assert json.loads((tmp / "report" / "max_torque.json").read_text()) == numbers


def test_same_seed_same_numbers_and_a_killed_study_resumes_to_them(first_study, tmp_path):
    prog, db_a, numbers, _ = first_study
    assert _study(prog, db_a, "--no-run") == numbers  # the report's numbers reproduce
    db = tmp_path / "b.db"
    cmd = [
        sys.executable,
        "-m",
        "torsim.cli.main",
        "study",
        "max-torque",
        "--programme",
        str(prog),
        "--db",
        str(db),
        "--workers",
        "1",
        "--bootstrap",
        "200",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while _count_runs(db) < 2 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)  # waits for a state (two stored rides), not for a time
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    stored = _count_runs(db)
    assert 2 <= stored < 32, "the study finished before it was killed"
    resumed = _study(prog, db)
    assert resumed == numbers


def test_another_seed_draws_other_rides(first_study, tmp_path):
    prog, _, numbers, _ = first_study
    from torsim.studies.programme import load_programme, with_seed

    p = load_programme(str(prog))
    assert with_seed(p, 6).ride_draws(0) != p.ride_draws(0)
    assert p.ride_draws(3) == load_programme(str(prog)).ride_draws(3)  # ride i is fixed
    assert numbers["seed"] == 5


@pytest.mark.parametrize(
    "case, needles",
    [
        ("negative_width", ["draws", "wet_length", "negative width"]),
        ("negative_sd", ["draws", "sd", "greater than or equal to 0"]),
        ("zero_rides", ["--rides", "got 0"]),
        ("no_friction", ["strength.press_fit.friction", "required"]),
        ("limit_without_unit", ["strength.body.permissible_stress.unit", "required"]),
    ],
)
def test_bad_input_is_one_line_exit_2_nothing_stored(tmp_path, case, needles):
    vehicle = BR120
    if case in ("no_friction", "limit_without_unit"):
        text = BR120.read_text(encoding="utf-8")
        if case == "no_friction":
            text = text.replace("friction = 0.12", "# no friction coefficient")
        else:
            text = text.replace(
                'source = "[L] drivetrain.axle_diameter of this file; [U] solid"',
                'source = "[L] x"\npermissible_stress = { value = 166.0, source = "drawing" }',
            )
        vehicle = tmp_path / "vehicle.toml"
        vehicle.write_text(text, encoding="utf-8")
    prog = _programme(
        tmp_path,
        vehicle,
        wet_low=8.0 if case == "negative_width" else 4.0,
        sd=-1.0 if case == "negative_sd" else 0.5,
    )
    db = tmp_path / "x.db"
    args = ["study", "max-torque", "--programme", prog, "--db", db]
    if case == "zero_rides":
        args += ["--rides", "0"]
    assert_clean_error(invoke(*args), *needles)
    assert not db.exists()


def test_transient_creep_lowers_the_peak_after_a_70_percent_drop_not_the_first_maximum():
    """The contact model is an axis: after the article's adhesion drop (70 %, 20 km/h) the
    run's peak — set by the self-excited swing-up — differs by a factor of more than 3 between
    the steady law and transient creep, while the first maximum and dt_max agree (the first
    swing is set by the step, the swing-up by the patch's relaxation; docs/max_torque.md)."""
    from torsim.analysis.events import torsional_events
    from torsim.config.parameters import load_vehicle
    from torsim.config.scenario import load_scenario
    from torsim.run.simulation import Simulation

    out = {}
    for transient in (False, True):
        vehicle = load_vehicle("br120", [("contact.transient", transient)])
        result = Simulation(vehicle, load_scenario("adhesion_step", [("adhesion_drop", 0.7)])).run()
        event = next(e for e in torsional_events(result) if e.wheel == "left")
        out[transient] = (result.summary()["axle_torque_peak_nm"], event)
    (peak_s, ev_s), (peak_t, ev_t) = out[False], out[True]
    assert peak_s > 3.0 * peak_t  # 72.1 vs 20.2 kNm
    assert ev_t.mt_first_max == pytest.approx(ev_s.mt_first_max, rel=0.05)  # 3.4 % apart
    assert ev_t.dt_max == pytest.approx(ev_s.dt_max, rel=0.02)
    assert ev_s.growth_rate > 2.0 * ev_t.growth_rate > 0  # both swing up, steady far faster


def test_measured_rides_are_set_against_the_prediction(first_study, tmp_path):
    """An imported ride (here a torsim-made one at 60 km/h, ``ride example``) gets, per contact
    model, the probability that a programme ride of its speed level stays below its maximum."""
    prog, db, numbers, _ = first_study
    ride = tmp_path / "ride"
    made = invoke(
        "ride", "example", ride, "--set", "scenario.initial_speed_kmh=60",
        "--set", "scenario.spraying.count=1",
    )  # fmt: skip
    assert made.exit_code == 0, made.stderr
    imported = invoke(
        "ride", "import", ride / "ride.mf4", "--campaign", "measured", "--channels",
        ride / "channels.toml", "--db", db,
    )  # fmt: skip
    assert imported.exit_code == 0, imported.stderr
    out = _study(prog, db, "--no-run", "--measured", "measured")
    (row,) = out["measured"]
    assert row["level_kmh"] == 60.0
    for model in ("steady", "transient"):
        f = row["models"][model]["non_exceedance"]
        assert 0.0 <= f <= 1.0
        period = row["models"][model]["return_period_rides"]  # JSON null: above the GEV's bound
        assert period == (pytest.approx(1 / (1 - f)) if f < 1 else None)
    assert {k: v for k, v in out.items() if k != "measured"} == {
        k: v for k, v in numbers.items() if k != "measured"
    }
    assert_clean_error(
        invoke("study", "max-torque", "--programme", prog, "--db", db, "--no-run",
               "--measured", "nothing"),
        "--measured", "nothing",
    )  # fmt: skip
