"""The user functions of the Exudyn coupling object (``ObjectGenericODE2``) of a vehicle with N
driven wheelsets on one vehicle node — a single-wheelset vehicle is the case N = 1.

Coordinates of the coupling object, in this order (``CouplingLayout``):

* per wheelset j = 0 … N−1: [rotor_j, directly driven wheel_j, indirectly driven wheel_j]
  angles (wheel side; the directly driven wheel is the ``right_wheel`` of the drive train);
* — unless the scenario holds the speed — the vehicle position x [m] (one node for the whole
  vehicle, carrying the N axles' share of the train);
* — with transient creep — one creep coordinate per contact, whose *velocity* is the creepage
  state ξ [-] of that contact.

Everything per wheel is a flat **contact table** of length 2N (``ContactTable``): contact k
belongs to wheelset ``wheelset[k]``, is on ``side[k]`` (0 directly driven / "right" rail, 1
indirectly driven / "left" rail), has its wheel at coordinate ``wheel[k]`` and its creep
coordinate at ``creep[k]``, and sits ``offset[k]`` metres along the vehicle from wheelset 1
(≤ 0: behind it). Its contact law and C1 are looked up on the track at ``x + offset[k]``, so a
wet section reaches each wheelset when that wheelset gets there. The generalised forces are

    rotor_j:      M_j(t)                        (wheelset j's PT2 motor torque, control/motor.py)
    wheel of k:   −F_k r                        (the contact law, model/laws.py; w_k = ω_k r − V)
    vehicle:      Σ_k F_k − N F_res(V)          (model/resistance.py, per axle × N)
    creep of k:   C (w_k − V_reg ξ_k)           (transient creep: C σ ξ' = C (w − V_reg ξ))

Steady law: F_k = F(w_k, V). Transient creep: the steady law in series with the patch's
tangential spring (docs/contact.md): the creepage the law sees is the state ξ of the relaxation
σ ξ' + V_reg ξ = w, and its slip velocity (C3's falling friction) is the patch's, V_reg ξ — the
wheel's slip w minus the spring's deflection rate σ ξ'. The steady state ξ = w / V_reg is the
steady law exactly. Written as a coordinate whose velocity is ξ, with the "mass" C σ in this
object's mass matrix, the relaxation is an ODE2 equation like the others, so Exudyn's
generalized-α integrates it and Newton sees it in the same analytic Jacobian. (ODE1
coordinates would live in a second object: this object's user functions see only its own ODE2
coordinates, so ξ would have to be read from the system state and the coupling terms would be
missing from this Jacobian.) The scale C = G a b c11 [N] makes the creep rows forces of the size
of the wheel rows: the coupling terms r C (wheel → creep) and r ∂F/∂ξ (creep → wheel) are then
of one size, which keeps Newton's residual norm balanced.

The Jacobian −∂f/∂q_t is analytic (the forces depend on q only through the piecewise constant
track sections), so Newton needs no numerical differentiation. Its entries per contact k, with
F_w = ∂F/∂w, F_V = ∂F/∂V (steady law) and i = wheel[k], v = the vehicle coordinate:

    J[i][i] = r² F_w,   J[i][v] = r (F_V − F_w),   J[v][i] = −r F_w,
    J[v][v] = −Σ_k (F_V − F_w) + N ∂F_res/∂V                     (each times Exudyn's f_qt)

and with transient creep (c = creep[k], F_ξ, F_w the law's creep slopes, V_reg = √(V² + v_min²))
the wheel rows couple to the creep velocity instead (see ``_transient_functions``).
Summation order: contacts in table order, starting from 0.0 — for N = 1 the same floating-point
operations as the former two-wheel functions (bit-identical results).

Why a per-step cache: Exudyn's implicit solver evaluates these functions a few times per step,
always at the step's end time t_{n+1}. What depends on time only — the motor torques, the step
changes of C1 — and the track-section lookup (at the first evaluation's x: the predicted
x_{n+1}, off by Newton's corrections of ~1e-8 m) are computed once per step and reused by the
later Newton evaluations and the Jacobian. A section boundary is thus seen at the step end.

These functions run ~600 000 times in a 20 s run: math only, no numpy, plain lists indexed by
the table (``ContactTable`` is what a compiled version of these loops takes as input).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

from torsim.config.scenario import AdhesionProfile
from torsim.errors import SimulationFailed
from torsim.model.resistance import V_EPS

DIRECTLY_DRIVEN, INDIRECTLY_DRIVEN = 0, 1  # side of a contact (the "right" / "left" rail)


class CreepRelaxation(NamedTuple):
    """Transient creep of every wheel: σ ξ' + V_reg ξ = w, V_reg = √(V² + v_min²)."""

    length: float  # relaxation length σ [m]
    scale: float  # C [N]: the creep rows are multiplied by it (see module docstring)
    v_min: float  # [m/s], the same regularisation speed as the steady law's


class ContactTable(NamedTuple):
    """The flat table of the 2N wheel–rail contacts, in coupling order (module docstring)."""

    wheelset: tuple[int, ...]  # wheelset index of each contact (0 = wheelset 1, leading)
    side: tuple[int, ...]  # DIRECTLY_DRIVEN (0, "right" rail) or INDIRECTLY_DRIVEN (1, "left")
    wheel: tuple[int, ...]  # index of the wheel's angle among the coupling's coordinates
    creep: tuple[int, ...]  # index of its creep coordinate (transient creep), else -1
    offset: tuple[float, ...]  # [m] along the vehicle from wheelset 1 (≤ 0 behind it)


class CouplingLayout(NamedTuple):
    """Where everything sits among the coupling object's coordinates."""

    size: int  # number of coordinates
    rotors: tuple[int, ...]  # rotor coordinate of each wheelset
    vehicle: int  # the vehicle coordinate, -1 with a held speed
    contacts: ContactTable


def coupling_layout(offsets: Sequence[float], hold_speed: bool, transient: bool) -> CouplingLayout:
    """The coordinate layout of N = len(offsets) wheelsets (offsets [m] from wheelset 1, per
    wheelset): [rotor, directly, indirectly driven wheel] per wheelset, (vehicle), (creep per
    contact)."""
    n = len(offsets)
    vehicle = -1 if hold_speed else 3 * n
    first_creep = 3 * n + (0 if hold_speed else 1)
    wheelset: list[int] = []
    side: list[int] = []
    wheel: list[int] = []
    creep: list[int] = []
    offset: list[float] = []
    for j, off in enumerate(offsets):
        for s in (DIRECTLY_DRIVEN, INDIRECTLY_DRIVEN):
            k = len(wheel)
            wheelset.append(j)
            side.append(s)
            wheel.append(3 * j + 1 + s)
            creep.append(first_creep + k if transient else -1)
            offset.append(float(off))
    size = first_creep + (2 * n if transient else 0)
    table = ContactTable(tuple(wheelset), tuple(side), tuple(wheel), tuple(creep), tuple(offset))
    return CouplingLayout(size, tuple(3 * j for j in range(n)), vehicle, table)


class CouplingFunctions(NamedTuple):
    forces: Callable  # forceUserFunction(mbs, t, item, q, q_t) -> generalised forces
    jacobian: Callable  # jacobianUserFunction(mbs, t, item, q, q_t, f_q, f_qt) -> matrix
    invalidate: Callable[[], None]  # call when a motor's set value or a load changes (preStep)
    contact_forces: list  # F_k [N] of the last force evaluation (the load transfer reads it)


class WheelLoads:
    """The normal load of each contact as a factor λ_k = Q_k / Q_0 on the static load Q_0 the
    laws were built for (axle-load transfer, torsim/model/load_transfer.py), set between
    steps by the control sampler (``set``), read by the load-scaled laws below.

    How a law follows Q: Hertz's semi-axes grow as a, b ∝ Q^(1/3) at fixed a/b (Johnson,
    Contact Mechanics, 1985, § 4.2), Kalker's c11 depends on a/b only, so the creep stiffness
    G a b c11 ∝ Q^(2/3) and the saturation μ Q ∝ Q. Polach's ε = (π/4) G a b c11 s / (Q μ)
    then scales as λ^(−1/3) and F = (2 Q μ / π) g(ε) as
    F(s, w; Q) = λ F(λ^(−1/3) s, w; Q_0) — the law at the static load, evaluated at the
    creepage κ s, κ = λ^(−1/3), times λ. The same holds for Kalker's linear law
    (F ∝ a b ∝ λ^(2/3)) and FASTSIM (normalised by μ Q and the creep stiffness). The slip
    velocity w in μ(w) (falling friction) is not scaled. Assumption: the relaxation length and
    the creep rows' scale C of transient creep stay those of the static load (σ ∝ Q^(1/3)
    changes by < 7 % for ±20 % of load)."""

    def __init__(self, n_contacts: int):
        self.factor = [1.0] * n_contacts  # λ_k
        self.creep_factor = [1.0] * n_contacts  # κ_k = λ_k^(−1/3)

    def set(self, loads: Sequence[float], static: Sequence[float]) -> None:
        """Loads Q_k [N] over the static Q_0,k [N], per contact."""
        for k, (q, q0) in enumerate(zip(loads, static, strict=True)):
            lam = q / q0
            if not lam > 0.0:  # a wheel off the rail: outside what this model describes
                raise SimulationFailed(
                    f"the load of contact {k + 1} fell to {q / 1e3:.1f} kN: the traction lifts "
                    "the wheelset off the rail (axle-load transfer)"
                )
            self.factor[k], self.creep_factor[k] = lam, lam ** (-1.0 / 3.0)


class ScaledLaw:
    """A law at load factor λ (``WheelLoads``) for the scalar and array paths outside the
    user functions (the initial steady state, post-processing): F = λ F(κ s, w), κ = λ^(−1/3),
    through the law's creep form; λ = 1 is the law itself."""

    def __init__(self, law, factor: float):
        self.law, self.factor, self.kappa = law, factor, factor ** (-1.0 / 3.0)
        self.v_min = law.v_min

    def _creepage(self, w, v):
        return w / (v * v + self.v_min * self.v_min) ** 0.5

    def force(self, w: float, v: float, c1: float = 1.0) -> float:
        if self.factor == 1.0:
            return self.law.force(w, v, c1)
        return self.factor * self.law.fast_creep_force(self.kappa * self._creepage(w, v), w, c1)

    def force_array(self, w, v, c1=1.0):
        if self.factor == 1.0:
            return self.law.force_array(w, v, c1)
        s = self._creepage(w, v)
        return self.factor * self.law.creep_force_array(self.kappa * s, w, c1)


def _loaded(law, kind: str, k: int, loads: WheelLoads, v_min: float):
    """(force, slopes) closures of ``law`` under contact k's load factor (WheelLoads), in the
    signature of the steady (``kind`` "fast_force") or the transient ("fast_creep_force") law.
    Built on the law's creep form F(ξ, w, C1) and its slopes (∂F/∂ξ, ∂F/∂w)."""
    creep_force, creep_slopes = law.fast_creep_force, law.fast_creep_slopes
    lams, kaps, vmin2, sqrt = loads.factor, loads.creep_factor, v_min * v_min, math.sqrt
    if kind == "fast_creep_force":

        def force(xi, w, c1):
            return lams[k] * creep_force(kaps[k] * xi, w, c1)

        def slopes(xi, w, c1):
            lam, kap = lams[k], kaps[k]
            f_xi, f_w = creep_slopes(kap * xi, w, c1)
            return lam * kap * f_xi, lam * f_w

        return force, slopes

    def steady_force(w, v, c1):
        return lams[k] * creep_force(kaps[k] * w / sqrt(v * v + vmin2), w, c1)

    def steady_slopes(w, v, c1):  # (∂F/∂w, ∂F/∂V) of λ F(κ w / V_reg, w)
        lam, kap = lams[k], kaps[k]
        v_reg2 = v * v + vmin2
        v_reg = sqrt(v_reg2)
        s = w / v_reg
        f_xi, f_w = creep_slopes(kap * s, w, c1)
        return lam * (kap * f_xi / v_reg + f_w), -lam * kap * f_xi * s * v / v_reg2

    return steady_force, steady_slopes


def _step_cache(
    profiles: Sequence[AdhesionProfile],
    table: ContactTable,
    motor_torques,
    force,
    slopes,
    loads: WheelLoads | None = None,
):
    """The per-step cache (module docstring), its ``refresh(t, x)`` and ``invalidate()``:
    ``stamp`` [t of the cached step], the motor torques per wheelset, and per contact the law's
    ``force`` and ``slopes`` closures and C1 at (t, x + offset) on its wheelset's profile — with
    ``loads``, the laws scaled to each contact's load (:class:`WheelLoads`; closures built once
    per law and contact)."""
    static = all(p.is_static() for p in profiles)
    sides, offsets, n_contacts = table.side, table.offset, len(table.side)
    # the profile of each contact's wheelset (one for all unless the rail differs per wheelset)
    lookups = [profiles[j if len(profiles) > 1 else 0].lookup for j in table.wheelset]
    stamp = [math.nan]
    torques = [0.0] * len(motor_torques)
    forces, slope_fns, c1s = [None] * n_contacts, [None] * n_contacts, [0.0] * n_contacts
    scaled: dict = {}

    def closures(law, k: int):
        if loads is None:
            return getattr(law, force), getattr(law, slopes)
        key = (id(law), k)
        if key not in scaled:
            scaled[key] = _loaded(law, force, k, loads, law.v_min)
        return scaled[key]

    def laws(t: float, x: float) -> None:
        for k in range(n_contacts):
            law, c1 = lookups[k](sides[k], t, x + offsets[k])
            (forces[k], slope_fns[k]), c1s[k] = closures(law, k), c1

    laws(0.0, 0.0)

    def refresh(t: float, x: float) -> None:
        stamp[0] = t
        for j, torque in enumerate(motor_torques):
            torques[j] = torque(t)
        if not static:
            laws(t, x)

    def invalidate() -> None:
        stamp[0] = math.nan

    return (stamp, torques, forces, slope_fns, c1s), refresh, invalidate


def _resistance(resistance, speed: float) -> float:
    f_roll, c_air, f_grade = resistance
    return f_roll * math.tanh(speed / V_EPS) + c_air * speed * abs(speed) + f_grade


def _resistance_slope(resistance, speed: float) -> float:
    """∂F_res/∂V [N s/m]."""
    f_roll, c_air, _ = resistance
    arg = (speed if speed >= 0.0 else -speed) / V_EPS
    sech2 = 0.0 if arg > 30.0 else 1.0 / math.cosh(arg) ** 2
    return f_roll / V_EPS * sech2 + 2.0 * c_air * abs(speed)


def coupling_functions(
    radius: float,
    profile: AdhesionProfile | Sequence[AdhesionProfile],
    motor_torques: Sequence[Callable[[float], float]],
    resistance: tuple[float, float, float],
    layout: CouplingLayout,
    hold_speed: float | None = None,
    creep: CreepRelaxation | None = None,
    loads: WheelLoads | None = None,
):
    """The coupling's user functions for Exudyn and the cache's ``invalidate``.

    radius [m]: wheel radius; ``motor_torques[j](t)`` [Nm]: wheelset j's motor torque at time t
    (wheel side); resistance: (F_roll [N], c_air [N s²/m²], F_grade [N]) of the whole vehicle
    node (per axle × N); layout: :func:`coupling_layout`; hold_speed [m/s]: the prescribed
    vehicle speed of a load vehicle (then no vehicle coordinate); creep: the relaxation of
    transient creep (then one creep coordinate per contact, last), None for the steady law;
    loads: each contact's load (axle-load transfer), None for the static loads; profile: the
    track's adhesion profile, or one per wheelset (the rail as each finds it).
    """
    profiles = [profile] if isinstance(profile, AdhesionProfile) else list(profile)
    if creep is not None:
        return _transient_functions(
            radius, profiles, motor_torques, resistance, layout, hold_speed, creep, loads
        )
    r, r2 = radius, radius * radius
    hold = hold_speed is not None
    v0 = hold_speed or 0.0
    size, rotors, iv, table = layout
    wheels = table.wheel
    n_w, n_c = len(rotors), len(wheels)
    cache, refresh, invalidate = _step_cache(
        profiles, table, motor_torques, "fast_force", "fast_slopes", loads
    )
    stamp, torques, force_fns, slope_fns, c1s = cache
    last = [0.0] * n_c

    def forces(mbs, t, item, q, q_t):
        speed = v0 if hold else q_t[iv]
        if t != stamp[0]:
            refresh(t, v0 * t if hold else q[iv])
        out = [0.0] * size
        for j in range(n_w):
            out[rotors[j]] = torques[j]
        total = 0.0
        for k in range(n_c):
            i = wheels[k]
            f = force_fns[k](q_t[i] * r - speed, speed, c1s[k])
            out[i] = -f * r
            last[k] = f
            total += f
        if not hold:
            out[iv] = total - _resistance(resistance, speed)
        return out

    def jacobian(mbs, t, item, q, q_t, f_q, f_qt):
        speed = v0 if hold else q_t[iv]
        if t != stamp[0]:
            refresh(t, v0 * t if hold else q[iv])
        jac = [[0.0] * size for _ in range(size)]
        fr, dsum = f_qt * r, 0.0
        for k in range(n_c):
            i = wheels[k]
            f_w, f_v = slope_fns[k](q_t[i] * r - speed, speed, c1s[k])
            jac[i][i] = f_qt * r2 * f_w
            if not hold:
                d = f_v - f_w  # d/dV at fixed ω (w = ω r − V)
                jac[i][iv] = fr * d
                jac[iv][i] = -fr * f_w
                dsum += d
        if not hold:
            jac[iv][iv] = -f_qt * (dsum - _resistance_slope(resistance, speed))
        return jac

    return CouplingFunctions(forces, jacobian, invalidate, last)


def _transient_functions(
    radius, profiles, motor_torques, resistance, layout, hold_speed, creep, loads
):
    """:func:`coupling_functions` with transient creep; ξ_k = the velocity of creep[k]."""
    r = radius
    hold = hold_speed is not None
    v0 = hold_speed or 0.0
    sqrt = math.sqrt
    scale, vmin2 = creep.scale, creep.v_min * creep.v_min
    size, rotors, iv, table = layout
    wheels, creeps = table.wheel, table.creep
    n_w, n_c = len(rotors), len(wheels)
    cache, refresh, invalidate = _step_cache(
        profiles, table, motor_torques, "fast_creep_force", "fast_creep_slopes", loads
    )
    stamp, torques, force_fns, slope_fns, c1s = cache
    last = [0.0] * n_c

    def forces(mbs, t, item, q, q_t):
        speed = v0 if hold else q_t[iv]
        if t != stamp[0]:
            refresh(t, v0 * t if hold else q[iv])
        out = [0.0] * size
        for j in range(n_w):
            out[rotors[j]] = torques[j]
        v_reg = sqrt(speed * speed + vmin2)
        total = 0.0
        for k in range(n_c):
            i, c = wheels[k], creeps[k]
            xi = q_t[c]
            slide = v_reg * xi  # the patch's slip velocity V_reg ξ
            f = force_fns[k](xi, slide, c1s[k])
            out[i] = -f * r
            out[c] = scale * (q_t[i] * r - speed - slide)
            last[k] = f
            total += f
        if not hold:
            out[iv] = total - _resistance(resistance, speed)
        return out

    def jacobian(mbs, t, item, q, q_t, f_q, f_qt):
        speed = v0 if hold else q_t[iv]
        if t != stamp[0]:
            refresh(t, v0 * t if hold else q[iv])
        jac = [[0.0] * size for _ in range(size)]
        v_reg = sqrt(speed * speed + vmin2)
        dvreg = speed / v_reg  # ∂V_reg/∂V
        k_, kr, kv = f_qt, f_qt * r, f_qt * scale  # −∂f/∂q_t times f_qt, row by row below
        dsum = 0.0
        for k in range(n_c):
            i, c = wheels[k], creeps[k]
            xi = q_t[c]
            f_xi, f_w = slope_fns[k](xi, v_reg * xi, c1s[k])
            # F = F(ξ, V_reg ξ): total derivatives in ξ and in V (through V_reg)
            d_xi = f_xi + f_w * v_reg
            jac[i][c] = kr * d_xi
            jac[c][i] = -kv * r
            jac[c][c] = kv * v_reg
            if not hold:
                d_v = f_w * xi * dvreg
                jac[i][iv] = kr * d_v
                jac[iv][c] = -k_ * d_xi
                jac[c][iv] = kv * (1.0 + dvreg * xi)
                dsum += d_v
        if not hold:
            jac[iv][iv] = -k_ * (dsum - _resistance_slope(resistance, speed))
        return jac

    return CouplingFunctions(forces, jacobian, invalidate, last)
