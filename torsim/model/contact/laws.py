"""Contact laws as plug-ins: what a law must provide, and the registry that builds one by name.

A contact law turns a wheel's slip into its tangential force. The coupling (Exudyn's user
functions, run/coupling.py), its analytic Jacobian, the stability map (torsim/analysis/stability.py)
and the post-processing (simulation.py, analysis.py) all use one law object per wheel and rail
condition through :class:`ContactLaw`; the built-ins are

* ``polach`` — Polach's closed form with falling friction (:class:`~.patch.PolachLaw`,
  the article's law and the default);
* ``fastsim`` — Kalker's FASTSIM, tabulated once per patch, constant friction μ0·C1
  (:class:`~torsim.model.contact.creep_laws.FastsimLaw`);
* ``kalker`` — Kalker's linear law F = C s, no saturation
  (:class:`~torsim.model.contact.creep_laws.KalkerLinearLaw`).

Pick one by ``contact.law`` (``--set contact.law=fastsim``), or plug in your own:

* by name, for vehicle files, ``--set`` and campaigns::

      register_contact_law("mine", lambda patch, condition, contact: MyLaw(patch, ...))

* as a plug-in that every process finds (campaign workers, Dask workers): an entry point of
  the group ``torsim.contact_laws`` in an installed package, loaded when its name is first
  looked up (:mod:`torsim.plugins`);

* or, through the API only, a factory of the same signature passed straight to a run:
  ``Simulation(vehicle, scenario, contact_law=factory)`` (and ``stability_map(...,
  contact_law=factory)``), as pvlib's ModelChain takes a name or a callable.

A factory is called as ``factory(patch, condition, contact)`` — the
:class:`~torsim.model.contact.patch.ContactPatch` (Hertz ellipse, Kalker's coefficients, the load
Q [N]), the :class:`~torsim.model.contact.patch.AdhesionCondition` of the rail (Polach's five
parameters) and the vehicle's ``contact`` block (``v_min``, the FASTSIM settings) — once per
rail condition of a run. :class:`~torsim.model.contact.creep_laws.CreepageLaw` is a base class that
derives everything from a scalar F(s, w, C1) and μ(w, C1): the shortest way to a law of one's
own (docs/contact.md).

This module imports nothing heavy (the vehicle's validation asks it for the known names); the
built-ins are registered explicitly at its end, each factory importing its module when called,
so no module of a law imports this one: no import cycle.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from torsim.errors import TorsimInputError

if TYPE_CHECKING:  # for the annotations only
    from torsim.config.parameters import Contact
    from torsim.model.contact.patch import AdhesionCondition, ContactPatch

Force = Callable[[float, float, float], float]
Slopes = Callable[[float, float, float], tuple[float, float]]


@runtime_checkable
class ContactLaw(Protocol):
    """What torsim needs from a contact law (one wheel, one rail condition). Units: slip
    velocity w = ω r − V [m/s], vehicle speed V [m/s], creepage s [-], force F [N] (positive in
    traction), C1 [-] the scenario's factor on μ (wet sections, adhesion steps).

    The per-step closures run ~10^5–10^6 times per run inside Exudyn's user functions: they
    must use ``math`` only (no numpy, no attribute look-ups inside), take positional arguments
    and return floats.
    """

    patch: ContactPatch  # ``patch.load`` Q [N] makes μ = F/Q; ``patch.kalker_stiffness`` scales
    v_min: float  # [m/s] the creepage's regularisation: s = w / √(V² + v_min²)

    fast_force: Force  # (w, V, C1) -> F [N]
    fast_slopes: Slopes  # (w, V, C1) -> (∂F/∂w, ∂F/∂V) [N s/m], for the analytic Jacobian

    def force(self, slip_velocity: float, speed: float, c1: float = 1.0) -> float:
        """F [N] (scalar): initial state, steady points, the stability map."""

    def force_array(self, slip_velocity: Any, speed: Any, c1: Any = 1.0) -> Any:
        """F [N] over numpy arrays (broadcasting): curves, adhesion maxima, analysis."""

    def creep_force_array(self, creepage: Any, slip_velocity: Any, c1: Any = 1.0) -> Any:
        """F [N] from creepage s [-] and slip velocity w [m/s], vectorised: the output's force
        columns (the steady law at s = w / V_reg, transient creep at the creepage state)."""

    def mu_array(self, slip_velocity: Any, c1: Any = 1.0, creepage: Any = 0.0) -> Any:
        """μ [-] the rail offers at slip velocity w (the output's ``mu_available``)."""


@runtime_checkable
class TransientContactLaw(ContactLaw, Protocol):
    """A law that also gives its force from a creepage *state* ξ (transient creep,
    ``contact.transient``, docs/contact.md): F(ξ, w_patch, C1) with the patch's slip velocity
    w_patch = V_reg ξ, and (∂F/∂ξ [N], ∂F/∂w_patch at fixed ξ [N s/m]); the steady law is
    F(w / V_reg, w, C1)."""

    fast_creep_force: Force  # (ξ, w, C1) -> F [N]
    fast_creep_slopes: Slopes  # (ξ, w, C1) -> (∂F/∂ξ [N], ∂F/∂w [N s/m])


ContactLawFactory = Callable[["ContactPatch", "AdhesionCondition", "Contact"], ContactLaw]

_REGISTRY: dict[str, ContactLawFactory] = {}


def register_contact_law(name: str, factory: ContactLawFactory) -> None:
    """Make ``contact.law = name`` build a contact law by ``factory``.

    Parameters
    ----------
    name : str
        The name a vehicle file, ``--set contact.law=...`` or a campaign uses.
    factory : callable
        ``factory(patch, condition, contact) -> law``, called once per rail condition of a
        run: the :class:`~torsim.model.contact.patch.ContactPatch` (load Q [N], Kalker's
        coefficients), the :class:`~torsim.model.contact.patch.AdhesionCondition` (Polach's
        parameters) and the vehicle's ``contact`` block. The law satisfies
        :class:`ContactLaw` (forces in N, slip velocities in m/s).

    Notes
    -----
    A law registered by this call exists in this process only: a campaign on more than one
    worker or on Dask refuses it. Provide it from an installed package as an entry point of
    the group ``torsim.contact_laws`` to have every process find it (:mod:`torsim.plugins`).
    """
    if not isinstance(name, str) or not name:
        raise ValueError("a contact law's name must be a non-empty string")
    _REGISTRY[name] = factory


def _lookup(name: str) -> ContactLawFactory | None:
    """The factory registered as ``name``, else the one an installed package's entry point
    declares (loaded now, once), else None."""
    if name not in _REGISTRY:
        from torsim import plugins

        factory = plugins.load(plugins.CONTACT_LAWS, name)
        if factory is not None:
            _REGISTRY[name] = factory
    return _REGISTRY.get(name)


def registered_in_script(name: str) -> bool:
    """Whether ``name`` is a law registered by a call in this process — neither built in nor
    from an entry point — which other processes do not know."""
    from torsim import plugins

    factory = _REGISTRY.get(name)
    return (
        factory is not None
        and name not in _BUILTIN
        and not plugins.is_plugin(plugins.CONTACT_LAWS, name, factory)
    )


def contact_law_names() -> list[str]:
    """The known contact laws' names: registered, and declared by installed plug-ins."""
    from torsim import plugins

    return sorted(set(_REGISTRY) | set(plugins.names(plugins.CONTACT_LAWS)))


def check_law_name(name: str) -> str:
    """``name`` if it is a known law, else a ValueError naming the known ones (the
    vehicle's validation reports it under ``contact.law``)."""
    if _lookup(name) is None:
        raise ValueError(f"unknown contact law '{name}'; expected one of {contact_law_names()}")
    return name


def law_label(law: str | ContactLawFactory) -> str:
    """A name for messages: the registered name or the callable's qualified name."""
    if isinstance(law, str):
        return law
    return getattr(law, "__qualname__", None) or type(law).__name__


def make_contact_law(
    law: str | ContactLawFactory,
    patch: ContactPatch,
    condition: AdhesionCondition,
    contact: Contact,
) -> ContactLaw:
    """The law ``law`` — a registered name or a factory — for one patch and rail condition.

    Raises TorsimInputError (key ``contact.law``) for an unknown name or a factory whose result
    lacks a part of :class:`ContactLaw`.
    """
    if isinstance(law, str):
        found = _lookup(law)
        if found is None:
            raise TorsimInputError(
                f"unknown contact law '{law}'; expected one of {contact_law_names()} "
                "or, through the API, a factory (patch, condition, contact) -> law",
                key="contact.law",
            )
        factory = found
    elif callable(law):
        factory = law
    else:
        raise TorsimInputError(
            f"expected a contact law's name or a factory, got {type(law).__name__}",
            key="contact.law",
        )
    built = factory(patch, condition, contact)
    missing = missing_parts(built)
    if missing:
        raise TorsimInputError(
            f"the contact law '{law_label(law)}' lacks {', '.join(missing)} "
            "(see torsim.model.contact.laws.ContactLaw)",
            key="contact.law",
        )
    return built


STEADY_PARTS = (
    "patch",
    "v_min",
    "fast_force",
    "fast_slopes",
    "force",
    "force_array",
    "creep_force_array",
    "mu_array",
)
TRANSIENT_PARTS = ("fast_creep_force", "fast_creep_slopes")


def missing_parts(law: Any, parts: tuple[str, ...] = STEADY_PARTS) -> list[str]:
    """The parts of :class:`ContactLaw` (or ``parts``) that ``law`` does not have."""
    return [n for n in parts if not hasattr(law, n)]


def require_transient(law: ContactLaw, label: str) -> TransientContactLaw:
    """``law`` if it gives its force from a creepage state, else a clear refusal."""
    missing = missing_parts(law, TRANSIENT_PARTS)
    if missing:
        raise TorsimInputError(
            f"transient creep needs a law with fast_creep_force and fast_creep_slopes (its force "
            f"from a creepage state); the contact law '{label}' lacks {', '.join(missing)}",
            key="contact.transient",
        )
    return law  # type: ignore[return-value]  # it has the parts: checked above


# ----------------------------------------------------------------------------- built-ins


def _polach(patch: ContactPatch, condition: AdhesionCondition, contact: Contact) -> ContactLaw:
    from torsim.model.contact.patch import PolachLaw

    return PolachLaw(patch, condition, contact.v_min)


def _fastsim(patch: ContactPatch, condition: AdhesionCondition, contact: Contact) -> ContactLaw:
    from torsim.model.contact.creep_laws import FastsimLaw

    return FastsimLaw(
        patch, condition, contact.v_min, contact.fastsim_grid, contact.fastsim_pressure
    )


def _kalker(patch: ContactPatch, condition: AdhesionCondition, contact: Contact) -> ContactLaw:
    from torsim.model.contact.creep_laws import KalkerLinearLaw

    return KalkerLinearLaw(patch, condition, contact.v_min)


register_contact_law("polach", _polach)
register_contact_law("fastsim", _fastsim)
register_contact_law("kalker", _kalker)
_BUILTIN = frozenset(_REGISTRY)  # the names above; any other is a script's or a plug-in's


# ----------------------------------------------------------------------------- the kernel
# The contact law per contact at its own normal load, in array form: what a linearisation of
# the whole vehicle (analysis/stability.py) needs per contact, and the formulas the coupling's
# per-step closures (coupling._loaded) evaluate one contact at a time.


def _load_factors(load_factor: Any, size: int) -> list[float]:
    import numpy as np

    return np.broadcast_to(np.asarray(load_factor, dtype=float), (size,)).tolist()


def contact_forces(
    law: ContactLaw, slip_velocity: Any, speed: float, c1: Any = 1.0, load_factor: Any = 1.0
) -> tuple[Any, Any, Any]:
    """The steady law per contact at its load: F, ∂F/∂w, ∂F/∂V, each an array over contacts.

    Parameters
    ----------
    law : ContactLaw
        The law built for the static load Q0 (``law.patch.load``).
    slip_velocity : array_like
        w = ω r − V of each contact [m/s].
    speed : float
        Vehicle speed V [m/s].
    c1 : array_like, default 1.0
        The rail's factor on μ per contact [-].
    load_factor : array_like, default 1.0
        λ = Q / Q0 per contact [-] (axle-load transfer, a wheelset at another static load).

    Returns
    -------
    tuple of numpy.ndarray
        F [N], ∂F/∂w [N s/m], ∂F/∂V at fixed w [N s/m].

    Notes
    -----
    λ = 1: the law's own ``fast_force``/``fast_slopes`` (bit for bit what a single wheelset
    gets). λ ≠ 1: Hertz's patch grows as Q^(1/3) at a fixed a/b, the creep stiffness as
    Q^(2/3), the saturation μ Q as Q (Johnson, Contact Mechanics, 1985, § 4.2; coupling.py's
    ``WheelLoads``), so F(s, w; Q) = λ F(κ s, w; Q0), κ = λ^(−1/3), s = w / V_reg,
    V_reg = √(V² + v_min²), through the law's creep form (``fast_creep_force``/``_slopes``)::

        ∂F/∂w = λ (κ F_ξ / V_reg + F_w),   ∂F/∂V = −λ κ F_ξ s V / V_reg².
    """
    import numpy as np

    w = np.atleast_1d(np.asarray(slip_velocity, dtype=float))
    size = w.size
    c1s, lams = _load_factors(c1, size), _load_factors(load_factor, size)
    out = np.empty((3, size))
    for k, (wk, ck, lam) in enumerate(zip(w.tolist(), c1s, lams, strict=True)):
        if lam == 1.0:
            out[0, k] = law.fast_force(wk, speed, ck)
            out[1, k], out[2, k] = law.fast_slopes(wk, speed, ck)
            continue
        creep = require_transient(law, type(law).__name__)
        kap = lam ** (-1.0 / 3.0)
        v_reg2 = speed * speed + law.v_min * law.v_min
        v_reg = math.sqrt(v_reg2)
        s = wk / v_reg
        f_xi, f_w = creep.fast_creep_slopes(kap * s, wk, ck)
        out[0, k] = lam * creep.fast_creep_force(kap * s, wk, ck)
        out[1, k] = lam * (kap * f_xi / v_reg + f_w)
        out[2, k] = -lam * kap * f_xi * s * speed / v_reg2
    return out[0], out[1], out[2]


def contact_creep_forces(
    law: ContactLaw, creepage: Any, slip_velocity: Any, c1: Any = 1.0, load_factor: Any = 1.0
) -> tuple[Any, Any, Any]:
    """The law per contact from its creepage state (transient creep) at its load: F, ∂F/∂ξ,
    ∂F/∂w (w the patch's slip velocity V_reg ξ, at fixed ξ), arrays over contacts [N, N,
    N s/m]. λ = 1: the law's ``fast_creep_*``; else F = λ F(κ ξ, w; Q0) as in
    :func:`contact_forces`, so ∂F/∂ξ = λ κ F_ξ(κ ξ, w), ∂F/∂w = λ F_w(κ ξ, w)."""
    import numpy as np

    creep = require_transient(law, type(law).__name__)
    xi = np.atleast_1d(np.asarray(creepage, dtype=float))
    size = xi.size
    w = np.broadcast_to(np.asarray(slip_velocity, dtype=float), (size,)).tolist()
    c1s, lams = _load_factors(c1, size), _load_factors(load_factor, size)
    out = np.empty((3, size))
    for k, (xk, wk, ck, lam) in enumerate(zip(xi.tolist(), w, c1s, lams, strict=True)):
        if lam == 1.0:
            out[0, k] = creep.fast_creep_force(xk, wk, ck)
            out[1, k], out[2, k] = creep.fast_creep_slopes(xk, wk, ck)
            continue
        kap = lam ** (-1.0 / 3.0)
        f_xi, f_w = creep.fast_creep_slopes(kap * xk, wk, ck)
        out[0, k] = lam * creep.fast_creep_force(kap * xk, wk, ck)
        out[1, k], out[2, k] = lam * kap * f_xi, lam * f_w
    return out[0], out[1], out[2]
