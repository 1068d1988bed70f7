"""Schwartz's slip control (article Section 2.2.2, Table 2) and three simple controllers.

The article describes the structure but not the block diagram (its Figure 6 is not in the text).
This is torsim's reconstruction. Every assumption is listed here, with what was measured (on
the class 120 chain of br120.toml) when the other readings were tried.

Structure (sampled every ``control.sample_time``, default 1 ms):

1. **Acceleration adaption.** ``a`` stands for the *vehicle* acceleration [m/s²]. It is estimated
   from the change of the measured rotor speed: a_meas = r·(ω_k − ω_{k−1})/T_s, smoothed by a
   first-order filter with time constant ``control.accel_filter_time`` (0.2 s), and the filtered
   value is **clamped to ± a_lim, a_lim = traction force / train mass** (``scenario.
   traction_force`` / ``train.mass``: the largest acceleration the driver's set value can give
   the train; ``accel_limit``, set by :func:`schwartz_factory`). The filter runs at **every
   sample, in both branches**. In the a₁ branch the set value uses this estimate, a₁ = a + Δa;
   its value is stored together with each new torque peak, and in the a₀ branch the stored value
   is used, a₀ = a_stored − Δa (eq. 9), while the filter goes on following the rotor; on the
   switch back to a₁ the filter's present value is used (it does not restart from the stored
   one). Why: ``a`` is meant to be the vehicle's acceleration, and a slipping wheel's is not —
   past the adhesion maximum the rotor accelerates at several m/s², while the vehicle cannot
   accelerate faster than its traction over its mass; the clamp keeps the estimate within what
   the vehicle can do. The filter runs in a₀ too so that the estimate stays continuous over the
   switches. What each choice does, measured on the class 120 chain (wet_ride, left rail at
   wetness 0.5; switches of the logic, peak |M_t|): at 20 km/h and one wet section 12 switches,
   48.7 kNm as coded; clamp lifted 6 switches, 42.3 kNm; filter frozen in a₀ and restarted from
   the stored value (this docstring's former reading) 8 switches, 56.0 kNm (+15 %). At 10 km/h
   over wet_intervals' two sections (a limit cycle right of the maximum, 21.8 s) 1590 switches,
   170.7 kNm as coded; clamp lifted 810, 165.9 kNm; filter frozen 514, 209.1 kNm (+22 %). The
   clamp changes the peaks by < 15 % here; the filter's branch is the larger choice. Both are
   reconstruction choices (the article gives no block diagram), pinned by
   tests/test_slip_control.py.
2. **Rotation-speed controller.** The speed set value ω_set [rad/s, wheel side] integrates
   a₁ or a₀ (divided by r); the P element gives M_set = k_P · (ω_set − ω). **k_P is read on the
   wheel side** (Nm wheel torque per rad/s wheel speed): read on the motor side, k_P·i² ≈ 3.1e5
   Nm s/rad against the ≈ 460 kg m² rotor puts the loop crossover near 100 Hz, above the PT2's
   30 Hz, and the loop oscillates (measured). While the wheels adhere, M_set ramps
   at k_P·Δa/r ≈ 5.9 kNm/s.
3. **Peak value storage and determination logic.** In a₁ the storage keeps the largest M_set
   since the last switch, in a₀ the smallest. When M_set falls ΔM below the stored maximum
   (the operating point has passed the adhesion maximum and the wheel speeds up), the logic
   switches to a₀; when it rises ΔM above the stored minimum (the wheel has regained adhesion),
   back to a₁. **ΔM is read on the motor side** (Schwartz's motor torque): ΔM_wheel = i·ΔM =
   482 Nm at i = 4.818. Smaller thresholds switch on torsional ripple of M_set (false peaks).
4. **Release of speed increase and anti-windup.** The driver's traction set value (the
   scenario's ``traction_force``, 300 kN per locomotive = 75 kN per axle, ×r as torque) caps
   M_set. At the cap, and at zero torque, ω_set is reset to ω + M_set/k_P, so that the speed
   set value never runs ahead of what the limited torque can follow: an increase of speed is
   only released while the traction set value is not reached, and the controller cannot wind
   down into a deadlock at zero torque.
5. **Start.** From halt (or any speed) with ω_set = ω + M_0/k_P, a = 0, the a₁ branch and the
   stored peak M_0 = the initial set value (0 from halt).
"""

from __future__ import annotations

import bisect
import math

from torsim.control.base import Measurement
from torsim.errors import TorsimInputError


class SchwartzSlipControl:
    """Schwartz's adhesion-maximum seeking slip control, reconstructed (see module docstring)."""

    state_names = ("branch", "speed_set", "accel_estimate", "torque_peak", "switches")

    def __init__(
        self,
        radius: float,
        k_p: float,
        delta_a: float,
        delta_m_wheel: float,
        torque_limit: float,
        sample_time: float,
        accel_filter_time: float,
        torque_filter_time: float = 0.0,
        accel_limit: float = math.inf,
    ):
        if torque_limit <= 0:
            raise TorsimInputError(
                "traction set value must be > 0 N", key="scenario.traction_force"
            )
        self.sample_time = sample_time
        self.r, self.k_p, self.delta_a = radius, k_p, delta_a
        self.delta_m = delta_m_wheel
        self.limit = torque_limit
        self.alpha = min(1.0, sample_time / accel_filter_time)
        self.beta = 1.0 if torque_filter_time <= 0 else min(1.0, sample_time / torque_filter_time)
        self.accel_limit = accel_limit
        self.smooth = 0.0
        self.branch = 1
        self.speed_set = self.accel = self.accel_stored = 0.0
        self.peak = self.prev_speed = 0.0
        self.switches = 0

    def start(self, m: Measurement, torque: float) -> None:
        self.branch, self.switches = 1, 0
        self.speed_set = m.rotor_speed + torque / self.k_p
        self.prev_speed = m.rotor_speed
        self.accel = self.accel_stored = 0.0
        self.peak = self.smooth = torque

    def step(self, m: Measurement) -> float:
        speed = m.rotor_speed
        ts = self.sample_time
        a_meas = self.r * (speed - self.prev_speed) / ts
        self.accel += self.alpha * (a_meas - self.accel)
        lim = self.accel_limit
        self.accel = -lim if self.accel < -lim else (lim if self.accel > lim else self.accel)
        if self.branch == 1:
            a_set = self.accel + self.delta_a
        else:
            a_set = self.accel_stored - self.delta_a
        self.prev_speed = speed
        self.speed_set += a_set / self.r * ts
        torque = self.k_p * (self.speed_set - speed)
        if torque > self.limit:  # driver limit reached: no further speed increase released
            torque = self.limit
            self.speed_set = speed + torque / self.k_p
        elif torque < 0.0:  # traction only: never wind below zero torque
            torque = 0.0
            self.speed_set = speed
        # determination logic on the smoothed set value: torsional ripple is no adhesion peak
        self.smooth += self.beta * (torque - self.smooth)
        m_smooth = self.smooth  # the smoothed torque set value [Nm]; m is the Measurement
        if self.branch == 1:
            if m_smooth > self.peak:
                self.peak, self.accel_stored = m_smooth, self.accel
            elif m_smooth < self.peak - self.delta_m:  # past the adhesion maximum
                self.branch, self.peak = 0, m_smooth
                self.switches += 1
        else:
            if m_smooth < self.peak:
                self.peak = m_smooth
            if m_smooth > self.peak + self.delta_m or torque == 0.0:  # regained / no torque
                self.branch, self.peak = 1, m_smooth
                self.switches += 1
        return torque

    def state(self) -> tuple[float, ...]:
        return (float(self.branch), self.speed_set, self.accel, self.peak, float(self.switches))


class ConstantTorque:
    """A fixed torque set value [Nm, wheel side], passed through the PT2 motor."""

    state_names: tuple[str, ...] = ()

    def __init__(self, torque: float, sample_time: float):
        self.torque, self.sample_time = torque, sample_time

    def start(self, m: Measurement, torque: float) -> None:
        pass

    def step(self, m: Measurement) -> float:
        return self.torque

    def state(self) -> tuple[float, ...]:
        return ()


class OpenLoop:
    """Torque set value from a time table [(t s, M Nm wheel side)], linear in between, held
    constant before the first and after the last point."""

    state_names: tuple[str, ...] = ()

    def __init__(self, table: list[tuple[float, float]], sample_time: float):
        if not table:
            raise TorsimInputError(
                "open_loop needs a non-empty table of [time, torque]", key="control.table"
            )
        times = [float(t) for t, _ in table]
        if any(b <= a for a, b in zip(times, times[1:], strict=False)):
            raise TorsimInputError("table times must increase", key="control.table")
        self.times, self.values = times, [float(v) for _, v in table]
        self.sample_time = sample_time

    def start(self, m: Measurement, torque: float) -> None:
        pass

    def step(self, m: Measurement) -> float:
        t, times, values = m.time, self.times, self.values
        if t <= times[0]:
            return values[0]
        if t >= times[-1]:
            return values[-1]
        k = bisect.bisect_right(times, t)
        f = (t - times[k - 1]) / (times[k] - times[k - 1])
        return values[k - 1] + f * (values[k] - values[k - 1])

    def state(self) -> tuple[float, ...]:
        return ()


class SpeedHold:
    """The slip control's rotation-speed P controller with its set value frozen at the start:
    M_set = M_0 + k_P (ω_set − ω), ω_set = the rotor speed at t = 0. Holds an operating point on
    either side of the adhesion maximum — what the stability map linearises (its ``control``
    option), used to check the map against time simulations."""

    state_names: tuple[str, ...] = ()

    def __init__(self, k_p: float, sample_time: float):
        self.k_p, self.sample_time = k_p, sample_time
        self.torque0 = self.speed_set = 0.0

    def start(self, m: Measurement, torque: float) -> None:
        self.torque0, self.speed_set = torque, m.rotor_speed

    def step(self, m: Measurement) -> float:
        return self.torque0 + self.k_p * (self.speed_set - m.rotor_speed)

    def state(self) -> tuple[float, ...]:
        return ()


def schwartz_factory(vehicle, scenario) -> SchwartzSlipControl:
    c = vehicle.control
    return SchwartzSlipControl(
        radius=vehicle.wheel.radius,
        k_p=c.k_p,
        delta_a=c.delta_a,
        delta_m_wheel=c.delta_m * vehicle.drivetrain.gear_ratio,
        torque_limit=scenario.traction_force / vehicle.train.driven_axles * vehicle.wheel.radius,
        sample_time=c.sample_time,
        accel_filter_time=c.accel_filter_time,
        torque_filter_time=c.torque_filter_time,
        accel_limit=scenario.traction_force / vehicle.train.mass,
    )


def constant_torque_factory(vehicle, scenario) -> ConstantTorque:
    return ConstantTorque(vehicle.control.torque, vehicle.control.sample_time)


def open_loop_factory(vehicle, scenario) -> OpenLoop:
    return OpenLoop(vehicle.control.table, vehicle.control.sample_time)


def speed_hold_factory(vehicle, scenario) -> SpeedHold:
    return SpeedHold(vehicle.control.k_p, vehicle.control.sample_time)
