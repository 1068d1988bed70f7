"""The first open question: the working point on the adhesion characteristic and the swing-up,
against the stability map (torsim/analysis/stability.py); scenario.initial_working_point; the study
from the database and its CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from torsim.analysis.events import torsional_events
from torsim.analysis.stability import adhesion_maximum, critical_slip, stability_map
from torsim.campaigns.runner import run_campaign
from torsim.campaigns.spec import CampaignSpec
from torsim.cli.main import app
from torsim.config.parameters import load_vehicle
from torsim.config.scenario import Scenario, Step
from torsim.db.store import Store
from torsim.errors import TorsimInputError
from torsim.run.simulation import Simulation
from torsim.studies.article import working_point_table

HOLD = [("control.kind", "speed_hold")]


def _start(kmh: float, point: float, duration: float = 1.0) -> Scenario:
    return Scenario(
        duration=duration,
        initial_speed_kmh=kmh,
        hold_speed=True,
        initial_working_point=point,
        steps=[Step(time=0.05, wheel="left", mu_factor=0.999)],
    )


def test_initial_working_point_is_relative_to_the_adhesion_maximum():
    veh = load_vehicle("br120", HOLD)
    sim = Simulation(veh, _start(40.0, 1.5, 0.01))
    w_max = adhesion_maximum(veh, 40.0)[0]  # an independent search on a 4× finer grid
    slip = sim._steady_state(sim.initial_torque())[1] * veh.wheel.radius - 40.0 / 3.6
    assert slip == pytest.approx(1.5 * w_max, abs=1.5 * 1e-3)
    with pytest.raises(TorsimInputError, match="not both"):
        from torsim.config.parameters import validate

        validate(
            Scenario,
            {"duration": 1.0, "initial_slip": 0.2, "initial_working_point": 1.2},
            source="test",
        )


@pytest.mark.parametrize("kmh", [20.0, 60.0])
def test_swing_up_right_of_the_critical_slip_decay_left_of_it(kmh):
    """Acceptance: left of the map's critical slip the wheelset mode decays, right of it it
    swings up, and the growth rate of the event (analysis.event_growth_rate) is the map's within
    20 %."""
    veh = load_vehicle("br120", HOLD)
    grid = np.linspace(0.05, 1.0, 96)
    critical = critical_slip(stability_map(veh, [kmh], grid, hold_speed=True))[kmh]
    for point in (0.9, 1.5):
        (event,) = torsional_events(Simulation(veh, _start(kmh, point)).run())
        frame = stability_map(veh, [kmh], [event.slip_before, 1.0], hold_speed=True)
        mode3 = frame[
            (frame["mode"] == "mode 3") & np.isclose(frame["slip_velocity"], event.slip_before)
        ]
        predicted = float(mode3["growth_rate"].iloc[0])
        assert (event.slip_before > critical) == (point > 1.2)
        assert (event.growth_rate > 0) == (event.slip_before > critical)
        assert event.growth_rate == pytest.approx(predicted, rel=0.2)
        assert event.mode == 3 or point < 1.0  # left of it the 21 Hz mode dominates M_t


SPEC = {
    "name": "working_point",
    "description": "two points at 20 km/h (test)",
    "scenario": "adhesion_step",
    "metrics": ["summary", "events"],
    "set": {
        "vehicle.control.kind": "speed_hold",
        "scenario.duration": 0.8,
        "scenario.adhesion_drop": 0.001,
        "scenario.adhesion_drop_time": 0.05,
        "scenario.initial_speed_kmh": 20.0,
    },
    "grid": {"scenario.initial_working_point": [0.9, 1.5]},
}


def test_study_from_the_database_and_its_cli(tmp_path):
    db = str(tmp_path / "study.db")
    report = run_campaign(CampaignSpec.model_validate(SPEC), Store(db), workers=1)
    assert report.done == 2
    stored = Store(db).query("select growth_rate, trip_delay_s, window_s from events")
    assert stored["growth_rate"].notna().all() and stored["trip_delay_s"].isna().all()
    table, curves, per_speed = working_point_table(Store(db), curve_points=40)
    assert list(table["swings_up"]) == [False, True]
    assert (table["swings_up"] == table["right_of_critical"]).all()
    assert table["relative_difference"].abs().max() < 0.2
    assert per_speed[20.0]["critical_slip_ms"] > per_speed[20.0]["adhesion_max_slip_ms"]
    runner = CliRunner()
    out = tmp_path / "figs"
    res = runner.invoke(
        app, ["study", "working-point", "--db", db, "--no-run", "--json", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert [s["sides_agree"] for s in data["speeds"]] == [True]
    assert (out / "working_point.png").stat().st_size > 20_000


def test_study_cli_bad_input(tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["study", "protection", "--db", str(tmp_path / "none.db"), "--no-run"])
    assert res.exit_code == 2 and "no database" in res.output
    Store(str(tmp_path / "empty.db"))
    res = runner.invoke(
        app, ["study", "working-point", "--db", str(tmp_path / "empty.db"), "--no-run"]
    )
    assert res.exit_code == 2 and "campaign 'working_point' is not in the database" in res.output
    res = runner.invoke(app, ["study", "protection", "--workers", "0"])
    assert res.exit_code == 2 and "--workers" in res.output
