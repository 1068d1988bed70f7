"""The state a run starts from: the physics of t = 0, apart from the build and the solve.

The drive train carries the initial motor torque steadily — both wheels at one speed (a static
axle twist), each wheelset at its own load — at the initial utilisation of the adhesion
maximum where wheelset 1 stands, or at the given initial slip; with axle-load transfer the
loads and the forces are solved together (the load–adhesion fixed point,
torsim/model/load_transfer.py). :class:`InitialState` holds these methods of
:class:`~torsim.run.simulation.Simulation`, which gives them its vehicle, scenario,
wheelsets, contact patch, rail profiles and axle-load model.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from torsim.config.layout import WHEELS
from torsim.config.parameters import Vehicle
from torsim.config.scenario import AdhesionProfile, Scenario
from torsim.errors import TorsimInputError
from torsim.model.axle_loads import AxleLoads
from torsim.model.contact.laws import (
    ContactLawFactory,
    law_label,
)
from torsim.model.contact.patch import (
    ADHESION_SEARCH_END,
    ContactPatch,
    adhesion_maximum,
)
from torsim.model.contact.scaling import load_factor
from torsim.model.drivetrain import chain_matrices
from torsim.model.load_transfer import fixed_point
from torsim.model.resistance import resistance_coefficients, resistance_force
from torsim.model.wheelsets import Wheelsets
from torsim.run.coupling import (
    ScaledLaw,
)


class InitialState:
    """The initial state of a :class:`~torsim.run.simulation.Simulation` (a base class of it:
    its methods read the Simulation's attributes)."""

    # what it reads, set by Simulation.__init__
    vehicle: Vehicle
    scenario: Scenario
    wheelsets: Wheelsets
    patch: ContactPatch
    contact_law: str | ContactLawFactory
    profiles: list[AdhesionProfile]
    axle_loads: AxleLoads | None
    scaled_loads: bool

    def _initial_laws(self, wheelset: int = 0):
        """(contact law, C1) of each wheel of ``wheelset`` where it stands at t = 0."""
        profile = self._profile_of(wheelset)
        return [profile.lookup(k, 0.0, 0.0 + self.wheelsets.offsets[wheelset]) for k in (0, 1)]

    def _profile_of(self, wheelset: int) -> AdhesionProfile:
        """The adhesion profile of ``wheelset`` (the rail as it finds it)."""
        return self.profiles[wheelset if len(self.profiles) > 1 else 0]

    def _adhesion_maximum(self) -> tuple[float, float]:
        """(common slip velocity [m/s], total force of both wheels [N]) at the adhesion maximum
        of the starting rail and speed (both wheels at one slip: a statically twisted axle);
        with a law that has none (Kalker's linear law), the largest force up to 5 m/s."""
        return adhesion_maximum(self._initial_laws(), self.scenario.initial_speed)

    def _initial_slip(self) -> float | None:
        """The scenario's given steady slip velocity at t = 0 [m/s] (``initial_slip``, or
        ``initial_working_point`` × the slip at the adhesion maximum), None if not given."""
        if self.scenario.initial_working_point is not None:
            w_max = self._adhesion_maximum()[0]
            if w_max >= ADHESION_SEARCH_END:  # Kalker's linear law: no maximum to refer to
                raise TorsimInputError(
                    f"the contact law '{law_label(self.contact_law)}' has no adhesion maximum "
                    f"below {ADHESION_SEARCH_END:g} m/s to refer the working point to; give "
                    "scenario.initial_slip instead",
                    key="scenario.initial_working_point",
                )
            return self.scenario.initial_working_point * w_max
        return self.scenario.initial_slip

    def initial_torque(self) -> float:
        """Initial motor torque [Nm] (of every motor): initial_utilisation × the adhesion
        maximum at V0 where wheelset 1 stands, or × the driver's traction set value where that
        is lower (the drive cannot ask for more)."""
        r, v0 = self.vehicle.wheel.radius, self.scenario.initial_speed
        w0 = self._initial_slip()
        if w0 is not None:
            return sum(law.force(w0, v0, c1) for law, c1 in self._initial_laws()) * r
        u = self.scenario.initial_utilisation
        if u == 0.0:
            return 0.0
        limit = self.scenario.traction_force / self.vehicle.train.driven_axles
        if self.scaled_loads:
            return u * self._vehicle_adhesion_maximum(limit) * r
        return u * min(self._adhesion_maximum()[1], limit) * r

    def _vehicle_adhesion_maximum(self, limit: float) -> float:
        """The largest tangential force per wheelset [N] that every wheelset carries steadily
        at its own load where it stands at t = 0 — set by the wheelset the traction unloads
        most. With load transfer the loads follow that force: the fixed point
        F = min_j F_max,j(Q_j(F)), found by iteration (Q moves by ≲ 20 % of F's share, so each
        step shrinks the error ~5-fold; 30 steps), at most ``limit`` [N] (the driver's set
        value per axle; a law without a maximum, Kalker's, gives that)."""
        v0, ws = self.scenario.initial_speed, self.wheelsets

        def step(force: float) -> float:
            loads = self._initial_loads(force * self.vehicle.wheel.radius)
            maxima = []
            for j in range(ws.count):
                lam = load_factor(loads[j], self.patch.load)
                laws = [(ScaledLaw(law, lam), c1) for law, c1 in self._initial_laws(j)]
                maxima.append(adhesion_maximum(laws, v0)[1])
            return min(*maxima, limit)

        start = min(self._adhesion_maximum()[1], limit)
        return fixed_point(step, start, lambda new, old: abs(new - old) <= 1e-9 * new, 30)

    def _steady_state(self, torque: float, wheelset: int = 0):
        """Angles [rad], common speed [rad/s] and wheel forces [N] carrying ``torque`` steadily
        in ``wheelset``'s drive train, on the rail where it stands at t = 0.

        Both wheels turn at one speed (a static axle twist), so their slip — and, on equal rail,
        their forces — are equal; the slip is solved from F_R + F_L = torque / r.
        """
        v0, r = self.scenario.initial_speed, self.vehicle.wheel.radius
        dtp = self.wheelsets.drivetrains[wheelset]
        laws = self._initial_laws(wheelset)
        if self.scaled_loads:  # the wheelset's own load at t = 0 (coupling.WheelLoads)
            factor = load_factor(self._initial_loads(torque)[wheelset], self.patch.load)
            laws = [(ScaledLaw(law, factor), c1) for law, c1 in laws]

        def residual(w):
            return sum(law.force(w, v0, c1) for law, c1 in laws) * r - torque

        slip = self._initial_slip()  # a given point, either side of the maximum
        if slip is None and torque <= 0:
            slip = 0.0
        elif slip is None:
            w_max = adhesion_maximum(laws, v0)[0]
            if residual(w_max) < 0:
                raise TorsimInputError(
                    "initial torque exceeds the adhesion maximum",
                    key="scenario.initial_utilisation",
                )
            slip = brentq(residual, 0.0, w_max, xtol=1e-14) if w_max > 0 else 0.0
        forces = [law.force(slip, v0, c1) for law, c1 in laws]
        names, _, stiff, _ = chain_matrices(dtp)
        tau = np.zeros(len(names))
        tau[names.index(dtp.motor)] += torque
        tau[names.index(dtp.right_wheel)] -= forces[0] * r
        tau[names.index(dtp.left_wheel)] -= forces[1] * r
        angles = np.linalg.lstsq(stiff, tau, rcond=None)[0]
        angles -= angles[names.index(dtp.left_wheel)]
        return dict(zip(names, angles, strict=True)), (v0 + slip) / r, forces

    def _initial_loads(self, torque: float) -> np.ndarray:
        """Wheel load Q per wheelset at t = 0 [N]: static, or with load transfer that of the
        steady start, every wheelset carrying ``torque`` / r and the vehicle accelerating by
        the force surplus (0 with a held speed)."""
        ws, loads = self.wheelsets, np.asarray(self.wheelsets.loads, dtype=float)
        if self.axle_loads is None:
            return loads
        sc, veh = self.scenario, self.vehicle
        traction = np.full(ws.count, torque / veh.wheel.radius)
        v0, acceleration = sc.initial_speed, 0.0
        if not sc.hold_speed:
            per_axle = resistance_coefficients(veh.train, sc.grade)
            surplus = traction.sum() - resistance_force(v0, *per_axle) * ws.count
            acceleration = surplus / (veh.train.mass_per_axle * ws.count)
        return self.axle_loads.loads(traction, acceleration, v0)

    # ------------------------------------------------------------------ run: build, solve, collect

    @staticmethod
    def _per_contact(per_wheelset) -> list[float]:
        """A value per wheelset repeated for its two contacts (the contact table's order)."""
        return [float(v) for v in per_wheelset for _ in WHEELS]

    def _patch_loads(self) -> list[float]:
        """Q_0 per contact [N]: the load the contact laws are built for (``wheel.load``)."""
        return [self.patch.load] * (2 * self.wheelsets.count)
