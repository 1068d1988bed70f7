"""The creep force's frequency response to a small slip oscillation, for the three contact
models: the steady law (quasi-static), the first-order relaxation (``contact.transient``) and
the transient patch (model/contact/transient_patch.py).

For a slip velocity w(t) = w0 + Δw sin(ωt) about a steady point w0 at rolling speed V, the
force's first harmonic is Δw |H| sin(ωt + arg H); H(ω) [N s/m] is the transfer function:

* steady law: H = ∂F/∂w at (w0, V) — real, frequency independent (the law's ``fast_slopes``);
* relaxation σ ξ' + V_reg ξ = w, F = F(ξ, V_reg ξ) (docs/contact.md): linearised about
  ξ0 = w0 / V_reg, H = (F_ξ + V_reg F_w) / (V_reg + iωσ) — the steady slope filtered by
  1/(1 + iωσ/V_reg) (F_ξ, F_w the law's ``fast_creep_slopes``);
* transient patch: simulated — settled at w0, then oscillated for whole periods, H the least
  squares fit of the force's first harmonic (no linearisation: Δw small enough that the
  response is linear, checked by the tests).

Re H < 0 at the wheelset mode is negative damping: it feeds the swing-up (docs/max_torque.md).
"""

from __future__ import annotations

import math

import numpy as np

from torsim.model.contact.transient_patch import TransientPatch

SETTLE_TRANSITS = 4  # the patch rolls this many contact lengths 2a at w0 before oscillating
SETTLE_TIME = 0.02  # [s] and at least this long
STEPS_PER_PERIOD = 200  # the patch's step resolves the oscillation at least this finely
MAX_STEP = 1e-4  # [s] the time simulation's step (docs/contact.md)
FIT_TIME = 0.1  # [s] the first harmonic is fitted over at least this long (and 4 periods)


def steady_response(law, w0: float, speed: float, c1: float = 1.0) -> float:
    """H of the steady law: ∂F/∂w [N s/m] at (w0, V), the law's own slope."""
    return float(law.fast_slopes(w0, speed, c1)[0])


def relaxation_response(
    law, w0: float, speed: float, freq, sigma: float, c1: float = 1.0
) -> np.ndarray:
    """H(f) [N s/m] of the first-order relaxation model with relaxation length σ [m] at the
    frequencies ``freq`` [Hz] (module docstring)."""
    v_reg = math.hypot(speed, law.v_min)
    f_xi, f_w = law.fast_creep_slopes(w0 / v_reg, w0, c1)
    omega = 2.0 * math.pi * np.asarray(freq, float)
    return (f_xi + v_reg * f_w) / (v_reg + 1j * omega * sigma)


def first_harmonic(t: np.ndarray, y: np.ndarray, omega: float) -> complex:
    """Least-squares c of y ≈ y0 + Im(c e^{iωt}) over samples (t, y): c = Re + i Im such that
    y1 = Re c · sin ωt + Im c · cos ωt."""
    basis = np.column_stack([np.ones_like(t), np.sin(omega * t), np.cos(omega * t)])
    coef = np.linalg.lstsq(basis, y, rcond=None)[0]
    return complex(coef[1], coef[2])


def patch_response(
    model: TransientPatch,
    w0: float,
    speed: float,
    freq: float,
    amplitude: float,
    periods: int | None = None,
    c1: float = 1.0,
) -> complex:
    """H(f) [N s/m] of the transient patch at (w0, V) for a slip oscillation of ``amplitude``
    Δw [m/s] at ``freq`` [Hz]: settle, then fit the force's first harmonic over ``periods``
    whole periods (default: 4 and at least FIT_TIME) after a first one (the slip is taken at
    each step's midpoint, the force at its end: the force of a step answers to the slip over
    that step)."""
    period = 1.0 / freq
    if periods is None:  # ≥ FIT_TIME: averages out the elements' passing ripple, aliased
        periods = max(4, math.ceil(FIT_TIME * freq))
    steps_per_period = max(STEPS_PER_PERIOD, math.ceil(period / MAX_STEP))
    h = period / steps_per_period
    transit = 2.0 * model.grid.a / speed if speed > 0 else 0.0
    settle = max(SETTLE_TRANSITS * transit, SETTLE_TIME)
    settle_steps = math.ceil(settle / h)
    model.reset()
    model.run(np.full(settle_steps, w0), speed, h, c1)
    n = (periods + 1) * steps_per_period  # the first period lets the start die out
    t_end = h * np.arange(1, n + 1)
    omega = 2.0 * math.pi * freq
    w = w0 + amplitude * np.sin(omega * (t_end - 0.5 * h))
    force = model.run(w, speed, h, c1)
    tail = slice(steps_per_period, None)
    return first_harmonic(t_end[tail], force[tail], omega) / amplitude


def phase_deg(h: complex) -> float:
    """arg H [°] in (−180, 180]: 0 in phase with the slip, ±180 opposed (a falling branch)."""
    return math.degrees(math.atan2(h.imag, h.real)) if h != 0 else float("nan")


WHEELSET_MODE_HZ = 50.8  # the class 120 wheelset mode (docs/max_torque.md)
DEFAULT_FREQS = (5.0, 7.0, 10.0, 14.0, 20.0, 30.0, 40.0, 50.8, 60.0, 80.0, 100.0, 140.0, 200.0)
FALLING_FACTOR = 3.0  # the falling-branch point: this many times the maximum's slip velocity
ADHESION_CREEPAGE = 2e-4  # [-] the adhesion-region point: all but the trailing edge adheres
FLAT = 0.02  # |H(0)| below this × F0/w0: the point is flat, a phase lag is not defined


def patch_maximum(model: TransientPatch, speed: float, upto: float) -> float:
    """Slip velocity [m/s] of the patch's steady maximum at V [m/s], searched on 0 … ``upto``
    (40 geometric points from upto/1000, then 21 between the best one's neighbours)."""
    grid = np.geomspace(1e-3 * upto, upto, 40)
    forces = [model.steady_force(w, speed) for w in grid]
    k = int(np.argmax(forces))
    fine = np.linspace(grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)], 21)
    forces = [model.steady_force(w, speed) for w in fine]
    return float(fine[int(np.argmax(forces))])


def operating_points(law, model: TransientPatch, speed: float) -> dict[str, float]:
    """Slip velocities [m/s] of the operating points at V [m/s], the same for every model:
    the adhesion region (creepage ``ADHESION_CREEPAGE``), the patch's steady maximum, the
    steady law's adhesion maximum, and its falling branch at ``FALLING_FACTOR`` times that
    slip (on the falling branch of both curves)."""
    from torsim.model.contact.patch import adhesion_maximum

    w_max = adhesion_maximum([(law, 1.0)], speed, refine=True)[0]
    return {
        "adhesion": ADHESION_CREEPAGE * speed,
        "patch maximum": patch_maximum(model, speed, w_max),
        "law maximum": w_max,
        "falling": FALLING_FACTOR * w_max,
    }


def patch_steady_slope(model: TransientPatch, w0: float, speed: float) -> float:
    """∂F/∂w [N s/m] of the patch's steady force at (w0, V), by central differences (±1 %)."""
    dw = 0.01 * w0
    plus, minus = model.steady_force(w0 + dw, speed), model.steady_force(w0 - dw, speed)
    return (plus - minus) / (2.0 * dw)


def lag_deg(h: complex, h0: float, secant: float) -> float | None:
    """How far H lags the model's own quasi-static response h0 [°] (0 … 180: behind); None
    where the point is flat (|h0| < FLAT · ``secant`` F0/w0)."""
    if abs(h0) < FLAT * abs(secant):
        return None
    return -math.degrees(math.atan2(h0 * h.imag, h0 * h.real))


def response_study(
    law,
    model: TransientPatch,
    sigma: float,
    speeds_kmh=(10.0, 20.0, 40.0, 60.0),
    freqs=DEFAULT_FREQS,
    amplitude: float = 0.005,
) -> dict:
    """The frequency response of the three models at each speed [km/h] at the operating points
    of :func:`operating_points`, with relaxation length σ [m] and slip amplitude Δw [m/s] (at
    most 5 % of w0); a dict of plain numbers (SI; H in N s/m, phases in degrees)."""
    rows, table = [], []
    for v_kmh in speeds_kmh:
        v = v_kmh / 3.6
        for name, w0 in operating_points(law, model, v).items():
            secant = law.force(w0, v) / w0
            quasi = {"steady": steady_response(law, w0, v), "patch": 0.0}
            quasi["relaxation"] = quasi["steady"]
            quasi["patch"] = patch_steady_slope(model, w0, v)
            every = list(freqs) + ([WHEELSET_MODE_HZ] if WHEELSET_MODE_HZ not in freqs else [])
            relax = relaxation_response(law, w0, v, every, sigma)
            for k, f in enumerate(every):
                hs = {
                    "steady": complex(quasi["steady"]),
                    "relaxation": complex(relax[k]),
                    "patch": patch_response(model, w0, v, f, min(amplitude, 0.05 * w0)),
                }
                for m, h in hs.items():
                    row = {
                        "speed_kmh": v_kmh,
                        "point": name,
                        "slip_velocity_ms": w0,
                        "freq_hz": f,
                        "model": m,
                        "re_n_s_per_m": h.real,
                        "im_n_s_per_m": h.imag,
                        "amplitude_n_s_per_m": abs(h),
                        "phase_deg": phase_deg(h),
                        "quasi_static_n_s_per_m": quasi[m],
                        "lag_deg": lag_deg(h, quasi[m], secant),
                    }
                    if f in freqs:
                        rows.append(row)
                    if f == WHEELSET_MODE_HZ:
                        table.append(row)
    return {
        "relaxation_length_m": sigma,
        "amplitude_ms": amplitude,
        "grid": {"strips": model.grid.strips, "elements": model.grid.elements},
        "rows": rows,
        "phase_at_50_8_hz": table,
    }
