"""The compiled coupling of one run: the arguments of ``_coupling.configure`` from the run's
contact table, laws, track and motors.

What is compiled (``_coupling.cpp``): the forces of the coupling object and their analytic
Jacobian (torsim/run/coupling.py — the contact laws and their slopes, the load-scaled laws of
axle-load transfer, the resistance, the PT2 motor torques, the per-step cache with the track's
sections and C1 steps), the preStep gate, and at each controller sample (sampler.py) the
sensors of every wheelset, the PT2s' new coefficients and the contacts' load factors. What
stays Python: the controllers (user-pluggable by design), the axle-load balance (numpy's sum
and matrix product, axle_loads.py), the records and the Result.

The configuration is the coupling's flat contact table (torsim/run/coupling.py, ``CouplingLayout``),
independent of the number of wheelsets: per contact its wheel and creep coordinate, track (rail)
and offset along the vehicle [m], and its load factors (axle-load transfer); per wheelset its
motor's rotor coordinate and PT2. The compiled functions are stateless (Exudyn gets them as plain
function pointers): the configuration lives in the extension and is installed right before the
solve (:meth:`NativeCoupling.install`) — one compiled run at a time per process.
"""

from __future__ import annotations

from collections.abc import Sequence

from torsim.config.scenario import AdhesionProfile
from torsim.model.contact.creep_laws import FastsimLaw, KalkerLinearLaw
from torsim.model.contact.patch import PolachLaw
from torsim.model.resistance import V_EPS
from torsim.run.coupling import CouplingFunctions, CouplingLayout, CreepRelaxation, WheelLoads
from torsim.run.native import NO_HOLD, module


def law_spec(law) -> dict | None:
    """The compiled law's parameters for a built-in law object, None for any other (a law of
    one's own, a subclass, Polach with C2/C4/C5 callables): that run takes the Python path.
    The derived constants are computed with the same expressions as the laws' closures."""
    kind = type(law)
    vmin2 = law.v_min * law.v_min
    if kind is PolachLaw:
        if law.c2 is not None or law.c4 is not None or law.c5 is not None:
            return None
        c = law.condition
        return {
            "kind": "polach",
            "vmin2": vmin2,
            "mu0": c.mu0,
            "ka": c.k_a,
            "ks": c.k_s,
            "a_inf": c.polach_a,
            "one_minus_a": 1.0 - c.polach_a,
            "b": c.polach_b,
            "eps_coef": law._eps_coef,
            "k": law._two_q_over_pi,
        }
    if kind is KalkerLinearLaw:
        return {"kind": "kalker", "vmin2": vmin2, "stiffness": law.stiffness}
    if kind is FastsimLaw:
        nodes, coef = law.table.x, law.table.c
        du = float(nodes[1] - nodes[0])
        return {
            "kind": "fastsim",
            "vmin2": vmin2,
            "stiffness": law.stiffness,
            "c3": coef[0].tolist(),
            "c2": coef[1].tolist(),
            "c1": coef[2].tolist(),
            "c0": coef[3].tolist(),
            "du": du,
            "inv_du": 1.0 / du,
            "last": len(nodes) - 2,
            "u_sat": float(nodes[-1]),
            "phi_sat": float(law.table(nodes[-1])),
            "mu0q": law.condition.mu0 * law.patch.load,
        }
    return None


def _profiles(profile) -> list[AdhesionProfile]:
    """The track's adhesion profile, or one per wheelset, as a list."""
    return [profile] if isinstance(profile, AdhesionProfile) else list(profile)


def profile_laws(profile) -> list:
    """Every law the run's profile(s) may hand a contact, each once, in a fixed order."""
    laws: dict[int, object] = {}
    for p in _profiles(profile):
        for _, items, _, _ in p.wheels:
            for law, _ in items:
                laws.setdefault(id(law), law)
    return list(laws.values())


def compilable(profile) -> bool:
    """True if every law of the profile(s) is a built-in the extension knows."""
    return all(law_spec(law) is not None for law in profile_laws(profile))


def _tracks(profiles: list[AdhesionProfile], laws: list) -> list[tuple]:
    """Per rail of each profile (right, left, in profile order): its section bounds [m], the
    index in ``laws`` and the factor C1 of each section, its C1 steps' times [s] and factors."""
    index = {id(law): i for i, law in enumerate(laws)}
    return [
        (
            list(bounds),
            [index[id(law)] for law, _ in items],
            [float(f) for _, f in items],
            list(times),
            [float(f) for f in factors],
        )
        for p in profiles
        for bounds, items, times, factors in p.wheels
    ]


def _contacts(layout: CouplingLayout, profiles: list[AdhesionProfile]) -> list[tuple]:
    """Per contact of the flat table: wheel and creep coordinate, its rail's track index (its
    wheelset's profile's rail where each wheelset has its own), offset [m] and wheelset."""
    table, rails = layout.contacts, len(profiles[0].wheels)
    return [
        (
            table.wheel[k],
            table.creep[k],
            (table.wheelset[k] if len(profiles) > 1 else 0) * rails + table.side[k],
            float(table.offset[k]),
            table.wheelset[k],
        )
        for k in range(len(table.wheel))
    ]


class NativeCoupling:
    """The compiled coupling of one run. ``functions`` are what the coupling object gets: the
    compiled force and Jacobian functions (pybind11 functions Exudyn calls directly) and
    ``invalidate``; :meth:`install` puts this run's configuration into the extension (the
    sampler passes the per-sample values on through the extension's own calls)."""

    def __init__(
        self,
        radius: float,
        profile: AdhesionProfile | Sequence[AdhesionProfile],
        motors: Sequence,
        resistance: tuple[float, float, float],
        layout: CouplingLayout,
        hold_speed: float | None = None,
        creep: CreepRelaxation | None = None,
        loads: WheelLoads | None = None,
    ):
        """The arguments of :func:`torsim.run.coupling.coupling_functions` — ``profile`` the track's
        adhesion profile or one per wheelset — with the PT2 motors (control/motor.py)
        themselves instead of their torque functions. Tracks: two per profile (its right and
        left rail, in profile order); contact k uses its wheelset's profile's rail."""
        self.ext = module()
        profiles = _profiles(profile)
        laws = profile_laws(profiles)
        tracks, contacts = _tracks(profiles, laws), _contacts(layout, profiles)
        self._args = (
            layout.size,
            layout.vehicle,
            NO_HOLD if hold_speed is None else float(hold_speed),
            float(radius),
            tuple(float(x) for x in resistance),
            V_EPS,
            None if creep is None else (creep.scale, creep.v_min * creep.v_min),
            [law_spec(law) for law in laws],
            tracks,
            contacts,
            [(int(r), m.sigma, m.wd) for r, m in zip(layout.rotors, motors, strict=True)],
        )
        self._motors = [(m.t0, m.m_set, m.c_cos, m.c_sin) for m in motors]
        self._loads = loads
        self.installed = False
        # the force and the Jacobian slots: compiled functions Exudyn calls without Python; the
        # last contact forces are read from the extension (contact_forces), not from a list
        self.functions = CouplingFunctions(
            self.ext.coupling_forces, self.ext.coupling_jacobian, self.ext.invalidate, []
        )

    def set_loads(self) -> None:
        """The contacts' load factors, as the Python ``WheelLoads`` holds them now."""
        if self.installed and self._loads is not None:
            self.ext.set_loads(self._loads.factor, self._loads.creep_factor)

    def contact_forces(self) -> list[float]:
        """F_k [N] per contact of the last force evaluation (the load transfer reads them)."""
        return self.ext.contact_forces()

    def install(self) -> None:
        """This run's configuration into the extension (right before the solve)."""
        self.ext.configure(*self._args)
        self.installed = True
        for j, state in enumerate(self._motors):
            self.ext.set_motor(j, *state)
        self.set_loads()
