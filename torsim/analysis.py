"""Torsional-vibration metrics of a Result: events, swing-up time, Vogel's law, energy estimate.

Definitions (article Section 4, Figs. 13–15; physics.md §6):

* **Event**: a change of the dynamic adhesion coefficient at one wheel — a step in time
  (``scenario.steps``/``adhesion_drop``) or a section boundary passed along the track. Its
  window runs to the next event (any wheel) or 1 s, whichever is first.
* **Before** values are means over the 20 ms before the event (one period of the wheelset mode).
* **dμ** = μ_after − μ_before of the *dynamic adhesion coefficient* μ0·C1·C3(w) (what the rail
  offers, Fig. 13 top), μ_after taken just after the event at the pre-event slip: the height of
  the step itself (negative for a drop).
* **dv_s** = slip velocity of the event's wheel at its first extreme after the event (its first
  turning point: a maximum when the wheel starts to slip, a minimum when it regains adhesion;
  the window's last value if it does not turn) − its value before [m/s].
* **dt_max** = time from the event to the first relative maximum of the dynamic torque M_t (the
  torque in the wheelset axle) [s], NaN if M_t does not turn in the window;
  **mt_first_max** = M_t there [Nm]; **mt_dynamic** = the
  amplitude of that first swing, (M_t at the first maximum − the minimum before it)/2 [Nm];
  **mt_abs_max** = the largest |M_t| in the window [Nm].
* **frequency_hz**: dominant frequency of M_t in the window (Hann-windowed FFT, 5–500 Hz).
* **Vogel** (eq. 1): M_t = 2π J_W f v_s / r_w with J_W the event wheel's inertia, f the dominant
  frequency and v_s = |dv_s|; ``vogel_ratio`` = mt_dynamic / Vogel, the simulated amplitude of
  the first swing over Vogel's prediction.
* **Energy estimate** (in the spirit of Yu and Breuer): ``energy_mt``, the dynamic-torque
  amplitude [Nm] of the limit cycle at which the contact's work per cycle on the wheelset mode
  equals the mode's damping loss (0: no limit cycle, the operating point is stable), see
  :func:`energy_balance_amplitude`.
* **Stress**: τ = 16 M / (π d³) for a solid axle of diameter d (``drivetrain.axle_diameter``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from torsim.model.drivetrain import chain_matrices
from torsim.model.modal import modal_analysis

WINDOW_MAX = 1.0  # [s] longest event window
BEFORE = 0.02  # [s] averaging span before an event


@dataclass
class Event:
    """Metrics of one adhesion change at one wheel (names are the database's columns)."""

    wheel: str
    time_s: float
    kind: str  # "time_step" or "section"
    d_mu: float
    d_vs: float
    slip_before: float
    dt_max: float
    mt_before: float
    mt_first_max: float
    mt_dynamic: float
    mt_abs_max: float
    frequency_hz: float
    vogel_mt: float
    vogel_ratio: float
    energy_mt: float
    stress_mpa: float

    def to_dict(self) -> dict:
        return asdict(self)


def shear_stress_mpa(torque: float, diameter: float) -> float:
    """Torsional shear stress τ = 16 M / (π d³) of a solid axle [MPa]; M [Nm], d [m]."""
    return 16.0 * abs(torque) / (math.pi * diameter**3) / 1e6


def vogel_torque(wheel_inertia: float, frequency: float, slip: float, radius: float) -> float:
    """Vogel's law (eq. 1): M_t = 2π J_W f v_s / r_w [Nm]."""
    return 2.0 * math.pi * wheel_inertia * frequency * abs(slip) / radius


def dominant_frequency(
    t: np.ndarray, x: np.ndarray, fmin: float = 5.0, fmax: float = 500.0
) -> float:
    """Frequency [Hz] of the largest spectral peak of x(t) (uniform t) within fmin … fmax."""
    if len(x) < 16:
        return float("nan")
    dt = float(np.median(np.diff(t)))
    y = (x - np.mean(x)) * np.hanning(len(x))
    n = 1 << int(math.ceil(math.log2(max(len(y) * 8, 1 / (0.25 * dt)))))
    spec = np.abs(np.fft.rfft(y, n))
    freq = np.fft.rfftfreq(n, dt)
    band = (freq >= fmin) & (freq <= fmax)
    if not band.any():
        return float("nan")
    k = int(np.flatnonzero(band)[np.argmax(spec[band])])
    if 0 < k < len(spec) - 1:  # parabolic refinement of the peak
        a, b, c = np.log(spec[k - 1 : k + 2] + 1e-300)
        k = k + 0.5 * (a - c) / (a - 2 * b + c)
    return float(k * (freq[1] - freq[0]))


def first_extreme(x: np.ndarray, tol: float) -> int:
    """Index of the first turning point of x (change of direction by more than ``tol``)."""
    start = x[0]
    direction, best = 0, 0
    for i in range(1, len(x)):
        if direction == 0:
            if abs(x[i] - start) > tol:
                direction = 1 if x[i] > start else -1
                best = i
            continue
        if (x[i] - x[best]) * direction > 0:
            best = i
        elif abs(x[i] - x[best]) > tol:
            return best
    return len(x) - 1


def first_relative_max(x: np.ndarray, tol: float) -> int:
    """Index of the first local maximum of x that stands ``tol`` above the minimum before it;
    −1 if there is none (the torque does not oscillate, e.g. at very low speed)."""
    low = x[0]
    for i in range(1, len(x) - 1):
        low = min(low, x[i])
        if x[i] >= x[i - 1] and x[i] > x[i + 1] and x[i] - low > tol:
            return i
    return -1


def refine_peak(t: np.ndarray, x: np.ndarray, i: int) -> tuple[float, float]:
    """(time, value) of the peak at sample i, refined by a parabola through i−1, i, i+1."""
    if 0 < i < len(x) - 1:
        a, b, c = x[i - 1], x[i], x[i + 1]
        den = a - 2 * b + c
        if den < 0:
            off = 0.5 * (a - c) / den
            return float(t[i] + off * (t[i + 1] - t[i])), float(b - 0.25 * (a - c) * off)
    return float(t[i]), float(x[i])


def energy_balance_amplitude(
    laws,
    slips: tuple[float, float],
    speed: float,
    omega: float,
    modal_damping: float,
    wheel_amplitudes: tuple[float, float],
    radius: float,
) -> float:
    """Slip-velocity amplitude v̂ [m/s] of the limit cycle of the wheelset mode.

    Energy per cycle fed by the contact of each wheel j whose slip oscillates as
    w_j = w0 + v̂_j cos θ: E_in = −(1/Ω) Σ_j ∫ F_j(w0 + v̂_j cos θ) v̂_j cos θ dθ (positive where
    the adhesion curve falls: a negative slope is negative damping). Energy absorbed by the
    mode's damping: E_d = π c Ω θ̂², c the modal damping coefficient of the mode normalised to
    the event wheel and θ̂ = v̂/(r Ω) its angle amplitude. The amplitude is the largest
    v̂ ≤ 5 m/s with E_in = E_d; zero when the contact absorbs energy at every amplitude (the
    operating point is stable).
    ``laws`` is a pair of (PolachLaw, C1) per wheel (right, left); ``wheel_amplitudes`` the mode
    shape's |amplitude| of the right and left wheel, normalised to the event wheel; ``slips``
    their operating slip velocities [m/s] at vehicle speed ``speed`` [m/s].
    """
    theta = np.linspace(0.0, 2.0 * math.pi, 181)[:-1]
    cos = np.cos(theta)

    def surplus(v_hat: float) -> float:
        e_in = 0.0
        for (lw, cc), amp, w0 in zip(laws, wheel_amplitudes, slips, strict=True):
            vj = v_hat * amp
            forces = lw.force_array(w0 + vj * cos, speed, cc)
            e_in -= np.mean(forces * vj * cos) * 2.0 * math.pi / omega
        e_d = math.pi * modal_damping * omega * (v_hat / (radius * omega)) ** 2
        return e_in - e_d

    grid = np.geomspace(1e-4, 5.0, 80)
    values = np.array([surplus(v) for v in grid])
    positive = np.flatnonzero(values > 0)
    if len(positive) == 0:
        return 0.0
    k = positive[-1]
    if k == len(grid) - 1:
        return float(grid[-1])
    lo, hi = grid[k], grid[k + 1]
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if surplus(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


def _event_list(result) -> list[tuple[float, str, str]]:
    d = result.data
    t, x = d["time"].to_numpy(), d["position"].to_numpy()
    events = []
    for wheel, (times, positions) in result.adhesion_changes.items():
        for te in times:
            if t[0] < te < t[-1]:
                events.append((float(te), wheel, "time_step"))
        for xb in positions:
            if x[0] < xb < x[-1]:
                k = int(np.searchsorted(x, xb))
                events.append((float(t[k]), wheel, "section"))
    return sorted(events)


def torsional_events(result, axle_diameter: float | None = None) -> list[Event]:
    """Every adhesion change in ``result`` with its metrics (see module docstring)."""
    veh = result.vehicle
    diameter = axle_diameter or veh.drivetrain.axle_diameter
    d = result.data
    t = d["time"].to_numpy()
    torque = d["axle_torque"].to_numpy()
    inertias = veh.drivetrain.reflected_inertias()
    wheel_name = {"right": veh.drivetrain.right_wheel, "left": veh.drivetrain.left_wheel}
    events = _event_list(result)
    modal = None
    out = []
    for k, (te, wheel, kind) in enumerate(events):
        later = [e[0] for e in events[k + 1 :] if e[0] > te + 1e-9]
        t_end = min([te + WINDOW_MAX, t[-1], *later])
        before = (t >= te - BEFORE) & (t < te)
        win = (t >= te) & (t <= t_end)
        if before.sum() < 2 or win.sum() < 16:
            continue
        tw, mw = t[win], torque[win]
        slip = d[f"slip_velocity_{wheel}"].to_numpy()
        slip_before = float(slip[before].mean())
        i0 = int(np.flatnonzero(win)[0])
        d_mu = float("nan")  # a measured ride has no available μ (torsim.rides.measured)
        if f"mu_available_{wheel}" in d:
            mu_av = d[f"mu_available_{wheel}"].to_numpy()
            d_mu = float(mu_av[min(i0 + 1, len(t) - 1)] - mu_av[before][-1])
        sw = slip[win]
        j = first_extreme(sw, tol=1e-3)
        d_vs = float(sw[j] - slip_before)
        mt_before = float(torque[before].mean())
        tol = max(50.0, 0.002 * abs(mt_before))
        i = first_relative_max(mw, tol)
        nan = float("nan")
        t_peak, m_peak = refine_peak(tw, mw, i) if i >= 0 else (nan, nan)
        freq = dominant_frequency(tw, mw)
        j_w = inertias[wheel_name[wheel]]
        vogel = vogel_torque(j_w, freq, d_vs, veh.wheel.radius) if math.isfinite(freq) else 0.0
        dyn = 0.5 * (m_peak - float(np.min(mw[: i + 1]))) if i >= 0 else nan
        if modal is None:
            modal = modal_analysis(veh.drivetrain)
        # operating slips the swing-up reaches: both wheels' mean over the window's last 50 ms
        late = win & (t >= t_end - 0.05)
        slips = (
            float(d["slip_velocity_right"][late].mean()),
            float(d["slip_velocity_left"][late].mean()),
        )
        energy = _energy_estimate(result, wheel, te, slips, modal)
        out.append(
            Event(
                wheel=wheel,
                time_s=te,
                kind=kind,
                d_mu=d_mu,
                d_vs=d_vs,
                slip_before=slip_before,
                dt_max=t_peak - te,
                mt_before=mt_before,
                mt_first_max=m_peak,
                mt_dynamic=dyn,
                mt_abs_max=float(np.max(np.abs(mw))),
                frequency_hz=freq,
                vogel_mt=vogel,
                vogel_ratio=dyn / vogel if vogel > 0 else float("nan"),
                energy_mt=energy,
                stress_mpa=shear_stress_mpa(float(np.max(np.abs(mw))), diameter),
            )
        )
    return out


def _energy_estimate(result, wheel: str, te: float, slips: tuple[float, float], modal) -> float:
    """Limit-cycle amplitude of the dynamic torque [Nm] after the event (energy balance)."""
    veh = result.vehicle
    dtp = veh.drivetrain
    names = modal.coordinates
    mode = min(2, len(names) - 1)  # the wheelset torsion mode (article: mode 3)
    raw = dict(zip(names, modal.mode_shapes[mode], strict=True))
    ref = raw[dtp.right_wheel if wheel == "right" else dtp.left_wheel]
    if ref == 0 or result.profile is None:
        return 0.0
    phi = {n: v / ref for n, v in raw.items()}  # mode shape, event wheel = 1
    omega = 2 * math.pi * modal.frequencies_hz[mode]
    _, _, _, damp = chain_matrices(dtp)
    vec = np.array([phi[n] for n in names])
    c_modal = float(vec @ damp @ vec)  # modal damping coefficient [Nm s/rad]
    x = float(np.interp(te, result.data["time"], result.data["position"]))
    speed = float(np.interp(te, result.data["time"], result.data["vehicle_speed"]))
    laws = tuple(result.profile.lookup(k, te + 1e-9, x) for k in (0, 1))
    amps = (abs(phi[dtp.right_wheel]), abs(phi[dtp.left_wheel]))
    v_hat = energy_balance_amplitude(laws, slips, speed, omega, c_modal, amps, veh.wheel.radius)
    twist = v_hat / (veh.wheel.radius * omega) * abs(phi[dtp.right_wheel] - phi[dtp.left_wheel])
    return float(dtp.springs[dtp.axle].stiffness * twist)


def events_frame(events: list[Event]) -> pd.DataFrame:
    """Events as a DataFrame (one row per event)."""
    return pd.DataFrame([e.to_dict() for e in events])


def linear_fit(x, y) -> dict:
    """Least-squares line y = slope x + intercept with R² and n."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 2 or np.ptp(x) == 0:
        return {"slope": float("nan"), "intercept": float("nan"), "r2": float("nan"), "n": len(x)}
    slope, intercept = np.polyfit(x, y, 1)
    resid = y - (slope * x + intercept)
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum(resid**2)) / ss_tot if ss_tot > 0 else 1.0
    return {"slope": float(slope), "intercept": float(intercept), "r2": r2, "n": int(len(x))}


def adhesion_step_study(
    vehicle, drops=None, scenario: str = "adhesion_step", progress=None
) -> pd.DataFrame:
    """The article's Section 4 study: one run per drop of the left wheel's μ (Figs. 14, 15).

    Returns one row per drop with the left-wheel event's metrics (``drop`` in 0 … 1).
    """
    from torsim.scenario import load_scenario
    from torsim.simulation import Simulation

    if drops is None:
        drops = [round(0.05 * k, 2) for k in range(1, 21)]
    rows = []
    for drop in drops:
        sc = load_scenario(scenario, [("adhesion_drop", float(drop))])
        result = Simulation(vehicle, sc).run()
        events = [e for e in torsional_events(result) if e.wheel == sc.adhesion_drop_wheel]
        rows.append({"drop": drop, **events[0].to_dict()})
        if progress is not None:
            progress(drop)
    return pd.DataFrame(rows)


def oscillation_growth_rate(
    t, x, frequency: float, amplitude_max: float = float("inf"), settle: float = 0.1
) -> float:
    """Exponential growth rate σ [1/s] of the oscillation of x(t) near ``frequency`` [Hz].

    Band-pass ±20 % around the frequency (Butterworth, zero phase), Hilbert envelope, and a
    log-linear fit where the envelope is below ``amplitude_max`` (the linear range), leaving out
    ``settle`` seconds at both ends (filter transients). σ > 0 grows, σ < 0 decays.
    """
    from scipy import signal

    t, x = np.asarray(t, float), np.asarray(x, float)
    nyquist = 0.5 / float(np.median(np.diff(t)))
    b, a = signal.butter(2, [0.8 * frequency / nyquist, 1.2 * frequency / nyquist], btype="band")
    envelope = np.abs(signal.hilbert(signal.filtfilt(b, a, x - np.mean(x))))
    sel = (t > t[0] + settle) & (t < t[-1] - settle) & (envelope < amplitude_max)
    sel &= envelope > 0
    if sel.sum() < 10:
        return float("nan")
    return float(np.polyfit(t[sel], np.log(envelope[sel]), 1)[0])
