"""Stability map: damping of every drive-train mode at each steady operating point of the
adhesion curve (issue: where does the 50 Hz wheelset mode become unstable?).

At vehicle speed V and a steady slip velocity w0 of both wheels (same rail), the coupled system
— drive train, both Polach contacts, the vehicle mass (unless the speed is held), the PT2 motor
and optionally the slip control's rotation-speed P loop — is linearised about the steady
operating point and its eigenvalues λ give, per mode, the damped frequency Im λ / 2π and the
damping ratio ζ = −Re λ / |λ|.

Linearised contact: δF_j = ∂F/∂w (r δω_j − δV) + ∂F/∂V δV — taken from the simulation's own
coupling Jacobian at the operating point (:func:`contact_jacobian`: the one contact kernel,
torsim/model/contact/kernel.py, of the law ``contact.law`` or a factory), divided by the masses.
Beyond the adhesion maximum ∂F/∂w < 0: the contact then acts on each wheel as a negative
damper r²·|∂F/∂w| — the mechanism of the article's torsional vibration. A law without a
falling branch (FASTSIM, Kalker's linear law) never gives ∂F/∂w < 0: its map stays stable.

Transient creep (``relaxation_length`` σ given, the vehicle's ``contact.transient``): each
wheel's creepage is a state, σ δξ' = r δω − δV − V_reg δξ − (V/V_reg) ξ0 δV with ξ0 = w0/V_reg,
and F = F(ξ, V_reg ξ) — the steady law at the patch's creepage and slip velocity (coupling.py):
δF = dF/dξ δξ + ∂F/∂V δV. The contact is then a spring r²·(dF/dξ)/σ in series with the
steady law's damper r²·(dF/dξ)/V_reg: at the wheelset mode's 50 Hz and low speed (ωσ/V ≳ 1) the
spring takes over, the contact damps — or, right of the maximum, excites — the mode less and
stiffens it. With σ → 0 this is the steady matrix.

Controller option (``control=True``): the rotation-speed controller M_set = k_P (ω_set − ω_rotor)
with its set value frozen at the operating point, acting continuously through the PT2 — an
approximation of the sampled (1 ms), switching Schwartz control, which is not linear. Without
it the motor torque is constant (open loop).

Modes are tracked by mode shape, not by sorting: the elastic modes of the levitating chain are
the reference at the largest slip of the grid; from there towards smaller slips each mode is
matched to the eigenvector whose angle part has the largest modal assurance criterion (MAC) with
the previous point's, by an optimal assignment. Overdamped modes (real λ) report frequency 0
and ζ ≥ 1.

**A vehicle of N driven wheelsets** (a ``[layout]``, e.g. ``br120_loco``; docs/stability.md):
the whole vehicle is linearised — every drive train (stacked as torsim.model.vehicle_modes
stacks them), the 2N contacts each at its own normal load, one vehicle speed V carrying N × the
per-axle train share, one PT2 per motor and one speed P loop per controller group — about one
**operating point: every wheelset at the same slip velocity w0** (all wheels turning at one
speed, the map's abscissa), each on its own adhesion curve at its own load; the loads are those
of the axle-load transfer (torsim/model/load_transfer.py) under the traction the wheelsets then
carry (a fixed point: the loads depend on the forces, the forces on the loads), with the
vehicle accelerating by the force surplus (0 with a held speed), as the simulation's steady
start (Simulation._initial_loads). Why not an equal traction share per motor: the most unloaded
wheelset's force has a lower maximum, so an equal share has no steady point for it beyond that
force — the falling branches of the others, where the map is about, would never be reached. At
one slip velocity every wheelset meets its own maximum and its own critical slip, in the units
a test engineer reads off a wheelset's slip. The loads are held at the operating point in the
linearisation (δQ = 0: the pitch balance is quasi-static, the simulation updates it once per 1
ms sample). A controller group of two motors acts on its fastest motor (torsim/run/sampler.py); at
one slip velocity its motors turn equally and that maximum has two one-sided derivatives — the
linearisation takes their mean, the mean of the group's rotor speeds. Modes: the levitating
vehicle's, each cluster of equal frequencies localised per wheelset
(``vehicle_modes.levitating_modes``, the numbering of ``torsim modal --vehicle``). At each
point each family (the N modes of one N-fold levitating frequency) takes the eigenvectors that
lie in the span of its previous shapes; those with eigenvalues within ``LOCALISE_TOL`` of each
other are localised per wheelset the same way, each localised vector with its own eigenvalue
(``vehicle_modes.localise_eigenpairs``), and matched to the family's modes by MAC
(``_track_families``). Why: identical wheelsets at one point have an N-fold eigenvalue, or one
split only by the weak coupling through the vehicle mass (≲ 4e-4 relative), whose eigenvectors
are any mixtures of the wheelsets (in and out of phase); the localised vector is the wheelset's
own mode. Each wheelset's torsion mode is the one of its levitating drive train
(``vehicle_modes.wheelset_torsion_modes``), tracked by shape; ``wheelset_share`` says how much
of the tracked (localised) shape's kinetic energy lies in that wheelset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from torsim.config.parameters import Vehicle
from torsim.config.scenario import WHEELS
from torsim.errors import TorsimInputError
from torsim.model import vehicle_modes as vm
from torsim.model.contact.kernel import DIRECTLY_DRIVEN, SIDES, creep_rates, side_wheels
from torsim.model.contact.laws import (
    ContactLaw,
    ContactLawFactory,
    contact_forces,
    law_label,
    make_contact_law,
    require_transient,
)
from torsim.model.contact.patch import adhesion_maximum as search_adhesion_maximum
from torsim.model.contact.patch import contact_patch, regularised_speed, resolve_condition
from torsim.model.contact.scaling import load_scaling
from torsim.model.load_transfer import fixed_point
from torsim.model.modal import axle_energy_share
from torsim.model.resistance import resistance_coefficients, resistance_force
from torsim.model.wheelsets import Wheelsets, vehicle_wheelsets
from torsim.run.coupling import (
    CouplingLayout,
    CreepRelaxation,
    UniformRail,
    WheelLoads,
    coupling_functions,
    coupling_layout,
)

OPERATING_POINT = (
    "every wheelset at the same slip velocity w0, each at its own wheel load from the "
    "axle-load transfer under the traction it then carries"
)
# relative: a family's eigenvalues this close are localised together. Identical wheelsets
# coupled through the vehicle mass split by ≲ 4e-4 (br120_loco, 20 km/h, the 21 Hz family at
# small slip); eigenvalues further apart (different loads; an overdamped mode's two real ones)
# have their own, already localised eigenvectors: mixing them would make a "own eigenvalue"
# out of unrelated ones.
LOCALISE_TOL = 1e-2


@dataclass(frozen=True)
class StateIndex:
    """The one index map of the state matrix: where each state and each contact's rows sit.

    States, in order: the angles φ of all inertias (drive trains stacked wheelset by wheelset,
    ``vehicle_modes.vehicle_coordinates``), their speeds ω, the vehicle speed V (unless held),
    one creepage ξ per contact (transient creep), then M and dM/dt of each motor. Contacts: two
    per wheelset, directly then indirectly driven (the drive train's right/left wheel), as the
    coupling's contact table.
    """

    coordinates: int  # number of inertias n (φ at 0 … n−1, ω at n … 2n−1)
    wheel: tuple[int, ...]  # per contact: its wheel's coordinate
    contact_wheelset: tuple[int, ...]  # per contact: its wheelset
    rotor: tuple[int, ...]  # per wheelset: its rotor's coordinate
    vehicle: int  # index of V, −1 with a held speed
    creep: tuple[int, ...]  # per contact: index of ξ, −1 for the steady law
    motor: tuple[int, ...]  # per wheelset: index of M (dM/dt at +1)
    size: int
    labels: tuple[str, ...]


def state_index(vehicle: Vehicle, hold_speed: bool, transient: bool) -> StateIndex:
    """The :class:`StateIndex` of ``vehicle`` (one wheelset without a layout: today's states)."""
    coords = vm.vehicle_coordinates(vehicle)
    trains = vm.wheelset_drivetrains(vehicle)
    single = len(trains) == 1
    at = {(c.wheelset_index, c.inertia): c.index for c in coords}
    n = len(coords)
    wheel, contact_ws, rotor = [], [], []
    for j, (_, _, train) in enumerate(trains):
        rotor.append(at[(j, train.motor)])
        for side in side_wheels(train):
            wheel.append(at[(j, side)])
            contact_ws.append(j)
    nv = 0 if hold_speed else 1
    first_creep = 2 * n + nv
    creep = [first_creep + k if transient else -1 for k in range(len(wheel))]
    first_motor = first_creep + (len(wheel) if transient else 0)
    motor = [first_motor + 2 * j for j in range(len(trains))]
    name = [c.inertia if single else c.label for c in coords]
    labels = [f"phi:{x}" for x in name] + [f"omega:{x}" for x in name]
    labels += [] if hold_speed else ["V"]
    if transient:  # contact k = 2 × wheelset + side; the side's name as the TOML writes it
        side_name = [WHEELS[k % len(SIDES)] for k in range(len(wheel))]
        labels += [
            f"xi:{side_name[k]}" if single else f"xi:{trains[contact_ws[k]][0]}.{side_name[k]}"
            for k in range(len(wheel))
        ]
    labels += ["M", "dM"] if single else [f"{x}:{w}" for w, _, _ in trains for x in ("M", "dM")]
    return StateIndex(
        n,
        tuple(wheel),
        tuple(contact_ws),
        tuple(rotor),
        -1 if hold_speed else 2 * n,
        tuple(creep),
        tuple(motor),
        first_motor + 2 * len(trains),
        tuple(labels),
    )


@dataclass(frozen=True)
class OperatingPoint:
    """The steady point a vehicle is linearised about (module docstring: one slip velocity).
    Per contact: arrays indexed by (wheelset, side) — side 0 the directly driven wheel
    (``kernel.SIDES``), contact k = 2 × wheelset + side in the flat order of the coupling."""

    speed: float  # V [m/s]
    slip: float  # w0 of every wheel [m/s]
    loads: np.ndarray  # Q of each wheel, per wheelset [N]
    factors: np.ndarray  # λ = Q / Q0 per (wheelset, side) [-] (Q0: the law's patch load)
    forces: np.ndarray  # F per (wheelset, side) [N]
    slopes: np.ndarray  # ∂F/∂w per (wheelset, side) at its load [N s/m] (laws.contact_forces)
    acceleration: float  # of the vehicle [m/s²] (0 with a held speed)


def _transfer(vehicle: Vehicle, wheelsets: Wheelsets):
    """(A, b, c) of Q = Q_static + A F + b Z + c a, or None without load transfer."""
    from torsim.model.load_transfer import transfer_matrix

    layout = vehicle.layout
    if layout is None or layout.load_transfer.model == "off" or wheelsets.count < 2:
        return None
    return transfer_matrix(layout)


def _loads_under(vehicle, wheelsets, transfer, traction, speed, hold_speed):
    """Q per wheelset [N] (rows; columns: points) under ``traction`` per wheelset [N]: the
    pitch balance (load_transfer.transfer_matrix) with the drawbar pull Z = ΣF − m a −
    R m / m_train and a = (ΣF − N R_axle) / (N m_axle), 0 with a held speed — the same
    quantities as the simulation's steady start (Simulation._initial_loads, axle_loads.py)."""
    from torsim.model.load_transfer import drawbar_pull

    a_mat, b_vec, c_vec = transfer
    train, n = vehicle.train, wheelsets.count
    per_axle = resistance_force(speed, *resistance_coefficients(train))
    total = traction.sum(axis=0)
    accel = 0.0 if hold_speed else (total - per_axle * n) / (train.mass_per_axle * n)
    z = drawbar_pull(total, accel, vehicle.layout, train.mass, per_axle * train.driven_axles)
    static = np.asarray(wheelsets.loads, dtype=float).reshape((n,) + (1,) * (traction.ndim - 1))
    b_vec = b_vec.reshape(static.shape)
    c_vec = c_vec.reshape(static.shape)
    return static + a_mat @ traction + b_vec * z + c_vec * accel, accel


def _fixed_point_loads(vehicle, wheelsets, loads, traction, speed, hold_speed, rtol, lifted=None):
    """(Q, a): the loads per wheelset [N] (rows; columns: points) with Q = Q(F(Q)) — from
    ``loads`` (the static ones), ``traction(Q)`` the tangential force per wheelset [N] at
    loads Q, iterated (:func:`_loads_under`) until Q moves by ≤ ``rtol`` of its largest
    value (at most 60 steps); the static loads and a = 0 without load transfer. ``lifted``:
    the message of the ValueError raised when a load drops to ≤ 0 (None: no check)."""
    transfer, accel = _transfer(vehicle, wheelsets), 0.0
    if transfer is None:
        return loads, accel

    def step(state):  # (Q, a) → the next
        new, accel = _loads_under(
            vehicle, wheelsets, transfer, traction(state[0]), speed, hold_speed
        )
        if lifted is not None and not (new > 0).all():
            raise ValueError(lifted)
        return new, accel

    def converged(new, old):
        return np.max(np.abs(new[0] - old[0])) <= rtol * np.max(old[0])

    return fixed_point(step, (loads, accel), converged, 60)


def operating_point(
    vehicle: Vehicle, law: ContactLaw, speed: float, slip: float, hold_speed: bool = False
) -> OperatingPoint:
    """Every wheel at slip velocity ``slip`` [m/s] at vehicle speed ``speed`` [m/s], each at
    its own load: static, or with load transfer the fixed point Q = Q(F(Q)) (iterated: the
    load moves by ≲ 20 % of a force's share, so each step shrinks the error ~5-fold)."""
    ws = vehicle_wheelsets(vehicle)
    q0 = law.patch.load
    w = np.full((ws.count, len(SIDES)), float(slip))  # (wheelset, side)

    def traction(loads):
        return contact_forces(law, w, speed, 1.0, (loads / q0)[:, None])[0].sum(axis=1)

    lifted = f"at w0 = {slip:g} m/s the traction lifts a wheelset off the rail (load transfer)"
    loads, accel = _fixed_point_loads(
        vehicle, ws, np.asarray(ws.loads, dtype=float), traction, speed, hold_speed, 1e-13, lifted
    )
    factors = np.broadcast_to((loads / q0)[:, None], w.shape).copy()
    forces, slopes, _ = contact_forces(law, w, speed, 1.0, factors)
    return OperatingPoint(speed, float(slip), loads, factors, forces, slopes, float(accel))


def contact_jacobian(
    vehicle: Vehicle,
    law: ContactLaw,
    point: OperatingPoint,
    hold_speed: bool = False,
    relaxation_length: float | None = None,
) -> tuple[np.ndarray, CouplingLayout]:
    """The coupling's Jacobian −∂f/∂q_t (f_qt = 1) at the operating point: the simulation's own
    user function (torsim/run/coupling.py) on a rail of the law at C1 = 1, each contact at its load
    factor, every wheel at ``point.slip`` — with transient creep (``relaxation_length`` σ [m])
    its creep coordinates at ξ0 = w0 / V_reg, scaled by C = 1 (the creep rows are then those of
    σ ξ' + V_reg ξ = w divided by σ). Returns (the matrix, the coupling's layout)."""
    ws = vehicle_wheelsets(vehicle)
    transient = relaxation_length is not None
    layout = coupling_layout([0.0] * ws.count, hold_speed, transient)
    loads = None
    if not (point.factors == 1.0).all():  # else the law itself: also a law without creep form
        loads = WheelLoads(2 * ws.count)
        per_contact = np.repeat(point.loads, len(SIDES)).tolist()  # λ = Q / Q0 as point.factors
        loads.set(per_contact, [law.patch.load] * len(per_contact))
    creep = None
    if relaxation_length is not None:
        creep = CreepRelaxation(relaxation_length, 1.0, law.v_min)
    f_roll, c_air, f_grade = resistance_coefficients(vehicle.train)  # per axle, N axles
    functions = coupling_functions(
        vehicle.wheel.radius,
        [UniformRail(law)],
        [lambda t: 0.0] * ws.count,
        (f_roll * ws.count, c_air * ws.count, f_grade * ws.count),
        layout,
        point.speed if hold_speed else None,
        creep,
        loads,
    )
    q_t = [0.0] * layout.size
    for i in layout.contacts.wheel:
        q_t[i] = (point.slip + point.speed) / vehicle.wheel.radius
    if not hold_speed:
        q_t[layout.vehicle] = point.speed
    if creep is not None:
        for c in layout.contacts.creep:
            q_t[c] = point.slip / regularised_speed(point.speed, law.v_min)
    jac = functions.jacobian(None, 0.0, 0, [0.0] * layout.size, q_t, 0.0, 1.0)
    return np.asarray(jac, dtype=float), layout


def state_matrix(
    vehicle: Vehicle,
    law: ContactLaw,
    speed: float,
    slip: float,
    control: bool = True,
    hold_speed: bool = False,
    relaxation_length: float | None = None,
    point: OperatingPoint | None = None,
) -> tuple[np.ndarray, list[str]]:
    """Linear state matrix A at (V = ``speed`` [m/s], w0 = ``slip`` [m/s]) and state names.

    States (:class:`StateIndex`): angles φ and speeds ω of the inertias (wheel side; all
    wheelsets' drive trains, stacked), V (unless held), the creepages ξ of the contacts (with
    transient creep: ``relaxation_length`` σ [m]), M and dM/dt per motor. ``point``: the
    operating point (default :func:`operating_point`: every wheel at ``slip``).

    The contacts, the vehicle's resistance and the creep relaxation enter through the
    coupling's own Jacobian J = −∂f/∂q_t (:func:`contact_jacobian`, the one contact kernel of
    the simulation): the rows of the wheels, the vehicle and the creep states get −J / mass
    (the wheel's inertia J_i, the vehicle's m = N m_axle, σ for a creep state), e.g. per
    contact k on wheel i::

        ω_i' ∋ −r (F_w r δω_i + (F_V − F_w) δV) / J_i,   V' ∋ (F_w r δω_i + (F_V − F_w) δV) / m
    """
    coords_n = vm.vehicle_coordinates(vehicle)
    _, mass, stiff, damp = vm.vehicle_chain_matrices(vehicle)
    idx = state_index(vehicle, hold_speed, relaxation_length is not None)
    ws = vehicle_wheelsets(vehicle)
    n = len(coords_n)
    jinv = 1.0 / np.diag(mass)
    point = point or operating_point(vehicle, law, speed, slip, hold_speed)
    a = np.zeros((idx.size, idx.size))
    a[:n, n : 2 * n] = np.eye(n)
    a[n : 2 * n, :n] = -jinv[:, None] * stiff
    a[n : 2 * n, n : 2 * n] = -jinv[:, None] * damp
    jac, layout = contact_jacobian(vehicle, law, point, hold_speed, relaxation_length)
    # the coupling's coordinates → (the state of their velocity, 1 / their mass)
    states, inv_mass = [], []
    table = layout.contacts
    for k, wheel in enumerate(table.wheel):
        states.append((wheel, n + idx.wheel[k]))
        inv_mass.append(jinv[idx.wheel[k]])
    if not hold_speed:
        states.append((layout.vehicle, idx.vehicle))
        inv_mass.append(1.0 / (vehicle.train.mass_per_axle * ws.count))
    if relaxation_length is not None:
        for k, creep in enumerate(table.creep):
            states.append((creep, idx.creep[k]))
            inv_mass.append(1.0 / relaxation_length)
    rows = [c for c, _ in states]
    cols = [s for _, s in states]
    a[np.ix_(cols, cols)] -= np.asarray(inv_mass)[:, None] * jac[np.ix_(rows, rows)]
    for j, rotor in enumerate(idx.rotor):  # motor torque on the rotor
        a[n + rotor, idx.motor[j]] += jinv[rotor]
    t_i, t_e = vehicle.motor.t_i, vehicle.motor.t_ers
    gain = -vehicle.control.k_p / (t_i * t_e)
    for j, i_m in enumerate(idx.motor):
        a[i_m, i_m + 1] = 1.0
        a[i_m + 1, i_m] = -1.0 / (t_i * t_e)
        a[i_m + 1, i_m + 1] = -t_i / (t_i * t_e)
        if control:  # the group's set value from the mean of its rotor speeds (docstring)
            group = ws.groups[ws.group_of(j)]
            for g in group:
                a[i_m + 1, n + idx.rotor[g]] += gain if len(group) == 1 else gain / len(group)
    return a, list(idx.labels)


def relaxation_length(vehicle: Vehicle, patch, transient: bool | None = None) -> float | None:
    """σ [m] of the vehicle's transient creep, or None for the steady law."""
    on = vehicle.contact.transient if transient is None else transient
    return (vehicle.contact.relaxation_length or patch.relaxation_length) if on else None


def _mac(u: np.ndarray, v: np.ndarray) -> float:
    num = abs(np.vdot(u, v)) ** 2
    den = (np.vdot(u, u).real * np.vdot(v, v).real) or 1.0
    return float(num / den)


def stability_map(
    vehicle: Vehicle,
    speeds_kmh,
    slips,
    condition: str | None = None,
    control: bool = True,
    hold_speed: bool = False,
    transient: bool | None = None,
    contact_law: str | ContactLawFactory | None = None,
) -> pd.DataFrame:
    """The drive train's modes linearised about steady slip, tracked over slip velocity.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle (drive train, contact, control); with a ``layout`` the whole vehicle, about
        the operating point of :func:`operating_point` (every wheel at one slip velocity).
    speeds_kmh : sequence of float
        Vehicle speeds [km/h].
    slips : sequence of float
        Steady slip velocities of every wheel [m/s].
    condition : str, optional
        Rail condition instead of the vehicle's ``contact.condition``.
    control : bool, default True
        Linearise with the speed controller's feedback.
    hold_speed : bool, default False
        The vehicle speed held constant (a load vehicle) instead of a free vehicle mass.
    transient : bool, optional
        With the creep states (default: the vehicle's ``contact.transient``).
    contact_law : str or callable, optional
        A law's name or factory instead of the vehicle's ``contact.law``.

    Returns
    -------
    pandas.DataFrame
        One row per (speed, slip, mode): ``frequency_hz`` [Hz], ``damping_ratio`` [-],
        ``growth_rate`` [1/s] (> 0 unstable), ``mu`` [-], ``slope`` [N s/m] (docs/stability.md).
        With N > 1 wheelsets also: ``wheelset`` (the levitating mode's), ``wheelset_torsion``
        (that wheelset's torsion mode), ``wheelset_share`` (the tracked shape's kinetic share
        in it [-]), ``wheel_load`` [N] (its wheels' load at the point); ``mu``, ``slope`` and
        ``axle_energy_share`` are that wheelset's.
    """
    patch = contact_patch(vehicle.wheel)
    sigma = relaxation_length(vehicle, patch, transient)
    law = vehicle_law(vehicle, condition, contact_law, patch, transient=sigma is not None)
    ws = vehicle_wheelsets(vehicle)
    single = ws.single
    coords = vm.vehicle_coordinates(vehicle)
    n = len(coords)
    w2, vecs = vm.levitating_modes(vehicle)
    rigid = vm.rigid_body(w2)
    elastic = [k for k in range(len(w2)) if not rigid[k]]
    ref_shapes = [vecs[:, k] for k in elastic]  # lowest first
    mode_names = [f"mode {k + 1}" for k in elastic]  # the numbering of `torsim modal`
    ref_freq = [math.sqrt(max(w2[k], 0)) / (2 * math.pi) for k in elastic]
    if single:
        shares = [
            axle_energy_share(
                dict(zip(vehicle.drivetrain.inertias, shape, strict=True)), vehicle.drivetrain
            )
            for shape in ref_shapes
        ]
        owner = [0] * len(ref_shapes)
    else:
        labels = [vm.label_mode(vehicle, shape) for shape in ref_shapes]
        owner = [ws.names.index(lab.wheelset) for lab in labels]
        shares = [lab.axle_shares[j] for lab, j in zip(labels, owner, strict=True)]
        torsion = set(vm.wheelset_torsion_modes(vehicle, np.column_stack(ref_shapes)))
        matrices = vm.localisation_matrices(vehicle)
        inertia = np.diag(matrices[0])
        wheelset_of = np.array([c.wheelset_index for c in coords])
    slips = np.sort(np.asarray(slips, float))[::-1]  # from the largest slip down
    rows = []
    for kmh in speeds_kmh:
        speed = kmh / 3.6
        previous = [s.astype(complex) for s in ref_shapes]
        for w in slips:
            point = operating_point(vehicle, law, speed, w, hold_speed)
            a, _ = state_matrix(vehicle, law, speed, w, control, hold_speed, sigma, point)
            lam, vec = scipy.linalg.eig(a)
            keep = lam.imag >= -1e-9
            lam, vec = lam[keep], vec[:, keep]
            shapes = [vec[:n, k] for k in range(len(lam))]
            if single:
                cost = np.array([[1.0 - _mac(p, s) for s in shapes] for p in previous])
                mode_idx, eig_idx = linear_sum_assignment(cost)
                tracked = {
                    m: (lam[e], shapes[e], 1.0 - cost[m, e])
                    for m, e in zip(mode_idx, eig_idx, strict=True)
                }
            else:  # by family, localised per wheelset (module docstring)
                tracked = _track_localised(vehicle, previous, lam, shapes, matrices)
            mu: Any  # one wheelset: the law's value; N: an array over the 2N contacts
            slope: Any
            if single:  # the law at the static load (one wheelset, no load transfer)
                mu, slope = law.force(w, speed) / patch.load, law.fast_slopes(w, speed, 1.0)[0]
            else:
                mu, slope = point.forces / point.loads[:, None], point.slopes
            for m, (lam_e, shape, mac) in tracked.items():
                mag = abs(lam_e)
                row = {
                    "speed_kmh": kmh,
                    "slip_velocity": w,
                    "mode": mode_names[m],
                    "reference_frequency_hz": ref_freq[m],
                    "frequency_hz": abs(lam_e.imag) / (2 * math.pi),
                    "damping_ratio": -lam_e.real / mag if mag > 0 else 0.0,
                    "growth_rate": lam_e.real,
                    "mac": mac,
                    "axle_energy_share": shares[m],
                    "mu": mu if single else float(mu[owner[m], DIRECTLY_DRIVEN]),
                    "slope": slope if single else float(slope[owner[m], DIRECTLY_DRIVEN]),
                }
                if not single:
                    j = owner[m]
                    row["wheelset"] = ws.names[j]
                    row["wheelset_torsion"] = m in torsion
                    energy = inertia * np.abs(shape) ** 2  # vm.kinetic_shares, inline
                    row["wheelset_share"] = float(energy[wheelset_of == j].sum() / energy.sum())
                    row["wheel_load"] = float(point.loads[j])
                rows.append(row)
                previous[m] = shape
    return pd.DataFrame(rows).sort_values(["speed_kmh", "mode", "slip_velocity"], ignore_index=True)


def _track_localised(vehicle, previous, lam, shapes, matrices):
    """Per mode m: (eigenvalue, shape, MAC with the previous shape) for a vehicle of N
    wheelsets (module docstring): each cluster of eigenvalues within ``LOCALISE_TOL`` of each
    other localised per wheelset with its own eigenvalues (``vehicle_modes.localise_eigenpairs``),
    then every mode matched by MAC as for one wheelset."""
    lam = np.array(lam, dtype=complex)
    phi = np.column_stack(shapes).astype(complex)
    for group in vm.clusters(lam, LOCALISE_TOL):
        if len(group) < 2:
            continue
        sub = phi[:, group] / np.linalg.norm(phi[:, group], axis=0)
        if np.linalg.svd(sub, compute_uv=False)[-1] < 1e-8:
            # shapes that span less than their number (a defective eigenvalue: the rigid
            # rotations at λ = 0 in open loop) have no basis to rotate; left as they are
            continue
        lam[group], phi[:, group] = vm.localise_eigenpairs(
            vehicle, lam[group], phi[:, group], matrices
        )
    local = [phi[:, k] for k in range(phi.shape[1])]
    cost = np.array([[1.0 - _mac(p, s) for s in local] for p in previous])
    mode_idx, eig_idx = linear_sum_assignment(cost)
    return {m: (lam[e], local[e], 1.0 - cost[m, e]) for m, e in zip(mode_idx, eig_idx, strict=True)}


def wheelset_modes(frame: pd.DataFrame, names=None) -> dict[str, str]:
    """Each wheelset's torsion mode in a stability map, {wheelset: mode}, in the order of
    ``names`` (the wheelsets front to rear; default: by mode number); one wheelset:
    {"ws1": :func:`wheelset_mode`}."""
    if "wheelset_torsion" not in frame:
        return {"ws1": wheelset_mode(frame)}
    torsion = frame[frame["wheelset_torsion"]].drop_duplicates("mode")
    found = dict(zip(torsion["wheelset"], torsion["mode"], strict=True))
    order = list(names) if names is not None else sorted(found, key=lambda w: _number(found[w]))
    return {w: found[w] for w in order if w in found}


def _number(mode: str) -> int:
    return int(mode.split()[-1])


def wheelset_mode(frame: pd.DataFrame) -> str:
    """The wheelset torsion mode of a stability map: the mode whose levitating shape stores the
    largest share of its strain energy in the axle spring (torsim.model.modal.wheelset_mode;
    mode 3 of the class 120)."""
    shares = frame.groupby("mode")["axle_energy_share"].first()
    return str(shares.idxmax()) if len(shares) else ""


def critical_slip(frame: pd.DataFrame, mode: str | None = None) -> dict[float, float | None]:
    """Per speed: the smallest slip velocity [m/s] at which ``mode``'s damping crosses zero
    (linear interpolation), or None if it stays stable over the grid."""
    mode = mode or wheelset_mode(frame)
    out = {}
    for kmh, g in frame[frame["mode"] == mode].groupby("speed_kmh"):
        g = g.sort_values("slip_velocity")
        z, w = g["damping_ratio"].to_numpy(), g["slip_velocity"].to_numpy()
        crossing = None
        for k in range(1, len(z)):
            if z[k - 1] > 0 >= z[k]:
                crossing = float(w[k - 1] + (w[k] - w[k - 1]) * z[k - 1] / (z[k - 1] - z[k]))
                break
        out[float(kmh)] = crossing
    return out


def wheel_load_at(frame: pd.DataFrame, mode: str, speed_kmh: float, slip: float | None):
    """The load [N] of ``mode``'s wheelset at slip velocity ``slip`` [m/s] (linear between
    the map's points), None without a slip or a ``wheel_load`` column (one wheelset)."""
    if slip is None or "wheel_load" not in frame:
        return None
    g = frame[(frame["mode"] == mode) & (frame["speed_kmh"] == speed_kmh)]
    g = g.sort_values("slip_velocity")
    return float(np.interp(slip, g["slip_velocity"], g["wheel_load"]))


def vehicle_law(
    vehicle: Vehicle,
    condition: str | None = None,
    contact_law: str | ContactLawFactory | None = None,
    patch=None,
    transient: bool = False,
) -> ContactLaw:
    """The vehicle's contact law (``contact.law``, or ``contact_law``) on its rail
    (``contact.condition``, or ``condition`` with the vehicle's overrides); ``transient``: one
    that gives its force from a creepage state, else a clear refusal."""
    if vehicle.contact.model == "transient_patch":  # no state matrix: docs/contact.md
        raise TorsimInputError(
            "the stability map linearises a contact law; the transient patch has no "
            "linearisation in the state-matrix sense (its element states are not ODE states): "
            "expected contact.model = 'law' (the patch's growth rate of the wheelset mode comes "
            "from its frequency response: torsim.analysis.response_growth, docs/stability.md)",
            key="contact.model",
        )
    choice = vehicle.contact.law if contact_law is None else contact_law
    law = make_contact_law(
        choice,
        contact_patch(vehicle.wheel) if patch is None else patch,
        resolve_condition(vehicle.contact, condition),
        vehicle.contact,
    )
    return require_transient(law, law_label(choice)) if transient else law


def adhesion_maximum(
    vehicle: Vehicle,
    speed_kmh: float,
    condition: str | None = None,
    w_max: float = 5.0,
    contact_law: str | ContactLawFactory | None = None,
) -> tuple[float, float]:
    """(slip velocity [m/s], μ) of the adhesion maximum at ``speed_kmh`` (grid of 20001
    points up to ``w_max`` [m/s]; a law without a maximum gives the range's end)."""
    law = vehicle_law(vehicle, condition, contact_law)
    w = np.linspace(0.0, w_max, 20001)
    slip, force = search_adhesion_maximum([(law, 1.0)], speed_kmh / 3.6, w)
    return slip, force / law.patch.load


def wheelset_adhesion_maxima(
    vehicle: Vehicle,
    speed_kmh: float,
    condition: str | None = None,
    hold_speed: bool = False,
    contact_law: str | ContactLawFactory | None = None,
    w_max: float = 5.0,
) -> list[tuple[float, float]]:
    """Per wheelset (layout order): (slip velocity [m/s], μ = F/Q) of its adhesion maximum
    along the map's operating points — every wheel at one slip w, the loads those of
    :func:`operating_point` at each w (grid of 20001 points up to ``w_max`` [m/s], the loads'
    fixed point iterated on the whole grid at once, F = λ F(κ w / V_reg, w; Q0) as
    ``laws.contact_forces``). A law without a maximum gives the range's end."""
    law = vehicle_law(vehicle, condition, contact_law)
    ws = vehicle_wheelsets(vehicle)
    speed = speed_kmh / 3.6
    w = np.linspace(0.0, w_max, 20001)
    q0 = law.patch.load
    static = np.repeat(np.asarray(ws.loads, dtype=float)[:, None], w.size, axis=1)
    v_reg = regularised_speed(speed, law.v_min)

    def traction(loads):  # both wheels of a wheelset: one slip, one load
        lam, kappa = load_scaling(loads, q0)
        return 2.0 * lam * law.creep_force_array(kappa * (w / v_reg), w, 1.0)

    loads, _ = _fixed_point_loads(vehicle, ws, static, traction, speed, hold_speed, 1e-12)
    lam, kappa = load_scaling(loads, q0)
    wheel = lam * law.creep_force_array(kappa * (w / v_reg), w, 1.0)
    best = np.argmax(wheel, axis=1)
    return [(float(w[k]), float(wheel[j, k] / loads[j, k])) for j, k in enumerate(best)]


def exudyn_eigenvalues(
    vehicle: Vehicle,
    speed: float,
    slip: float,
    condition: str | None = None,
    relaxation_length: float | None = None,
    contact_law: str | ContactLawFactory | None = None,
) -> np.ndarray:
    """Complex eigenvalues [1/s] of the drive train on the linearised contacts, from Exudyn.

    Open loop and held speed. Steady law: each wheel's contact is the damper r²·∂F/∂w to
    ground, added as the damping matrix of an ObjectGenericODE2 over the two wheels. Transient
    creep (``relaxation_length`` σ [m]): as in the simulation (coupling.py), two creep
    coordinates whose velocities are ξ_R, ξ_L, mass C σ, and the linearised coupling as a
    (non-symmetric) damping matrix over [wheels, creep coordinates]: C σ δξ' = C (r δω − V_reg δξ),
    J δω' = … − r (dF/dξ) δξ. Exudyn's complex eigenvalue solver then linearises the whole system
    itself (the creep coordinates' positions add two zero eigenvalues). The cross-check of
    :func:`state_matrix`.
    """
    import exudyn as exu
    import exudyn.itemInterface as eii

    from torsim.model.drivetrain import add_drivetrain

    law = vehicle_law(vehicle, condition, contact_law, transient=relaxation_length is not None)
    r = vehicle.wheel.radius
    sc = exu.SystemContainer()
    mbs = sc.AddSystem()
    handles = add_drivetrain(mbs, vehicle.drivetrain)
    wheels = [handles.nodes[side] for side in side_wheels(vehicle.drivetrain)]
    if relaxation_length is None:
        c = r**2 * law.fast_slopes(slip, speed, 1.0)[0]
        mass, damping = np.zeros((2, 2)), np.diag([c, c])
    else:
        v_reg = regularised_speed(speed, law.v_min)
        xi0 = slip / v_reg
        creep_law = require_transient(law, type(law).__name__)  # vehicle_law checked it
        vmin2 = law.v_min * law.v_min
        dF_dxi = creep_rates(creep_law.fast_creep_slopes, xi0, speed, 1.0, 1.0, 1.0, vmin2)[0]
        scale = law.patch.kalker_stiffness
        wheels += [mbs.AddNode(eii.Node1D(referenceCoordinates=[0.0])) for _ in range(2)]
        mass = np.diag([0.0, 0.0, scale * relaxation_length, scale * relaxation_length])
        damping = np.zeros((4, 4))  # generalised force = −damping · q_t
        for j in (0, 1):
            damping[j, 2 + j] = r * dF_dxi
            damping[2 + j, j] = -scale * r
            damping[2 + j, 2 + j] = scale * v_reg
    return _contact_eigenvalues(mbs, wheels, mass, damping)


def exudyn_vehicle_eigenvalues(
    vehicle: Vehicle,
    speed: float,
    slopes: np.ndarray,
    hold_speed: bool = True,
) -> np.ndarray:
    """Complex eigenvalues [1/s] of a whole vehicle's drive trains on linearised steady
    contacts, from Exudyn — the independent check of :func:`state_matrix` for N wheelsets
    (open loop, the steady law).

    Every wheelset's drive train as the simulation builds it (``add_drivetrain`` per
    wheelset); one ``ObjectGenericODE2`` over the 2N wheels (contact order of
    :class:`StateIndex`) and — unless ``hold_speed`` — a vehicle node with the mass
    N × ``train.mass_per_axle``, whose damping matrix is the contacts' and the resistance's
    linearisation, generalised force = −D q_t, per contact k on wheel i (v the vehicle)::

        D[i,i] = r² F_w,  D[i,v] = r (F_V − F_w),  D[v,i] = −r F_w,
        D[v,v] = −Σ_k (F_V − F_w) + N ∂F_res/∂V.

    ``slopes``: (2N, 2) of (∂F/∂w, ∂F/∂V) [N s/m] per contact, given by the caller (a test
    takes them by finite differences of the simulation's load-scaled law). Exudyn's complex
    eigenvalue solver then linearises the whole system itself; the vehicle position adds one
    zero eigenvalue.
    """
    import exudyn as exu
    import exudyn.itemInterface as eii

    from torsim.model.drivetrain import add_drivetrain

    r = vehicle.wheel.radius
    ws = vehicle_wheelsets(vehicle)
    sc = exu.SystemContainer()
    mbs = sc.AddSystem()
    wheels = []
    for j, train in enumerate(ws.drivetrains):
        handles = add_drivetrain(mbs, train, ws.prefix(j))
        wheels += [handles.nodes[side] for side in side_wheels(train)]
    f_w, f_v = np.asarray(slopes, float).T
    size = len(wheels) + (0 if hold_speed else 1)
    mass, damping = np.zeros((size, size)), np.zeros((size, size))
    for k in range(len(wheels)):
        damping[k, k] = r**2 * f_w[k]
    if not hold_speed:
        v = len(wheels)
        wheels.append(mbs.AddNode(eii.Node1D(referenceCoordinates=[0.0])))
        mass[v, v] = vehicle.train.mass_per_axle * ws.count
        _, c_air, _ = resistance_coefficients(vehicle.train)
        damping[v, v] = -np.sum(f_v - f_w) + ws.count * 2.0 * c_air * abs(speed)
        for k in range(v):
            damping[k, v] = r * (f_v[k] - f_w[k])
            damping[v, k] = -r * f_w[k]
    return _contact_eigenvalues(mbs, wheels, mass, damping)


def _contact_eigenvalues(mbs, wheels: list, mass: np.ndarray, damping: np.ndarray) -> np.ndarray:
    """Complex eigenvalues [1/s] of ``mbs`` (drive trains already added) with the linearised
    contacts as one ``ObjectGenericODE2`` over the nodes ``wheels``: ``mass`` and the
    (non-symmetric) ``damping`` matrix, generalised force = −damping · q_t, no stiffness."""
    import exudyn as exu
    import exudyn.itemInterface as eii

    n = len(wheels)
    mbs.AddObject(
        eii.ObjectGenericODE2(
            nodeNumbers=wheels,
            massMatrix=mass,
            stiffnessMatrix=np.zeros((n, n)),
            dampingMatrix=damping,
        )
    )
    mbs.Assemble()
    lam, _ = exu.solver.ComputeODE2Eigenvalues(
        mbs, computeComplexEigenvalues=True, useAbsoluteValues=False
    )
    return np.asarray(lam)
