"""An independent compiled reference of torsim's equations (numba), for B2 and as a check.

The same physics as torsim's Exudyn model — chain of inertias with spring-dampers, Polach's
creep force with the article's C3, the regularised creepage, train resistance, the PT2 motor
solved exactly per controller sample, and the reconstructed Schwartz slip control — written
again from the equations, not from torsim's code, and integrated by a different method:
Alexander's 2-stage SDIRK (L-stable, 2nd order) with Newton and an analytic Jacobian, at a
fixed step. Only the parameter values are taken from torsim's parameter set.

State y = [φ_1..φ_n, ω_1..ω_n, x, V] (wheel side), n inertias in chain order.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from torsim.model.contact.patch import contact_patch, resolve_condition
from torsim.model.drivetrain import chain_matrices

GAMMA = 1.0 - 1.0 / math.sqrt(2.0)


@njit(cache=True)
def polach(w, v, p):
    """(F, dF/dw, dF/dV); p = [mu0, kA, kS, A, B, v_min, eps_coef, 2Q/pi, c1]."""
    mu0, ka, ks, a_inf, b, vmin, ec, k, c1 = p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8]
    vr = math.sqrt(v * v + vmin * vmin)
    s = w / vr
    dec = (1.0 - a_inf) * math.exp(-b * abs(w))
    mu = mu0 * c1 * (dec + a_inf)
    sgn = 1.0 if w > 0 else (-1.0 if w < 0 else 0.0)
    mu_w = -mu0 * c1 * b * dec * sgn
    e = ec * s / mu
    ke = ka * e
    g = ke / (1.0 + ke * ke) + math.atan(ks * e)
    ge = ka * (1.0 - ke * ke) / (1.0 + ke * ke) ** 2 + ks / (1.0 + (ks * e) ** 2)
    e_w = ec * (mu / vr - s * mu_w) / (mu * mu)
    e_v = -ec * s * v / (vr * vr) / mu
    return k * mu * g, k * (mu_w * g + mu * ge * e_w), k * mu * ge * e_v


@njit(cache=True)
def rhs(y, torque, model, f, jac, want_jac):
    """dy/dt into ``f`` and (if ``want_jac``) its Jacobian into ``jac``.

    model = (n, 1/J, K, D, rotor, right, left, r, mass, Polach right, Polach left, resistance).
    """
    n, jinv, kmat, dmat, im, ir, il, r, mass, pr, pl, res = model
    v = y[2 * n + 1]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc -= kmat[i, j] * y[j] + dmat[i, j] * y[n + j]
        f[n + i] = acc
        f[i] = y[n + i]
    f[n + im] += torque
    fr, frw, frv = polach(y[n + ir] * r - v, v, pr)
    fl, flw, flv = polach(y[n + il] * r - v, v, pl)
    f[n + ir] -= fr * r
    f[n + il] -= fl * r
    for i in range(n):
        f[n + i] *= jinv[i]
    roll, cair, grade = res[0], res[1], res[2]
    f[2 * n] = v
    f[2 * n + 1] = (fr + fl - roll * math.tanh(v / 0.01) - cair * v * abs(v) - grade) / mass
    if not want_jac:
        return
    jac[:, :] = 0.0
    for i in range(n):
        jac[i, n + i] = 1.0
        for j in range(n):
            jac[n + i, j] = -jinv[i] * kmat[i, j]
            jac[n + i, n + j] = -jinv[i] * dmat[i, j]
    jac[n + ir, n + ir] -= jinv[ir] * r * r * frw
    jac[n + il, n + il] -= jinv[il] * r * r * flw
    jac[n + ir, 2 * n + 1] -= jinv[ir] * r * (frv - frw)
    jac[n + il, 2 * n + 1] -= jinv[il] * r * (flv - flw)
    jac[2 * n, 2 * n + 1] = 1.0
    arg = abs(v) / 0.01
    sech2 = 0.0 if arg > 30.0 else 1.0 / math.cosh(arg) ** 2
    jac[2 * n + 1, n + ir] = r * frw / mass
    jac[2 * n + 1, n + il] = r * flw / mass
    jac[2 * n + 1, 2 * n + 1] = (
        frv - frw + flv - flw - roll / 0.01 * sech2 - 2 * cair * abs(v)
    ) / mass


@njit(cache=True)
def lu_factor(a, piv):
    """In-place LU with partial pivoting (small dense matrices)."""
    m = a.shape[0]
    for k in range(m):
        p = k
        big = abs(a[k, k])
        for i in range(k + 1, m):
            if abs(a[i, k]) > big:
                big, p = abs(a[i, k]), i
        piv[k] = p
        if p != k:
            for j in range(m):
                a[k, j], a[p, j] = a[p, j], a[k, j]
        for i in range(k + 1, m):
            a[i, k] /= a[k, k]
            lik = a[i, k]
            for j in range(k + 1, m):
                a[i, j] -= lik * a[k, j]


@njit(cache=True)
def lu_solve(a, piv, b):
    """Solve in place with the factors of :func:`lu_factor`."""
    m = a.shape[0]
    for k in range(m):
        p = piv[k]
        if p != k:
            b[k], b[p] = b[p], b[k]
    for i in range(m):
        for j in range(i):
            b[i] -= a[i, j] * b[j]
    for i in range(m - 1, -1, -1):
        for j in range(i + 1, m):
            b[i] -= a[i, j] * b[j]
        b[i] /= a[i, i]


@njit(cache=True)
def stage(z, base, t_m, model, gh, f, jac, mat, piv, g):
    """Solve z = base + gh·f(z) by Newton (Jacobian and LU once, at the stage start)."""
    size = z.shape[0]
    rhs(z, t_m, model, f, jac, True)
    for i in range(size):
        for j in range(size):
            mat[i, j] = -gh * jac[i, j]
        mat[i, i] += 1.0
    lu_factor(mat, piv)
    for _ in range(30):
        big, scale = 0.0, 1.0
        for i in range(size):
            g[i] = base[i] + gh * f[i] - z[i]
        lu_solve(mat, piv, g)
        for i in range(size):
            z[i] += g[i]
            big = max(big, abs(g[i]))
            scale = max(scale, abs(z[i]))
        rhs(z, t_m, model, f, jac, False)
        if big < 1e-12 * scale:
            return


@njit(cache=True)
def pt2(t, t0, mset, cc, cs, sigma, wd):
    tau = t - t0
    return mset + math.exp(-sigma * tau) * (cc * math.cos(wd * tau) + cs * math.sin(wd * tau))


# Controller and motor state between samples (one float array, so that both references share
# the sampling code): Schwartz's branch (1 = raising the torque), the speed set value [rad/s],
# the filtered acceleration [m/s^2], the acceleration stored at the last torque peak, the torque
# extremum of the current branch, the smoothed torque [Nm], the speed at the last sample, the
# switch count; then the PT2's M(t) = M_set + e^(-σ(t-t0)) (c_c cos ω_d(t-t0) + c_s sin ...).
BRANCH, SPEED_SET, ACCEL, STORED, PEAK, SMOOTH, PREV, SWITCHES, T0, MSET, CC, CS = range(12)


@njit(cache=True)
def control_start(speed, m0, ctrl):
    """The controller state at the start (unloaded, raising branch)."""
    c = np.zeros(12)
    c[BRANCH], c[SPEED_SET] = 1.0, speed + m0 / ctrl[0]
    c[PEAK] = c[SMOOTH] = c[MSET] = m0
    c[PREV] = speed
    return c


@njit(cache=True)
def control_sample(c, speed, t, ctrl, r, ts, sigma, wd):
    """One controller sample at time ``t`` [s] on the measured wheel-side rotor ``speed``
    [rad/s]; ctrl = [k_p, delta_a, delta_m_wheel, limit, alpha, beta, a_limit]. Updates ``c``
    and hands the new torque set value to the PT2, carrying M and dM/dt over (exact PT2)."""
    k_p, da, dm, lim, alpha, beta, alim = (
        ctrl[0],
        ctrl[1],
        ctrl[2],
        ctrl[3],
        ctrl[4],
        ctrl[5],
        ctrl[6],
    )
    a_meas = r * (speed - c[PREV]) / ts
    accel = c[ACCEL] + alpha * (a_meas - c[ACCEL])
    accel = min(max(accel, -alim), alim)
    c[ACCEL] = accel
    a_set = accel + da if c[BRANCH] == 1.0 else c[STORED] - da
    c[PREV] = speed
    speed_set = c[SPEED_SET] + a_set / r * ts
    torque = k_p * (speed_set - speed)
    if torque > lim:
        torque = lim
        speed_set = speed + torque / k_p
    elif torque < 0.0:
        torque = 0.0
        speed_set = speed
    c[SPEED_SET] = speed_set
    smooth = c[SMOOTH] + beta * (torque - c[SMOOTH])
    c[SMOOTH] = smooth
    if c[BRANCH] == 1.0:
        if smooth > c[PEAK]:
            c[PEAK] = smooth
            c[STORED] = accel
        elif smooth < c[PEAK] - dm:
            c[BRANCH] = 0.0
            c[PEAK] = smooth
            c[SWITCHES] += 1.0
    else:
        if smooth < c[PEAK]:
            c[PEAK] = smooth
        if smooth > c[PEAK] + dm or torque == 0.0:
            c[BRANCH] = 1.0
            c[PEAK] = smooth
            c[SWITCHES] += 1.0
    # PT2: carry M, M' over to the new set value
    tau = t - c[T0]
    e = math.exp(-sigma * tau)
    cos, sin = math.cos(wd * tau), math.sin(wd * tau)
    cc, cs = c[CC], c[CS]
    m_now = c[MSET] + e * (cc * cos + cs * sin)
    rate = e * ((cs * wd - sigma * cc) * cos - (cc * wd + sigma * cs) * sin)
    c[T0], c[MSET] = t, torque
    c[CC] = m_now - torque
    c[CS] = (rate + sigma * c[CC]) / wd


@njit(cache=True)
def simulate(y0, m0, t_end, h, ts, model, sigma, wd, ctrl, out_every, axle_k, axle_d):
    """Integrate; ctrl = [k_p, delta_a, delta_m_wheel, limit, alpha, beta, a_limit].
    Output columns: t, V, F_R, F_L, M_set, axle torque."""
    n, _, _, _, im, ir, il, r, _, pr, pl, _ = model
    steps = int(round(t_end / h))
    per_sample = int(round(ts / h))
    y = y0.copy()
    nout = steps // out_every + 1
    out = np.zeros((nout, 6))
    c = control_start(y[n + im], m0, ctrl)
    size = 2 * n + 2
    f, g, base = np.zeros(size), np.zeros(size), np.zeros(size)
    z1, z2 = np.zeros(size), np.zeros(size)
    jac, mat = np.zeros((size, size)), np.zeros((size, size))
    piv = np.zeros(size, dtype=np.int64)
    k_out = 0
    for step in range(steps):
        t = step * h
        if step % per_sample == 0:  # controller sample at the start of the step
            control_sample(c, y[n + im], t, ctrl, r, ts, sigma, wd)
        if step % out_every == 0:
            fr = polach(y[n + ir] * r - y[2 * n + 1], y[2 * n + 1], pr)[0]
            fl = polach(y[n + il] * r - y[2 * n + 1], y[2 * n + 1], pl)[0]
            out[k_out, 0], out[k_out, 1] = t, y[2 * n + 1]
            out[k_out, 2], out[k_out, 3], out[k_out, 4] = fr, fl, c[MSET]
            out[k_out, 5] = axle_k * (y[ir] - y[il]) + axle_d * (y[n + ir] - y[n + il])
            k_out += 1
        # SDIRK2: stage 1 at t + γh, stage 2 at t + h (simplified Newton per stage)
        t0, mset, cc, cs = c[T0], c[MSET], c[CC], c[CS]
        m1 = pt2(t + GAMMA * h, t0, mset, cc, cs, sigma, wd)
        z1[:] = y
        stage(z1, y, m1, model, GAMMA * h, f, jac, mat, piv, g)
        for i in range(size):
            base[i] = y[i] + (1.0 - GAMMA) * h * f[i]  # f holds f(z1) after the stage
        m2 = pt2(t + h, t0, mset, cc, cs, sigma, wd)
        z2[:] = z1
        stage(z2, base, m2, model, GAMMA * h, f, jac, mat, piv, g)
        y[:] = z2
    return out[:k_out], y, int(c[SWITCHES])


def reference_inputs(vehicle, scenario) -> dict:
    """The reference's numbers for a torsim Vehicle/Scenario (constant adhesion, vehicle free):
    parameter values only, taken from torsim's parameter set; the equations are this module's."""
    from torsim.run.simulation import Simulation  # only for the steady initial state's numbers

    if scenario.hold_speed or scenario.all_sections() or scenario.all_steps():
        raise ValueError("the reference covers the acceleration-type scenarios only")
    names, mass_m, kmat, dmat = chain_matrices(vehicle.drivetrain)
    n = len(names)
    jinv = 1.0 / np.diag(mass_m)
    dt = vehicle.drivetrain
    im, ir, il = names.index(dt.motor), names.index(dt.right_wheel), names.index(dt.left_wheel)
    patch = contact_patch(vehicle.wheel)
    cond = resolve_condition(vehicle.contact)
    eps_coef = math.pi / 4.0 * patch.kalker_stiffness / patch.load
    p = np.array(
        [
            cond.mu0,
            cond.k_a,
            cond.k_s,
            cond.polach_a,
            cond.polach_b,
            vehicle.contact.v_min,
            eps_coef,
            2 * patch.load / math.pi,
            1.0,
        ]
    )
    train = vehicle.train
    weight = train.mass_per_axle * 9.81
    k_air = (
        {"passenger": 0.33e-6, "cargo": 0.25e-6}[train.kind] if train.k_air is None else train.k_air
    )
    res = np.array(
        [
            weight * train.k_roll,
            weight * k_air * 3.6**2,
            weight * math.sin(math.atan(scenario.grade)),
        ]
    )
    r = vehicle.wheel.radius
    v0 = scenario.initial_speed
    y0 = np.zeros(2 * n + 2)
    y0[n : 2 * n] = v0 / r
    y0[2 * n + 1] = v0
    sim = Simulation(vehicle, scenario)
    m0 = sim.initial_torque()
    if m0:
        raise ValueError("the reference starts unloaded (initial_utilisation = 0)")
    motor = vehicle.motor
    sigma = 1.0 / (2 * motor.t_ers)
    wd = math.sqrt(1.0 / (motor.t_i * motor.t_ers) - sigma**2)
    c = vehicle.control
    ctrl = np.array(
        [
            c.k_p,
            c.delta_a,
            c.delta_m * dt.gear_ratio,
            scenario.traction_force / train.driven_axles * r,
            min(1.0, c.sample_time / c.accel_filter_time),
            1.0 if c.torque_filter_time <= 0 else min(1.0, c.sample_time / c.torque_filter_time),
            scenario.traction_force / train.mass,
        ]
    )
    axle = dt.springs[dt.axle]
    return {
        "y0": y0,
        "m0": m0,
        "t_end": scenario.end_time,
        "ts": c.sample_time,
        "model": (n, jinv, kmat, dmat, im, ir, il, r, train.mass_per_axle, p, p, res),
        "sigma": sigma,
        "wd": wd,
        "ctrl": ctrl,
        "axle_k": axle.stiffness,
        "axle_d": axle.damping,
        "driven_axles": train.driven_axles,
    }


def summarise(out, speed_end, switches, driven_axles, wall) -> dict:
    """The figures both references report, from the output columns of :func:`simulate`."""
    return {
        "speed_end_kmh": float(speed_end * 3.6),
        "max_total_tangential_force_kn": float((out[:, 2] + out[:, 3]).max() * driven_axles / 1e3),
        "controller_switches": int(switches),
        "axle_torque_peak_nm": float(np.abs(out[:, 5]).max()),
        "wall_time_s": wall,
        "series": out,
    }


def reference_run(vehicle, scenario, step=1e-4, output_step=1e-3):
    """Run the SDIRK2 reference at the fixed ``step`` [s] on a torsim Vehicle/Scenario."""
    i = reference_inputs(vehicle, scenario)
    n = i["model"][0]
    start = time.perf_counter()
    out, y, switches = simulate(
        i["y0"],
        i["m0"],
        i["t_end"],
        step,
        i["ts"],
        i["model"],
        i["sigma"],
        i["wd"],
        i["ctrl"],
        int(round(output_step / step)),
        i["axle_k"],
        i["axle_d"],
    )
    wall = time.perf_counter() - start
    return summarise(out, y[2 * n + 1], switches, i["driven_axles"], wall)
