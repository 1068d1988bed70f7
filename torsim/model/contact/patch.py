"""Wheel–rail tangential contact: Hertz, Kalker coefficients, Polach, Kalker linear, FASTSIM.

Longitudinal direction only: the drive train's torsion is driven by the longitudinal creep force;
spin is negligible here (ψ ≈ 0.04 1/m) and lateral creep is absent on straight track.

Sign conventions: slip velocity w = ω r − V [m/s] (positive in traction), creepage
s = w / V_reg (dimensionless), tangential force F [N] positive in traction.

Creepage at standstill (assumption, documented in docs/contact.md): s = w / V_reg with
V_reg = sqrt(V² + v_min²). It equals w/|V| to within (v_min/V)²/2 (5e-5 at 10 m/s with the
default v_min = 0.1 m/s), is smooth (good for Newton and for linearisation) and finite for
every finite input. Below v_min the contact behaves like a steep viscous coupling
(slope ≈ G a b c11 / v_min), which holds the wheels at the rail's speed at standstill.

Two paths compute the Polach force: :meth:`PolachLaw.force` (``math`` only, scalar — the Exudyn
user function calls it ~10^5–10^6 times per run) and :meth:`PolachLaw.force_array` (numpy, for
curves). They are tested to agree to 1e-12.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import brentq
from scipy.special import ellipe, ellipk

from torsim.config.parameters import DATA_DIR, ConditionFile, Contact, Wheel, read_toml, validate
from torsim.errors import TorsimInputError

# ----------------------------------------------------------------------------- Hertz


@dataclass(frozen=True)
class HertzContact:
    """Hertzian contact ellipse. a: semi-axis in rolling direction [m], b: lateral [m]."""

    a: float
    b: float
    p0: float  # maximum pressure [Pa]
    m: float  # Hertz coefficient of a [-]
    n: float  # Hertz coefficient of b [-]
    load: float  # normal force [N]


def hertz_coefficients(ratio: float) -> tuple[float, float, float]:
    """Hertz m, n and eccentricity e for curvature ratio ``ratio`` = B/A ≥ 1 (a ≥ b).

    Solves B/A = [E(e)/(1−e²) − K(e)] / [K(e) − E(e)] for e (scipy parameter m = e²), then
    m = [2E/(π(1−e²))]^(1/3), n = [2E√(1−e²)/π]^(1/3) (Johnson, Contact Mechanics, ch. 4).
    """
    if ratio < 1.0:
        raise ValueError("ratio must be >= 1 (swap the axes)")
    if ratio - 1.0 < 1e-12:
        return 1.0, 1.0, 0.0

    def gap(e2: float) -> float:
        k, ee = ellipk(e2), ellipe(e2)
        return (ee / (1 - e2) - k) / (k - ee) - ratio

    e2 = brentq(gap, 1e-12, 1 - 1e-15, xtol=1e-15, rtol=1e-15, maxiter=500)
    ee = ellipe(e2)
    m = (2 * ee / (math.pi * (1 - e2))) ** (1 / 3)
    n = (2 * ee * math.sqrt(1 - e2) / math.pi) ** (1 / 3)
    return float(m), float(n), math.sqrt(e2)


def hertz_ellipse(
    wheel_radius: float,
    rail_head_radius: float,
    load: float,
    youngs_modulus: float,
    poisson: float,
    wheel_transverse_radius: float | None = None,
) -> HertzContact:
    """Contact ellipse of wheel on straight rail (same material): semi-axes [m], p0 [Pa].

    Gap h = A x² + B y², A = 1/(2 r_w), B = ½ (1/R_wheel,transverse + 1/R_rail,head).
    """
    if load <= 0:
        raise TorsimInputError(f"wheel load must be > 0 N, got {load}", key="wheel.load")
    curv_wt = 0.0
    if wheel_transverse_radius is not None and math.isfinite(wheel_transverse_radius):
        curv_wt = 1.0 / wheel_transverse_radius
    big_a = 1.0 / (2.0 * wheel_radius)
    big_b = 0.5 * (curv_wt + 1.0 / rail_head_radius)
    if big_b <= 0:
        raise TorsimInputError("transverse curvatures must sum to > 0", key="wheel")
    swap = big_a > big_b
    m, n, _ = hertz_coefficients(max(big_a, big_b) / min(big_a, big_b))
    scale = (3 * load * (1 - poisson**2) / (2 * youngs_modulus * (big_a + big_b))) ** (1 / 3)
    # m goes with the direction of the smaller curvature: rolling direction when A < B
    a, b = (n * scale, m * scale) if swap else (m * scale, n * scale)
    return HertzContact(a=a, b=b, p0=3 * load / (2 * math.pi * a * b), m=m, n=n, load=load)


# ----------------------------------------------------------------------------- Kalker table


def _load_kalker_table() -> dict[str, np.ndarray]:
    rows: dict[str, list[list[float]]] = {"a_over_b": [], "b_over_a": []}
    with open(DATA_DIR / "kalker_coefficients.csv") as fh:
        lines = [line for line in fh if not line.startswith("#")]
    for rec in csv.DictReader(lines):
        rows[rec["case"]].append([float(rec[k]) for k in list(rec)[1:]])
    return {case: np.array(v) for case, v in rows.items()}


_KALKER = _load_kalker_table()


def kalker_coefficients(a: float, b: float, poisson: float) -> tuple[float, float, float]:
    """Kalker's c11, c22, c23 [-] for semi-axes a (rolling), b and Poisson's ratio.

    Linear interpolation in g = min(a/b, b/a) within the table (0.1 … 1); in ν, CONTACT's
    parabola through 1/c at ν = 0, 0.25, 0.5 (Kalker 1990 Table E.3).
    """
    case = "a_over_b" if a <= b else "b_over_a"
    g = a / b if a <= b else b / a
    table = _KALKER[case]
    if g < 0.1 - 1e-12:
        raise TorsimInputError(
            f"ellipse ratio {g:.3f} outside Kalker's table (0.1 … 1)", key="wheel"
        )
    if not 0.0 <= poisson <= 0.5:
        raise TorsimInputError(f"Poisson's ratio must be in 0 … 0.5, got {poisson}")
    at_g = np.array([np.interp(g, table[:, 0], table[:, j]) for j in range(1, 10)]).reshape(3, 3)
    nu = poisson
    w0 = 8 * (nu - 0.25) * (nu - 0.5)
    w1 = -16 * nu * (nu - 0.5)
    w2 = 8 * nu * (nu - 0.25)
    inv = w0 / at_g[:, 0] + w1 / at_g[:, 1] + w2 / at_g[:, 2]
    c11, c22, c23 = (1.0 / inv).tolist()
    return c11, c22, c23


# ----------------------------------------------------------------------------- patch


@dataclass(frozen=True)
class ContactPatch:
    """Everything geometric and elastic the creep-force laws need, computed once."""

    hertz: HertzContact
    shear_modulus: float  # G [Pa]
    c11: float
    c22: float
    c23: float
    poisson: float = 0.28  # ν [-], for the tangential stiffness

    @property
    def a(self) -> float:
        return self.hertz.a

    @property
    def b(self) -> float:
        return self.hertz.b

    @property
    def load(self) -> float:
        return self.hertz.load

    @property
    def kalker_stiffness(self) -> float:
        """G a b c11 [N per unit creepage]: Kalker's linear law F = G a b c11 s."""
        return self.shear_modulus * self.a * self.b * self.c11

    @property
    def tangential_stiffness(self) -> float:
        """k_t = 4 G a_e / (2 − ν) [N/m], a_e = √(ab): Mindlin's tangential stiffness of a
        circular contact between two bodies of the same steel (Mindlin, J. Appl. Mech. 16, 1949;
        Johnson, Contact Mechanics, 1985, § 7.2), taken for the ellipse at its mean radius."""
        g, a_e = self.shear_modulus, math.sqrt(self.a * self.b)
        return 4.0 * g * a_e / (2.0 - self.poisson)

    @property
    def relaxation_length(self) -> float:
        """σ = G a b c11 / k_t [m]: the rolling distance over which the creep force settles
        (Pacejka, Tire and Vehicle Dynamics, 3rd ed. 2012, ch. 7: slip stiffness over the
        tangential stiffness; Kalker 1990 § 4: of the order of the contact length 2a)."""
        return self.kalker_stiffness / self.tangential_stiffness

    @property
    def shear_stiffness_c(self) -> float:
        """Polach's contact shear stiffness C = 3/8 · G/a · c11 [N/m³]."""
        return 3.0 / 8.0 * self.shear_modulus / self.a * self.c11


def contact_patch(wheel: Wheel, load: float | None = None) -> ContactPatch:
    """Hertz ellipse and Kalker coefficients of ``wheel`` at ``load`` [N] (default static)."""
    hertz = hertz_ellipse(
        wheel.radius,
        wheel.rail_head_radius,
        wheel.load if load is None else load,
        wheel.youngs_modulus,
        wheel.poisson,
        wheel.transverse_radius,
    )
    c11, c22, c23 = kalker_coefficients(hertz.a, hertz.b, wheel.poisson)
    shear = wheel.youngs_modulus / (2 * (1 + wheel.poisson))
    return ContactPatch(
        hertz=hertz, shear_modulus=shear, c11=c11, c22=c22, c23=c23, poisson=wheel.poisson
    )


# ----------------------------------------------------------------------------- conditions


@dataclass(frozen=True)
class AdhesionCondition:
    """Polach's five parameters; mu = mu0 · C3 with C3 = (1 − A) e^(−B|w|) + A."""

    name: str
    mu0: float
    k_a: float
    k_s: float
    polach_a: float
    polach_b: float  # [s/m]
    description: str = ""

    def __post_init__(self):
        src = f"condition '{self.name}'"
        for key in ("mu0", "k_a", "k_s", "polach_a"):
            if not getattr(self, key) > 0:
                raise TorsimInputError(f"must be > 0, got {getattr(self, key)}", src, key)
        if self.polach_b < 0:
            raise TorsimInputError(f"must be >= 0 s/m, got {self.polach_b}", src, "polach_b")
        if not self.k_s <= self.k_a <= 1.0:
            raise TorsimInputError(
                f"Polach requires k_s <= k_a <= 1, got k_s = {self.k_s}, k_a = {self.k_a}",
                src,
                "k_s",
            )
        if self.polach_a > 1.0:
            raise TorsimInputError(
                f"A = mu_inf/mu0 must be <= 1, got {self.polach_a}", src, "polach_a"
            )


def builtin_conditions() -> dict[str, dict]:
    """The shipped named conditions (article, dry, wet) as raw dicts."""
    return read_toml(DATA_DIR / "conditions.toml")


def load_condition(name_or_path: str) -> AdhesionCondition:
    """A named condition (article, dry, wet) or a TOML file with the five keys."""
    builtins = builtin_conditions()
    if name_or_path in builtins:
        data, source = builtins[name_or_path], "conditions.toml"
    elif name_or_path.endswith(".toml") or "/" in name_or_path:
        data, source = read_toml(Path(name_or_path)), name_or_path
    else:
        raise TorsimInputError(
            f"unknown adhesion condition '{name_or_path}'; expected one of "
            f"{sorted(builtins)} or a TOML file path",
            key="contact.condition",
        )
    if not isinstance(data, dict):
        raise TorsimInputError("expected a table of the five Polach keys", source=source)
    values = validate(ConditionFile, data, source=source).model_dump()  # strict, finite, ranged
    name = Path(name_or_path).stem if source != "conditions.toml" else name_or_path
    return AdhesionCondition(name=name, **values)


def resolve_condition(contact: Contact, name: str | None = None) -> AdhesionCondition:
    """The vehicle's condition (or ``name``) with the vehicle's explicit overrides applied."""
    base = load_condition(name or contact.condition)
    over = {k: getattr(contact, k) for k in ("mu0", "k_a", "k_s", "polach_a", "polach_b")}
    over = {k: v for k, v in over.items() if v is not None}
    if not over:
        return base
    fields = {**base.__dict__, **over}
    return AdhesionCondition(**fields)


# ----------------------------------------------------------------------------- Polach


def regularised_speed(speed: float, v_min: float) -> float:
    """V_reg = sqrt(V² + v_min²) [m/s], the creepage's denominator (see module docstring)."""
    return math.sqrt(speed * speed + v_min * v_min)


class PolachLaw:
    """Polach's creep force (article eq. 2, 3, 5) for one contact patch and condition.

    μ = μ0 · C1 · C2 · C3(|w|) · C4 · C5 (article eq. 4). C3 is Polach's falling friction;
    C1 (position along/across the rail: wet/dry sections, adhesion steps) is passed per call
    as ``c1``; C2, C4, C5 default to 1 and may be given as callables
    (C2(y_w), C4(|w|), C5(|s|)) — then the scalar path calls them too.
    """

    def __init__(
        self,
        patch: ContactPatch,
        condition: AdhesionCondition,
        v_min: float = 0.1,
        c2: Callable[[float], float] | None = None,
        c4: Callable[[float], float] | None = None,
        c5: Callable[[float], float] | None = None,
    ):
        self.patch, self.condition, self.v_min = patch, condition, v_min
        self.c2, self.c4, self.c5 = c2, c4, c5
        # ε = (2/3) C π a² b s / (Q μ) = (π/4) G a b c11 · s / (Q μ)
        self._eps_coef = math.pi / 4.0 * patch.kalker_stiffness / patch.load
        self._two_q_over_pi = 2.0 * patch.load / math.pi
        self.fast_force = self._make_fast_force()
        self.fast_slopes = self._make_fast_slopes()
        self.fast_creep_force, self.fast_creep_slopes = self._make_fast_creep()

    def _make_fast_force(self) -> Callable[[float, float, float], float]:
        """:meth:`force` as a closure over local constants: the same arithmetic without
        attribute look-ups, for the per-step user function (falls back when C2/C4/C5 are set)."""
        if self.c2 is not None or self.c4 is not None or self.c5 is not None:
            return self.force
        c = self.condition
        mu0, ka, ks, a_inf, b = c.mu0, c.k_a, c.k_s, c.polach_a, c.polach_b
        one_minus_a, vmin2 = 1.0 - a_inf, self.v_min * self.v_min
        eps_coef, k = self._eps_coef, self._two_q_over_pi
        exp, sqrt, atan = math.exp, math.sqrt, math.atan

        def fast_force(w: float, v: float, c1: float = 1.0) -> float:
            mu = mu0 * c1 * (one_minus_a * exp(-b * (w if w >= 0.0 else -w)) + a_inf)
            if mu <= 0.0:
                return 0.0
            eps = eps_coef * w / (sqrt(v * v + vmin2) * mu)
            ka_eps = ka * eps
            return k * mu * (ka_eps / (1.0 + ka_eps * ka_eps) + atan(ks * eps))

        return fast_force

    def _make_fast_slopes(self) -> Callable[[float, float, float], tuple[float, float]]:
        """(∂F/∂w [N s/m], ∂F/∂V [N s/m]) analytically, as a closure over local constants (math
        only; default C2, C4, C5) — for the implicit solver's Jacobian user function, called
        when Exudyn renews its Jacobian.

        With g(ε) = kA ε/(1 + (kA ε)²) + atan(kS ε): F = (2Q/π) μ g(ε), ε = κ s/μ,
        s = w/V_reg, μ = μ0 C1 ((1 − A) e^(−B|w|) + A).
        """
        c = self.condition
        mu0, ka, ks, a_inf, b = c.mu0, c.k_a, c.k_s, c.polach_a, c.polach_b
        one_minus_a, vmin2 = 1.0 - a_inf, self.v_min * self.v_min
        eps_coef, k = self._eps_coef, self._two_q_over_pi
        exp, sqrt, atan = math.exp, math.sqrt, math.atan

        def fast_slopes(w: float, v: float, c1: float = 1.0) -> tuple[float, float]:
            v_reg2 = v * v + vmin2
            v_reg = sqrt(v_reg2)
            s = w / v_reg
            scale = mu0 * c1
            decay = scale * one_minus_a * exp(-b * (w if w >= 0.0 else -w))
            mu = decay + scale * a_inf
            if mu <= 0.0:
                return 0.0, 0.0
            mu_w = -b * decay if w > 0.0 else b * decay if w < 0.0 else 0.0
            eps = eps_coef * s / mu
            ka_eps, ks_eps = ka * eps, ks * eps
            den = 1.0 + ka_eps * ka_eps
            g = ka_eps / den + atan(ks_eps)
            g_eps = ka * (1.0 - ka_eps * ka_eps) / (den * den) + ks / (1.0 + ks_eps * ks_eps)
            eps_w = eps_coef * (mu / v_reg - s * mu_w) / (mu * mu)
            eps_v = -eps_coef * s * v / (v_reg2 * mu)
            return k * (mu_w * g + mu * g_eps * eps_w), k * mu * g_eps * eps_v

        return fast_slopes

    def _make_fast_creep(self):
        """Polach's force from a creepage *state* ξ (transient creep, docs/contact.md) and the
        slip velocity w, which sets μ through C3: (force(ξ, w, c1) [N],
        slopes(ξ, w, c1) = (∂F/∂ξ [N], ∂F/∂w at fixed ξ [N s/m])); math only, default C2, C4,
        C5. With ξ = w / V_reg (the steady state) force(ξ, w) is :meth:`force`.

        F = (2Q/π) μ g(ε), ε = κ ξ/μ: ∂F/∂ξ = (2Q/π) κ g'(ε) and, as μ enters ε too,
        ∂F/∂w = (2Q/π) μ_w (g − ε g').
        """
        c = self.condition
        mu0, ka, ks, a_inf, b = c.mu0, c.k_a, c.k_s, c.polach_a, c.polach_b
        one_minus_a = 1.0 - a_inf
        eps_coef, k = self._eps_coef, self._two_q_over_pi
        exp, atan = math.exp, math.atan

        def creep_force(xi: float, w: float, c1: float = 1.0) -> float:
            mu = mu0 * c1 * (one_minus_a * exp(-b * (w if w >= 0.0 else -w)) + a_inf)
            if mu <= 0.0:
                return 0.0
            ka_eps = ka * eps_coef * xi / mu
            return k * mu * (ka_eps / (1.0 + ka_eps * ka_eps) + atan(ks * eps_coef * xi / mu))

        def creep_slopes(xi: float, w: float, c1: float = 1.0) -> tuple[float, float]:
            scale = mu0 * c1
            decay = scale * one_minus_a * exp(-b * (w if w >= 0.0 else -w))
            mu = decay + scale * a_inf
            if mu <= 0.0:
                return 0.0, 0.0
            mu_w = -b * decay if w > 0.0 else b * decay if w < 0.0 else 0.0
            eps = eps_coef * xi / mu
            ka_eps, ks_eps = ka * eps, ks * eps
            den = 1.0 + ka_eps * ka_eps
            g = ka_eps / den + atan(ks_eps)
            g_eps = ka * (1.0 - ka_eps * ka_eps) / (den * den) + ks / (1.0 + ks_eps * ks_eps)
            return k * g_eps * eps_coef, k * mu_w * (g - eps * g_eps)

        return creep_force, creep_slopes

    def mu(self, slip_velocity: float, c1: float = 1.0, creepage: float = 0.0) -> float:
        """Adhesion coefficient μ [-] at slip velocity [m/s] (eq. 4 and 5)."""
        c = self.condition
        w = abs(slip_velocity)
        mu = c.mu0 * c1 * ((1.0 - c.polach_a) * math.exp(-c.polach_b * w) + c.polach_a)
        if self.c2 is not None:
            mu *= self.c2(0.0)
        if self.c4 is not None:
            mu *= self.c4(w)
        if self.c5 is not None:
            mu *= self.c5(abs(creepage))
        return mu

    def force(self, slip_velocity: float, speed: float, c1: float = 1.0) -> float:
        """Tangential force F [N] (scalar, math only); slip velocity w, vehicle speed V [m/s]."""
        c = self.condition
        s = slip_velocity / math.sqrt(speed * speed + self.v_min * self.v_min)
        if self.c2 is None and self.c4 is None and self.c5 is None:
            w = slip_velocity if slip_velocity >= 0.0 else -slip_velocity
            mu = c.mu0 * c1 * ((1.0 - c.polach_a) * math.exp(-c.polach_b * w) + c.polach_a)
        else:
            mu = self.mu(slip_velocity, c1, s)
        if mu <= 0.0:
            return 0.0
        eps = self._eps_coef * s / mu
        ka_eps = c.k_a * eps
        return (
            self._two_q_over_pi * mu * (ka_eps / (1.0 + ka_eps * ka_eps) + math.atan(c.k_s * eps))
        )

    def force_and_slopes(
        self, slip_velocity: float, speed: float, c1: float = 1.0
    ) -> tuple[float, float, float]:
        """(F [N], ∂F/∂w [N s/m], ∂F/∂V [N s/m]); the slopes analytically for the default C2,
        C4, C5 (see ``fast_slopes``)."""
        return (self.force(slip_velocity, speed, c1), *self.fast_slopes(slip_velocity, speed, c1))

    def mu_array(self, slip_velocity, c1=1.0, creepage=0.0) -> np.ndarray:
        """Vectorised :meth:`mu` over numpy arrays (broadcasting)."""
        c = self.condition
        w = np.abs(np.asarray(slip_velocity, float))
        mu = (
            c.mu0
            * np.asarray(c1, float)
            * ((1.0 - c.polach_a) * np.exp(-c.polach_b * w) + c.polach_a)
        )
        if self.c2 is not None:
            mu = mu * self.c2(0.0)
        if self.c4 is not None:
            mu = mu * np.vectorize(self.c4)(w)
        if self.c5 is not None:
            mu = mu * np.vectorize(self.c5)(np.abs(creepage))
        return mu

    def force_array(self, slip_velocity, speed, c1=1.0) -> np.ndarray:
        """Vectorised :meth:`force` over numpy arrays (broadcasting)."""
        w = np.asarray(slip_velocity, float)
        v = np.asarray(speed, float)
        return self.creep_force_array(w / np.sqrt(v * v + self.v_min * self.v_min), w, c1)

    def creep_force_array(self, creepage, slip_velocity, c1=1.0) -> np.ndarray:
        """Force [N] from creepage s [-] and slip velocity w [m/s] (which sets μ), vectorised:
        the steady law with s = w / V_reg, the transient one with the creepage state."""
        c = self.condition
        w = np.asarray(slip_velocity, float)
        s = np.asarray(creepage, float)
        mu = self.mu_array(w, c1, s)
        with np.errstate(divide="ignore", invalid="ignore"):
            eps = np.where(mu > 0, self._eps_coef * s / np.where(mu > 0, mu, 1.0), 0.0)
        ka_eps = c.k_a * eps
        out = self._two_q_over_pi * mu * (ka_eps / (1.0 + ka_eps**2) + np.arctan(c.k_s * eps))
        return np.where(mu > 0, out, 0.0)

    def slope(self, slip_velocity: float, speed: float, c1: float = 1.0) -> float:
        """∂F/∂w [N s/m] by central difference (for linearisation and diagnostics)."""
        h = 1e-7 * max(1.0, abs(slip_velocity))
        return (
            self.force(slip_velocity + h, speed, c1) - self.force(slip_velocity - h, speed, c1)
        ) / (2 * h)


# ----------------------------------------------------------------------------- Kalker, FASTSIM


def kalker_linear_force(patch: ContactPatch, creepage, reduction: float = 1.0) -> np.ndarray:
    """Kalker's linear law F = k · G a b c11 · s [N] (no saturation), k = ``reduction``."""
    return reduction * patch.kalker_stiffness * np.asarray(creepage, float)


def fastsim_force(
    patch: ContactPatch,
    creepage,
    mu: float,
    spin: float = 0.0,
    grid: int = 24,
    lateral: float = 0.0,
    reduction: float = 1.0,
    pressure: str = "parabolic",
) -> np.ndarray:
    """Longitudinal force [N] by Kalker's FASTSIM (VSD 11, 1982), vectorised over creepages.

    ``pressure`` is the normal pressure that bounds the traction: ``"parabolic"``, Kalker's
    p = (2N/πab)(1 − x²/a² − y²/b²) of the simplified theory, or ``"hertz"``, the Hertzian
    p = (3N/2πab)√(1 − x²/a² − y²/b²) that Polach's closed form assumes (with it FASTSIM and
    Polach agree within 1 %, with the parabolic one within 7.4 %, see docs/contact.md).

    ``grid`` strips across y, ``grid`` elements along x per strip. Constant friction ``mu``
    (no falling branch: FASTSIM saturates where Polach falls, article Fig. 5). Pure longitudinal
    creepage plus optional lateral creepage and spin [1/m]; the lateral force is discarded.
    ``reduction`` scales Kalker's coefficients (flexibilities / reduction), as is done to match a
    measured initial slope.
    """
    xi = np.atleast_1d(np.asarray(creepage, float))[:, None]  # (n, 1): strips broadcast
    a, b, g = patch.a, patch.b, patch.shear_modulus
    l1 = 8 * a / (3 * g * patch.c11 * reduction)
    l2 = 8 * a / (3 * g * patch.c22 * reduction)
    l3 = math.pi * a * math.sqrt(a / b) / (4 * g * patch.c23 * reduction)
    dy = 2 * b / grid
    y = -b + dy * (np.arange(grid) + 0.5)  # strip centres
    ay = a * np.sqrt(np.clip(1 - (y / b) ** 2, 0, None))  # half-length of each strip
    dx = 2 * ay / grid
    if pressure not in ("parabolic", "hertz"):
        raise TorsimInputError(
            f"unknown pressure '{pressure}'; expected parabolic or hertz",
            key="contact.fastsim_pressure",
        )
    hertzian = pressure == "hertz"
    pz0 = (1.5 if hertzian else 2.0) * patch.load / (math.pi * a * b)
    px = np.zeros((xi.shape[0], grid))
    py = np.zeros_like(px)
    fx = np.zeros(xi.shape[0])
    for k in range(grid):  # march from the leading edge x = a(y) to −a(y), element centres
        step = dx * (0.5 if k == 0 else 1.0)
        x = ay - dx * (k + 0.5)
        px = px - (xi / l1 - spin * y / l3) * step
        py = py - (lateral / l2 + spin * x / l3) * step
        shape = np.clip(1 - (x / a) ** 2 - (y / b) ** 2, 0, None)
        bound = mu * pz0 * (np.sqrt(shape) if hertzian else shape)
        mag = np.hypot(px, py)
        scale = np.where(mag > bound, bound / np.where(mag > 0, mag, 1.0), 1.0)
        px, py = px * scale, py * scale
        fx += (px * dx * dy).sum(axis=1)  # midpoint rule: exact where p is linear in x
    # FASTSIM's traction is the rail's on the wheel; report the force the wheel transmits
    return -fx


# ----------------------------------------------------------------------------- curves


@dataclass
class AdhesionCurve:
    """μ = F/Q over slip velocity at one vehicle speed, for one law."""

    law: str
    speed_kmh: float
    slip_velocity_ms: np.ndarray
    mu: np.ndarray
    mu_max: float
    slip_velocity_at_max_ms: float


def default_slip_grid(max_slip: float = 5.0, n: int = 400) -> np.ndarray:
    """Slip velocities [m/s], dense near zero where the curves rise steeply."""
    return max_slip * np.linspace(0.0, 1.0, n) ** 2


ADHESION_SEARCH_END = 5.0  # [m/s] the default search for the adhesion maximum ends here


def _summed_force(laws, w: np.ndarray, speed: float) -> np.ndarray:
    """Sum [N] of the pairs' (law, C1) forces over the slip grid ``w`` [m/s] at ``speed`` [m/s].

    Started from an array of zeros (not the int 0 of a bare ``sum``): the result is always an
    array, and 0.0 + F is F, so the values are those of the plain sum.
    """
    return sum((law.force_array(w, speed, c1) for law, c1 in laws), np.zeros_like(w))


def adhesion_maximum(laws, speed: float, slips=None, refine: bool = False) -> tuple[float, float]:
    """(slip velocity [m/s], total force [N]) where the summed force of ``laws`` — pairs
    (law, C1), one per wheel at one common slip (a statically twisted axle) — is largest at
    vehicle speed ``speed`` [m/s], over the grid ``slips`` [m/s] (default 0 … 5 m/s in 5001
    points, 1 mm/s apart).

    ``refine``: where the maximum lies strictly inside the grid, search again between its
    neighbours on 401 points. A law without a maximum in the range (Kalker's linear law rises
    without bound, FASTSIM saturates on a plateau) returns the end of the range or the start of
    the plateau: the largest force the search saw.
    """
    w = np.linspace(0.0, ADHESION_SEARCH_END, 5001) if slips is None else np.asarray(slips, float)
    total = _summed_force(laws, w, speed)
    k = int(np.argmax(total))
    if refine and 0 < k < len(w) - 1 and total[k + 1] < total[k]:
        ww = np.linspace(w[k - 1], w[k + 1], 401)
        fine = _summed_force(laws, ww, speed)
        j = int(np.argmax(fine))
        return float(ww[j]), float(fine[j])
    return float(w[k]), float(total[k])


def adhesion_curve(
    law, name: str, speed_kmh: float, slip_velocity: np.ndarray | None = None
) -> AdhesionCurve:
    """Adhesion characteristic μ(w) = F/Q of the contact law ``law`` (any
    :class:`~.laws.ContactLaw`, labelled ``name``) at vehicle speed ``speed_kmh``.

    The built-in FASTSIM and Kalker laws use Kalker's coefficients reduced by Polach's initial
    factor (kA + kS)/2, so that all three share the condition's initial slope (article Fig. 5
    compares shapes, not stiffnesses); FASTSIM uses the constant friction coefficient μ0.
    """
    if speed_kmh < 0:
        raise TorsimInputError(f"speeds must be >= 0 km/h, got {speed_kmh}", key="--speeds")
    w = default_slip_grid() if slip_velocity is None else np.asarray(slip_velocity, float)
    speed = speed_kmh / 3.6
    load = law.patch.load
    mu = law.force_array(w, speed) / load
    w_max, f_max = adhesion_maximum([(law, 1.0)], speed, w, refine=True)
    return AdhesionCurve(name, speed_kmh, w, mu, f_max / load, w_max)
