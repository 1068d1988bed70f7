"""An explicit, step-adapted compiled reference of torsim's equations (numba), for B2.

The same model as the SDIRK2 reference (benchmarks/reference_numba.py) — chain of inertias with
spring-dampers, Polach's creep force with the article's C3, the regularised creepage, train
resistance, the PT2 motor solved exactly per controller sample, the reconstructed Schwartz slip
control sampled every 1 ms — integrated by Dormand and Prince's embedded Runge–Kutta pair
RK5(4)7M (J. Comput. Appl. Math. 6, 1980, 19–26; coefficients as in Hairer, Nørsett, Wanner,
*Solving ODEs I*, 2nd ed., Table II.5.2), 5th-order solution, 4th-order error estimate, FSAL.

Step-size control: Gustafsson's PI controller in the form of Hairer's DOPRI5 code
(h_new = h · 0.9 · err^-0.17 · err_old^0.04, clamped to [0.2 h, 10 h]; no growth right after a
rejection). The error norm is the root mean square of e_i / (atol_i + rtol · max(|y_i|, |ŷ_i|))
with one tolerance ``tol``: rtol = tol and atol_i = tol × a scale per kind of state — 1e-3 rad
for the angles (the axle twist at 7 kNm), 1 rad/s for the speeds of rotation, 1 m/s for V.

Each controller period is integrated on its own: the step never crosses a sample, so the
controller sees the state at the sample exactly as in the SDIRK2 reference and in torsim. A step
cut short by the sample keeps the proposal before the cut for the next period.

Where the steps go (20 s acceleration run, ~200,000 accepted steps, almost independent of
``tol``): up to ≈ 5 s the step is set by stability, not accuracy — the creep force's eigenvalue
≈ −2.3e4/V 1/s (V the vehicle speed, bounded by the creepage regularisation at halt) allows
~1e-5 s at low speed, and the controller finds that limit by itself (~180,000 steps); from there
on the step is set by the accuracy asked for, 1–2 steps per 1 ms sample.

Tolerance, chosen by convergence (``TOL`` = 5e-8): the largest tol whose halving changes the
total tangential force and the axle torque over the first 9.5 s by less than 1e-4 of their
maxima, sample by sample, with the same switch count. Against tol = 1e-9 the force series is
off by 14 % at tol = 1e-5 (at 1.6 s, near standstill, where the creepage is most sensitive),
1.8e-3 at 1e-6, 1.7e-4 at 1e-7, 8.5e-5 at 5e-8, 4.2e-5 at 2.5e-8; the axle torque by < 1e-4
from 1e-6 on. The cost hardly depends on tol (the early steps are stability-bound): 1e-6 to
1e-8 adds ~5 % steps. B2 repeats the halving at ``TOL`` in every run and reports it. The peak
axle torque of the 20 s run is set by one event of the switching sequence and moves by ~0.3 %
with any perturbation, tol included; it is compared over perturbed runs (README, Performance).

State y = [θ_1..θ_n, ω_1..ω_n, V], θ_i = φ_i − φ_right wheel: the springs see only differences
of angles (K·1 = 0: no spring to the ground), and relative angles stay small, so that the error
norm measures the twists that matter, not the ~300 rad the wheels turn in 20 s. The vehicle's
position is not a state: nothing depends on it.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from benchmarks.reference_numba import (
    CC,
    CS,
    MSET,
    SWITCHES,
    T0,
    control_sample,
    control_start,
    pt2,
    reference_inputs,
    summarise,
)

# Dormand–Prince RK5(4)7M: nodes c, stage coefficients a, 5th-order weights b (= the last stage
# row, FSAL) and e = b5 − b4 for the error estimate
C2, C3, C4, C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
A21 = 1 / 5
A31, A32 = 3 / 40, 9 / 40
A41, A42, A43 = 44 / 45, -56 / 15, 32 / 9
A51, A52, A53, A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
A61, A62, A63, A64, A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
B1, B3, B4, B5, B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
E1, E3, E4, E5, E6, E7 = (
    71 / 57600,
    -71 / 16695,
    71 / 1920,
    -17253 / 339200,
    22 / 525,
    -1 / 40,
)
# PI step-size control (Hairer's DOPRI5 defaults)
# h_new = h / fac with fac in [FAC_MIN, FAC_MAX]: the step grows at most 10×, shrinks at most 5×
SAFETY, FAC_MIN, FAC_MAX, BETA = 0.9, 0.1, 5.0, 0.04
EXPO = 0.2 - 0.75 * BETA

ANGLE_SCALE, SPIN_SCALE, SPEED_SCALE = 1e-3, 1.0, 1.0  # rad, rad/s, m/s (atol = tol × scale)
TOL = 5e-8  # rtol, and atol / scale: converged (module docstring)


@njit(cache=True)
def creep_force(w, v, p):
    """Polach's creep force [N] at slip w [m/s] and vehicle speed v [m/s]: the force of the
    SDIRK2 reference's ``polach`` without its derivatives; p = [mu0, kA, kS, A, B, v_min,
    eps_coef, 2Q/pi, c1]. The creepage w / sqrt(v² + v_min²) is regularised at standstill."""
    mu = p[0] * p[8] * ((1.0 - p[3]) * math.exp(-p[4] * abs(w)) + p[3])
    e = p[6] * w / math.sqrt(v * v + p[5] * p[5]) / mu
    ke = p[1] * e
    return p[7] * mu * (ke / (1.0 + ke * ke) + math.atan(p[2] * e))


@njit(cache=True)
def rhs(y, torque, model, springs, f):
    """dy/dt into ``f`` for y = [θ, ω, V]; ``torque`` [Nm] on the rotor (wheel side).

    model = (n, 1/J, K, D, rotor, right, left, r, mass, Polach right, Polach left, resistance)
    as in the SDIRK2 reference; ``springs`` rows [i, j, stiffness, damping] are the chain's
    spring-dampers (the off-diagonal entries of K and D), cheaper than the dense products.
    """
    n, jinv, _, _, im, ir, il, r, mass, pr, pl, res = model
    v = y[2 * n]
    for i in range(n):
        f[i] = y[n + i] - y[n + ir]
        f[n + i] = 0.0
    for s in range(springs.shape[0]):
        i, j = int(springs[s, 0]), int(springs[s, 1])
        moment = springs[s, 2] * (y[i] - y[j]) + springs[s, 3] * (y[n + i] - y[n + j])
        f[n + i] -= moment
        f[n + j] += moment
    f[n + im] += torque
    fr = creep_force(y[n + ir] * r - v, v, pr)
    fl = creep_force(y[n + il] * r - v, v, pl)
    f[n + ir] -= fr * r
    f[n + il] -= fl * r
    for i in range(n):
        f[n + i] *= jinv[i]
    roll, cair, grade = res[0], res[1], res[2]
    f[2 * n] = (fr + fl - roll * math.tanh(v / 0.01) - cair * v * abs(v) - grade) / mass


@njit(cache=True)
def simulate(
    y0, m0, t_end, ts, model, springs, sigma, wd, ctrl, out_every, axle_k, axle_d, tol, scale
):
    """Integrate sample period by sample period. Output columns as the SDIRK2 reference's
    (t, V, F_R, F_L, M_set, axle torque) at every ``out_every``-th sample; also returns the
    final state, the switch count and [accepted steps, rejected steps, force evaluations]."""
    n, _, _, _, im, ir, il, r, _, pr, pl, _ = model
    size = 2 * n + 1
    samples = int(round(t_end / ts))
    y = y0.copy()
    out = np.zeros(((samples - 1) // out_every + 1, 6))
    c = control_start(y[n + im], m0, ctrl)
    k1, k2, k3, k4 = np.zeros(size), np.zeros(size), np.zeros(size), np.zeros(size)
    k5, k6, k7 = np.zeros(size), np.zeros(size), np.zeros(size)
    z, y_new = np.zeros(size), np.zeros(size)
    h, err_old = 1e-6, 1e-4
    accepted, rejected, evaluations = 0, 0, 0
    k_out = 0
    for sample in range(samples):
        t, t_stop = sample * ts, (sample + 1) * ts
        control_sample(c, y[n + im], t, ctrl, r, ts, sigma, wd)
        if sample % out_every == 0:
            v = y[2 * n]
            out[k_out, 0], out[k_out, 1] = t, v
            out[k_out, 2] = creep_force(y[n + ir] * r - v, v, pr)
            out[k_out, 3] = creep_force(y[n + il] * r - v, v, pl)
            out[k_out, 4] = c[MSET]
            out[k_out, 5] = axle_k * (y[ir] - y[il]) + axle_d * (y[n + ir] - y[n + il])
            k_out += 1
        t0, mset, cc, cs = c[T0], c[MSET], c[CC], c[CS]
        rhs(y, pt2(t, t0, mset, cc, cs, sigma, wd), model, springs, k1)
        evaluations += 1
        was_rejected = False
        last = False
        while not last:
            step = h
            if t + 1.01 * h >= t_stop:  # land on the sample (no sliver of a step left)
                step, last = t_stop - t, True
            for i in range(size):
                z[i] = y[i] + step * A21 * k1[i]
            rhs(z, pt2(t + C2 * step, t0, mset, cc, cs, sigma, wd), model, springs, k2)
            for i in range(size):
                z[i] = y[i] + step * (A31 * k1[i] + A32 * k2[i])
            rhs(z, pt2(t + C3 * step, t0, mset, cc, cs, sigma, wd), model, springs, k3)
            for i in range(size):
                z[i] = y[i] + step * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i])
            rhs(z, pt2(t + C4 * step, t0, mset, cc, cs, sigma, wd), model, springs, k4)
            for i in range(size):
                z[i] = y[i] + step * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i])
            rhs(z, pt2(t + C5 * step, t0, mset, cc, cs, sigma, wd), model, springs, k5)
            for i in range(size):
                z[i] = y[i] + step * (
                    A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]
                )
            rhs(z, pt2(t + step, t0, mset, cc, cs, sigma, wd), model, springs, k6)
            for i in range(size):
                y_new[i] = y[i] + step * (
                    B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i]
                )
            rhs(y_new, pt2(t + step, t0, mset, cc, cs, sigma, wd), model, springs, k7)
            evaluations += 6
            err = 0.0
            for i in range(size):
                e = step * (
                    E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]
                )
                sc = tol * (scale[i] + max(abs(y[i]), abs(y_new[i])))
                err += (e / sc) ** 2
            err = math.sqrt(err / size)
            if not math.isfinite(err) or step < 1e-13:
                raise RuntimeError("the explicit reference lost its step (non-finite or < 1e-13 s)")
            fac_err = err**EXPO
            if err <= 1.0:
                fac = min(FAC_MAX, max(FAC_MIN, fac_err / err_old**BETA / SAFETY))
                h_new = step / fac
                if was_rejected:
                    h_new = min(h_new, step)
                err_old = max(err, 1e-4)
                accepted += 1
                was_rejected = False
                y[:] = y_new
                k1[:] = k7  # FSAL
                t = t_stop if last else t + step
                if step < h and h_new >= step:
                    # cut short by the sample, and that shorter step was fine: the next period
                    # starts with the proposal before the cut
                    h = max(h, h_new)
                else:
                    h = h_new
            else:
                h = step / min(FAC_MAX, fac_err / SAFETY)
                rejected += 1
                was_rejected = True
                last = False
    stats = np.array([accepted, rejected, evaluations], dtype=np.int64)
    return out[:k_out], y, int(c[SWITCHES]), stats


def dopri_run(vehicle, scenario, tol=TOL, output_step=1e-3):
    """Run the explicit reference on a torsim Vehicle/Scenario at the tolerance ``tol``
    (module docstring); same output as :func:`benchmarks.reference_numba.reference_run`, plus
    the step statistics."""
    i = reference_inputs(vehicle, scenario)
    n, kmat = i["model"][0], i["model"][2]
    if np.abs(kmat.sum(axis=1)).max() > 1e-9 * np.abs(kmat).max():
        raise ValueError("relative angles need a chain without a spring to the ground (K·1 = 0)")
    ir = i["model"][5]
    dmat = i["model"][3]
    springs = np.array(
        [
            [a, b, -kmat[a, b], -dmat[a, b]]
            for a in range(n)
            for b in range(a + 1, n)
            if kmat[a, b] or dmat[a, b]
        ]
    )
    ts = i["ts"]
    out_every = int(round(output_step / ts))
    if out_every < 1 or abs(out_every * ts - output_step) > 1e-9 * ts:
        raise ValueError(f"output_step must be a multiple of the controller sample {ts} s")
    y0 = np.zeros(2 * n + 1)  # [θ, ω, V] from the SDIRK2 reference's [φ, ω, x, V]
    y0[:n] = i["y0"][:n] - i["y0"][ir]
    y0[n : 2 * n] = i["y0"][n : 2 * n]
    y0[2 * n] = i["y0"][2 * n + 1]
    scale = np.array([ANGLE_SCALE] * n + [SPIN_SCALE] * n + [SPEED_SCALE])
    start = time.perf_counter()
    out, y, switches, stats = simulate(
        y0,
        i["m0"],
        i["t_end"],
        ts,
        i["model"],
        springs,
        i["sigma"],
        i["wd"],
        i["ctrl"],
        out_every,
        i["axle_k"],
        i["axle_d"],
        tol,
        scale,
    )
    wall = time.perf_counter() - start
    result = summarise(out, y[2 * n], switches, i["driven_axles"], wall)
    result.update(
        steps_accepted=int(stats[0]), steps_rejected=int(stats[1]), evaluations=int(stats[2])
    )
    return result
