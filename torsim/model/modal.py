"""Modal analysis of the levitating drive train and identification of unknown inertias.

The article's Table 3 gives the eigenfrequencies of the free drive train (no contact), Table 1
the stiffnesses and damping rates, but no inertias. :func:`identify_inertias` recovers them:
with the table's springs and equal wheel inertias there are five unknowns for five non-zero
frequencies. The problem has several exact solutions; only the family in which the rotor carries
by far the largest reflected inertia is physical (a ~1.4 MW traction motor has ~20 kg m² of its
own, ×i² ≈ 460 kg m² on the wheel side), see :func:`choose_physical`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import exudyn as exu
import numpy as np
import scipy.linalg
from scipy.optimize import least_squares

from torsim.config.parameters import DriveTrain
from torsim.model.drivetrain import build_levitating, chain_matrices


@dataclass
class ModalResult:
    """Eigen-analysis of the levitating drive train, modes sorted by undamped frequency."""

    coordinates: list[str]
    frequencies_hz: list[float]  # undamped eigenfrequencies [Hz]
    damped_frequencies_hz: list[float]  # damped eigenfrequencies [Hz]
    damping_ratios: list[float]  # modal damping ratios [-] (0 for the rigid-body mode)
    mode_shapes: list[list[float]]  # per mode: amplitude per coordinate, max |amplitude| = 1

    def to_dict(self) -> dict:
        return asdict(self)


def _normalise(vec: np.ndarray) -> np.ndarray:
    """Scale so that the largest-magnitude entry is +1 (the article's 'standardised' amplitudes)."""
    k = int(np.argmax(np.abs(vec)))
    return vec / vec[k]


def modal_analysis(drivetrain: DriveTrain) -> ModalResult:
    """Undamped and damped modes of the free drive train from Exudyn's eigenvalue solver."""
    _, mbs, handles = build_levitating(drivetrain)
    omega2, vectors = exu.solver.ComputeODE2Eigenvalues(mbs, useAbsoluteValues=True)
    order = np.argsort(omega2)
    omega2, vectors = np.asarray(omega2)[order], np.asarray(vectors)[:, order]
    idx = [handles.ode2[n] for n in handles.names]
    omega = np.sqrt(np.clip(omega2, 0.0, None))
    omega[omega < 1e-3 * max(omega.max(), 1.0)] = 0.0  # rigid-body mode: numerically ~1e-5 rad/s

    lam, _ = exu.solver.ComputeODE2Eigenvalues(
        mbs, computeComplexEigenvalues=True, useAbsoluteValues=False
    )
    lam = np.asarray(lam)
    damped, ratios = [], []
    for w in omega:
        if w == 0.0:
            damped.append(0.0)
            ratios.append(0.0)
            continue
        # each oscillating mode is a conjugate pair; pick the one with |λ| nearest ω (Im ≥ 0)
        cand = lam[lam.imag >= 0]
        j = int(np.argmin(np.abs(np.abs(cand) - w)))
        damped.append(float(cand[j].imag / (2 * math.pi)))
        ratios.append(float(-cand[j].real / abs(cand[j])))
    shapes = [_normalise(vectors[idx, m]).tolist() for m in range(len(omega))]
    return ModalResult(
        coordinates=handles.names,
        frequencies_hz=(omega / (2 * math.pi)).tolist(),
        damped_frequencies_hz=damped,
        damping_ratios=ratios,
        mode_shapes=shapes,
    )


def axle_energy_share(shape: dict[str, float], drivetrain: DriveTrain) -> float:
    """Share of a mode's strain energy stored in the axle spring (``drivetrain.axle``) [-];
    ``shape``: the mode's amplitude per inertia name. Zero for the rigid-body mode."""
    energy = {
        name: k * (shape[a] - shape[b]) ** 2
        for name, (a, b, k, _) in drivetrain.reflected_springs().items()
    }
    total = sum(energy.values())
    return energy[drivetrain.axle] / total if total > 0 else 0.0


def wheelset_mode(modal: ModalResult, drivetrain: DriveTrain) -> int:
    """Index of the wheelset torsion mode in ``modal``: the elastic mode that stores the largest
    share of its strain energy in the axle spring (``axle_energy_share``). For the class 120
    that is the article's mode 3, 50.76 Hz, with 81 % of its strain energy in the axle (the
    21 Hz mode has 19 %); for a drive whose gear sits on the axle it is the far wheel swinging
    against the rest. Chosen by shape, not by position, so that any topology finds its own."""
    shares = [
        axle_energy_share(dict(zip(modal.coordinates, shape, strict=True)), drivetrain)
        for shape in modal.mode_shapes
    ]
    return int(np.argmax(shares))


def frequencies_scipy(mass: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """Undamped eigenfrequencies [Hz] of K φ = ω² M φ by scipy (sorted)."""
    w2 = scipy.linalg.eigh(stiffness, mass, eigvals_only=True)
    return np.sqrt(np.clip(w2, 0.0, None)) / (2 * math.pi)


# ----------------------------------------------------------------------------- identification


@dataclass
class InertiaSolution:
    """One set of inertias [kg m^2, wheel side] reproducing the target frequencies."""

    inertias: dict[str, float]
    frequencies_hz: list[float]
    residuals_hz: list[float]
    max_abs_residual_hz: float
    physical: bool


def identify_inertias(
    drivetrain: DriveTrain,
    targets_hz: list[float],
    equal: list[tuple[str, ...]] | None = None,
    bounds: tuple[float, float] = (0.1, 5000.0),
    starts: int = 60,
    seed: int = 1,
) -> list[InertiaSolution]:
    """All distinct inertia sets whose non-zero eigenfrequencies match ``targets_hz``.

    The springs of ``drivetrain`` are kept; each group in ``equal`` (default: the two wheels)
    shares one unknown, every other inertia is its own unknown. The number of unknowns must equal
    the number of targets. Multi-start least squares in log-space within ``bounds`` [kg m^2];
    solutions with a residual below 1e-6 Hz are kept, duplicates merged, sorted by rotor inertia
    (largest first). Nothing is chosen here: see :func:`choose_physical`.
    """
    names, _, stiffness, _ = chain_matrices(drivetrain)
    if equal is None:
        equal = [(drivetrain.right_wheel, drivetrain.left_wheel)]
    groups: list[list[str]] = [list(g) for g in equal]
    grouped = {n for g in groups for n in g}
    groups += [[n] for n in names if n not in grouped]
    if len(groups) != len(targets_hz):
        raise ValueError(
            f"{len(groups)} unknown inertias but {len(targets_hz)} target frequencies; "
            "they must be equal"
        )
    pos = {n: i for i, n in enumerate(names)}
    target = np.sort(np.asarray(targets_hz, float))

    def expand(logj: np.ndarray) -> np.ndarray:
        j = np.empty(len(names))
        for g, lj in zip(groups, logj, strict=True):
            for n in g:
                j[pos[n]] = math.exp(lj)
        return j

    def residual(logj: np.ndarray) -> np.ndarray:
        f = frequencies_scipy(np.diag(expand(logj)), stiffness)[1:]
        return (f - target) / target

    rng = np.random.default_rng(seed)
    lo, hi = math.log(bounds[0]), math.log(bounds[1])
    found: list[np.ndarray] = []
    for _ in range(starts):
        x0 = rng.uniform(lo, hi, len(groups))
        sol = least_squares(residual, x0, bounds=(lo, hi), xtol=1e-15, ftol=1e-15, gtol=1e-15)
        if np.max(np.abs(sol.fun)) > 1e-7:
            continue
        j = expand(sol.x)
        if not any(np.allclose(j, k, rtol=1e-4) for k in found):
            found.append(j)
    solutions = []
    for j in found:
        f = frequencies_scipy(np.diag(j), stiffness)
        res = f[1:] - target
        inertias = {n: float(j[pos[n]]) for n in names}
        solutions.append(
            InertiaSolution(
                inertias=inertias,
                frequencies_hz=f.tolist(),
                residuals_hz=res.tolist(),
                max_abs_residual_hz=float(np.max(np.abs(res))),
                physical=is_physical(inertias, drivetrain.motor),
            )
        )
    solutions.sort(key=lambda s: -s.inertias[drivetrain.motor])
    return solutions


def is_physical(inertias: dict[str, float], motor: str) -> bool:
    """The rotor is the largest reflected inertia, at least twice any other."""
    others = [v for k, v in inertias.items() if k != motor]
    return inertias[motor] >= 2.0 * max(others)


def choose_physical(solutions: list[InertiaSolution]) -> InertiaSolution | None:
    """The physical solution: rotor ≥ 2× every other inertia; of several, the largest rotor."""
    physical = [s for s in solutions if s.physical]
    return physical[0] if physical else None


@dataclass
class VehicleMode:
    """One mode of a vehicle's levitating drive trains, assigned to its wheelset by shape."""

    frequency_hz: float  # undamped [Hz]
    wheelset: str  # the wheelset whose drive train carries the mode
    share: float  # share of the mode's kinetic energy in that drive train [-]
    axle_energy_share: float  # share of its strain energy in that wheelset's axle spring [-]
    wheelset_torsion: bool  # the wheelset torsion mode of that wheelset
    shape: dict[str, float]  # amplitude per inertia of the wheelset, max |amplitude| = 1

    def to_dict(self) -> dict:
        return asdict(self)


def vehicle_modes(vehicle, cluster_tol: float = 1e-6) -> list[VehicleMode]:
    """The modes of a vehicle's levitating drive trains (no contact: uncoupled), each assigned
    to its wheelset by shape (torsim.model.vehicle_modes).

    Identical drive trains give N-fold eigenfrequencies, and an eigen solver returns any basis
    of such an eigenspace — mixtures of the wheelsets. Each cluster of frequencies within
    ``cluster_tol`` (relative) is therefore localised (``vehicle_modes.levitating_modes``: per
    wheelset the vector of the span with the largest kinetic share there) and reported at the
    cluster's mean frequency; a mode belongs to the wheelset with the largest kinetic share
    (``label_mode``), and the torsion mode of each wheelset is the assignment of one mode per
    wheelset with the largest axle strain-energy shares (``wheelset_torsion_modes``: the single
    drive train's criterion, :func:`wheelset_mode`, per wheelset)."""
    from torsim.model import vehicle_modes as vm

    coords = vm.vehicle_coordinates(vehicle)
    omega2, vectors = vm.levitating_modes(vehicle, cluster_tol)
    freq = np.sqrt(np.clip(omega2, 0.0, None)) / (2.0 * np.pi)
    freq[vm.rigid_body(omega2)] = 0.0
    shapes = [vectors[:, k] for k in range(vectors.shape[1])]
    freqs = [0.0] * len(freq)
    for group in vm.clusters(freq, cluster_tol):  # the clusters levitating_modes localised
        for k in group:
            freqs[k] = float(freq[group].mean())
    elastic = [k for k, f in enumerate(freqs) if f > 0.0]
    torsion = vm.wheelset_torsion_modes(vehicle, np.column_stack([shapes[k] for k in elastic]))
    torsion_modes = {elastic[c] for c in torsion}
    modes = []
    for k, (f, shape) in enumerate(zip(freqs, shapes, strict=True)):
        label = vm.label_mode(vehicle, shape)
        j = [c.wheelset for c in coords].index(label.wheelset)
        own = [c for c in coords if c.wheelset == label.wheelset]
        local = _normalise(np.array([shape[c.index] for c in own]))
        modes.append(
            VehicleMode(
                f,
                label.wheelset,
                label.wheelset_share,
                label.axle_shares[coords[j].wheelset_index] if f > 0.0 else 0.0,
                k in torsion_modes,
                {c.inertia: float(v) for c, v in zip(own, local, strict=True)},
            )
        )
    return modes
