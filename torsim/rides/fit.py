"""Polach's five parameters fitted to measured creep force over slip (slow slip sweeps).

The model is torsim's own :class:`~torsim.model.contact.patch.PolachLaw` for the vehicle's contact
patch (Hertz and Kalker from ``wheel``), evaluated at each sample's slip velocity w and vehicle
speed V (its creepage s = w / V_reg). Residual: (F_model − F_measured) / Q, in units of μ.

Parameters: μ0, k_A, k_S, A (= μ∞/μ0), B [s/m]. Polach requires k_S ≤ k_A ≤ 1 and A ≤ 1, so
the optimiser (``scipy.optimize.least_squares``, trust-region reflective with bounds) works on
(μ0, k_A, ρ = k_S/k_A, A, B) with ρ, k_A, A in (0, 1]; k_S = ρ k_A. Several starting points,
the best kept (the characteristic's falling branch makes the problem non-convex).

Uncertainty: the covariance of the estimate, s² (JᵀJ)⁻¹ with J the residuals' Jacobian at the
optimum and s² = Σr² / (n − 5), carried to k_S through k_S = ρ k_A (delta method); 95 %
confidence intervals ± t(0.975, n − 5)·σ. They assume independent residuals of equal spread:
samples of a sweep are correlated (filters, the torsional oscillation), so thin a dense record
(``stride``) to about one sample per 5 ms, and treat intervals of a parameter at a bound as
unreliable (flagged ``at_bound``).

The force of a measured ride is the left (indirectly driven) wheel's, F_L = (M_t − J_L ω̇_L)/r
(torsim.rides.measured): exact at every frequency, needing only the axle torque and the wheel
speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import stats
from scipy.optimize import least_squares

from torsim.errors import TorsimInputError
from torsim.model.contact.patch import AdhesionCondition, ContactPatch, PolachLaw

NAMES = ("mu0", "k_a", "k_s", "polach_a", "polach_b")
LOWER = np.array([1e-3, 1e-3, 1e-3, 1e-3, 0.0])  # μ0, k_A, ρ, A, B
UPPER = np.array([2.0, 1.0, 1.0, 1.0, 20.0])
STARTS = (
    (1.2, 0.5, 0.5, 0.4, 0.5),  # μ0 as a multiple of the largest measured μ
    (1.0, 0.9, 0.4, 0.6, 0.2),
    (1.5, 0.3, 0.3, 0.3, 1.0),
)


@dataclass
class PolachFit:
    """Fitted parameters, their standard errors and 95 % intervals, residuals."""

    values: dict[str, float]
    std: dict[str, float]
    ci95: dict[str, tuple[float, float]]
    residual_rms: float  # [-] in units of μ
    residual_max: float  # [-]
    n: int
    mean_speed: float  # [m/s]
    slip_range: tuple[float, float]  # [m/s]
    at_bound: list[str] = field(default_factory=list)

    def condition(self, name: str = "fitted", description: str = "") -> AdhesionCondition:
        return AdhesionCondition(name=name, description=description, **self.values)

    def to_dict(self) -> dict:
        return {
            "values": self.values,
            "std": self.std,
            "ci95": {k: list(v) for k, v in self.ci95.items()},
            "residual_rms": self.residual_rms,
            "residual_max": self.residual_max,
            "n": self.n,
            "mean_speed_kmh": self.mean_speed * 3.6,
            "slip_range_ms": list(self.slip_range),
            "at_bound": self.at_bound,
        }


def _condition(x: np.ndarray) -> AdhesionCondition:
    mu0, ka, rho, a, b = (float(v) for v in x)
    return AdhesionCondition("fit", mu0, ka, rho * ka, a, b)


def fit_polach(
    slip: np.ndarray, speed: np.ndarray, force: np.ndarray, patch: ContactPatch, v_min: float
) -> PolachFit:
    """Least-squares fit of Polach's parameters to force [N] over slip velocity [m/s] at
    vehicle speed [m/s] (arrays of equal length; see module docstring)."""
    slip, speed, force = (np.asarray(a, float).ravel() for a in (slip, speed, force))
    ok = np.isfinite(slip) & np.isfinite(speed) & np.isfinite(force)
    slip, speed, force = slip[ok], speed[ok], force[ok]
    if len(slip) < 20:
        raise TorsimInputError(f"need at least 20 samples to fit 5 parameters, got {len(slip)}")
    q = patch.load
    mu_meas = force / q

    def residual(x):
        return PolachLaw(patch, _condition(x), v_min).force_array(slip, speed) / q - mu_meas

    mu_top = float(np.max(np.abs(mu_meas)))
    best = None
    for start in STARTS:
        x0 = np.clip(np.array(start) * [mu_top, 1, 1, 1, 1], LOWER + 1e-6, UPPER - 1e-6)
        sol = least_squares(residual, x0, bounds=(LOWER, UPPER), x_scale="jac", method="trf")
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None  # STARTS is not empty
    x, jac, r = best.x, best.jac, best.fun
    dof = max(len(r) - len(x), 1)
    s2 = float(r @ r) / dof
    try:
        cov_x = s2 * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        cov_x = np.full((5, 5), np.nan)
    # (μ0, kA, ρ, A, B) → (μ0, kA, kS = ρ kA, A, B): Jacobian of the map (delta method)
    m = np.eye(5)
    m[2, 1], m[2, 2] = x[2], x[1]
    cov = m @ cov_x @ m.T
    p = np.array([x[0], x[1], x[2] * x[1], x[3], x[4]])
    sigma = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    t = float(stats.t.ppf(0.975, dof))
    near = np.minimum(x - LOWER, UPPER - x) < 1e-6 * (UPPER - LOWER)
    at_bound = [name for name, hit in zip(NAMES, near, strict=True) if hit]  # ρ → k_s
    return PolachFit(
        values={k: float(v) for k, v in zip(NAMES, p, strict=True)},
        std={k: float(v) for k, v in zip(NAMES, sigma, strict=True)},
        ci95={
            k: (float(v - t * e), float(v + t * e)) for k, v, e in zip(NAMES, p, sigma, strict=True)
        },
        residual_rms=math.sqrt(float(np.mean(r**2))),
        residual_max=float(np.max(np.abs(r))),
        n=len(r),
        mean_speed=float(np.mean(speed)),
        slip_range=(float(np.min(slip)), float(np.max(slip))),
        at_bound=at_bound,
    )


def write_condition(fit: PolachFit, path: str | Path, source: str) -> None:
    """A condition TOML (the five keys of conditions.toml) usable as ``contact.condition``."""
    lines = [
        f"# Polach parameters fitted by `torsim ride fit-adhesion` to {source}",
        f"# {fit.n} samples, slip {fit.slip_range[0]:.3f} … {fit.slip_range[1]:.3f} m/s, "
        f"mean speed {fit.mean_speed * 3.6:.1f} km/h; residual rms {fit.residual_rms:.2e}, "
        f"max {fit.residual_max:.2e} (units of μ).",
        "# 95 % confidence intervals (independent residuals assumed, see torsim/rides/fit.py):",
    ]
    for k in NAMES:
        lo, hi = fit.ci95[k]
        flag = "  (at a bound: interval unreliable)" if k in fit.at_bound else ""
        lines.append(f"#   {k:9s} {fit.values[k]:.5g}  [{lo:.5g}, {hi:.5g}]{flag}")
    lines.append(f'description = "fitted to {Path(source).name} (torsim ride fit-adhesion)"')
    lines += [f"{k} = {fit.values[k]!r}" for k in NAMES]
    from torsim.files import write_text

    write_text(path, "\n".join(lines) + "\n")  # whole or not at all
