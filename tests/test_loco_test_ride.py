"""The whole-vehicle test ride of loco_wet_intervals (issue 22): one wheelset under test per
run, held at its adhesion limit by the traction demand (studies/traction_demand.py), meets the
water sprayed ahead of wheelset 1 at rest at its limit — also the rear bogie's trailing
wheelset, whose water arrives after the three ahead of it have lost traction in it."""

from __future__ import annotations

import dataclasses

import pandas as pd
import pytest

from torsim.analysis.events import EventSelection, torsional_events
from torsim.campaigns.spec import expand_cases, load_campaign
from torsim.config.parameters import Vehicle, validate
from torsim.config.scenario import Scenario
from torsim.run.simulation import Simulation
from torsim.studies.traction_demand import traction_demand_at_limit


@pytest.fixture(scope="module")
def cases():
    return expand_cases(load_campaign("loco_wet_intervals"))


def _models(case):
    """(Vehicle, Scenario) of a campaign case."""
    return (
        validate(Vehicle, case.vehicle, "loco_wet_intervals"),
        validate(Scenario, case.scenario, "loco_wet_intervals"),
    )


def _case(cases, speed, wetness, wheelset):
    """The campaign's case of ``wheelset`` under test (the cases are listed per wheelset)."""
    per_wheelset = [
        c for c in cases
        if c.scenario["initial_speed_kmh"] == speed
        and c.scenario["spraying"]["wetness"] == {"left": wetness}
    ]  # fmt: skip
    return per_wheelset[wheelset]


def _first_drop(scenario, vehicle, wheelset):
    events = pd.DataFrame(
        [dataclasses.asdict(e) for e in torsional_events(Simulation(vehicle, scenario).run())]
    )
    drops = events[(events["wheelset"] == wheelset) & (events["change"] == "dry->wet")]
    return drops.sort_values("time_s").iloc[[0]]


def test_the_campaigns_traction_demands_hold_each_wheelset_under_test_at_its_limit(cases):
    for c in cases:
        vehicle, scenario = _models(c)
        speed, wet = scenario.initial_speed_kmh, scenario.spraying.wetness["left"]
        k = [_case(cases, speed, wet, j).scenario["traction_force"] for j in range(4)].index(
            scenario.traction_force
        )
        expected = traction_demand_at_limit(vehicle, scenario, k)
        assert scenario.traction_force == pytest.approx(expected, abs=10.0)  # rounded to 10 N


def test_the_rear_wheelset_meets_its_first_water_at_rest_at_its_limit(cases):
    """Wheelset 4 under test at 60 km/h, fully wet rail: its first dry→wet change comes
    3.8 s into the run, after wheelsets 1–3 have met the water (their traction lost lowers its
    load); it transmits ≥ 97 % of its maximum, left of it, the axle at rest — the event the
    laws are about. The former design (the demand 300 kN, water at 0.2 s, every controller
    ramping from wheelset 1's start) met it below its limit and is refused by the selection."""
    c = _case(cases, 60.0, 1.0, 3)
    vehicle, scenario = _models(c)
    drop = _first_drop(scenario.model_copy(update={"duration": 4.0}), vehicle, "ws4")
    assert drop["time_s"].item() > 3.7
    assert drop["utilisation"].item() >= 0.97 and drop["working_point"].item() <= 1.0
    assert drop["amplitude_before_nm"].item() < 1000.0
    assert EventSelection().mask(drop).item()

    spraying = scenario.spraying.model_copy(update={"start_time": 0.2})
    former = scenario.model_copy(
        update={"traction_force": 300e3, "spraying": spraying, "duration": 1.2}
    )
    assert not EventSelection().mask(_first_drop(former, vehicle, "ws4")).item()
