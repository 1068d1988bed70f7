"""A campaign's ``runs.simulated_s`` is the time the run integrated: a wet ride of the
locomotive lasts until its last wheelset has passed the water, longer than the scenario's end
time (the first wheelset's) by the vehicle's length over its speed."""

from __future__ import annotations

import pytest


def test_a_wet_ride_stores_the_time_it_integrated_the_last_wheelset_included():
    from torsim.campaigns.runner import run_case
    from torsim.campaigns.spec import expand_cases
    from torsim.config.parameters import Vehicle
    from torsim.config.scenario import Scenario
    from torsim.model.wheelsets import vehicle_wheelsets
    from torsim.studies.programme import load_programme

    programme = load_programme("max_torque").model_copy(update={"vehicle": "br120_loco"})
    (case,) = expand_cases(programme.block_spec("steady", 3, 4))  # its 60 km/h level
    scenario = dict(case.scenario)  # one short wet section, passed in about half a second
    scenario["spraying"] = dict(scenario["spraying"], start=1.0, wet_length=2.0, count=1)
    vehicle = Vehicle.model_validate(case.vehicle)
    payload = {
        "case_index": 0,
        "param_hash": case.param_hash,
        "params": case.params,
        "vehicle": case.vehicle,
        "scenario": scenario,
        "metrics": [],
    }
    out = run_case(payload)
    assert out["status"] == "done", out.get("error")
    first = Scenario.model_validate(scenario)
    # the vehicle's length behind its first wheelset, from the layout's wheelset positions
    behind = -min(vehicle_wheelsets(vehicle).offsets)
    assert behind > 10.0  # a locomotive: four wheelsets over ~11 m
    assert out["simulated_s"] == pytest.approx(first.end_time + behind / first.initial_speed)
    assert out["simulated_s"] > 1.1 * first.end_time
