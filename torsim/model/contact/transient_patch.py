"""The transient distributed contact patch: Kalker's simplified theory in time (transient
FASTSIM) with friction that falls with each element's own sliding velocity.

Physics (docs/contact.md, "The transient patch"; Kalker, "A fast algorithm for the simplified
theory of rolling contact", Vehicle System Dynamics 11 (1982) 1–13; Kalker, *Three-dimensional
elastic bodies in rolling contact*, 1990, ch. 5, transient rolling):

* The Hertz ellipse (semi-axes a in the rolling direction, b lateral) is cut into ``strips``
  strips parallel to the rolling direction, each strip of half-length a(y) into ``elements``
  elements of length Δx(y) = 2 a(y) / elements — FASTSIM's grid (model/contact.py,
  ``fastsim_force``).
* The rail's material passes through the patch from the leading edge x = a(y) to the trailing
  edge x = −a(y) at the rolling speed V and enters unstrained. Where it adheres, the tangential
  surface displacement u of a material element grows with the rigid slip velocity
  w = ω r − V: du/dt = w along the element's path (∂u/∂t − V ∂u/∂x = w in the patch's frame);
  its traction is p = u / L with Kalker's flexibility L = 8 a / (3 G c11) (longitudinal).
* Where |p| would exceed μ p_z (p_z Kalker's parabolic or the Hertzian pressure, as FASTSIM's
  ``pressure``), the element slides: p = μ p_z sign(u), and its sliding velocity w_s — the
  part of w its deformation does not take up — sets its own μ = μ(w_s) through the rail's
  condition (Polach's C3, :meth:`~torsim.model.contact.PolachLaw.mu_array`, with C1): static
  friction μ(0) = μ0 C1 for sticking, falling friction for sliding.
* Longitudinal only: spin and lateral creepage are zero (straight track, ψ ≈ 0.04 1/m
  negligible, docs/contact.md), so the traction is a scalar per element.

Discretisation, and why it is exact in transport: the elements are *material* points (a
Lagrangian grid per strip, spacing Δx(y)), not fixed nodes. Each strip carries its phase
φ ∈ [0, 1): its element m sits ζ = m + φ − ½ element lengths behind the leading edge. A step
of length h advances φ by V h / Δx(y); whole elements shift down the strip, a new unstrained
element enters at the leading edge, the last leaves at the trailing edge. Transport is thus
exact for any V and h (no interpolation, no numerical diffusion), and an element that entered
during the step has felt the slip only since it entered (time ζ Δx / V). The force is the
midpoint rule over the elements, each weighted by the part of its cell inside the patch
(cells cut by the edges count partly). An element stands for the material of that part: where
the trailing edge cuts its cell (the element itself may have just left), its traction bound is
taken at the part's centre and it keeps adhering or sliding there — otherwise the material
between the last element and the edge, which carries the largest traction in adhesion, would
be lost (a first-order error, 0.7 % at 20 elements); what remains is second order in Δx. At
φ = 0 the elements sit at FASTSIM's centres and the steady state is FASTSIM's.

Standstill: nothing is transported when V = 0, and every element in the patch keeps its
deformation: the patch is a tangential spring of stiffness Σ (cell area) / L
(≈ (3π/8) G b c11 for the continuous ellipse) that slides element by element where the bound
is reached — valid at V → 0 without any regularisation (no v_min; the first-order relaxation
model needs V_reg = √(V² + v_min²) instead). Rolling backwards (V < 0, material entering at the
rear) is not modelled: V is taken as max(V, 0).

Where the state lives: the element displacements u (strips × (elements + 1)) and the strip
phases φ are internal to the patch and advanced once per *accepted* time step by
:meth:`TransientPatch.step` (like a hysteresis state). They are not ODE states: 400 elements
per wheel as ODE states would make the solver's Jacobian 400× larger for a quantity whose
evolution over a step is known exactly (transport) or is a projection (the traction bound), and
the sliding/sticking switch is not differentiable. The price: w is taken as constant over a
step, so the step must resolve the patch's transit time 2a / V; in a coupled run the step is
implicit all the same (a trial step per force evaluation, torsim/run/patch_contacts.py).

Compiled: :func:`~torsim.model.contact.compiled_patch.step` (``_patch.cpp`` beside this module)
is the same step in C++; this module's :func:`step_numpy` is the fallback where the extension
was not built, and the two are tested to agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from torsim.model.contact.patch import AdhesionCondition, ContactPatch, PolachLaw

DEFAULT_STRIPS = 20  # lateral strips (convergence study: docs/contact.md)
DEFAULT_ELEMENTS = 40  # elements per strip along the rolling direction (the same study)
PRESSURES = ("hertz", "parabolic")
NEWTON_ITERATIONS = 30  # at most, for an element's sliding velocity (converges in 3–6)


@dataclass(frozen=True)
class PatchGrid:
    """The patch's strips and elements; lengths [m], areas [m²], pressures [Pa].

    Arrays are per strip (``strips``) or per strip and element slot (strips × (elements + 1)):
    slot m of a strip holds the material element at ζ = m + φ − ½ element lengths behind the
    leading edge (module docstring).
    """

    strips: int
    elements: int
    a: float  # semi-axis in the rolling direction [m]
    b: float  # lateral semi-axis [m]
    flexibility: float  # L = 8a / (3 G c11 k) [m/Pa], k the reduction on Kalker's c11
    strip_half_length: np.ndarray  # a(y) [m]
    element_length: np.ndarray  # Δx(y) = 2 a(y) / elements [m]
    strip_width: float  # Δy = 2b / strips [m]
    pressure_peak: float  # p_z at the centre: 3Q/(2πab) (Hertz) or 2Q/(πab) (parabolic) [Pa]
    edge_shape: np.ndarray  # (a(y)/a)²: p_z's shape factor 1 − y²/b² of each strip [-]
    hertzian: bool  # p_z ∝ √(1 − x²/a² − y²/b²) (True) or ∝ (1 − x²/a² − y²/b²)

    @property
    def slots(self) -> int:
        """Element slots per strip: elements + 1 (a cell cut by each edge)."""
        return self.elements + 1

    @property
    def stiffness(self) -> float:
        """Tangential stiffness of the patch at standstill, Σ cell area / L [N/m]."""
        return float(np.sum(2.0 * self.strip_half_length) * self.strip_width / self.flexibility)


def patch_grid(
    patch: ContactPatch,
    strips: int = DEFAULT_STRIPS,
    elements: int = DEFAULT_ELEMENTS,
    reduction: float = 1.0,
    pressure: str = "hertz",
) -> PatchGrid:
    """FASTSIM's grid on ``patch`` (strip centres across y, ``elements`` per strip), Kalker's
    flexibility L = 8a/(3 G c11 · reduction) and the pressure that bounds the traction."""
    if pressure not in PRESSURES:
        raise ValueError(f"unknown pressure '{pressure}'; expected one of {PRESSURES}")
    if strips < 1 or elements < 1:
        raise ValueError("strips and elements must be >= 1")
    a, b = patch.a, patch.b
    dy = 2.0 * b / strips
    y = -b + dy * (np.arange(strips) + 0.5)
    shape = np.clip(1.0 - (y / b) ** 2, 0.0, None)
    half = a * np.sqrt(shape)
    hertzian = pressure == "hertz"
    return PatchGrid(
        strips=strips,
        elements=elements,
        a=a,
        b=b,
        flexibility=8.0 * a / (3.0 * patch.shear_modulus * patch.c11 * reduction),
        strip_half_length=half,
        element_length=2.0 * half / elements,
        strip_width=dy,
        pressure_peak=(1.5 if hertzian else 2.0) * patch.load / (math.pi * a * b),
        edge_shape=shape,
        hertzian=hertzian,
    )


def low_frequency_relaxation_length(grid: PatchGrid) -> float:
    """σ_p [m] of the patch in full adhesion: the rolled distance of the first-order lag its
    force has for a slow slip oscillation, F/F_steady → 1 − iωσ_p/V (ω → 0).

    An element d behind the leading edge carries the slip integrated over the last d/V, so
    its traction's transfer function is (1 − e^(−iωd/V))/(iωd/V) ≈ 1 − iωd/(2V); weighting by
    its steady traction ∝ d gives σ_p = ∫∫ d² / (2 ∫∫ d) = (2/3) ∫ a(y)³ dy / ∫ a(y)² dy over
    the strips — (3π/16) a for the continuous ellipse. Computed on the grid's strips.
    """
    half = grid.strip_half_length
    return float((2.0 / 3.0) * np.sum(half**3) / np.sum(half**2))


@dataclass
class PatchState:
    """Element displacements u [m] (strips × slots) and strip phases φ [-] (module docstring)."""

    u: np.ndarray
    phase: np.ndarray

    def copy(self) -> PatchState:
        return PatchState(self.u.copy(), self.phase.copy())


def unstrained(grid: PatchGrid) -> PatchState:
    """Every element unstrained, the elements at FASTSIM's centres (φ = 0)."""
    return PatchState(np.zeros((grid.strips, grid.slots)), np.zeros(grid.strips))


def _cell_weights(zeta: np.ndarray, elements: int) -> np.ndarray:
    """Length of each element's cell [ζ − ½, ζ + ½] inside the strip [0, elements], in
    element lengths [-]."""
    return np.clip(zeta + 0.5, 0.0, elements) - np.clip(zeta - 0.5, 0.0, elements)


def _pressure(grid: PatchGrid, zeta: np.ndarray) -> np.ndarray:
    """p_z [Pa] at elements ζ element lengths behind the leading edge (0 outside the patch).

    With x = a(y)(1 − 2ζ/n): 1 − x²/a² − y²/b² = (a(y)/a)² (4ζ/n)(1 − ζ/n).
    """
    n = grid.elements
    r = np.clip(zeta / n, 0.0, 1.0)
    shape = grid.edge_shape[:, None] * 4.0 * r * (1.0 - r)
    return grid.pressure_peak * (np.sqrt(shape) if grid.hertzian else shape)


def _sliding_velocity(law, u_trial, bound_lp, tau, c1, mu_rigid):
    """Sliding velocity w_s ≥ 0 [m/s] of sliding elements: the root of
    g(w_s) = |u_trial| − L p_z μ(w_s) − τ w_s, bracketed by [0, |u_trial|/τ] (g(0) > 0 for a
    sliding element, g < 0 at the upper end). Newton on the law's μ (central differences),
    safeguarded by bisection, started from μ at the rigid slip ``mu_rigid`` (in full sliding
    w_s is the rigid slip)."""
    lo = np.zeros_like(u_trial)
    hi = u_trial / tau
    start = (u_trial - bound_lp * mu_rigid) / tau
    ws = np.where((start > lo) & (start < hi), start, 0.5 * hi)
    for _ in range(NEWTON_ITERATIONS):
        step_w = 1e-7 * np.maximum(ws, 1e-3)
        mu = law.mu_array(ws, c1)
        g = u_trial - bound_lp * mu - tau * ws
        lo = np.where(g > 0, ws, lo)
        hi = np.where(g > 0, hi, ws)
        dmu = (law.mu_array(ws + step_w, c1) - law.mu_array(np.maximum(ws - step_w, 0.0), c1)) / (
            ws + step_w - np.maximum(ws - step_w, 0.0)
        )
        dg = -bound_lp * dmu - tau
        newton = ws - g / np.where(dg < 0, dg, -1.0)
        inside = (newton >= lo) & (newton <= hi) & (dg < 0)
        new = np.where(inside, newton, 0.5 * (lo + hi))
        if np.all(np.abs(new - ws) <= 1e-12 + 1e-10 * ws):
            return new
        ws = new
    return ws


def step_numpy(
    grid: PatchGrid,
    state: PatchState,
    law: PolachLaw,
    slip_velocity: float,
    speed: float,
    h: float,
    c1: float = 1.0,
) -> float:
    """Advance ``state`` by one accepted step of ``h`` [s] at slip velocity w [m/s] and rolling
    speed V [m/s] (both constant over the step) on a rail whose μ(w_s, C1) is ``law``'s;
    returns the creep force F [N] at the step's end (positive in traction, as w).

    numpy, vectorised over all elements; the compiled
    :func:`~torsim.model.contact.compiled_patch.step` does the same arithmetic in C++.
    """
    v = max(speed, 0.0)
    n = grid.elements
    advance = v * h / grid.element_length  # element lengths per step, per strip
    phase = state.phase + advance
    shift = np.floor(phase).astype(int)
    phase -= shift
    slots = np.arange(grid.slots)
    source = slots[None, :] - shift[:, None]  # the slot each element came from
    u = np.where(
        source >= 0, np.take_along_axis(state.u, np.clip(source, 0, n), axis=1), 0.0
    )  # elements shifted in from before the leading edge enter unstrained
    zeta = slots[None, :] + phase[:, None] - 0.5
    # time in contact during the step: an element that entered in it has slipped only since
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(advance[:, None] > 0, zeta / advance[:, None], np.inf)
    tau = h * np.clip(np.where(zeta > 0, frac, 0.0), 0.0, 1.0)
    u_trial = u + slip_velocity * tau
    # the bound at the centre of the part of an element's cell inside the patch: the element
    # itself, except where its cell is cut by the trailing edge (module docstring)
    bound_lp = grid.flexibility * _pressure(grid, np.minimum(zeta, 0.5 * (zeta - 0.5 + n)))
    mag = np.abs(u_trial)
    mu_static = law.mu_array(0.0, c1)
    sliding = mag > bound_lp * mu_static
    if np.any(sliding):
        mag_s, lp_s, tau_s = mag[sliding], bound_lp[sliding], tau[sliding]
        mu_rigid = law.mu_array(slip_velocity, c1)
        ws = _sliding_velocity(law, mag_s, lp_s, np.maximum(tau_s, 1e-300), c1, mu_rigid)
        mag[sliding] = lp_s * law.mu_array(ws, c1)
    state.u = np.sign(u_trial) * mag
    state.phase = phase
    weights = _cell_weights(zeta, n) * grid.element_length[:, None] * grid.strip_width
    return float(np.sum(state.u * weights) / grid.flexibility)


class TransientPatch:
    """One wheel's transient patch: grid, rail, state; ``step`` per accepted time step.

    Parameters
    ----------
    patch : ContactPatch
        Hertz ellipse, Kalker's coefficients, load Q [N].
    condition : AdhesionCondition
        The rail: μ(w_s) = μ0 C1 ((1 − A) e^(−B w_s) + A) per element (Polach's C3).
    strips, elements : int
        Grid (default 20 strips × 40 elements, from the convergence study in docs/contact.md).
    reduction : float
        Factor on Kalker's c11 (1: Kalker's flexibility; Polach's (kA + kS)/2 gives the
        condition's initial slope, as the FASTSIM law of the time simulation uses).
    pressure : str
        ``"hertz"`` (default, §8 of the physics: the Hertzian pressure Polach assumes) or
        ``"parabolic"`` (Kalker's simplified theory, FASTSIM's default).
    compiled : bool or None
        Use the C++ step (``torsim.model.contact.compiled_patch``); None: where it was built.
    """

    def __init__(
        self,
        patch: ContactPatch,
        condition: AdhesionCondition,
        strips: int = DEFAULT_STRIPS,
        elements: int = DEFAULT_ELEMENTS,
        reduction: float = 1.0,
        pressure: str = "hertz",
        compiled: bool | None = None,
    ):
        from torsim.model.contact import compiled_patch as native_patch

        self.grid = patch_grid(patch, strips, elements, reduction, pressure)
        self.law = PolachLaw(patch, condition)  # its μ(w, C1): the rail's friction
        self.state = unstrained(self.grid)
        if compiled is None:
            compiled = native_patch.available()
        elif compiled and not native_patch.available():
            raise RuntimeError("torsim's compiled patch (torsim.model.contact._patch) is not built")
        self.compiled = compiled
        self._native = native_patch
        self.force = 0.0  # F [N] after the last step

    def reset(self) -> None:
        """Unstrained, elements at FASTSIM's centres."""
        self.state = unstrained(self.grid)
        self.force = 0.0

    def step(self, slip_velocity: float, speed: float, h: float, c1: float = 1.0) -> float:
        """Advance one accepted step h [s] at w, V [m/s]; the force F [N] at its end."""
        self.force = self.advance(self.state, slip_velocity, speed, h, c1)
        return self.force

    def advance(
        self, state: PatchState, slip_velocity: float, speed: float, h: float, c1: float = 1.0
    ) -> float:
        """The step of :meth:`step` on ``state`` (any state of this grid, updated in place;
        the coupling's trial steps and commits, torsim/run/patch_contacts.py); F [N]."""
        if self.compiled:
            return self._native.step(
                self.grid, state, self.law.condition, slip_velocity, speed, h, c1
            )
        return step_numpy(self.grid, state, self.law, slip_velocity, speed, h, c1)

    def run(self, slip_velocity, speed, h: float, c1: float = 1.0) -> np.ndarray:
        """Forces [N] after each step of a slip-velocity (and speed) history [m/s], one value
        per step (arrays or scalars, broadcast)."""
        w, v = np.broadcast_arrays(np.asarray(slip_velocity, float), np.asarray(speed, float))
        if self.compiled:
            out = self._native.run(self.grid, self.state, self.law.condition, w, v, h, c1)
        else:
            pairs = zip(w.ravel().tolist(), v.ravel().tolist(), strict=True)
            out = np.array([self.step(wk, vk, h, c1) for wk, vk in pairs])
        self.force = float(out[-1]) if out.size else self.force
        return out

    def steady_force(self, slip_velocity: float, speed: float, c1: float = 1.0) -> float:
        """F [N] in steady rolling: from unstrained, roll until every element has been
        renewed, in steps of one element length of the middle strip (elements at FASTSIM's
        centres there)."""
        if not speed > 0.0:
            raise ValueError(f"steady rolling needs a speed > 0 m/s, got {speed}")
        self.reset()
        h = float(np.max(self.grid.element_length)) / speed
        steps = 2 * (self.grid.elements + 2)
        return float(self.run(np.full(steps, slip_velocity), speed, h, c1)[-1])
