"""The transient patch (model/contact/transient_patch.py) against closed forms and independent code:
steady rolling is FASTSIM, a slow small slip oscillation is a first-order lag with the patch's
own relaxation length, the grid converges, an independent plain-Python patch agrees on a slip
step and a 50 Hz oscillation, and the compiled step is the numpy step."""

from __future__ import annotations

import functools
import json
import math

import numpy as np
import pytest

from torsim.model.contact import compiled_patch as native_patch
from torsim.model.contact.creep_response import patch_response, relaxation_response
from torsim.model.contact.patch import (
    AdhesionCondition,
    PolachLaw,
    contact_patch,
    fastsim_force,
    load_condition,
)
from torsim.model.contact.transient_patch import TransientPatch, low_frequency_relaxation_length

from .inprocess import invoke
from .patch_reference import ReferencePatch

CONSTANT = AdhesionCondition("constant", mu0=0.36, k_a=1.0, k_s=1.0, polach_a=1.0, polach_b=0.0)
V20 = 20.0 / 3.6  # [m/s]
compiled_only = pytest.mark.skipif(not native_patch.available(), reason="_patch not built")


@pytest.fixture(scope="module")
def patch(br120):
    return contact_patch(br120.wheel)


@pytest.fixture(scope="module")
def article():
    return load_condition("article")


@pytest.mark.parametrize("pressure, grid", [("hertz", 20), ("parabolic", 40)])
def test_steady_rolling_is_fastsim(patch, pressure, grid):
    """Constant friction (FASTSIM has no falling branch), the same grid: the patch rolled until
    every element is renewed gives FASTSIM's force within 0.5 % from small creepage to full
    sliding, and Kalker's linear law G a b c11 s (1.73e7 N per unit creepage, the CONTACT
    peer's value, docs/contact.md) at small creepage.

    With the parabolic pressure at 20 × 20 the two differ by 0.6 % at creepage 1e-4, where the
    trailing edge's slip zone is about one element long: there the patch is the closer of the
    two to the semi-analytic simplified theory (1.1 % against FASTSIM's 1.7 %); at 40 × 40
    both are within 0.7 % of it and of each other within 0.5 %."""
    model = TransientPatch(patch, CONSTANT, strips=grid, elements=grid, pressure=pressure)
    creepages = np.array([1e-5, 1e-4, 5e-4, 1e-3, 2e-3, 4e-3, 1e-2, 3e-2])
    steady = np.array([model.steady_force(s * V20, V20) for s in creepages])
    fastsim = fastsim_force(patch, creepages, 0.36, grid=grid, pressure=pressure)
    assert np.max(np.abs(steady / fastsim - 1.0)) < 0.005
    assert patch.kalker_stiffness == pytest.approx(1.73e7, rel=0.01)
    assert steady[0] == pytest.approx(patch.kalker_stiffness * 1e-5, rel=0.005)
    assert steady[-1] == pytest.approx(0.36 * patch.load, rel=0.005)  # full sliding: μ Q


def test_relaxation_length_of_the_patch_in_closed_form(patch):
    """σ_p = (2/3) ∫a(y)³dy / ∫a(y)²dy → (3π/16) a for the continuous ellipse (0.59 a, 5.0 mm
    on the class 120 patch): not Mindlin's σ = C_ξ/k_t = 1.6 a that the relaxation model
    uses by default (docs/contact.md says why)."""
    fine = TransientPatch(patch, CONSTANT, strips=400).grid
    assert low_frequency_relaxation_length(fine) == pytest.approx(3 * math.pi / 16 * patch.a, 1e-4)
    assert patch.relaxation_length / low_frequency_relaxation_length(fine) > 2.5


@pytest.mark.parametrize("x", [0.05, 0.1, 0.2])
def test_small_oscillation_tends_to_the_relaxation_model(patch, article, x):
    """About a steady point in the adhesion region (creepage 2e-4, the whole patch but its
    trailing edge adheres), H/H(0) of the patch is 1/(1 + iωσ_p/V) within 2 % at ωσ_p/V ≤ 0.2,
    through the relaxation model's own transfer function (creep_response.py) with σ = σ_p."""
    law = PolachLaw(patch, article, v_min=1e-6)
    model = TransientPatch(patch, article, reduction=0.5 * (article.k_a + article.k_s))
    sigma = low_frequency_relaxation_length(model.grid)
    w0 = 2e-4 * V20
    h0 = (model.steady_force(1.01 * w0, V20) - model.steady_force(0.99 * w0, V20)) / (0.02 * w0)
    freq = x * V20 / (2 * math.pi * sigma)
    h = patch_response(model, w0, V20, freq, 0.05 * w0)
    relax = relaxation_response(law, w0, V20, [freq, 0.0], sigma)
    assert abs(h / h0 - relax[0] / relax[1]) < 0.02 * abs(relax[0] / relax[1])


@pytest.mark.parametrize("w", [0.002, 0.05, 0.3])
def test_halving_the_element_length_changes_the_force_less_than_half_a_percent(patch, article, w):
    """Default grid (20 strips × 40 elements) against 80 elements per strip: steady force, and
    the force history of a slip step, within 0.5 %. (20 elements against 40 is not: 0.56 % in
    the transient at w = 0.002 m/s, where the trailing edge's slip zone is about an element
    long and the force ripples with the elements' phase.)"""
    coarse = TransientPatch(patch, article, elements=40)
    fine = TransientPatch(patch, article, elements=80)
    assert coarse.steady_force(w, V20) == pytest.approx(fine.steady_force(w, V20), rel=0.005)
    h = 1e-4
    history = np.where(np.arange(200) < 50, 0.2 * w, w)
    coarse.reset()
    fine.reset()
    fc, ff = coarse.run(history, V20, h), fine.run(history, V20, h)
    assert np.max(np.abs(fc - ff)) < 0.005 * np.max(np.abs(ff))


@functools.cache
def _reference_forces(patch, condition, case, w, h):
    """The plain-Python patch's forces [N] (computed once per case for both step paths)."""
    reference = ReferencePatch(patch, PolachLaw(patch, condition), 8, 10)
    return np.array([reference.step(wk, V20, h) for wk in w])


@pytest.mark.parametrize("case", ["slip step", "50 Hz"])
@pytest.mark.parametrize("compiled", [False, True])
def test_independent_patch_agrees_on_a_transient(patch, article, case, compiled):
    """The plain-Python patch of tests/patch_reference.py (other bookkeeping, brentq for the
    sliding velocity) against the model on a slip step from adhesion into sliding and a 50 Hz
    slip oscillation across the adhesion maximum at 20 km/h, within 0.5 %."""
    if compiled and not native_patch.available():
        pytest.skip("_patch not built")
    h = 1e-4
    t = h * np.arange(1, 201)
    if case == "slip step":
        w = np.where(t > 0.005, 0.4, 0.01)
    else:
        w = 0.15 + 0.1 * np.sin(2 * np.pi * 50 * (t - 0.5 * h))
    model = TransientPatch(patch, article, strips=8, elements=10, compiled=compiled)
    expected = _reference_forces(patch, article, case, tuple(w.tolist()), h)
    got = model.run(w, V20, h)
    assert np.max(np.abs(got - expected)) < 0.005 * np.max(np.abs(expected))
    assert np.ptp(expected) > 0.1 * np.max(np.abs(expected))  # a transient, not a constant


@compiled_only
def test_compiled_step_is_the_numpy_step(patch, article):
    """Random slips and speeds, from standstill to 60 km/h, on the default grid."""
    rng = np.random.default_rng(34)
    w = rng.uniform(-0.5, 1.0, 300)
    v = rng.uniform(0.0, 17.0, 300)
    v[:50] = 0.0
    a = TransientPatch(patch, article, compiled=True)
    b = TransientPatch(patch, article, compiled=False)
    fa, fb = a.run(w, v, 1e-4, 0.8), b.run(w, v, 1e-4, 0.8)
    assert np.allclose(fa, fb, rtol=1e-9, atol=1e-6)
    assert np.allclose(a.state.u, b.state.u, rtol=1e-9, atol=1e-18)


def test_standstill_is_a_spring_that_slides_at_the_static_limit(patch, article):
    """V = 0: nothing is transported, the patch is the tangential spring Σ area / L (force
    k_t × the integrated slip) until elements reach μ0 p_z; held long enough, every element
    slides and the force is the rail's μ(w_s) Q at the sliding velocity."""
    model = TransientPatch(patch, article)
    h, w = 1e-5, 1e-3
    force = model.run(np.full(10, w), 0.0, h)
    assert force[-1] == pytest.approx(model.grid.stiffness * w * 10 * h, rel=1e-9)
    slide = model.run(np.full(2000, 0.5), 0.0, 1e-4)
    mu_at_slip = PolachLaw(patch, article).mu(0.5)
    assert slide[-1] == pytest.approx(mu_at_slip * patch.load, rel=0.01)


def test_local_falling_friction_in_full_sliding(patch, article):
    """Rolling at a large slip every element slides at ≈ the rigid slip: F → μ(w) Q with the
    rail's falling friction (Polach's C3), and C1 scales it."""
    model = TransientPatch(patch, article)
    law = PolachLaw(patch, article)
    for w in (2.0, 5.0):
        assert model.steady_force(w, V20) == pytest.approx(law.mu(w) * patch.load, rel=0.01)
    assert model.steady_force(2.0, V20, 0.5) == pytest.approx(
        law.mu(2.0, 0.5) * patch.load, rel=0.01
    )


def test_cli_response_json_and_plot(tmp_path):
    png = tmp_path / "r.png"
    result = invoke(
        "contact",
        "response",
        "--speeds",
        "20",
        "--freqs",
        "10,50.8",
        "--strips",
        "8",
        "--elements",
        "10",
        "--json",
        "--plot",
        png,
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    rows = data["rows"]
    assert {r["model"] for r in rows} == {"steady", "relaxation", "patch"}
    assert {r["point"] for r in rows} == {"adhesion", "patch maximum", "law maximum", "falling"}
    lag = {(r["model"], r["point"]): r for r in data["phase_at_50_8_hz"]}
    relax = lag[("relaxation", "falling")]
    sigma = data["relaxation_length_m"]
    expected = math.degrees(math.atan(2 * math.pi * 50.8 * sigma / (20 / 3.6)))
    assert relax["lag_deg"] == pytest.approx(expected, abs=0.1)
    assert png.stat().st_size > 10_000


def test_cli_response_table_names_the_units():
    result = invoke(
        "contact", "response", "--speeds", "40", "--freqs", "50.8", "--strips", "6",
        "--elements", "8",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    for needle in ("50.8 Hz", "kN", "Re H", "lag", "falling", "patch"):
        assert needle in result.output


def test_braking_is_traction_mirrored(patch, article):
    """The patch is odd in the slip: a step history and its negative give opposite forces."""
    model = TransientPatch(patch, article, strips=10, elements=20)
    w = np.where(np.arange(120) < 40, 0.02, 0.6)
    ahead = model.run(w, V20, 1e-4)
    model.reset()
    assert np.allclose(model.run(-w, V20, 1e-4), -ahead, rtol=1e-12, atol=1e-9)
    with pytest.raises(ValueError, match="speed > 0"):
        model.steady_force(0.1, 0.0)
