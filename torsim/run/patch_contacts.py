"""The transient patch as the coupling's contact model (``contact.model = "transient_patch"``):
one patch state per wheel–rail contact, implicit in the time step, committed once per
accepted step.

Why implicit. Over a step h the patch's force answers to the slip velocity w of the step at
once: every element in the patch takes up w τ (τ ≤ h its time in contact during the step), so
∂F/∂w ≈ h Σ A/L in adhesion (A/L an element's cell area over the flexibility) — on the wheel
the spring of the patch, seen through one step. With the force of the last accepted step
(explicit, one step late, no Jacobian entry) the wheel-on-patch oscillation loses its damping
at low speed: measured with such a variant (not kept) after a 70 % drop at 1 km/h and 50 %
utilisation, the re-adhering wheel keeps a ~230 Hz swing of ±7 kN that this coupling damps out
within 30 ms (at 20 km/h and at 97 % utilisation the two agree within 0.1–6 % of the drop's
force fall; none blew up within 0.1 s — "unstable" would overstate it). So the patch is a term
of the step's own residual:

* the patch state S_n (element displacements and strip phases, ``PatchState``) is that of the
  last **accepted** step, ending at t_n;
* every force evaluation of the step ending at t (Newton's iterations, Exudyn's Jacobian
  calls) computes the patch step from S_n over h = t − t_n at the evaluated (w, V) *as a
  trial* — on a copy of S_n, S_n untouched — and returns its force: backward Euler in the
  slip (the patch's step holds w constant over h; the end value is taken);
* the Jacobian's ∂F/∂w and ∂F/∂V are one-sided differences of the same trial step
  (``DW``, ``DV`` = 1e-6 m/s; the force is piecewise linear in w where elements adhere and
  smooth where they slide, so the truncation error is that of one element switching inside
  the 1e-6 m/s, and the rounding error ~1e-10 F / 1e-6 m/s ≈ 1e-4 of the slope): a derivative
  computed from its force;
* the state is committed once per accepted step, in the preStep of the next step
  (torsim/run/sampler.py: there t is the END of the new step and Exudyn's state its START,
  the accepted end of the last step): S_{n+1} is the trial from S_n to that start at the
  accepted (w, V) — the last trial's state where its inputs are those bit for bit (the usual
  case: Newton's last evaluation is at the accepted state), else the step recomputed. A
  rejected step retried with a smaller step calls preStep again with the same start: nothing
  is committed twice (``commit`` acts only when the start advanced past the last commit).

Alternatives weighed: the element states as ODE states (800 per wheel, a non-differentiable
stick/slip switch inside the solver's Jacobian), or the explicit force at a smaller step (the
lost damping is that of one step's lag). The price of the trial: one patch step per force
evaluation, ~3 per step with modified Newton (the Jacobian's differences add < 1 %), against
one per step explicit (benchmarks/patch_cost.py).

Where the coupling's functions see this: :meth:`PatchContacts.kernel` gives contact k the
(force, rates) pair of the steady path of torsim/run/coupling.py — ``force(w, V, C1)`` and
``rates(w, V, C1)`` = (∂F/∂w, ∂F/∂V) — so the coupling places the patch like a steady law, and
:meth:`PatchContacts.begin` (called from the coupling's per-step refresh) sets the t of the
step being evaluated. The compiled coupling (run/native/) does not have the patch: a run
with the patch takes the Python coupling (``Simulation._compiled_coupling``). The patch's own
step is compiled (``compiled_patch``, ``_patch.cpp``) where it was built, numpy otherwise.
Each contact's patch is built at the wheel's static load (no axle-load transfer with the
patch: refused at the build).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from torsim.model.contact.patch_rail import PatchRail
from torsim.model.contact.transient_patch import PatchState

DW = 1e-6  # [m/s] the one-sided difference of the trial step in w
DV = 1e-6  # [m/s] ... and in V


class PatchContacts:
    """The patch states of the coupling's 2N contacts (module docstring).

    Parameters
    ----------
    states : sequence of PatchState
        Each contact's patch state at t = 0 (the steady state of its initial slip, or
        unstrained from standstill), in the contact table's order.
    forces : sequence of float
        Their forces at t = 0 [N].
    """

    def __init__(self, states: Sequence[PatchState], forces: Sequence[float]):
        n = len(states)
        self.states = list(states)  # S_n, the last accepted step's
        self.t_commit = 0.0  # t_n [s]
        self.t = 0.0  # end of the step being evaluated [s]
        # per contact the last trial: ((h, w, V, C1), its rail, its state, its force)
        self.last: list[tuple | None] = [None] * n
        self.commits = 0  # accepted steps committed
        self.trials = 0  # trial steps (every force evaluation and difference of every contact)
        self.recomputed = 0  # ... of them whose state was recomputed (no matching trial)
        self.records: list[tuple] = [(0.0, *forces)]  # (t [s], F_k [N] …) per commit

    def begin(self, t: float) -> None:
        """The step being evaluated ends at t [s] (the coupling's per-step refresh)."""
        self.t = t

    def _trial(self, k: int, rail: PatchRail, w: float, v: float, c1: float, keep: bool):
        h = self.t - self.t_commit
        self.trials += 1
        state = self.states[k].copy()
        force = rail.advance(state, w, v, h, c1)
        if keep:
            self.last[k] = ((h, w, v, c1), rail, state, force)
        return force

    def kernel(self, rail: PatchRail, k: int):
        """(force, rates) of contact ``k`` on ``rail`` for the coupling's steady path:
        ``force(w, V, C1)`` [N], ``rates(w, V, C1)`` = (∂F/∂w, ∂F/∂V) [N s/m] of the trial
        step from the committed state over the step being evaluated."""
        last = self.last

        def force(w: float, v: float, c1: float) -> float:
            done = last[k]
            if done is not None and done[0] == (self.t - self.t_commit, w, v, c1):
                return done[3]
            return self._trial(k, rail, w, v, c1, True)

        def rates(w: float, v: float, c1: float) -> tuple[float, float]:
            f0 = force(w, v, c1)
            f_w = (self._trial(k, rail, w + DW, v, c1, False) - f0) / DW
            f_v = (self._trial(k, rail, w, v + DV, c1, False) - f0) / DV
            return f_w, f_v

        return force, rates

    def commit(self, t_start: float, slips: Sequence[float], speed: float) -> None:
        """Commit the accepted step ending at ``t_start`` [s] (the new step's start), its
        slip velocities w_k [m/s] and speed V [m/s] read from the accepted state: once per
        accepted step (module docstring)."""
        if not t_start > self.t_commit:
            return
        h = t_start - self.t_commit
        forces = []
        for k, w in enumerate(slips):
            done = self.last[k]
            assert done is not None  # every step evaluates every contact's force
            key, rail, state, force = done
            c1 = key[3]
            if key != (h, w, speed, c1):  # not the accepted point: the step again
                state = self.states[k].copy()
                force = rail.advance(state, w, speed, h, c1)
                self.recomputed += 1
            self.states[k] = state
            forces.append(force)
        self.t_commit = t_start
        self.last[:] = [None] * len(self.last)  # in place: the kernels' closures hold the list
        self.commits += 1
        self.records.append((t_start, *forces))

    def history(self) -> tuple[np.ndarray, np.ndarray]:
        """(t [s], F [N] per commit × contact): the committed forces, and the last step's
        (evaluated, never committed: no preStep follows it) where it ends later."""
        rows = list(self.records)
        t_last = self.t_commit
        if self.t > t_last and all(d is not None for d in self.last):
            rows.append((self.t, *(d[3] for d in self.last if d is not None)))
        data = np.array(rows, dtype=float)
        return data[:, 0], data[:, 1:]
