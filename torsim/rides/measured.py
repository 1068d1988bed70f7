"""A measured ride as a :class:`torsim.Result`: the same event analysis, the same table.

What a measurement has, and what follows from it (wheel side, SI; J from the vehicle file):

* **Slip velocity** w = ω r − V per wheel, from the wheel speeds and the vehicle speed.
* **Position** x(t) = ∫ V dt (``scipy.integrate.cumulative_trapezoid``), for the spraying.
* **Tangential force of the left (indirectly driven) wheel**, from its equation of motion — the
  axle is the only torque on it besides the contact: J_L ω̇_L = M_t − F_L r, so
  F_L = (M_t − J_L ω̇_L) / r, exact at every frequency. ω̇ is a Savitzky–Golay derivative
  (cubic, 5 ms: short against the wheelset mode's 20 ms period).
* **Tangential force of the right (directly driven) wheel**, only with a motor torque or current
  channel: F_R = (M_motor − M_t − (J_drive + J_R) ω̇_R) / r, the drive (rotor, gears, hollow
  shaft) taken as rigid — quasi-static, valid for means over a period of its 21 Hz mode or more,
  not for single samples. Without motor torque μ_R is not measured.
* **μ** = F / Q (Q the static wheel load ``wheel.load``): the *transmitted* adhesion coefficient.
  The rail's available μ (the simulation's ``mu_available_*``) cannot be measured.
* **dμ** of a measured event: ``d_mu_transmitted``, the change of the transmitted μ of the
  event's wheel between the 20 ms before the event and the 20 ms from the first turning point of
  its slip (when the wheel has taken up the change, as for dv_s) — the step of the adhesion
  characteristic as the wheel feels it, computed by ``torsional_events`` for simulated runs
  too, so that the two compare like with like. NaN where μ of that wheel is not measured.
  ``d_mu`` (the step of the rail's available μ, the simulation's Fig. 14 quantity) is NaN.
* dv_s, dt_max, M_t, frequency, Vogel and the stress are ``torsim.torsional_events``'s
  unchanged. The energy estimate needs the contact law and is 0 for measured rides.

**Adhesion changes** (the events' times), documented criteria:

* with a **spraying** channel: each switching of the valve is a section boundary where the rail
  changes between dry and wet, ``lead`` metres ahead of the wheelset — so the change reaches
  both wheels when the vehicle has run ``lead`` further (one event per wheel, kind "section");
* otherwise from the **slip**: a change is where the mean slip of both wheels, low-passed at
  10 Hz (below the 21 Hz drive mode; the 51 Hz wheelset mode, wheels in antiphase, cancels in
  the mean), changes faster than ``SLIP_RATE`` = 1 m/s² — a slip-controlled drive near the
  adhesion maximum changes the slip five to ten times slower (0.1–0.2 m/s² measured on the
  class 120 before the adhesion step). Its onset: the contact force changes at once, so the
  wheel's circumferential acceleration r ω̇ jumps (ΔF r²/J: 27 m/s² for the article's 35 %
  drop at 20 km/h); the onset is the first sample from 50 ms before the detection on where r ω̇
  leaves its mean of the 20 ms before that by more than 5 of its standard deviations there,
  and at least ``ONSET_ACCEL`` = 2 m/s². The wheel whose acceleration jumps first is the
  event's, both wheels if they jump within 1 ms (kind "slip"). The zero-phase filters
  (150 Hz, the 5 ms derivative) move the onset early by up to ~3 ms. Changes within 0.2 s of
  the previous one belong to its swing-up.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pandas as pd
from scipy import signal
from scipy.integrate import cumulative_trapezoid
from scipy.ndimage import label

from torsim.analysis.events import BEFORE, Event, torsional_events
from torsim.config.parameters import Vehicle
from torsim.rides.reader import MeasuredSeries

SLIP_RATE = 1.0  # [m/s²] slip-change rate that marks an adhesion change (see docstring)
SLIP_LOWPASS = 10.0  # [Hz] low-pass of the mean slip for the detection
MIN_GAP = 0.2  # [s] changes closer than this to the previous one belong to its swing-up
DERIVATIVE_SPAN = 5e-3  # [s] Savitzky–Golay window for wheel accelerations
ONSET_ACCEL = 2.0  # [m/s²] least jump of a wheel's acceleration that marks the onset


def derived_frame(series: MeasuredSeries, vehicle: Vehicle) -> pd.DataFrame:
    """The series with position, slip velocities, forces and μ added (see module docstring)."""
    d = series.data.copy()
    t, r, q = d["time"].to_numpy(), vehicle.wheel.radius, vehicle.wheel.load
    speed = d["vehicle_speed"].to_numpy()
    d["position"] = cumulative_trapezoid(speed, t, initial=0.0)
    dtp = vehicle.drivetrain
    inertia = dtp.reflected_inertias()
    accel = {}
    for side in ("right", "left"):
        omega = d[f"wheel_speed_{side}"].to_numpy()
        d[f"slip_velocity_{side}"] = omega * r - speed
        accel[side] = wheel_acceleration(omega, series.rate_hz)
    torque = d["axle_torque"].to_numpy()
    d["force_left"] = (torque - inertia[dtp.left_wheel] * accel["left"]) / r
    d["mu_left"] = d["force_left"] / q
    if "motor_torque" in d:
        drive = sum(j for name, j in inertia.items() if name != dtp.left_wheel)
        d["force_right"] = (d["motor_torque"].to_numpy() - torque - drive * accel["right"]) / r
        d["mu_right"] = d["force_right"] / q
    return d


def wheel_acceleration(omega: np.ndarray, rate_hz: float) -> np.ndarray:
    """dω/dt [rad/s²]: cubic Savitzky–Golay derivative over ``DERIVATIVE_SPAN``."""
    window = max(5, int(round(DERIVATIVE_SPAN * rate_hz)) | 1)
    return signal.savgol_filter(omega, window, 3, deriv=1, delta=1.0 / rate_hz)


def spraying_changes(frame: pd.DataFrame, lead: float, rails: str = "both") -> dict:
    """Section boundaries [m] where the spraying switches, ``lead`` ahead, for the wheels of
    the sprayed ``rails``."""
    on = frame["spraying"].to_numpy() > 0.5
    x = frame["position"].to_numpy()
    k = np.flatnonzero(on[1:] != on[:-1]) + 1  # first sample after each switching
    boundaries = [float(0.5 * (x[i - 1] + x[i]) + lead) for i in k]
    return {side: ([], boundaries if rails in (side, "both") else []) for side in ("right", "left")}


def wet_after(frame: pd.DataFrame, event_time: float, lead: float) -> bool:
    """Whether the rail is wet after a spraying boundary passed at ``event_time`` [s]: the
    valve's state when the nozzle, ``lead`` ahead, was where the wheel is then."""
    t, x = frame["time"].to_numpy(), frame["position"].to_numpy()
    x_nozzle = float(np.interp(event_time, t, x)) - lead
    i = min(int(np.searchsorted(x, x_nozzle, side="right")), len(x) - 1)
    return bool(frame["spraying"].to_numpy()[i] > 0.5)


def wet_under_wheel(frame: pd.DataFrame, lead: float) -> np.ndarray:
    """Per sample, whether the rail under the wheel is wet: the valve's state when the nozzle,
    ``lead`` [m] ahead, was where the wheel is now (as :func:`wet_after`, for every sample)."""
    x = frame["position"].to_numpy()
    i = np.clip(np.searchsorted(x, x - lead, side="right"), 0, len(x) - 1)
    return frame["spraying"].to_numpy()[i] > 0.5


def slip_changes(frame: pd.DataFrame, rate_hz: float, radius: float) -> dict:
    """Times [s] of adhesion changes found from the slip, per wheel (see module docstring)."""
    t = frame["time"].to_numpy()
    slip = {s: frame[f"slip_velocity_{s}"].to_numpy() for s in ("right", "left")}
    sos = signal.butter(4, SLIP_LOWPASS / (0.5 * rate_hz), output="sos")
    mean = signal.sosfiltfilt(sos, 0.5 * (slip["right"] + slip["left"]))
    rate = np.gradient(mean, t)
    edge = int(0.1 * rate_hz)  # the filter's start and end transients
    fast = np.abs(rate) > SLIP_RATE
    fast[:edge], fast[-edge:] = False, False
    accel = {
        s: radius * wheel_acceleration(frame[f"wheel_speed_{s}"].to_numpy(), rate_hz)
        for s in ("right", "left")
    }
    regions, count = label(fast)
    changes: dict[str, tuple[list, list]] = {"right": ([], []), "left": ([], [])}
    last = -math.inf
    for n in range(1, count + 1):
        k = int(np.flatnonzero(regions == n)[0])
        if t[k] - last < MIN_GAP:
            continue
        onsets = {s: _onset(t, a, t[k]) for s, a in accel.items()}
        if not all(math.isfinite(v) for v in onsets.values()):
            continue
        first = min(onsets.values())
        for side, onset in onsets.items():
            if onset - first <= 1e-3:
                changes[side][0].append(first)
        last = first
    return changes


def _onset(t: np.ndarray, accel: np.ndarray, t_detect: float) -> float:
    """First time from ``t_detect`` − 50 ms on where the wheel's circumferential acceleration
    ``accel`` [m/s²] leaves its level of the 20 ms before (see module docstring)."""
    ref = (t >= t_detect - 0.05 - BEFORE) & (t < t_detect - 0.05)
    if ref.sum() < 4:
        return math.nan
    level, spread = float(accel[ref].mean()), float(accel[ref].std())
    search = np.flatnonzero((t >= t_detect - 0.05) & (t <= t_detect + 0.2))
    away = np.abs(accel[search] - level) > max(5 * spread, ONSET_ACCEL)
    return float(t[search[np.argmax(away)]]) if away.any() else math.nan


def measured_result(
    series: MeasuredSeries, vehicle: Vehicle, lead: float = 0.0, rails: str = "both"
):
    """A :class:`~torsim.run.simulation.Result` of the measured ride (no scenario, no contact law)
    and the criterion its adhesion changes were found by ('spraying' or 'slip'). ``lead`` [m]
    and ``rails`` are the spraying channel's."""
    from torsim.run.simulation import Result

    frame = derived_frame(series, vehicle)
    if "spraying" in frame:
        changes, criterion = spraying_changes(frame, lead, rails), "spraying"
    else:
        changes = slip_changes(frame, series.rate_hz, vehicle.wheel.radius)
        criterion = "slip"
    metadata = {
        "origin": "measured",
        "source": str(series.source),
        "source_hash": series.source_hash,
        "format": series.file_format,
        "rate_hz": series.rate_hz,
        "criterion": criterion,
        "spraying_lead": lead,
    }
    return Result(frame, metadata, vehicle, None, changes, None), criterion


def measured_events(result, criterion: str) -> list[Event]:
    """``torsional_events`` of the measured ride, with the measured dμ and the criterion as the
    kind ('section' for spraying boundaries, 'slip' for changes found from the slip).

    The kind of change (``change``: 'dry->wet' / 'wet->dry') is the valve's (spraying) or the
    slip's direction (slip rising: adhesion lost), not dμ's sign: the available dμ is not
    measured."""
    events = torsional_events(result)
    lead = result.metadata.get("spraying_lead", 0.0)
    out = []
    for e in events:
        # the rail's available μ is not measured; the transmitted dμ (analysis) only on the
        # left wheel, whose force is exact (see the module docstring)
        extra: dict[str, Any] = {"d_mu": math.nan}
        if e.wheel != "left":
            extra["d_mu_transmitted"] = math.nan
        if criterion == "spraying":
            extra["kind"] = "section"
            wet = wet_after(result.data, e.time_s, lead)
        else:
            extra["kind"] = "slip"
            wet = e.d_vs > 0
        extra["change"] = "dry->wet" if wet else "wet->dry"
        out.append(dataclasses.replace(e, **extra))
    return out
