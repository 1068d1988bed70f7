"""Contact laws beside Polach's for the time simulation: a base for laws of one's own, Kalker's
linear law and FASTSIM (tabulated). Each satisfies :class:`torsim.model.contact.laws.ContactLaw`,
including the creepage-state pair of transient creep.

Common to all: slip velocity w = ω r − V [m/s], creepage s = w / V_reg with
V_reg = √(V² + v_min²) (the regularisation of model/contact.py), force F [N] positive in
traction, C1 [-] the scenario's factor on μ. Kalker's coefficients are reduced by Polach's
initial factor (kA + kS)/2 of the rail's condition, so that every law has the condition's
initial slope C = (kA + kS)/2 · G a b c11 (as in ``torsim contact curves``, article Fig. 5).
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING

import numpy as np

from torsim.errors import TorsimInputError
from torsim.model.contact.patch import AdhesionCondition, ContactPatch, fastsim_force

if TYPE_CHECKING:  # imported where FASTSIM's table is made: ~30 ms of every run's start else
    from scipy.interpolate import PchipInterpolator


def initial_reduction(condition: AdhesionCondition) -> float:
    """Polach's factor (kA + kS)/2 on Kalker's slope [-]: the condition's initial slope."""
    return 0.5 * (condition.k_a + condition.k_s)


class CreepageLaw:
    """A contact law given as a scalar F(s, w, C1) — creepage s [-], slip velocity w [m/s] (for
    a speed or slip dependence such as falling friction), C1 [-] — and the μ(w, C1) the rail
    offers; the rest of :class:`~torsim.model.contact.laws.ContactLaw` follows.

    Subclass it and define ``creep_force(s, w, c1)`` (``math`` only: it runs in Exudyn's user
    function) and ``mu(w, c1)``; define ``creep_slopes(s, w, c1) -> (∂F/∂s [N], ∂F/∂w [N s/m])``
    for an analytic Jacobian, else central differences are taken (relative step 1e-6). Then
    register a factory (torsim.model.contact.laws) or pass one as ``Simulation(...,
    contact_law=factory)``. The vectorised paths call the scalar ones sample by sample (they
    serve curves and post-processing, not the solver); override them where that is too slow.
    """

    def __init__(self, patch: ContactPatch, v_min: float = 0.1):
        self.patch, self.v_min = patch, v_min
        self.fast_force, self.fast_slopes = self._make_steady()
        self.fast_creep_force, self.fast_creep_slopes = self.creep_force, self.creep_slopes

    # --------------------------------------------------------------- to define in a subclass

    def creep_force(self, s: float, w: float, c1: float = 1.0) -> float:
        """F [N] at creepage s [-] and slip velocity w [m/s]."""
        raise NotImplementedError

    def mu(self, w: float, c1: float = 1.0) -> float:
        """μ [-] the rail offers at slip velocity w [m/s]."""
        raise NotImplementedError

    def creep_slopes(self, s: float, w: float, c1: float = 1.0) -> tuple[float, float]:
        """(∂F/∂s [N], ∂F/∂w at fixed s [N s/m]) by central differences."""
        f = self.creep_force
        hs, hw = 1e-6 * max(abs(s), 1e-9), 1e-6 * max(abs(w), 1e-9)
        return (
            (f(s + hs, w, c1) - f(s - hs, w, c1)) / (2.0 * hs),
            (f(s, w + hw, c1) - f(s, w - hw, c1)) / (2.0 * hw),
        )

    # --------------------------------------------------------------- derived

    def _make_steady(self):
        """fast_force(w, V, C1) and fast_slopes(w, V, C1) from the creepage pair, with
        ∂s/∂w = 1/V_reg and ∂s/∂V = −s V / V_reg²."""
        vmin2, sqrt = self.v_min * self.v_min, math.sqrt
        force, slopes = self.creep_force, self.creep_slopes

        def fast_force(w: float, v: float, c1: float = 1.0) -> float:
            return force(w / sqrt(v * v + vmin2), w, c1)

        def fast_slopes(w: float, v: float, c1: float = 1.0) -> tuple[float, float]:
            v_reg2 = v * v + vmin2
            v_reg = sqrt(v_reg2)
            s = w / v_reg
            f_s, f_w = slopes(s, w, c1)
            return f_s / v_reg + f_w, -f_s * s * v / v_reg2

        return fast_force, fast_slopes

    def force(self, slip_velocity: float, speed: float, c1: float = 1.0) -> float:
        """F [N] (scalar) at slip velocity w and vehicle speed V [m/s]."""
        return self.fast_force(slip_velocity, speed, c1)

    def creep_force_array(self, creepage, slip_velocity, c1=1.0) -> np.ndarray:
        """F [N] from creepage s [-] and slip velocity w [m/s], vectorised (broadcasting)."""
        return np.vectorize(self.creep_force, otypes=[float])(creepage, slip_velocity, c1)

    def force_array(self, slip_velocity, speed, c1=1.0) -> np.ndarray:
        """F [N] over arrays of w and V [m/s] (broadcasting)."""
        w, v = np.asarray(slip_velocity, float), np.asarray(speed, float)
        return self.creep_force_array(w / np.sqrt(v * v + self.v_min**2), w, c1)

    def mu_array(self, slip_velocity, c1=1.0, creepage=0.0) -> np.ndarray:
        """μ [-] the rail offers, vectorised."""
        return np.vectorize(self.mu, otypes=[float])(np.abs(slip_velocity), c1)


class KalkerLinearLaw(CreepageLaw):
    """Kalker's linear law F = C s, C = (kA + kS)/2 · G a b c11 [N] (Kalker, *Three-dimensional
    elastic bodies in rolling contact*, 1990, ch. 1: the limit of vanishing creepage).

    Valid where the whole patch adheres, i.e. for C |s| ≪ μ Q (on the class 120 patch and the
    article's rail, |s| ≪ μ0 Q / C = 4.0e-3, a slip of ≪ 2 cm/s at 20 km/h). It has **no
    saturation**: the force grows without bound with the slip, so a slip control never finds
    an adhesion maximum — with this law it pulls its traction set value, and nothing limits
    the wheel's force. It knows no friction: C1 (wet sections, adhesion steps) and Polach's C3
    do not act on it; ``mu_array`` reports the rail's μ0 · C1 nonetheless, so that the output's
    ``mu_available`` says what the rail would offer. A reference for small creepage and for the
    linearised drive train, not a law to start a train on.
    """

    def __init__(self, patch: ContactPatch, condition: AdhesionCondition, v_min: float = 0.1):
        self.condition = condition
        self.stiffness = initial_reduction(condition) * patch.kalker_stiffness  # C [N]
        super().__init__(patch, v_min)
        stiffness, vmin2, sqrt = self.stiffness, v_min * v_min, math.sqrt

        def fast_force(w: float, v: float, c1: float = 1.0) -> float:
            return stiffness * w / sqrt(v * v + vmin2)

        def fast_slopes(w: float, v: float, c1: float = 1.0) -> tuple[float, float]:
            v_reg2 = v * v + vmin2
            v_reg = sqrt(v_reg2)
            return stiffness / v_reg, -stiffness * w * v / (v_reg2 * v_reg)

        self.fast_force, self.fast_slopes = fast_force, fast_slopes

    def creep_force(self, s: float, w: float, c1: float = 1.0) -> float:
        return self.stiffness * s

    def creep_slopes(self, s: float, w: float, c1: float = 1.0) -> tuple[float, float]:
        return self.stiffness, 0.0

    def mu(self, w: float, c1: float = 1.0) -> float:
        return self.condition.mu0 * c1

    def creep_force_array(self, creepage, slip_velocity, c1=1.0) -> np.ndarray:
        return self.stiffness * np.asarray(creepage, float)

    def mu_array(self, slip_velocity, c1=1.0, creepage=0.0) -> np.ndarray:
        return self.condition.mu0 * np.asarray(c1, float) * np.ones_like(slip_velocity, float)


# ----------------------------------------------------------------------------- FASTSIM

TABLE_POINTS = 2049  # nodes of the FASTSIM table over 0 … u_sat
SCAN_POINTS = 4001  # the scan that finds where the discrete FASTSIM saturates
SCAN_END = 64.0  # [-] u up to which it is scanned (saturation: 3.3 parabolic, 8.7 Hertz)


@functools.cache
def fastsim_table(patch: ContactPatch, grid: int, pressure: str) -> PchipInterpolator:
    """FASTSIM's normalised force φ(u) = F / (μ Q) over u = C s / (μ Q) ≥ 0, as a piecewise
    cubic (PCHIP through FASTSIM's values on a uniform grid), cached per patch and setting.

    Why one table serves every μ, C1 and reduction: FASTSIM with pure longitudinal creepage is
    linear in the creepage until the traction meets the bound μ p, so scaling s and μ together
    scales every traction alike — F(s, μ) = μ Q φ(C s / (μ Q)) exactly (and reducing Kalker's
    coefficients by k scales s by k). The table runs from u = 0 to u_sat, where the discrete
    FASTSIM has saturated in every element (φ constant to 1e-13 beyond: u_sat = 3.33 with the
    parabolic pressure, 8.7 with the Hertzian one at grid 24); beyond it φ = φ(u_sat).
    Returns the scipy PchipInterpolator (its ``.x`` and ``.c`` are what the closures use).
    """
    k, q = patch.kalker_stiffness, patch.load
    scan = np.linspace(0.0, SCAN_END, SCAN_POINTS)
    values = fastsim_force(patch, scan * q / k, 1.0, grid=grid, pressure=pressure) / q
    unsaturated = np.flatnonzero(np.abs(values - values[-1]) > 1e-13 * values[-1])
    u_sat = scan[min(unsaturated[-1] + 1, SCAN_POINTS - 1)]
    nodes = np.linspace(0.0, u_sat, TABLE_POINTS)
    phi = fastsim_force(patch, nodes * q / k, 1.0, grid=grid, pressure=pressure) / q
    from scipy.interpolate import PchipInterpolator

    return PchipInterpolator(nodes, phi)


class FastsimLaw(CreepageLaw):
    """Kalker's FASTSIM (model/contact.py, ``fastsim_force``) as a contact law for the time
    simulation: F = μ Q φ(C s / (μ Q)), μ = μ0 · C1, C = (kA + kS)/2 · G a b c11.

    FASTSIM per call marches a grid² patch (24² elements: ~0.1 ms in numpy) — far too slow for
    the 10^5–10^6 calls of a run. So φ is tabulated once per patch (:func:`fastsim_table`,
    2049 nodes on a uniform grid over 0 … u_sat) and the closures evaluate the piecewise cubic
    Hermite interpolant with ``math`` only: the interval index is computed (uniform grid, no
    bisection), the cubic by Horner, the slopes from the interpolant's own derivative (so the
    Jacobian is exact for the force the solver sees). Error against direct FASTSIM, measured
    on 40 001 points over the whole table on the class 120 patch: 3e-6 μQ with the parabolic
    pressure (grid 24; 2e-6 at grid 48), 6e-5 μQ with the Hertzian one (grid 24; 4.5e-5 at
    48), whose discrete force has more kinks at small creepage (one where each element
    saturates; the √ bound is small near the patch's edges). Both are far below FASTSIM's own
    discretisation error (grid 24 against the semi-analytic simplified theory: up to 1 %);
    tests/test_laws.py holds it. A call costs ~0.45 µs, as much as Polach's.

    Physics it leaves out, on purpose: FASTSIM has **constant friction** μ0 · C1 — no falling
    branch (Polach's C3 does not apply): the force saturates at μ Q and stays there, however
    fast the wheel slips; no speed dependence beyond the creepage's s = w / V_reg. A slip
    control then sees a plateau, not a maximum. The traction bound is Kalker's parabolic
    pressure or the Hertzian one (``contact.fastsim_pressure``), on ``contact.fastsim_grid``.
    """

    def __init__(
        self,
        patch: ContactPatch,
        condition: AdhesionCondition,
        v_min: float = 0.1,
        grid: int = 24,
        pressure: str = "parabolic",
    ):
        if pressure not in ("parabolic", "hertz"):
            raise TorsimInputError(
                f"unknown pressure '{pressure}'; expected parabolic or hertz",
                key="contact.fastsim_pressure",
            )
        self.condition, self.grid, self.pressure = condition, grid, pressure
        self.stiffness = initial_reduction(condition) * patch.kalker_stiffness  # C [N]
        self.table = fastsim_table(patch, grid, pressure)
        super().__init__(patch, v_min)
        self.fast_force, self.fast_slopes, self.fast_creep_force, self.fast_creep_slopes = (
            self._make_closures()
        )

    def _make_closures(self):
        nodes, coef = self.table.x, self.table.c  # coef[:, k]: cubic in d = u − nodes[k]
        c3, c2, c1_, c0 = (coef[j].tolist() for j in range(4))
        du = float(nodes[1] - nodes[0])
        inv_du, last = 1.0 / du, len(nodes) - 2
        u_sat, phi_sat = float(nodes[-1]), float(self.table(nodes[-1]))
        mu0q, stiffness = self.condition.mu0 * self.patch.load, self.stiffness
        vmin2, sqrt = self.v_min * self.v_min, math.sqrt

        def phi(x: float) -> float:  # x ≥ 0
            if x >= u_sat:
                return phi_sat
            k = int(x * inv_du)
            k = last if k > last else k
            d = x - k * du
            return c0[k] + d * (c1_[k] + d * (c2[k] + d * c3[k]))

        def phi_prime(x: float) -> float:  # x ≥ 0
            if x >= u_sat:
                return 0.0
            k = int(x * inv_du)
            k = last if k > last else k
            d = x - k * du
            return c1_[k] + d * (2.0 * c2[k] + d * 3.0 * c3[k])

        def creep_force(s: float, w: float = 0.0, c1: float = 1.0) -> float:
            mu_q = mu0q * c1
            if mu_q <= 0.0:
                return 0.0
            u = stiffness * s / mu_q
            return mu_q * phi(u) if u >= 0.0 else -mu_q * phi(-u)

        def creep_slopes(s: float, w: float = 0.0, c1: float = 1.0) -> tuple[float, float]:
            mu_q = mu0q * c1
            if mu_q <= 0.0:
                return 0.0, 0.0
            u = stiffness * s / mu_q
            return stiffness * phi_prime(u if u >= 0.0 else -u), 0.0  # φ' even; no μ(w)

        def fast_force(w: float, v: float, c1: float = 1.0) -> float:
            return creep_force(w / sqrt(v * v + vmin2), w, c1)

        def fast_slopes(w: float, v: float, c1: float = 1.0) -> tuple[float, float]:
            v_reg2 = v * v + vmin2
            v_reg = sqrt(v_reg2)
            s = w / v_reg
            f_s = creep_slopes(s, w, c1)[0]
            return f_s / v_reg, -f_s * s * v / v_reg2

        return fast_force, fast_slopes, creep_force, creep_slopes

    def creep_force(self, s: float, w: float = 0.0, c1: float = 1.0) -> float:
        return self.fast_creep_force(s, w, c1)

    def creep_slopes(self, s: float, w: float = 0.0, c1: float = 1.0) -> tuple[float, float]:
        return self.fast_creep_slopes(s, w, c1)

    def mu(self, w: float, c1: float = 1.0) -> float:
        return self.condition.mu0 * c1

    def creep_force_array(self, creepage, slip_velocity=0.0, c1=1.0) -> np.ndarray:
        """Vectorised, the same interpolant (numpy): F = μ Q sign(u) φ(min(|u|, u_sat))."""
        s = np.asarray(creepage, float)
        mu_q = self.condition.mu0 * self.patch.load * np.asarray(c1, float)
        safe = np.where(mu_q > 0, mu_q, 1.0)
        u = self.stiffness * s / safe
        x = np.minimum(np.abs(u), self.table.x[-1])
        return np.where(mu_q > 0, np.sign(u) * safe * self.table(x), 0.0)

    def mu_array(self, slip_velocity, c1=1.0, creepage=0.0) -> np.ndarray:
        return self.condition.mu0 * np.asarray(c1, float) * np.ones_like(slip_velocity, float)
