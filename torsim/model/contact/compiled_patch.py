"""The optional compiled step of the transient patch (``_patch.cpp``): the arithmetic of
:func:`~torsim.model.contact.transient_patch.step_numpy` in C++, for the accepted-step update
of every element of one wheel's patch. Where the extension was not built (no compiler at
install time) :func:`available` is False and the patch runs its numpy step.

Friction: the C++ step evaluates Polach's μ(w_s) = μ0 C1 ((1 − A) e^(−B w_s) + A) from the
condition's μ0, A, B itself (it cannot call Python per element); tests/test_transient_patch.py
holds it to :meth:`torsim.model.contact.PolachLaw.mu_array` through the steps' agreement.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from torsim.model.contact.patch import AdhesionCondition

# The grid and state are transient_patch's PatchGrid and PatchState, read by attribute: this
# module sits below transient_patch (which calls it), so it names neither type.
PatchGrid = Any
PatchState = Any

try:
    from torsim.model.contact import _patch
except ImportError:  # not built: the numpy step runs
    _patch = None  # type: ignore[assignment]


def available() -> bool:
    """Whether the compiled step was built and imports."""
    return _patch is not None


def _grid(grid: PatchGrid) -> tuple[int, np.ndarray, np.ndarray, float, float, float, bool]:
    return (
        grid.elements,
        np.ascontiguousarray(grid.element_length, dtype=float),
        np.ascontiguousarray(grid.edge_shape, dtype=float),
        grid.strip_width,
        grid.flexibility,
        grid.pressure_peak,
        grid.hertzian,
    )


def step(
    grid: PatchGrid,
    state: PatchState,
    condition: AdhesionCondition,
    slip_velocity: float,
    speed: float,
    h: float,
    c1: float = 1.0,
) -> float:
    """One accepted step (as ``step_numpy``), ``state`` updated in place; F [N]."""
    one = np.array([slip_velocity], dtype=float)
    return float(run(grid, state, condition, one, np.array([speed], dtype=float), h, c1)[0])


def run(grid, state, condition, slip_velocity, speed, h: float, c1: float = 1.0) -> np.ndarray:
    """Steps over histories of w and V [m/s] (equal lengths); forces [N] after each step."""
    assert _patch is not None
    w = np.ascontiguousarray(slip_velocity, dtype=float)
    v = np.ascontiguousarray(speed, dtype=float)
    n, length, shape, width, flex, peak, hertzian = _grid(grid)
    c = condition
    return _patch.run(
        state.u, state.phase, n, length, shape, width, flex, peak, hertzian,
        c.mu0, c.polach_a, c.polach_b, w, v, h, c1,
    )  # fmt: skip
