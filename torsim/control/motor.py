"""The torque-controlled traction motor as a PT2 element (article eq. 8, after Schwartz).

    G(s) = M / M_set = 1 / (1 + s T_I + s² T_I T_ers),   T_ers = 3.75 ms, T_I = 2 T_ers

i.e. T_I T_ers M'' + T_I M' + M = M_set: damping D = T_I / (2 √(T_I T_ers)) = 1/√2, natural
frequency ω_n = 1/√(T_I T_ers) ≈ 188.6 rad/s ≈ 30 Hz.

The set value is a zero-order hold over each controller sample (as the article's Simulink side
delivers it), so the PT2 is solved **exactly** over each sample from its state (M, M') at the
sample instant: with σ = 1/(2 T_ers), ω_d = √(ω_n² − σ²), Δ = M_k − M_set and τ = t − t_k,

    M(t) = M_set + e^(−σ τ) [Δ cos ω_d τ + (M'_k + σ Δ)/ω_d · sin ω_d τ].

The motor torque M(t) is then a smooth, C¹ function of time that the coupling user function
applies to the rotor. Why not an ODE2 coordinate with the set value as a load: Exudyn's implicit
integrator applies loads at the step's end, which turns each jump of the set value into an
error of order h (measured: halving the step from 1e-4 s to 5e-5 s then changed v(20 s) of the
acceleration run by 0.3 % and the peak axle torque by 4.5 %); the exact solution has no such
error, and its state is still held per sample like the controller's.
"""

from __future__ import annotations

import math

import numpy as np

from torsim.config.parameters import Motor


class PT2Motor:
    """PT2 torque response to a piecewise-constant set value, solved exactly per sample."""

    def __init__(self, motor: Motor, torque: float = 0.0):
        if motor.t_i <= 0 or motor.t_ers <= 0:
            raise ValueError("PT2 time constants must be > 0")
        self.wn = 1.0 / math.sqrt(motor.t_i * motor.t_ers)
        self.sigma = 1.0 / (2.0 * motor.t_ers)
        if self.sigma >= self.wn:
            raise ValueError("torsim's PT2 needs an underdamped motor (T_I < 4 T_ers)")
        self.wd = math.sqrt(self.wn**2 - self.sigma**2)
        self.t0, self.m_set = 0.0, torque
        self.c_cos, self.c_sin = 0.0, 0.0  # coefficients of the current sample

    def set_value(self, t: float, m_set: float) -> None:
        """A new set value [Nm] from time ``t`` [s] on (the state at ``t`` carries over)."""
        torque, rate = self.state(t)
        delta = torque - m_set
        self.t0, self.m_set = t, m_set
        self.c_cos = delta
        self.c_sin = (rate + self.sigma * delta) / self.wd

    def torque(self, t: float) -> float:
        """Motor torque M(t) [Nm] (math only: runs in the user function)."""
        tau = t - self.t0
        wt = self.wd * tau
        return self.m_set + math.exp(-self.sigma * tau) * (
            self.c_cos * math.cos(wt) + self.c_sin * math.sin(wt)
        )

    def torque_array(self, t, t0, m_set, c_cos, c_sin) -> np.ndarray:
        """M(t) [Nm] over arrays: t [s] with each sample's start t0 [s], set value [Nm] and
        coefficients (as held by :meth:`set_value`) — the recorded run, replayed vectorised."""
        tau = np.asarray(t, float) - t0
        wt = self.wd * tau
        return m_set + np.exp(-self.sigma * tau) * (c_cos * np.cos(wt) + c_sin * np.sin(wt))

    def state(self, t: float) -> tuple[float, float]:
        """(M [Nm], dM/dt [Nm/s]) at time t."""
        tau = t - self.t0
        e = math.exp(-self.sigma * tau)
        c, s = math.cos(self.wd * tau), math.sin(self.wd * tau)
        torque = self.m_set + e * (self.c_cos * c + self.c_sin * s)
        rate = e * (
            (self.c_sin * self.wd - self.sigma * self.c_cos) * c
            - (self.c_cos * self.wd + self.sigma * self.c_sin) * s
        )
        return torque, rate


def natural_frequency(motor: Motor) -> float:
    """Undamped natural angular frequency of the PT2 [rad/s]."""
    return 1.0 / math.sqrt(motor.t_i * motor.t_ers)


def damping_ratio(motor: Motor) -> float:
    """Damping ratio D of the PT2 [-]: T_I / (2 sqrt(T_I T_ers))."""
    return motor.t_i / (2.0 * math.sqrt(motor.t_i * motor.t_ers))
