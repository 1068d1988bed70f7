"""The wheelset mode's growth rate with a contact given by its frequency response
(torsim/analysis/response_growth.py): the frozen-frequency fixed point against the exact
eigenvalues where a state matrix exists, and the patch's answer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from torsim.analysis import response_growth as rg
from torsim.analysis import stability as st
from torsim.config.parameters import load_vehicle
from torsim.model.contact.creep_laws import initial_reduction
from torsim.model.contact.patch import adhesion_maximum, contact_patch, resolve_condition

SPEED = 20.0 / 3.6  # [m/s]


@pytest.fixture(scope="module")
def br120():
    vehicle = load_vehicle("br120")
    patch = contact_patch(vehicle.wheel)
    steady = st.vehicle_law(vehicle, None, None, patch, transient=False)
    transient = st.vehicle_law(vehicle, None, None, patch, transient=True)
    w_max = adhesion_maximum([(steady, 1.0)], SPEED, refine=True)[0]
    return vehicle, steady, transient, st.relaxation_length(vehicle, patch, True), w_max


def _nearest(matrix: np.ndarray, lam: complex) -> complex:
    values = np.linalg.eigvals(matrix)
    return complex(values[np.argmin(np.abs(values - lam))])


@pytest.mark.parametrize("factor", [0.5, 2.0, 3.0])
def test_the_steady_laws_response_gives_the_state_matrix_eigenvalue(br120, factor):
    vehicle, law, _, _, w_max = br120
    w = factor * w_max
    point = st.operating_point(vehicle, law, SPEED, w, hold_speed=True)
    g = rg.wheelset_mode_growth(vehicle, law, SPEED, w, rg.steady_response(point))
    a, _ = st.state_matrix(vehicle, law, SPEED, w, True, hold_speed=True)
    lam = complex(g.growth_rate, 2 * math.pi * g.frequency_hz)
    assert lam == pytest.approx(_nearest(a, lam), rel=1e-12)
    assert 45.0 < g.frequency_hz < 56.0  # the class 120's wheelset mode (50.8 Hz levitating)
    assert (g.growth_rate > 0) == (factor > 1.0)  # unstable beyond the maximum


@pytest.mark.parametrize("factor", [2.0, 3.0])
def test_the_relaxations_response_meets_the_exact_eigenvalue_with_creep_states(br120, factor):
    """Frozen frequency H(i Im λ) against the state matrix that carries ξ (H(λ) exactly): on
    the falling branch, where the growth rate is a few 1/s, within 2 % of it — the
    approximation's O(Re λ / Im λ) bound (module docstring)."""
    vehicle, law, law_t, sigma, w_max = br120
    w = factor * w_max
    point = st.operating_point(vehicle, law, SPEED, w, hold_speed=True)
    g = rg.wheelset_mode_growth(
        vehicle, law_t, SPEED, w, rg.relaxation_response(law_t, point, sigma)
    )
    a, _ = st.state_matrix(vehicle, law_t, SPEED, w, True, hold_speed=True, relaxation_length=sigma)
    exact = _nearest(a, complex(g.growth_rate, 2 * math.pi * g.frequency_hz))
    assert g.growth_rate == pytest.approx(exact.real, rel=0.02)
    assert g.frequency_hz == pytest.approx(exact.imag / (2 * math.pi), rel=1e-3)
    steady = rg.wheelset_mode_growth(vehicle, law, SPEED, w, rg.steady_response(point))
    assert 0 < g.growth_rate < steady.growth_rate  # the lag takes part of the negative damping


def test_the_patch_converges_and_grows_where_its_own_curve_falls(br120):
    """The patch's fixed point converges in a few iterations on its fitted band, and its
    wheelset mode grows at twice the law's maximum slip — where the patch's own steady curve
    falls too (its maximum lies at a smaller slip: docs/contact.md) — and is damped well
    inside its adhesion region (a tenth of its maximum's slip)."""
    vehicle, law, _, _, w_max = br120
    reduction = initial_reduction(resolve_condition(vehicle.contact))
    out = {}
    for w in (0.02 * w_max, 2.0 * w_max):
        point = st.operating_point(vehicle, law, SPEED, w, hold_speed=True)
        amplitude = min(0.005, 0.05 * w)
        response = rg.patch_response_of(vehicle, point, 8, 16, reduction, amplitude)
        out[w] = rg.wheelset_mode_growth(vehicle, law, SPEED, w, response)
        assert out[w].iterations < 8
    small, large = out.values()
    assert small.growth_rate < 0 < large.growth_rate
