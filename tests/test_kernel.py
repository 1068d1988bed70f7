"""The one contact kernel (torsim/model/contact/kernel.py): every entry of the coupling's Jacobian —
Python and compiled — and of the stability map's state matrix against central differences of
the force, for every built-in law, steady and transient creep, one and four wheelsets, a moving
and a held vehicle; and the stability map and the coupling's Jacobian taking their derivatives
from the same kernel.

The bound of a central difference: with a step h_j on coordinate j, the difference of f_i has
a truncation error ≈ h_j² |f_i'''| / 6 and a rounding error ≈ ε |f_i| / h_j (ε = 2.2e-16). The
step h_j = 1e-6 × the coordinate's scale makes the truncation ≲ 1e-12 relative; the test asks
each entry to agree to 1e-6 of itself plus 20 ε max|f_i| / h_j — the rounding the difference
itself cannot resolve (an entry smaller than that is zero to the difference). FASTSIM's force
is a piecewise cubic (PCHIP, continuous in its first derivative only): a difference across a
node has an error ≈ h |Δφ''| instead of h², so its steps are 1e-8 of the scale (measured: up
to 8e-6 relative at 1e-6, ≤ 1e-7 at 1e-8; the rounding term then ≈ 1e-10 relative).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from torsim.analysis.stability import (
    contact_jacobian,
    critical_slip,
    operating_point,
    stability_map,
    state_index,
    state_matrix,
    vehicle_law,
)
from torsim.config.parameters import load_vehicle
from torsim.config.scenario import load_scenario
from torsim.model import vehicle_modes as vm
from torsim.model.contact import kernel
from torsim.model.contact.creep_laws import CreepageLaw
from torsim.model.contact.laws import register_contact_law
from torsim.model.contact.patch import PolachLaw, regularised_speed
from torsim.model.resistance import resistance_coefficients, resistance_force
from torsim.run import native
from torsim.run.coupling import ScaledLaw, coupling_layout
from torsim.run.native.coupling import NativeCoupling
from torsim.run.simulation import Simulation

EPS = np.finfo(float).eps
REL = 1e-6
LAWS = ("polach", "fastsim", "kalker")
CASES = [
    pytest.param(v, law, form, held, id=f"{v}-{law}-{form}-{held}")
    for v in ("br120", "br120_loco")
    for law in LAWS
    for form in ("steady", "transient")
    for held in ("moving", "held")
]


def _step(law: str) -> float:
    """The relative step of the central differences (module docstring)."""
    return 1e-8 if law == "fastsim" else 1e-6


def _central(f, x: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(∂f/∂x by central differences with steps h, the steps, max |f_i| over the evaluations)."""
    f0 = np.asarray(f(x))
    cols, peak = [], np.abs(f0)
    for j in range(len(x)):
        up, down = x.copy(), x.copy()
        up[j] += h[j]
        down[j] -= h[j]
        fu, fd = np.asarray(f(up)), np.asarray(f(down))
        peak = np.maximum(peak, np.maximum(np.abs(fu), np.abs(fd)))
        cols.append((fu - fd) / (up[j] - down[j]))
    return np.column_stack(cols), h, peak


def _assert_close(analytic, fd, h, peak, what):
    bound = REL * np.abs(analytic) + 20.0 * EPS * peak[:, None] / h[None, :]
    bad = np.argwhere(np.abs(analytic - fd) > bound)
    assert bad.size == 0, (
        f"{what}: entries {bad[:4].tolist()} analytic "
        f"{[analytic[tuple(b)] for b in bad[:4]]} vs differences {[fd[tuple(b)] for b in bad[:4]]}"
    )
    worst = np.abs(analytic - fd) / np.maximum(np.abs(analytic), 1e-300)
    return float(worst[np.abs(analytic) > 1e3 * (bound - REL * np.abs(analytic))].max(initial=0))


def _states(layout, radius, speed, rng, n=12):
    """Coupling states: every wheel at its own slip (both signs, adhesion to gross sliding),
    creepage states near their steady value, the vehicle at ``speed``."""
    v_reg = math.hypot(speed, 0.1)
    for _ in range(n):
        q_t = np.zeros(layout.size)
        q_t[list(layout.rotors)] = speed / radius
        slips = rng.choice([-1.0, 1.0], len(layout.contacts.wheel)) * rng.choice(
            [0.004, 0.03, 0.2, 0.9, 3.0], len(layout.contacts.wheel)
        )
        for k, i in enumerate(layout.contacts.wheel):
            q_t[i] = (speed + slips[k]) / radius
            c = layout.contacts.creep[k]
            if c >= 0:
                q_t[c] = slips[k] / v_reg * rng.uniform(0.5, 1.5)
        if layout.vehicle >= 0:
            q_t[layout.vehicle] = speed
        yield q_t


def _scales(layout, radius, speed):
    scale = np.full(layout.size, max(speed, 1.0) / radius)
    for c in layout.contacts.creep:
        if c >= 0:  # ξ's scale 1: the creep row C (ω r − V − V_reg ξ) is a difference of terms
            scale[c] = 1.0  # of C V, so its rounding is ε C V / h, not ε |f_c| / h
    if layout.vehicle >= 0:
        scale[layout.vehicle] = max(speed, 1.0)
    return scale


@pytest.mark.parametrize(("vehicle", "law", "form", "held"), CASES)
def test_coupling_jacobian_is_the_central_difference_of_its_forces(vehicle, law, form, held):
    """−∂f/∂q_t of the Python and the compiled coupling, every entry, against central
    differences of the forces the same coupling computes; on the locomotive with wheel loads
    of ±25 % (λ, κ per contact), on br120 at the static load."""
    veh = load_vehicle(vehicle, [("contact.law", law), ("contact.transient", form == "transient")])
    base = "acceleration" if held == "moving" else "wet_ride"
    sim = Simulation(veh, load_scenario(base, [("duration", 0.1)]), coupling="python")
    model = sim._build()
    python = model.coupling
    sc, ws = sim.scenario, sim.wheelsets
    layout = coupling_layout(ws.offsets, bool(sc.hold_speed), sim.creep is not None)
    radius, speed = veh.wheel.radius, sc.initial_speed
    rng = np.random.default_rng(3)
    loads, static = model.wheel_loads, sim._patch_loads()
    compiled = None
    if native.status()[0]:
        hold = sc.initial_speed if sc.hold_speed else None
        compiled = NativeCoupling(
            radius, sim.profiles, model.motors, model.resistance, layout, hold, sim.creep, loads
        )
        assert native.claim()
    try:
        if compiled is not None:
            compiled.install()
        q = [0.0] * layout.size
        for sample, q_t in enumerate(_states(layout, radius, speed, rng)):
            if loads is not None:
                loads.set(static * rng.uniform(0.75, 1.25, len(static)), static)
                if compiled is not None:
                    compiled.set_loads()
            t = 0.01 * sample

            def forces(x, t=t):
                return python.forces(None, t, 0, q, x.tolist())

            fd, h, peak = _central(forces, q_t, _step(law) * _scales(layout, radius, speed))
            jac = -np.array(python.jacobian(None, t, 0, q, q_t.tolist(), 0.0, 1.0))
            _assert_close(jac, fd, h, peak, f"Python Jacobian, state {sample}")
            if compiled is not None:
                ext = native.module()
                got = -np.asarray(ext.jacobian(t, q, q_t.tolist(), 1.0))
                fd_c, _, _ = _central(lambda x, t=t, e=ext: e.forces(t, q, x.tolist()), q_t, h)
                _assert_close(got, fd_c, h, peak, f"compiled Jacobian, state {sample}")
    finally:
        if compiled is not None:
            native.release()


def _contact_rhs(vehicle, law, point, sigma, hold, x):
    """The contacts' share of the state derivative — ω' of each wheel, V', ξ' — at the contact
    states x = [ω of the 2N wheels, (V), (ξ of the 2N contacts)], from the law's plain force
    (``ScaledLaw.force``, ``creep_force_array``: not the kernel's closures) and the resistance
    of model/resistance.py."""
    ws = vm.wheelset_drivetrains(vehicle)
    n_c, r = 2 * len(ws), vehicle.wheel.radius
    _, mass, _, _ = vm.vehicle_chain_matrices(vehicle)
    idx = state_index(vehicle, hold, sigma is not None)
    inertia = np.diag(mass)[list(idx.wheel)]
    omega = x[:n_c]
    speed = point.speed if hold else x[n_c]
    forces = np.empty(n_c)
    if sigma is None:
        for k in range(n_c):
            lam = point.factors.flat[k]  # contact k = 2 × wheelset + side
            forces[k] = ScaledLaw(law, lam).force(omega[k] * r - speed, speed)
    else:
        xi = x[n_c + (0 if hold else 1) :]
        v_reg = regularised_speed(speed, law.v_min)
        lam = point.factors.ravel()
        forces = lam * law.creep_force_array(lam ** (-1.0 / 3.0) * xi, v_reg * xi, 1.0)
    out = [-r * forces / inertia]
    if not hold:
        m = vehicle.train.mass_per_axle * len(ws)
        res = len(ws) * resistance_force(speed, *resistance_coefficients(vehicle.train))
        out.append([(forces.sum() - res) / m])
    if sigma is not None:
        out.append((omega * r - speed - v_reg * xi) / sigma)
    return np.concatenate(out)


@pytest.mark.parametrize(("vehicle", "law", "form", "held"), CASES)
def test_state_matrix_is_the_central_difference_of_the_force(vehicle, law, form, held):
    """Every entry of the state matrix's rows and columns of the wheel speeds, V and the
    creepages, less the drive train's own damping, against central differences of the
    contacts' share of the state derivative (:func:`_contact_rhs`) — at slips left and right
    of the adhesion maximum (Kalker's: small slips), at the loads of the operating point (load
    transfer on br120_loco)."""
    veh = load_vehicle(vehicle, [("contact.law", law), ("contact.transient", form == "transient")])
    hold = held == "held"
    sigma = 0.01 if form == "transient" else None
    mech = vehicle_law(veh, transient=sigma is not None)
    idx = state_index(veh, hold, sigma is not None)
    _, mass, _, damp = vm.vehicle_chain_matrices(veh)
    n, r = idx.coordinates, veh.wheel.radius
    rows = [n + j for j in idx.wheel] + ([] if hold else [idx.vehicle]) + list(idx.creep)
    rows = [i for i in rows if i >= 0]
    speed = 20.0 / 3.6
    # Kalker's linear law has no maximum: small slips (0.4 m/s would lift a wheelset)
    for slip in (0.001, 0.004) if law == "kalker" else (0.05, 0.4, 2.0):
        point = operating_point(veh, mech, speed, slip, hold)
        a, _ = state_matrix(veh, mech, speed, slip, False, hold, sigma, point)
        block = a[np.ix_(rows, rows)].copy()
        wheels = list(idx.wheel)
        block[: len(wheels), : len(wheels)] += (damp / np.diag(mass)[:, None])[
            np.ix_(wheels, wheels)
        ]
        x = [(slip + speed) / r] * len(wheels) + ([] if hold else [speed])
        if sigma is not None:
            x += [slip / regularised_speed(speed, mech.v_min)] * len(wheels)
        x = np.asarray(x)
        scale = np.where(x != 0, np.abs(x), 1.0)
        fd, h, peak = _central(
            lambda y, p=point: _contact_rhs(veh, mech, p, sigma, hold, y), x, _step(law) * scale
        )
        _assert_close(block, fd, h, peak, f"state matrix at w0 = {slip}")


# ----------------------------------------------------------------------------- one kernel


def test_state_matrix_is_the_coupling_jacobian_over_the_masses():
    """The state matrix's contact entries are the coupling's Jacobian divided by the masses,
    bit for bit — for a law of one's own too (a registered Polach variant): they have no
    derivative of their own."""

    class Stiffer(CreepageLaw):  # Polach's force at 1.5 × the creepage
        def __init__(self, patch, condition, contact):
            self.polach = PolachLaw(patch, condition, contact.v_min)
            super().__init__(patch, contact.v_min)

        def creep_force(self, s, w, c1=1.0):
            return self.polach.fast_creep_force(1.5 * s, w, c1)

        def creep_slopes(self, s, w, c1=1.0):
            f_s, f_w = self.polach.fast_creep_slopes(1.5 * s, w, c1)
            return 1.5 * f_s, f_w

        def mu(self, w, c1=1.0):
            return self.polach.mu(w, c1)

    register_contact_law("polach_stiffer_test", Stiffer)
    for name in ("polach", "polach_stiffer_test"):
        veh = load_vehicle("br120_loco", [("contact.law", name)])
        law = vehicle_law(veh)
        point = operating_point(veh, law, 20.0 / 3.6, 0.3)
        jac, layout = contact_jacobian(veh, law, point)
        a, _ = state_matrix(veh, law, 20.0 / 3.6, 0.3, False, False, None, point)
        idx = state_index(veh, False, False)
        _, mass, _, damp = vm.vehicle_chain_matrices(veh)
        n = idx.coordinates
        for k, i in enumerate(layout.contacts.wheel):
            j = idx.wheel[k]
            jinv = 1.0 / mass[j, j]
            assert a[n + j, n + j] == -jinv * damp[j, j] - jinv * jac[i, i]
            assert a[n + j, idx.vehicle] == -jinv * jac[i, layout.vehicle]
        if name == "polach":
            polach = jac
    assert not np.allclose(jac, polach)  # the variant's force changed the Jacobian


def test_changing_the_kernel_changes_the_coupling_and_the_critical_slip(monkeypatch):
    """A change of the one steady kernel (∂F/∂w doubled) reaches both the coupling's Jacobian
    and the stability map's critical slip: neither has a derivative of its own."""
    veh = load_vehicle("br120")
    law = vehicle_law(veh)
    slips = np.linspace(0.05, 1.0, 40)

    def measure():
        point = operating_point(veh, law, 20.0 / 3.6, 0.3)
        jac, layout = contact_jacobian(veh, law, point)
        i = layout.contacts.wheel[0]
        crit = critical_slip(stability_map(veh, [20.0], slips))[20.0]
        return jac[i, i], crit

    j0, crit0 = measure()
    real = kernel.steady_rates

    def doubled(*args):
        f_w, f_v = real(*args)
        return 2.0 * f_w, f_v

    monkeypatch.setattr(kernel, "steady_rates", doubled)
    j1, crit1 = measure()
    assert j1 == 2.0 * j0
    assert crit0 is not None and crit1 is not None and crit1 != pytest.approx(crit0, rel=1e-3)
