"""Schwartz's slip control as documented (torsim/control/slip.py, item 1): the acceleration
estimate clamped to ± traction force / train mass, and its filter running in both branches.
Unit tests drive the controller with made-up rotor speeds; the ride tests measure on the class
120 chain (wet_ride at 20 km/h) what each choice does."""

import math

import pytest

from torsim.control.base import Measurement
from torsim.control.slip import SchwartzSlipControl, schwartz_factory

R, KP, DA, TS = 0.625, 1.0e4, 0.05, 1e-3


def _control(accel_limit: float = 0.5) -> SchwartzSlipControl:
    c = SchwartzSlipControl(R, KP, DA, 482.0, 5e4, TS, 0.2, accel_limit=accel_limit)
    c.start(Measurement(time=0.0, rotor_speed=10.0, motor_torque=2e4), 2e4)
    return c


def _ramp(c: SchwartzSlipControl, accel: float, samples: int, speed: float = 10.0) -> float:
    """Feed rotor speeds rising at ``accel`` [m/s², vehicle side]; returns the last speed."""
    for k in range(1, samples + 1):
        speed += accel / R * TS
        c.step(Measurement(time=k * TS, rotor_speed=speed, motor_torque=2e4))
    return speed


def test_the_acceleration_estimate_is_clamped_to_traction_force_over_train_mass():
    clamped, free = _control(0.5), _control(math.inf)
    _ramp(clamped, 8.0, 1000)  # a slipping wheel's rotor: 8 m/s² for 1 s (5 filter times)
    _ramp(free, 8.0, 1000)
    assert clamped.accel == pytest.approx(0.5)  # held at the limit, not 8 m/s²
    assert free.accel == pytest.approx(8.0, rel=0.01)  # the filter alone follows the wheel
    _ramp(clamped, -8.0, 1000)
    assert clamped.accel == pytest.approx(-0.5)
    from torsim.config.parameters import load_vehicle
    from torsim.config.scenario import load_scenario

    vehicle, scenario = load_vehicle("br120"), load_scenario("wet_ride")
    built = schwartz_factory(vehicle, scenario)
    assert built.accel_limit == pytest.approx(scenario.traction_force / vehicle.train.mass)


def test_the_filter_runs_in_both_branches_and_a0_uses_the_stored_estimate():
    c = _control(math.inf)
    _ramp(c, 0.3, 400)
    c.branch, c.accel_stored = 0, 0.1  # in a₀, a stored estimate of 0.1 m/s²
    before, set_before = c.accel, c.speed_set
    speed = _ramp(c, 2.0, 1, speed=c.prev_speed)
    # the filter moved towards the new 2 m/s² although the branch is a₀ ...
    assert c.accel == pytest.approx(before + c.alpha * (2.0 - before))
    # ... while the speed set value integrated a₀ = a_stored − Δa, not the filtered estimate
    assert c.speed_set - set_before == pytest.approx((0.1 - DA) / R * TS)
    _ramp(c, 2.0, 200, speed=speed)  # still in a₀ (no rise of ΔM): the filter kept running
    assert c.branch == 0 and c.accel > 1.0
    c.branch = 1
    set_before, accel_now = c.speed_set, c.accel
    c.step(Measurement(time=1.0, rotor_speed=c.prev_speed, motor_torque=2e4))
    # back in a₁ the present filtered value is used (no restart from the stored 0.1)
    assert c.speed_set - set_before == pytest.approx(
        (accel_now * (1 - c.alpha) + DA) / R * TS, rel=1e-9
    )
