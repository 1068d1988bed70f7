"""A contact law at another normal load: the load scaling of Hertz's patch.

At a fixed ratio a/b the patch's semi-axes grow as Q^(1/3), the creep stiffness G a b c11 as
Q^(2/3) and the saturation μ Q as Q (Johnson, *Contact Mechanics*, 1985, § 4.2). A law built
for the static load Q0 therefore gives the force at the load Q as

    F(s, w; Q) = λ F(κ s, w; Q0),   λ = Q / Q0,   κ = λ^(−1/3),

through the law's creep form (s the creepage, w the slip velocity): axle-load transfer, a
wheelset at another static load (coupling.py ``WheelLoads``, ``ScaledLaw``; laws.py
``contact_forces``). The two factors are written here once; the compiled coupling
(native/_coupling.cpp) computes κ with the same libm ``pow`` for speed.
"""

from __future__ import annotations

THIRD = -1.0 / 3.0  # the exponent of κ = λ^(−1/3)


def load_factor(load, static_load):
    """λ = Q / Q0 [-] of the load ``load`` [N] over the law's static load ``static_load`` [N]
    (floats or numpy arrays)."""
    return load / static_load


def creepage_factor(factor):
    """κ = λ^(−1/3) [-]: the factor on the creepage of a law at load factor ``factor`` = λ."""
    return factor**THIRD


def load_scaling(load, static_load):
    """(λ, κ) = (Q / Q0, (Q / Q0)^(−1/3)) [-] of the load ``load`` [N] over ``static_load``
    [N] (see the module docstring)."""
    factor = load_factor(load, static_load)
    return factor, creepage_factor(factor)
