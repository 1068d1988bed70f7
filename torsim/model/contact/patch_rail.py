"""The transient patch on one rail condition: what the coupled run's contact model
(``contact.model = "transient_patch"``) builds per condition in place of a contact law.

A :class:`PatchRail` carries one wheel's :class:`~.transient_patch.TransientPatch` grid on the
rail's condition and gives the run what it asks of a rail outside the time steps:

* the patch's **steady** force F(w, V, C1) [N] (steady rolling, FASTSIM's state:
  :meth:`TransientPatch.steady_force`) — for the initial state (the drive train carrying its
  torque on the patch's own steady curve, at the initial utilisation of the *patch's*
  adhesion maximum) and the steady state each contact's patch starts from;
* μ(w, C1) of the rail (Polach's C3, :meth:`~.patch.PolachLaw.mu_array`): the available
  adhesion column.

The time steps themselves are the coupling's (torsim/run/patch_contacts.py: a trial step per
force evaluation, one commit per accepted step).

Flexibility: Kalker's c11 times Polach's (kA + kS)/2 of the condition
(:func:`~.creep_laws.initial_reduction`): Polach's initial slope is
dF/ds(0) = (2Q/π) μ (π/4) G a b c11/(Q μ) (kA + kS) = (kA + kS)/2 · G a b c11, and the patch
in full adhesion has Kalker's G a b c11 · reduction (L = 8a/(3 G c11 k)), so with this
reduction the two share the initial slope. (The brief named kA alone; kA alone would give the
patch a slope 4/3 of Polach's on the article's rail, kA = 0.72, kS = 0.36.) Hertzian pressure:
the one Polach's derivation assumes. Beyond the initial slope the curves differ
(docs/contact.md: the patch's maximum is higher and at a smaller slip).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator

from torsim.errors import TorsimInputError
from torsim.model.contact.creep_laws import initial_reduction
from torsim.model.contact.patch import AdhesionCondition, ContactPatch, PolachLaw
from torsim.model.contact.transient_patch import PatchState, TransientPatch, unstrained

TABLE_SLIPS = np.concatenate([[0.0], np.geomspace(1e-4, 5.0, 80)])  # [m/s], force_array's table


class PatchRail:
    """One wheel's transient patch on one rail condition (module docstring).

    Parameters
    ----------
    patch : ContactPatch
        Hertz ellipse, Kalker's coefficients, the wheel load Q [N].
    condition : AdhesionCondition
        The rail: μ(w_s) = μ0 C1 ((1 − A) e^(−B w_s) + A) per element; its (kA + kS)/2 reduces c11.
    strips, elements : int
        The patch's grid.
    v_min : float
        [m/s] the contact block's regularisation speed: only the creepage column uses it.
    """

    def __init__(
        self,
        patch: ContactPatch,
        condition: AdhesionCondition,
        strips: int,
        elements: int,
        v_min: float = 0.1,
    ):
        self.patch, self.condition, self.v_min = patch, condition, v_min
        self.reduction = initial_reduction(condition)
        self.model = TransientPatch(
            patch, condition, strips, elements, reduction=self.reduction, pressure="hertz"
        )
        self.grid = self.model.grid
        self.friction = PolachLaw(patch, condition, v_min)  # μ(w, C1): the rail's friction
        self._steady: dict[tuple, tuple[PatchState, float]] = {}
        self._tables: dict[tuple, PchipInterpolator] = {}

    def steady_state(self, slip_velocity: float, speed: float, c1: float = 1.0):
        """(patch state, F [N]) of steady rolling at w, V [m/s] on this rail at C1 (a copy of
        the state: the caller may advance it). At V = 0 only w = 0 is steady: unstrained."""
        key = (float(slip_velocity), float(speed), float(c1))
        if key not in self._steady:
            if not speed > 0.0:
                if slip_velocity != 0.0:
                    raise TorsimInputError(
                        "the transient patch has no steady state at V = 0 with a slip "
                        f"({slip_velocity:g} m/s): a run from standstill starts without torque",
                        key="scenario.initial_utilisation",
                    )
                self._steady[key] = (unstrained(self.grid), 0.0)
            else:
                force = self.model.steady_force(slip_velocity, speed, c1)
                self._steady[key] = (self.model.state.copy(), force)
        state, force = self._steady[key]
        return state.copy(), force

    def force(self, slip_velocity: float, speed: float, c1: float = 1.0) -> float:
        """The patch's steady force F [N] at w, V [m/s] (odd in w)."""
        if slip_velocity < 0.0:
            return -self.force(-slip_velocity, speed, c1)
        return self.steady_state(slip_velocity, speed, c1)[1]

    def force_array(self, slip_velocity, speed, c1=1.0) -> np.ndarray:
        """:meth:`force` over an array of w [m/s] at one V and C1 (the adhesion maximum's
        search of the initial state): monotone cubic through the steady force on
        ``TABLE_SLIPS`` (81 points, 0 and 0.1 mm/s … 5 m/s), odd in w; each table is built
        once per (V, C1)."""
        v, c = float(np.asarray(speed).reshape(-1)[0]), float(np.asarray(c1).reshape(-1)[0])
        if not (np.all(np.asarray(speed) == v) and np.all(np.asarray(c1) == c)):
            raise ValueError("PatchRail.force_array takes one speed and one C1")
        if (v, c) not in self._tables:
            forces = [self.force(float(w), v, c) for w in TABLE_SLIPS]
            self._tables[(v, c)] = PchipInterpolator(TABLE_SLIPS, forces, extrapolate=True)
        w = np.asarray(slip_velocity, float)
        return np.sign(w) * self._tables[(v, c)](np.abs(w))

    def mu_array(self, slip_velocity, c1=1.0, creepage=0.0) -> np.ndarray:
        """μ0 C1 C3(|w|) [-]: the rail's friction at slip w [m/s] (the available adhesion)."""
        return self.friction.mu_array(slip_velocity, c1)

    def mu(self, slip_velocity: float, c1: float = 1.0, creepage: float = 0.0) -> float:
        return self.friction.mu(slip_velocity, c1)

    def advance(self, state: PatchState, w: float, speed: float, h: float, c1: float) -> float:
        """One patch step of ``state`` (in place) over h [s] at w, V [m/s]; F [N]."""
        return self.model.advance(state, w, speed, h, c1)
