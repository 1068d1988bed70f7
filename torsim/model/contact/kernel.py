"""The one contact kernel: a contact's force and every derivative of it that the coupling's
Jacobian and the stability map's state matrix need, composed once from the contact law's own
creep pair.

What a law writes (model/contact/laws.py, ``TransientContactLaw``): its force from a creepage
F(ξ, w, C1) — ξ [-] the creepage, w [m/s] the slip velocity that sets μ (Polach's falling
friction C3), C1 [-] the rail's factor — and that force's two partial derivatives
(∂F/∂ξ [N], ∂F/∂w at fixed ξ [N s/m]). Nothing else of a law is differentiated by hand.

What a contact of the coupling sees (torsim/run/coupling.py, docs/contact.md) is one of two
compositions of that law, each at the contact's load (axle-load transfer, ``WheelLoads``:
λ = Q / Q0, κ = λ^(−1/3); Hertz: F(s, w; Q) = λ F(κ s, w; Q0), Johnson 1985, § 4.2)::

    steady      F = λ F_law(κ w / V_reg, w, C1)       w = ω r − V, V_reg = √(V² + v_min²)
    transient   F = λ F_law(κ ξ, V_reg ξ, C1)         ξ the contact's creepage state

The chain rule of each composition is written once, here (:func:`steady_rates`,
:func:`creep_rates`), and gives the contact's *rates* (F_x, F_V): x its own variable (w, or
ξ), V the vehicle speed. The coupling places the rates of every contact into its Jacobian in
one loop for both compositions; the stability map's state matrix is that Jacobian divided by
the masses (analysis/stability.py); a built-in law's ``fast_slopes`` is :func:`steady_rates`
at λ = κ = 1 (:func:`steady_slopes_of`).

Why this and not the C++ kernel as the one source (docs/contact.md, "One kernel per contact
law"): a contact law of one's own is Python and must run everywhere, and the built-in
laws must run without a compiler (the Python coupling is the fallback), so the Python kernel
has to exist in any case; making it the source and the compiled coupling
(native/_coupling.cpp) its transcription — the same operations in the same order, held bit for
bit by tests/test_native.py and, with this module, against central differences of the force by
tests/test_kernel.py — keeps one definition and one place to change. Derivatives by automatic
or complex-step differentiation would drop the hand-written creep slopes too, but change every
Jacobian's rounding (the compiled and the Python coupling would no longer agree bit for bit)
and cost the Python coupling a multiple of a Jacobian's time; generating both languages from
one set of equations needs a build-time code generator for three laws. Neither pays today.

Math only, no numpy: these run inside Exudyn's user functions.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

Slopes = Callable[[float, float, float], tuple[float, float]]

DIRECTLY_DRIVEN, INDIRECTLY_DRIVEN = 0, 1  # a contact's side: its wheel on the drive train
SIDES = (DIRECTLY_DRIVEN, INDIRECTLY_DRIVEN)  # contact k = 2 × wheelset + side, everywhere


def side_wheels(train: Any) -> tuple[str, str]:
    """The drive train's wheel inertias indexed by side (the TOML's ``right_wheel`` — the
    directly driven one — and ``left_wheel``)."""
    return train.right_wheel, train.left_wheel


def steady_rates(
    creep_slopes: Slopes, w: float, v: float, c1: float, lam: float, kap: float, vmin2: float
) -> tuple[float, float]:
    """(∂F/∂w, ∂F/∂V at fixed w) [N s/m] of the steady contact F = λ F(κ w / V_reg, w, C1),
    from the law's creep slopes: s = w / V_reg, ∂s/∂w = 1 / V_reg, ∂s/∂V = −s V / V_reg²::

        ∂F/∂w = λ (κ F_ξ / V_reg + F_w),   ∂F/∂V = −λ κ F_ξ s V / V_reg².

    λ = κ = 1 is the law at its own load (multiplying by 1.0 is exact: the same bits)."""
    v_reg2 = v * v + vmin2
    v_reg = math.sqrt(v_reg2)
    s = w / v_reg
    f_xi, f_w = creep_slopes(kap * s, w, c1)
    return lam * (kap * f_xi / v_reg + f_w), -lam * kap * f_xi * s * v / v_reg2


def creep_rates(
    creep_slopes: Slopes, xi: float, v: float, c1: float, lam: float, kap: float, vmin2: float
) -> tuple[float, float]:
    """(dF/dξ [N], ∂F/∂V at fixed ξ [N s/m]) of the transient contact
    F = λ F(κ ξ, V_reg ξ, C1) — the patch's slip velocity V_reg ξ sets μ (C3)::

        dF/dξ = λ κ F_ξ + λ F_w V_reg,   ∂F/∂V = λ F_w ξ V / V_reg."""
    v_reg = math.sqrt(v * v + vmin2)
    g_xi, g_w = creep_slopes(kap * xi, v_reg * xi, c1)
    f_xi, f_w = lam * kap * g_xi, lam * g_w
    return f_xi + f_w * v_reg, f_w * xi * (v / v_reg)


def steady_slopes_of(creep_slopes: Slopes, v_min: float) -> Slopes:
    """A law's ``fast_slopes(w, V, C1)`` — (∂F/∂w, ∂F/∂V) at its own load — from its creep
    slopes (:func:`steady_rates` at λ = κ = 1)."""
    vmin2 = v_min * v_min

    def fast_slopes(w: float, v: float, c1: float = 1.0) -> tuple[float, float]:
        return steady_rates(creep_slopes, w, v, c1, 1.0, 1.0, vmin2)

    return fast_slopes


def contact_kernel(law: Any, transient: bool, loads: tuple[list, list] | None, k: int):
    """(force, rates) of contact ``k`` for the coupling's user functions, math only.

    Steady: ``force(w, V, C1)`` [N], ``rates(w, V, C1)`` = (∂F/∂w, ∂F/∂V); transient:
    ``force(ξ, V_reg ξ, C1)`` [N], ``rates(ξ, V, C1)`` = (dF/dξ, ∂F/∂V at fixed ξ).
    ``loads``: (λ, κ), the lists of every contact's load factors (``WheelLoads``, read at each
    call: they change between steps), or None for the law at its static load — then, steady,
    the law's own ``fast_force``/``fast_slopes`` (also a law of one's own without a creep
    form). The creep form is checked by the caller (``laws.require_transient``)."""
    if loads is None and not transient:
        return law.fast_force, law.fast_slopes
    creep_force, creep_slopes = law.fast_creep_force, law.fast_creep_slopes
    vmin2, sqrt = law.v_min * law.v_min, math.sqrt
    if loads is None:  # transient at the static load

        def rates(xi, v, c1):
            return creep_rates(creep_slopes, xi, v, c1, 1.0, 1.0, vmin2)

        return creep_force, rates
    lams, kaps = loads
    if transient:

        def force(xi, w, c1):
            return lams[k] * creep_force(kaps[k] * xi, w, c1)

        def loaded_rates(xi, v, c1):
            return creep_rates(creep_slopes, xi, v, c1, lams[k], kaps[k], vmin2)

        return force, loaded_rates

    def steady_force(w, v, c1):
        return lams[k] * creep_force(kaps[k] * w / sqrt(v * v + vmin2), w, c1)

    def steady_loaded_rates(w, v, c1):
        return steady_rates(creep_slopes, w, v, c1, lams[k], kaps[k], vmin2)

    return steady_force, steady_loaded_rates
