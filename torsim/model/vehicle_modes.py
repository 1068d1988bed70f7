"""Which wheelset and drive train each inertia of a whole vehicle belongs to, and the labels of
its modes by shape: the bookkeeping for `torsim modal --vehicle br120_loco` and for a stability
map with N wheelsets (N wheelset torsion modes close together, each to be told apart by shape).

The coordinates of a vehicle's drive trains are stacked wheelset by wheelset (the layout's
order, front to rear), each in its drive train's inertia order (``DriveTrain.inertias``, the
order of ``chain_matrices``). A vehicle without a layout is one wheelset, ``ws1``, with the
vehicle's ``[drivetrain]``.

Shares of a mode (real or complex shape φ over those coordinates):

* kinetic share of wheelset k: Σ_{i∈k} J_i |φ_i|² / Σ_i J_i |φ_i|² (reflected inertias);
* axle share of wheelset k: k_axle |φ_a − φ_b|² of its axle spring (``drivetrain.axle``) over
  the strain energy of all springs — the criterion of ``torsim.model.modal.wheelset_mode``
  (the article's mode 3 of the class 120 stores 81 % of its strain energy in the axle).

With identical, uncoupled drive trains (the levitating vehicle) each frequency is N-fold and an
eigen-solver may return any basis of it; :func:`localise` rotates a cluster's basis so that each
vector lies in one wheelset as far as the span allows (one generalised eigenproblem per
wheelset). Coupled through the contacts and the vehicle mass the modes are combinations of the
wheelsets' (in or out of phase); the shares then say how much each wheelset takes part.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from torsim.config.layout import DEFAULT_DRIVETRAIN
from torsim.config.parameters import DriveTrain, Vehicle
from torsim.model.drivetrain import chain_matrices


@dataclass(frozen=True)
class Coordinate:
    """One rotational coordinate of the vehicle's stacked drive trains."""

    index: int  # position in the stacked vector
    wheelset: str  # wheelset name (layout order)
    wheelset_index: int
    drivetrain: str  # "default" (the vehicle's [drivetrain]) or a key of [drivetrains]
    inertia: str  # the inertia's name in that drive train

    @property
    def label(self) -> str:
        """``wheelset.inertia``, e.g. ``ws3.right_wheel``."""
        return f"{self.wheelset}.{self.inertia}"


@dataclass(frozen=True)
class ModeLabel:
    """Which wheelset a mode belongs to, by its shape."""

    wheelset: str  # the wheelset with the largest kinetic share
    wheelset_share: float  # that share [-]
    kinetic_shares: tuple[float, ...]  # per wheelset [-], sum 1
    axle_shares: tuple[float, ...]  # per wheelset: strain energy in its axle / total [-]


def wheelset_drivetrains(vehicle: Vehicle) -> list[tuple[str, str, DriveTrain]]:
    """(wheelset name, drive-train name, drive train) per wheelset, in layout order."""
    if vehicle.layout is None:
        return [("ws1", DEFAULT_DRIVETRAIN, vehicle.drivetrain)]
    out = []
    for name, ws in vehicle.layout.wheelsets.items():
        train = (
            vehicle.drivetrain
            if ws.drivetrain == DEFAULT_DRIVETRAIN
            else vehicle.drivetrains[ws.drivetrain]
        )
        out.append((name, ws.drivetrain, train))
    return out


def vehicle_coordinates(vehicle: Vehicle) -> list[Coordinate]:
    """Every drive-train inertia of the vehicle with its wheelset and drive train, stacked."""
    coords: list[Coordinate] = []
    for k, (wheelset, dt_name, train) in enumerate(wheelset_drivetrains(vehicle)):
        for inertia in train.inertias:
            coords.append(Coordinate(len(coords), wheelset, k, dt_name, inertia))
    return coords


def vehicle_chain_matrices(
    vehicle: Vehicle,
) -> tuple[list[Coordinate], np.ndarray, np.ndarray, np.ndarray]:
    """(coordinates, M, K, D) of the levitating vehicle: the drive trains' matrices
    (``chain_matrices``, wheel side) block-diagonal, uncoupled (no contact)."""
    blocks = [chain_matrices(train)[1:] for _, _, train in wheelset_drivetrains(vehicle)]
    mass, stiff, damp = (scipy.linalg.block_diag(*[b[i] for b in blocks]) for i in range(3))
    return vehicle_coordinates(vehicle), mass, stiff, damp


def _wheelset_slices(coords: list[Coordinate]) -> list[np.ndarray]:
    count = max(c.wheelset_index for c in coords) + 1
    return [np.array([c.index for c in coords if c.wheelset_index == k]) for k in range(count)]


def kinetic_shares(vehicle: Vehicle, shape: np.ndarray) -> np.ndarray:
    """Share of the mode's kinetic energy in each wheelset's drive train [-] (sum 1)."""
    coords = vehicle_coordinates(vehicle)
    phi = np.asarray(shape)
    if phi.shape != (len(coords),):
        raise ValueError(f"shape has {phi.shape} entries; expected ({len(coords)},)")
    inertia = np.concatenate(
        [list(t.reflected_inertias().values()) for _, _, t in wheelset_drivetrains(vehicle)]
    )
    energy = inertia * np.abs(phi) ** 2
    per_wheelset = np.array([energy[s].sum() for s in _wheelset_slices(coords)])
    return per_wheelset / per_wheelset.sum()


def axle_shares(vehicle: Vehicle, shape: np.ndarray) -> np.ndarray:
    """Share of the mode's strain energy stored in each wheelset's axle spring [-]; zeros for
    a rigid-body motion."""
    phi = np.asarray(shape)
    index = {(c.wheelset_index, c.inertia): c.index for c in vehicle_coordinates(vehicle)}
    total, axle_energy = 0.0, []
    for k, (_, _, train) in enumerate(wheelset_drivetrains(vehicle)):
        for name, (a, b, stiffness, _) in train.reflected_springs().items():
            energy = stiffness * abs(phi[index[(k, a)]] - phi[index[(k, b)]]) ** 2
            total += energy
            if name == train.axle:
                axle_energy.append(energy)
    axles = np.array(axle_energy)
    return axles / total if total > 0 else np.zeros_like(axles)


def label_mode(vehicle: Vehicle, shape: np.ndarray) -> ModeLabel:
    """The wheelset a mode belongs to (largest kinetic share) and its shares."""
    names = [w for w, _, _ in wheelset_drivetrains(vehicle)]
    kin = kinetic_shares(vehicle, shape)
    k = int(np.argmax(kin))
    return ModeLabel(
        names[k],
        float(kin[k]),
        tuple(map(float, kin)),
        tuple(map(float, axle_shares(vehicle, shape))),
    )


def localisation_matrices(vehicle: Vehicle) -> tuple[np.ndarray, list[np.ndarray]]:
    """(M, [M_k per wheelset]) for :func:`localise`: the stacked mass matrix and its
    restriction to each wheelset's coordinates (zero elsewhere); computed once by a caller
    that localises many times (the stability map)."""
    coords, mass, _, _ = vehicle_chain_matrices(vehicle)
    blocks = []
    for s in _wheelset_slices(coords):
        mk = np.zeros_like(mass)
        mk[np.ix_(s, s)] = mass[np.ix_(s, s)]
        blocks.append(mk)
    return mass, blocks


def localise(vehicle: Vehicle, shapes: np.ndarray, matrices=None) -> np.ndarray:
    """A basis of the span of ``shapes`` (columns; a cluster of equal or close frequencies)
    whose vectors each lie in one wheelset as far as the span allows.

    For each wheelset in turn the vector of the (remaining) span with the largest kinetic
    share there: the top eigenvector of (Φᵀ M_k Φ, Φᵀ M Φ), M_k the mass matrix restricted to
    wheelset k; the span is then reduced by it (M-orthogonally) and the next wheelset taken.
    ``matrices``: :func:`localisation_matrices` of the vehicle, if the caller has them.
    Returns as many columns as ``shapes`` has, each scaled to max |entry| = 1. Complex shapes
    (eigenvectors of a damped system, analysis/stability.py) use the Hermitian forms Φᴴ M_k Φ."""
    mass, blocks = matrices if matrices is not None else localisation_matrices(vehicle)
    phi = np.asarray(shapes)
    phi = phi if np.iscomplexobj(phi) else phi.astype(float)  # complex: a damped system's
    if phi.ndim != 2 or phi.shape[0] != len(mass):
        raise ValueError(f"shapes must be ({len(mass)}, m); got {phi.shape}")
    basis, out = phi.copy(), []
    for _ in range(phi.shape[1]):
        best: tuple[float, np.ndarray, np.ndarray] | None = None
        for mk in blocks:
            adj = basis.conj().T  # the transpose for real shapes (the same numbers)
            vals, vecs = scipy.linalg.eigh(adj @ mk @ basis, adj @ mass @ basis)
            if best is None or vals[-1] > best[0]:
                best = (vals[-1], basis @ vecs[:, -1], vecs)
        if best is None:  # a vehicle always has a wheelset
            raise ValueError("the vehicle has no wheelset coordinates")
        _, vec, vecs = best
        out.append(vec / vec[np.argmax(np.abs(vec))])
        basis = basis @ vecs[:, :-1]  # the rest of the span, M-orthogonal to the chosen vector
    return np.column_stack(out)


def wheelset_torsion_modes(vehicle: Vehicle, shapes: np.ndarray) -> list[int]:
    """Index (column of ``shapes``) of each wheelset's torsion mode, in wheelset order: the
    assignment of one mode per wheelset that maximises the summed axle shares (the single
    wheelset's criterion, ``modal.wheelset_mode``, per wheelset)."""
    phi = np.asarray(shapes)
    shares = np.column_stack([axle_shares(vehicle, phi[:, m]) for m in range(phi.shape[1])])
    rows, cols = linear_sum_assignment(-shares)  # rows: wheelsets, cols: modes
    return [int(c) for _, c in sorted(zip(rows, cols, strict=True))]


def clusters(values: np.ndarray, tol: float) -> list[np.ndarray]:
    """Indices of ``values`` (real or complex) grouped where they lie within ``tol`` relative
    (|a − b| ≤ tol · max(|a|, 1)) of a group's first member, in order of appearance."""
    vals = np.asarray(values)
    left, out = list(range(len(vals))), []
    while left:
        first = left[0]
        scale = tol * max(abs(vals[first]), 1.0)
        group = [k for k in left if abs(vals[k] - vals[first]) <= scale]
        out.append(np.array(group))
        left = [k for k in left if k not in group]
    return out


def localise_clusters(vehicle: Vehicle, values: np.ndarray, shapes: np.ndarray, tol: float):
    """``shapes`` (columns, one per value) with each cluster of equal ``values`` (within
    ``tol``, :func:`clusters`) replaced by its localised basis (:func:`localise`); a value
    alone keeps its shape as it is (bit for bit: a single wheelset is untouched)."""
    out = np.array(shapes, copy=True)
    for group in clusters(values, tol):
        if len(group) > 1:
            out[:, group] = localise(vehicle, out[:, group])
    return out


def levitating_modes(vehicle: Vehicle, cluster_tol: float = 1e-6):
    """(ω² [1/s²] ascending, shapes as columns) of the levitating, uncoupled drive trains, each
    cluster of equal frequencies (relative ``cluster_tol``) localised per wheelset
    (:func:`localise_clusters`); a single wheelset's are ``scipy.linalg.eigh``'s as they are."""
    _, mass, stiff, _ = vehicle_chain_matrices(vehicle)
    omega2, vectors = scipy.linalg.eigh(stiff, mass)
    freq = np.sqrt(np.clip(omega2, 0.0, None))
    freq[rigid_body(omega2)] = 0.0  # rigid-body modes: one cluster
    return omega2, localise_clusters(vehicle, freq, vectors, cluster_tol)


def rigid_body(omega2: np.ndarray) -> np.ndarray:
    """Which of the eigenvalues ``omega2`` [1/s²] are rigid-body motions (a mask): ω below
    1e-3 of the largest ω (at least 1 rad/s) — round-off of a zero eigenvalue."""
    omega = np.sqrt(np.clip(omega2, 0.0, None))
    return omega < 1e-3 * max(omega.max(), 1.0)


def localise_eigenpairs(vehicle: Vehicle, values: np.ndarray, shapes: np.ndarray, matrices=None):
    """A family of eigenvalues and shapes (columns, the angle part) of a linearised vehicle —
    the N modes that come from one N-fold mode of the levitating drive trains — as its
    localised basis U = Φ T (:func:`localise`) and each U column's own eigenvalue: the
    diagonal of the family's matrix in that basis, T⁻¹ Λ T (A U = U T⁻¹ Λ T; the trace, the
    family's sum of eigenvalues, is kept). For an exactly multiple eigenvalue (uncoupled
    identical wheelsets) that is the eigenvalue itself; for wheelsets coupled weakly (through
    the vehicle mass) each wheelset's mode without the coupling, to first order; for modes
    already localised (different loads) their own eigenvalues up to the coupling squared over
    their distance. One column is returned as it is (bit for bit). ``matrices``: as
    :func:`localise`."""
    lam = np.array(values, dtype=complex, copy=True)
    phi = np.array(shapes, dtype=complex, copy=True)
    if phi.shape[1] < 2:
        return lam, phi
    local = localise(vehicle, phi, matrices)
    t = np.linalg.lstsq(phi, local, rcond=None)[0]
    return np.diag(np.linalg.solve(t, np.diag(lam) @ t)), local
