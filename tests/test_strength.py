"""Axle stress and press-fit formulas (torsim/model/strength.py) against closed forms.

No textbook's worked example could be read here, so the numeric checks are built from the
closed forms with numbers chosen to give exact results by hand (stated in each test): the
solid-shaft press fit of one steel, p = ξ E (1 − Q_A²)/2 with ξ = δ/d and Q_A = d/D (the
form Roloff/Matek, Maschinenelemente, "Pressverbände", gives for a solid shaft and hub of one
material), and elementary torsion τ = 16 M/(π d³). The general two-material Lamé solution
(Shigley's form) must reduce to the one-steel closed form for any bore.
"""

import math

import pytest

from torsim.model.strength import (
    AxleStrength,
    PressFit,
    combined_stress,
    holding_torque,
    lame_pressure,
    lame_pressure_same_steel,
    shear_stress,
    verification,
)


def _fit(**kw) -> PressFit:
    base = dict(
        seat_diameter=0.100,
        bore=0.0,
        hub_outer_diameter=0.200,
        hub_outer_meaning="test ring",
        seat_length=0.050,
        interference=0.1e-3,
        friction=0.1,
        youngs_modulus_hub=200e9,
        youngs_modulus_shaft=200e9,
        poisson_hub=0.3,
        poisson_shaft=0.3,
        source="test",
    )
    return PressFit(**{**base, **kw})


def test_press_fit_worked_example_by_hand():
    # E = 200 GPa, δ = 0.1 mm, d = 100 mm, D = 200 mm, solid: ξ = 1e-3, Q_A = 0.5,
    # p = 1e-3 · 200e9 · (1 − 0.25) / 2 = 75 MPa exactly
    fit = _fit()
    assert lame_pressure(fit) == pytest.approx(75e6, rel=1e-9)
    # M_hold = (π/2) μ p d² L = (π/2) · 0.1 · 75e6 · 0.01 · 0.05 = 3750 π/2 Nm
    assert holding_torque(fit) == pytest.approx(3750 * math.pi / 2, rel=1e-9)
    # bore 50 mm: factor (1 − 0.25)(1 − 0.25)/(1 − 0.0625) = 0.6 → p = 100 MPa · 0.6 = 60 MPa
    assert lame_pressure(_fit(bore=0.05)) == pytest.approx(60e6, rel=1e-9)


@pytest.mark.parametrize("bore", [0.0, 0.02, 0.05, 0.08])
@pytest.mark.parametrize("nu", [0.0, 0.28, 0.3])
def test_two_material_lame_reduces_to_the_one_steel_closed_form(bore, nu):
    fit = _fit(bore=bore, poisson_hub=nu, poisson_shaft=nu, hub_outer_diameter=0.17)
    closed = lame_pressure_same_steel(200e9, 0.1e-3, 0.100, bore, 0.17)
    assert lame_pressure(fit) == pytest.approx(closed, rel=1e-9)


def test_softer_hub_holds_less():
    assert lame_pressure(_fit(youngs_modulus_hub=100e9)) < lame_pressure(_fit())


def test_shear_stress_closed_form_and_hollow_factor():
    # M = 10 kNm on d = 100 mm solid: 16 · 1e4 / (π · 1e-3) Pa
    assert shear_stress(10e3, 0.1) == pytest.approx(16e4 / (math.pi * 1e-3), rel=1e-12)
    for d, di in [(0.2, 0.06), (0.23, 0.09), (0.16, 0.1)]:
        ratio = shear_stress(50e3, d, di) / shear_stress(50e3, d)
        assert ratio == pytest.approx(d**4 / (d**4 - di**4), rel=1e-12)
        assert ratio > 1


def test_combined_stress_is_the_resultant_moment_rule():
    # M_R = √(3² + 4² + 12²) kNm = 13 kNm; σ = 32 · 13e3 / (π 0.1³)
    sigma = combined_stress(4e3, 3e3, 12e3, 0.1)
    assert sigma == pytest.approx(32 * 13e3 / (math.pi * 1e-3), rel=1e-12)
    # torsion alone: σ = 2 τ (32 vs 16), and K scales it
    assert combined_stress(5e3, 0, 0, 0.1, concentration=1.5) == pytest.approx(
        3 * shear_stress(5e3, 0.1), rel=1e-12
    )


def test_verification_reports_no_limit_without_one_and_safety_with_interval():
    strength = AxleStrength.model_validate(
        {
            "wheel_seat": {"diameter": 0.1, "source": "t"},
            "body": {
                "diameter": 0.1,
                "bore": 0.03,
                "source": "t",
                "permissible_stress": {"value": 100.0, "unit": "MPa", "source": "drawing X"},
            },
            "press_fit": _fit().model_dump(),
        }
    )
    out = verification(strength, {"low": 2000.0, "estimate": 2500.0, "high": 3000.0})
    assert out["sections"]["wheel_seat"]["limit"] is None
    assert out["sections"]["wheel_seat"]["torques"]["high"]["utilisation"] is None
    util = out["sections"]["body"]["torques"]["high"]["utilisation"]
    assert util == pytest.approx(shear_stress(3000.0, 0.1, 0.03) / 100e6, rel=1e-12)
    s = {k: v["slip_safety"] for k, v in out["press_fit"]["torques"].items()}
    assert s["high"] < s["estimate"] < s["low"]
    assert s["estimate"] == pytest.approx(holding_torque(_fit()) / 2500.0, rel=1e-12)


def test_br120_strength_section_loads_without_changing_the_case_hash():
    from torsim.config.parameters import load_vehicle

    vehicle = load_vehicle("br120")
    assert vehicle.strength is not None and vehicle.strength.press_fit.friction > 0
    assert "strength" not in vehicle.model_dump(mode="json")  # no part of a case's tree
