"""Growth rate of the wheelset torsion mode with a contact given by its frequency response —
the stability map's answer for a contact that has no state matrix (the transient patch).

The stability map (analysis/stability.py) linearises the contact in state space: the steady
law is a damper r² ∂F/∂w on each wheel, the first-order relaxation adds one creep state per
wheel. The transient patch (model/contact/transient_patch.py) has hundreds of element states
that switch between adhesion and sliding: no state matrix is written for it. About a steady
point its small-signal behaviour is still linear — its transfer function H(iω) = δF/δw [N s/m]
(model/contact/creep_response.py, fitted from the patch itself) — and that is what the
wheelset mode sees. With the speed held (a load vehicle, the article's test rides), the
linearised drive train with a frequency-dependent contact on each wheel k is

    (λ² M + λ (D + r² Σ_k H_k(λ) e_k e_kᵀ) + K) φ = 0

(plus the motor, the PT2 and the speed loop of the state matrix). H_k is known on the
imaginary axis only (a patch simulated for whole periods), so H_k(λ) is taken at λ's own
frequency, H_k(i Im λ) — the *frozen-frequency* approximation of a lightly damped mode: its
error is of the order of (Re λ / Im λ) · ω |H'(iω) / H(iω)|, a few per cent of the growth rate
for the wheelset mode's |ζ| ≲ 0.05. The equation is solved by a fixed point on ω = Im λ: the
steady law's state matrix with each wheel's r² ∂F/∂w replaced by r² H_k(iω), its eigenvalue
nearest the last one, until ω moves by < ``FREQ_TOL``.

Checked in tests/test_response_growth.py: with the steady law's H (real, frequency
independent) it is the state matrix's eigenvalue exactly; with the relaxation's
H = (dF/dξ) / (V_reg + iωσ) it agrees with the state matrix that carries the creep states
(the exact eigenvalue, no frozen frequency) within the approximation's bound.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from torsim.analysis.stability import (
    OperatingPoint,
    _mac,
    operating_point,
    state_index,
    state_matrix,
)
from torsim.config.parameters import Vehicle
from torsim.model import vehicle_modes as vm
from torsim.model.contact.kernel import SIDES, creep_rates
from torsim.model.contact.patch import contact_patch, regularised_speed, resolve_condition
from torsim.model.contact.scaling import creepage_factor
from torsim.model.contact.transient_patch import TransientPatch

FREQ_TOL = 1e-6  # relative change of Im λ at which the fixed point stops
ITERATIONS = 30  # at most (it converges in 3–6: H changes slowly with ω)
BAND, BAND_POINTS = 0.15, 9  # the patch's H is fitted on 9 frequencies across ±15 % of the mode

# H_k(f) [N s/m] of contact k (= 2 × wheelset + side) at frequency f [Hz]
Response = Callable[[int, float], complex]


@dataclass(frozen=True)
class ModeGrowth:
    """The wheelset mode at one operating point: λ = growth_rate + i 2π frequency_hz."""

    frequency_hz: float  # damped frequency Im λ / 2π [Hz]
    growth_rate: float  # Re λ [1/s] (> 0: the mode grows, the swing-up)
    damping_ratio: float  # −Re λ / |λ| [-]
    iterations: int  # of the fixed point on Im λ


def _wheelset_shapes(vehicle: Vehicle) -> list[np.ndarray]:
    """Each wheelset's levitating torsion-mode shape (angles), wheelset order."""
    _, vecs = vm.levitating_modes(vehicle)
    return [vecs[:, m] for m in vm.wheelset_torsion_modes(vehicle, vecs)]


def wheelset_mode_growth(
    vehicle: Vehicle,
    law,
    speed: float,
    slip: float,
    response: Response,
    control: bool = True,
    wheelset: int = 0,
) -> ModeGrowth:
    """The torsion mode of ``wheelset`` (0: wheelset 1) at held speed ``speed`` [m/s], every
    wheel at slip velocity ``slip`` [m/s] (the stability map's operating point), with the
    contacts' responses ``response(k, f)`` [N s/m] instead of the steady law's slopes.
    ``law``: the steady law the operating point and the rest of the state matrix come from
    (its forces set the loads and the motor torque). Module docstring: the method."""
    point = operating_point(vehicle, law, speed, slip, hold_speed=True)
    a0, _ = state_matrix(vehicle, law, speed, slip, control, hold_speed=True, point=point)
    n = len(vm.vehicle_coordinates(vehicle))
    idx = state_index(vehicle, True, False)
    _, mass, _, _ = vm.vehicle_chain_matrices(vehicle)
    r2 = vehicle.wheel.radius**2
    rows = [n + idx.wheel[k] for k in range(len(idx.wheel))]
    gains = [r2 / mass[idx.wheel[k], idx.wheel[k]] for k in range(len(idx.wheel))]
    steady = point.slopes.reshape(-1)  # ∂F/∂w per contact k, in the state matrix already

    values, vectors = np.linalg.eig(a0)
    shape = _wheelset_shapes(vehicle)[wheelset]
    upper = [m for m in range(len(values)) if values[m].imag > 0]
    lam = values[max(upper, key=lambda m: _mac(vectors[:n, m], shape))]  # by the angles' shape
    iterations = 0
    while iterations < ITERATIONS:
        iterations += 1
        freq = lam.imag / (2.0 * math.pi)
        a = a0.astype(complex)
        for k, row in enumerate(rows):
            a[row, row] -= gains[k] * (response(k, freq) - steady[k])
        values = np.linalg.eigvals(a)
        new = values[np.argmin(np.abs(values - lam))]
        done = abs(new.imag - lam.imag) <= FREQ_TOL * abs(lam.imag)
        lam = new
        if done:
            break
    return ModeGrowth(lam.imag / (2.0 * math.pi), lam.real, -lam.real / abs(lam), iterations)


# ------------------------------------------------------------------- the three contacts' H


def steady_response(point: OperatingPoint) -> Response:
    """The steady law: H = ∂F/∂w of each contact at its load (real, any frequency)."""
    slopes = point.slopes.reshape(-1)
    return lambda k, f: complex(slopes[k])


def relaxation_response(law, point: OperatingPoint, sigma: float) -> Response:
    """First-order relaxation σ ξ' + V_reg ξ = w: H = (dF/dξ) / (V_reg + iωσ), dF/dξ of each
    contact at its load from the one kernel (``creep_rates``), σ [m]."""
    v_reg = regularised_speed(point.speed, law.v_min)
    xi0 = point.slip / v_reg
    factors = point.factors.reshape(-1)
    vmin2 = law.v_min * law.v_min
    dfdxi = [
        creep_rates(law.fast_creep_slopes, xi0, point.speed, 1.0, lam, creepage_factor(lam), vmin2)[
            0
        ]
        for lam in factors
    ]
    return lambda k, f: dfdxi[k] / (v_reg + 2j * math.pi * f * sigma)


def patch_response_of(
    vehicle: Vehicle,
    point: OperatingPoint,
    strips: int,
    elements: int,
    reduction: float,
    amplitude: float,
) -> Response:
    """The transient patch of each contact at its own load (Hertz ellipse at Q, the vehicle's
    rail condition, ``reduction`` on Kalker's c11): H fitted from the patch in time
    (creep_response.patch_response, slip amplitude ``amplitude`` [m/s]) on ``BAND_POINTS``
    frequencies across ±``BAND`` of the first one asked (the mode's; another band where the
    mode moves outside it), and between them interpolated (cubic, real and imaginary part).
    Why a band: a fitted H carries the elements' passing ripple (≲ 0.1 %), which a fixed
    point on ω evaluated afresh at every iterate would chase; the interpolant is smooth.
    Contacts at one load share one patch."""
    from scipy.interpolate import CubicSpline

    from torsim.model.contact.creep_response import patch_response

    condition = resolve_condition(vehicle.contact)
    loads = np.repeat(point.loads, len(SIDES))  # per contact k
    models: dict[float, TransientPatch] = {}
    bands: dict[float, list[tuple[np.ndarray, CubicSpline]]] = {}

    def fit(q: float, f: float) -> tuple[np.ndarray, CubicSpline]:
        if q not in models:
            patch = contact_patch(vehicle.wheel, q)
            models[q] = TransientPatch(patch, condition, strips, elements, reduction)
        freqs = f * np.linspace(1.0 - BAND, 1.0 + BAND, BAND_POINTS)
        h = [patch_response(models[q], point.slip, point.speed, fk, amplitude) for fk in freqs]
        return freqs, CubicSpline(freqs, np.asarray(h))

    def response(k: int, f: float) -> complex:
        q = float(loads[k])
        for freqs, spline in bands.setdefault(q, []):
            if freqs[0] <= f <= freqs[-1]:
                return complex(spline(f))
        bands[q].append(fit(q, f))  # a band about f where the mode has moved
        return complex(bands[q][-1][1](f))

    return response
