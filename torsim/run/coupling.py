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
    wheel of k:   −F_k r                        (the contact law, model/contact/; w_k = ω_k r − V)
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
track sections), so Newton needs no numerical differentiation. Each contact's derivatives come
from the one contact kernel (torsim/model/contact/kernel.py: the law's creep slopes composed once,
for both the steady and the transient contact); one loop places them. Its entries per contact
k, with F_w = ∂F/∂w, F_V = ∂F/∂V (steady law) and i = wheel[k], v = the vehicle coordinate:

    J[i][i] = r² F_w,   J[i][v] = r (F_V − F_w),   J[v][i] = −r F_w,
    J[v][v] = −Σ_k (F_V − F_w) + N ∂F_res/∂V                     (each times Exudyn's f_qt)

and with transient creep (c = creep[k], V_reg = √(V² + v_min²)) the wheel rows couple to the
creep velocity instead, with the kernel's dF/dξ and ∂F/∂V at fixed ξ (``coupling_functions``).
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
from torsim.model.contact.kernel import DIRECTLY_DRIVEN, INDIRECTLY_DRIVEN, contact_kernel
from torsim.model.contact.scaling import creepage_factor, load_factor
from torsim.model.resistance import V_EPS
from torsim.run.patch_contacts import PatchContacts


class CreepRelaxation(NamedTuple):
    """Transient creep of every wheel: σ ξ' + V_reg ξ = w, V_reg = √(V² + v_min²)."""

    length: float  # relaxation length σ [m]
    scale: float  # C [N]: the creep rows are multiplied by it (see module docstring)
    v_min: float  # [m/s], the same regularisation speed as the steady law's


class UniformRail(NamedTuple):
    """A rail of one law at one C1 everywhere and always — an ``AdhesionProfile`` for the
    coupling's functions at an operating point (the stability map's linearisation)."""

    law: object
    c1: float = 1.0

    def lookup(self, side: int, t: float, x: float):
        return self.law, self.c1

    def is_static(self) -> bool:
        return True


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
            lam = load_factor(q, q0)
            if not lam > 0.0:  # a wheel off the rail: outside what this model describes
                raise SimulationFailed(
                    f"the load of contact {k + 1} fell to {q / 1e3:.1f} kN: the traction lifts "
                    "the wheelset off the rail (axle-load transfer)"
                )
            self.factor[k], self.creep_factor[k] = lam, creepage_factor(lam)


class ScaledLaw:
    """A law at load factor λ (``WheelLoads``) for the scalar and array paths outside the
    user functions (the initial steady state, post-processing): F = λ F(κ s, w), κ = λ^(−1/3),
    through the law's creep form; λ = 1 is the law itself."""

    def __init__(self, law, factor: float):
        self.law, self.factor, self.kappa = law, factor, creepage_factor(factor)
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


def _step_cache(
    profiles: Sequence[AdhesionProfile | UniformRail],
    table: ContactTable,
    motor_torques,
    transient: bool,
    loads: WheelLoads | None = None,
    patch: PatchContacts | None = None,
):
    """The per-step cache (module docstring), its ``refresh(t, x)`` and ``invalidate()``:
    ``stamp`` [t of the cached step], the motor torques per wheelset, and per contact the
    kernel's ``force`` and ``rates`` closures of its law (torsim/model/contact/kernel.py,
    ``contact_kernel``) and C1 at (t, x + offset) on its wheelset's profile — with ``loads``,
    the law scaled to each contact's load (:class:`WheelLoads`; closures built once per law and
    contact); with ``patch``, each contact's transient patch (run/patch_contacts.py: the
    closures of its trial step, told the step's end t at each refresh)."""
    static = all(p.is_static() for p in profiles)
    sides, offsets, n_contacts = table.side, table.offset, len(table.side)
    # the profile of each contact's wheelset (one for all unless the rail differs per wheelset)
    lookups = [profiles[j if len(profiles) > 1 else 0].lookup for j in table.wheelset]
    stamp = [math.nan]
    torques = [0.0] * len(motor_torques)
    forces, slope_fns, c1s = [None] * n_contacts, [None] * n_contacts, [0.0] * n_contacts
    scaled: dict = {}

    factors = None if loads is None else (loads.factor, loads.creep_factor)

    def closures(law, k: int):
        key = (id(law), -1 if loads is None else k)
        if patch is not None:
            key = (id(law), k)
            if key not in scaled:
                scaled[key] = patch.kernel(law, k)
        elif key not in scaled:
            scaled[key] = contact_kernel(law, transient, factors, k)
        return scaled[key]

    def laws(t: float, x: float) -> None:
        for k in range(n_contacts):
            law, c1 = lookups[k](sides[k], t, x + offsets[k])
            (forces[k], slope_fns[k]), c1s[k] = closures(law, k), c1

    laws(0.0, 0.0)

    def refresh(t: float, x: float) -> None:
        stamp[0] = t
        if patch is not None:
            patch.begin(t)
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
    profile: AdhesionProfile | Sequence[AdhesionProfile | UniformRail],
    motor_torques: Sequence[Callable[[float], float]],
    resistance: tuple[float, float, float],
    layout: CouplingLayout,
    hold_speed: float | None = None,
    creep: CreepRelaxation | None = None,
    loads: WheelLoads | None = None,
    patch: PatchContacts | None = None,
):
    """The coupling's user functions for Exudyn and the cache's ``invalidate``.

    radius [m]: wheel radius; ``motor_torques[j](t)`` [Nm]: wheelset j's motor torque at time t
    (wheel side); resistance: (F_roll [N], c_air [N s²/m²], F_grade [N]) of the whole vehicle
    node (per axle × N); layout: :func:`coupling_layout`; hold_speed [m/s]: the prescribed
    vehicle speed of a load vehicle (then no vehicle coordinate); creep: the relaxation of
    transient creep (then one creep coordinate per contact, last), None for the steady law;
    loads: each contact's load (axle-load transfer), None for the static loads; profile: the
    track's adhesion profile, or one per wheelset; patch: the transient patch (the steady path).

    One set of functions for both contact forms: contact k's force and rates (F_x, F_V) come
    from the kernel (torsim/model/contact/kernel.py) at its own variable x_k — the slip velocity
    w = ω r − V (steady) or the creepage state ξ (transient) — and enter the Jacobian as

        wheel row i:    −r F  →  J[i][u] = r ∂x/∂q_t[u] F_x,   J[i][v] = r F_V
        vehicle row v:  +F    →  J[v][u] = −∂x/∂q_t[u] F_x,    J[v][v] = −Σ F_V + ∂F_res/∂V

    (each times f_qt; u = the coordinate x depends on: the wheel, ∂x/∂q_t = r; the creep
    coordinate, ∂x/∂q_t = 1), with transient creep the relaxation's rows C (w − V_reg ξ) too."""
    profiles = [profile] if isinstance(profile, AdhesionProfile) else list(profile)
    hold, v0 = hold_speed is not None, hold_speed or 0.0
    size, rotors, iv, table = layout
    n_w = len(rotors)
    cache, refresh, invalidate = _step_cache(
        profiles, table, motor_torques, creep is not None, loads, patch
    )
    stamp, torques, force_fns, _, c1s = cache
    last = [0.0] * len(table.wheel)
    contacts = _contacts_function(table, radius, creep, force_fns, c1s, last)
    jacobian = _jacobian_function(layout, radius, hold_speed, creep, resistance, cache, refresh)

    def forces(mbs, t, item, q, q_t):
        speed = v0 if hold else q_t[iv]
        if t != stamp[0]:
            refresh(t, v0 * t if hold else q[iv])
        out = [0.0] * size
        for j in range(n_w):
            out[rotors[j]] = torques[j]
        total = contacts(q_t, speed, out)
        if not hold:
            out[iv] = total - _resistance(resistance, speed)
        return out

    return CouplingFunctions(forces, jacobian, invalidate, last)


def _contacts_function(table: ContactTable, r: float, creep, force_fns, c1s, last) -> Callable:
    """The contacts' part of the generalised forces, ``contacts(q_t, speed, out) -> ΣF``: each
    wheel's −F r (and with transient creep each creep row's C (w − V_reg ξ)) written into
    ``out``, each F into ``last``; the force closures and C1 of the step cache. Its own
    function so that each of the two loops reads alone; the closures are the same."""
    wheels, creeps, n_c = table.wheel, table.creep, len(table.wheel)
    if creep is None:

        def steady_contacts(q_t, speed, out) -> float:
            total = 0.0
            for k in range(n_c):
                i = wheels[k]
                f = force_fns[k](q_t[i] * r - speed, speed, c1s[k])
                out[i] = -f * r
                last[k] = f
                total += f
            return total

        return steady_contacts
    sqrt, scale, vmin2 = math.sqrt, creep.scale, creep.v_min * creep.v_min

    def transient_contacts(q_t, speed, out) -> float:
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
        return total

    return transient_contacts


def _jacobian_function(
    layout: CouplingLayout, r: float, hold_speed, creep, resistance, cache, refresh
) -> Callable:
    """The coupling's ``jacobianUserFunction`` (``coupling_functions``' docstring: the entries
    per contact), on the step cache's rate closures and C1."""
    size, _, iv, table = layout
    wheels, creeps = table.wheel, table.creep
    transient = creep is not None
    own = creeps if transient else wheels  # the coordinate whose velocity x_k depends on
    r2, n_c = r * r, len(wheels)
    hold, v0 = hold_speed is not None, hold_speed or 0.0
    scale, vmin2 = (creep.scale, creep.v_min * creep.v_min) if creep is not None else (0.0, 0.0)
    stamp, _, _, rate_fns, c1s = cache

    def jacobian(mbs, t, item, q, q_t, f_q, f_qt):
        speed = v0 if hold else q_t[iv]
        if t != stamp[0]:
            refresh(t, v0 * t if hold else q[iv])
        jac = [[0.0] * size for _ in range(size)]
        fr = f_qt * r
        # the wheel row's and the vehicle row's factors on F_x: r ∂x/∂q_t and ∂x/∂q_t
        k_wheel, k_vehicle = (fr, f_qt) if transient else (f_qt * r2, fr)
        dsum = 0.0
        for k in range(n_c):
            i, u = wheels[k], own[k]
            x = q_t[u] if transient else q_t[u] * r - speed
            f_x, f_v = rate_fns[k](x, speed, c1s[k])
            jac[i][u] = k_wheel * f_x
            if not hold:
                d = f_v if transient else f_v - f_x  # d/dV at fixed q_t[u] (w = ω r − V)
                jac[i][iv] = fr * d
                jac[iv][u] = -k_vehicle * f_x
                dsum += d
        if transient:
            _relaxation_rows(jac, q_t, speed, f_qt * scale, r, vmin2, wheels, creeps, iv)
        if not hold:
            jac[iv][iv] = -f_qt * (dsum - _resistance_slope(resistance, speed))
        return jac

    return jacobian


def _relaxation_rows(jac, q_t, speed, kv, r, vmin2, wheels, creeps, iv) -> None:
    """The creep rows −∂/∂q_t of C (ω r − V − V_reg ξ) times f_qt (``kv`` = f_qt C): the
    relaxation σ ξ' + V_reg ξ = w, not the law (module docstring)."""
    v_reg = math.sqrt(speed * speed + vmin2)
    dvreg = speed / v_reg  # ∂V_reg/∂V
    for i, c in zip(wheels, creeps, strict=True):
        jac[c][i] = -kv * r
        jac[c][c] = kv * v_reg
        if iv >= 0:
            jac[c][iv] = kv * (1.0 + dvreg * q_t[c])
