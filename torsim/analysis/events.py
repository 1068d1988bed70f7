"""Torsional-vibration metrics of a Result: events, swing-up time, Vogel's law, energy estimate.

Definitions (article Section 4, Figs. 13–15; Vogel: article eq. 1 and Section 1.1):

* **Event**: a change of the dynamic adhesion coefficient at one wheel — a step in time
  (``scenario.steps``/``adhesion_drop``) or a section boundary passed along the track. Its
  window runs to the next event (any wheel) or 1 s, whichever is first.
* **Before** values are means over the 20 ms before the event (one period of the wheelset mode).
* **dμ** = μ_after − μ_before of the *dynamic adhesion coefficient* μ0·C1·C3(w) (what the rail
  offers, Fig. 13 top), μ_after taken just after the event at the pre-event slip: the height of
  the step itself (negative for a drop).
* **dμ transmitted** (``d_mu_transmitted``) = the change of the utilised μ = F/Q of the event's
  wheel between the 20 ms before the event and the 20 ms from the first turning point of its
  slip (when the wheel has taken up the change, as for dv_s): the step as the wheel feels it,
  and the kind of dμ a measurement gives (torsim.rides.measured). NaN where μ = F/Q of that
  wheel is not known.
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
* **Grouping** (test rides): ``change`` is ``dry->wet`` where the rail's adhesion drops
  (dμ < 0) and ``wet->dry`` where it rises; ``rails`` is ``both`` where the other wheel's rail
  changes at the same instant, else ``one``; ``mode`` is the drive train's mode (the article's
  numbering, Table 3: 1 the rigid mode, 3 the wheelset torsion mode at 50.76 Hz) whose
  eigenfrequency lies nearest to ``frequency_hz``.
* **State when the change arrives**: ``amplitude_before_nm`` is half the peak-to-peak M_t over
  the 20 ms before the event [Nm] — the torsional swing still present (superposition: a change
  arriving before the last swing has decayed); ``working_point`` is the event wheel's slip
  velocity before the change over the slip velocity at the adhesion maximum of its rail then
  [-] (< 1 left of the maximum, 1 at it, > 1 right of it, where the wheelset mode loses its
  damping, docs/stability.md); ``utilisation`` is the event wheel's tangential force before the
  change over the adhesion maximum of its rail then [-] (1: the drive at its adhesion limit).
* **After the change**: ``growth_rate`` is the exponential growth rate [1/s] of the wheelset
  mode's swing in the window (> 0 it swings up; :func:`event_growth_rate`); ``trip_delay_s`` the
  time from the change to the first new trip of a vibration protection (control/protection.py;
  NaN without one, or without a trip in the window); ``traction_mean_n`` the mean tangential
  force of both wheels over the window [N] and ``window_s`` its length [s] — their weighted mean
  over a ride's events is the traction a protection costs (docs/open_questions.md).
* **Speed**: ``speed_kmh_event`` is the vehicle speed over the 20 ms before the change [km/h]
  — the event's own speed (a measured ride that accelerates has one per event; the run's
  ``speed_kmh`` is its start or mean).
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from torsim.config.parameters import DriveTrain
from torsim.config.scenario import WHEELS
from torsim.model.drivetrain import chain_matrices
from torsim.model.modal import modal_analysis, wheelset_mode

WINDOW_MAX = 1.0  # [s] longest event window
BEFORE = 0.02  # [s] averaging span before an event


@dataclass
class Event:
    """Metrics of one adhesion change at one wheel (:func:`torsional_events`).

    Each field is declared, with its unit and meaning, in :mod:`torsim.db.metrics` (the store
    refuses an undeclared one); the definitions are in :mod:`torsim.analysis.events`. The main ones:
    ``wheel``, ``time_s`` [s], ``d_mu`` [-] (the step of the dynamic adhesion coefficient),
    ``d_vs`` [m/s] (the slip velocity's change to its first turning point), ``dt_max`` [s]
    (event to the first maximum of the axle torque M_t), ``mt_first_max``, ``mt_dynamic``,
    ``mt_abs_max`` [Nm], ``frequency_hz`` [Hz], ``vogel_mt`` [Nm] (Vogel's law, article eq. 1),
    ``stress_mpa`` [MPa] (torsional shear stress of the axle).
    """

    wheel: str
    time_s: float
    kind: str  # "time_step" or "section"
    d_mu: float
    d_mu_transmitted: float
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
    change: str  # "dry->wet" (dμ < 0) or "wet->dry"
    rails: str  # "one", or "both" when the other rail changes at the same instant
    mode: int | None  # article's mode number nearest to frequency_hz (3: wheelset torsion)
    amplitude_before_nm: float
    working_point: float
    utilisation: float
    growth_rate: float = float("nan")  # [1/s] of the swing near frequency_hz in the window
    trip_delay_s: float = float("nan")  # [s] event → first trip of a vibration protection
    traction_mean_n: float = float("nan")  # [N] mean tangential force of both wheels, window
    window_s: float = float("nan")  # [s] length of the event's window
    wheel_inertia: str = ""  # the drive train's inertia of ``wheel`` (e.g. "left_wheel")
    wheelset: str | None = None  # the wheelset's name on a vehicle of N > 1 (None: N = 1)
    wheel_load_n: float | None = None  # [N] its wheel load before the event (load transfer)
    speed_kmh_event: float = float("nan")  # [km/h] vehicle speed over the 20 ms before

    def to_dict(self) -> dict:
        """The fields; ``wheelset`` only where there is more than one (a single-wheelset
        run's events keep today's keys)."""
        out = asdict(self)
        for key in ("wheelset", "wheel_load_n"):
            if out[key] is None:
                del out[key]
        return out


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

    def surplus(v_hat):
        """E_in − E_d at the amplitude ``v_hat`` [m/s], a float or a column (n, 1) of them
        (then n values, each computed as for the float alone: elementwise, one mean per row)."""
        e_in = 0.0
        for (lw, cc), amp, w0 in zip(laws, wheel_amplitudes, slips, strict=True):
            vj = v_hat * amp
            forces = lw.force_array(w0 + vj * cos, speed, cc)
            e_in -= np.mean(forces * vj * cos, axis=-1) * 2.0 * math.pi / omega
        e_d = math.pi * modal_damping * omega * (v_hat / (radius * omega)) ** 2
        return e_in - (e_d[:, 0] if np.ndim(e_d) else e_d)

    grid = np.geomspace(1e-4, 5.0, 80)
    # the grid in one call of each law (80 × 180 slips; the laws broadcast, model/contact/laws.py):
    # ~4 ms less per event than 80 calls, the same values (tests/test_analysis.py)
    values = surplus(grid[:, None])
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
    """Every adhesion change in ``result`` with its torsional metrics.

    Parameters
    ----------
    result : Result
        A simulated run (:meth:`Simulation.run`) or a measured ride.
    axle_diameter : float, optional
        Axle diameter d [m] for the shear stress τ = 16 M / (π d³); default the vehicle's
        ``drivetrain.axle_diameter``.

    Returns
    -------
    list of Event
        One per adhesion change at one wheel, in time order (empty if there is none); on a
        vehicle of N > 1 wheelsets every wheelset's, in wheelset order, each event naming its
        wheelset (found on :meth:`torsim.Result.wheelset`, at its own track position).
        The definitions of the metrics are in :mod:`torsim.analysis.events` (article Section 4).
    """
    names = getattr(result, "wheelset_names", ("ws1",))
    if len(names) == 1:
        return _wheelset_events(result, axle_diameter)
    trains = result.wheelsets.drivetrains  # each wheelset's own ([drivetrains.<name>])
    return [
        e for j, name in enumerate(names)
        for e in _wheelset_events(result.wheelset(j), axle_diameter, name, trains[j])
    ]  # fmt: skip


def _wheelset_events(
    result,
    axle_diameter: float | None = None,
    wheelset: str | None = None,
    drivetrain: DriveTrain | None = None,
) -> list[Event]:
    """The events of a single-wheelset result (``wheelset``: its name on a vehicle, whose
    ``drivetrain`` it has; default the vehicle's one drive train)."""
    veh = result.vehicle
    dtp = drivetrain if drivetrain is not None else veh.drivetrain
    diameter = axle_diameter or dtp.axle_diameter
    d = result.data
    t = d["time"].to_numpy()
    torque = d["axle_torque"].to_numpy()
    inertias = dtp.reflected_inertias()
    wheel_name = dict(zip(WHEELS, (dtp.right_wheel, dtp.left_wheel), strict=True))
    events = _event_list(result)
    if not events:
        return []
    modal = modal_analysis(dtp)
    # the swing is in the elastic modes: slower content (the drive's and the slip control's
    # response) is kept out of the frequency search
    f_low = 0.5 * min(f for f in modal.frequencies_hz if f > 0.0)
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
        d_mu_tr = _transmitted_mu_change(d, wheel, t, before, float(tw[j]))
        mt_before = float(torque[before].mean())
        tol = max(50.0, 0.002 * abs(mt_before))
        i = first_relative_max(mw, tol)
        nan = float("nan")
        t_peak, m_peak = refine_peak(tw, mw, i) if i >= 0 else (nan, nan)
        freq = dominant_frequency(tw, mw, fmin=f_low)
        j_w = inertias[wheel_name[wheel]]
        vogel = vogel_torque(j_w, freq, d_vs, veh.wheel.radius) if math.isfinite(freq) else 0.0
        dyn = 0.5 * (m_peak - float(np.min(mw[: i + 1]))) if i >= 0 else nan
        # operating slips the swing-up reaches: both wheels' mean over the window's last 50 ms
        late = win & (t >= t_end - 0.05)
        slips = (
            float(d["slip_velocity_right"][late].mean()),
            float(d["slip_velocity_left"][late].mean()),
        )
        energy = _energy_estimate(result, dtp, wheel, te, slips, modal)
        mt_pre = torque[before]
        point = _working_point(result, wheel, before, slip_before)
        simultaneous = any(
            abs(o[0] - te) < 1e-9 and o[1] != wheel for o in events[:k] + events[k + 1 :]
        )
        out.append(
            Event(
                wheel=wheel,
                time_s=te,
                kind=kind,
                d_mu=d_mu,
                d_mu_transmitted=d_mu_tr,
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
                change="dry->wet" if d_mu < 0 else "wet->dry",
                rails="both" if simultaneous else "one",
                mode=nearest_mode(freq, modal.frequencies_hz),
                amplitude_before_nm=0.5 * float(np.ptp(mt_pre)),
                working_point=point[0],
                utilisation=point[1],
                growth_rate=event_growth_rate(tw, mw, _wheelset_frequency(modal, dtp)),
                trip_delay_s=_trip_delay(d, win, te),
                traction_mean_n=_traction(d, win),
                window_s=float(t_end - te),
                wheel_inertia=wheel_name[wheel],
                wheelset=wheelset,
                wheel_load_n=float(d["wheel_load"][before].mean()) if "wheel_load" in d else None,
                speed_kmh_event=3.6 * float(d["vehicle_speed"].to_numpy()[before].mean()),
            )
        )
    return out


def _transmitted_mu_change(d, wheel: str, t, before, t_turn: float) -> float:
    """Change of μ = F/Q of ``wheel`` from the 20 ms before the event to the 20 ms from the
    slip's first turning point at ``t_turn`` [s] (see module docstring); NaN without μ."""
    column = f"mu_{wheel}"
    if column not in d:
        return float("nan")
    mu = d[column].to_numpy()
    after = (t >= t_turn) & (t < t_turn + BEFORE)
    if before.sum() < 2 or after.sum() < 2:
        return float("nan")
    return float(mu[after].mean() - mu[before].mean())


def event_growth_rate(t: np.ndarray, torque: np.ndarray, frequency: float) -> float:
    """Growth rate σ [1/s] of the swing of the dynamic torque at ``frequency`` [Hz] (the
    wheelset mode's) after an event: σ > 0 it swings up, σ < 0 it decays.

    :func:`oscillation_growth_rate` on the window with a 4th-order band-pass (the 21 Hz mode,
    which the same change excites and which decays more slowly left of the adhesion maximum,
    is then 30 dB down), fitted where the envelope is above 1 % of its largest value (a decay
    is followed until it meets the other modes' leakage); where the swing grows more than
    30-fold (a swing-up, which the contact saturates into a limit cycle) only the part below
    30 % of its largest envelope is fitted — the linear range. NaN if the window is shorter
    than 0.3 s.
    """
    if not math.isfinite(frequency) or t[-1] - t[0] < 0.3:
        return float("nan")
    envelope = band_envelope(t, torque, frequency, order=4)
    inner = envelope[(t > t[0] + 0.1) & (t < t[-1] - 0.1)]
    if len(inner) < 10:
        return float("nan")
    largest = float(inner.max())
    limit = 0.3 * largest if largest > 30.0 * inner[0] else float("inf")
    return oscillation_growth_rate(
        t,
        torque,
        frequency,
        amplitude_max=limit,
        amplitude_min=0.01 * largest,
        order=4,
        envelope=envelope,  # the same band and order: not filtered twice
    )


def _traction(d: pd.DataFrame, win: np.ndarray) -> float:
    """Mean tangential force of both wheels over the window [N]; NaN without force columns
    (a measured ride)."""
    if "force_right" not in d or "force_left" not in d:
        return float("nan")
    return float((d["force_right"][win] + d["force_left"][win]).mean())


def _trip_delay(d: pd.DataFrame, win: np.ndarray, te: float) -> float:
    """Time [s] from the event at ``te`` to the first new trip of a vibration protection in
    the window (the ``protection_trips`` column of torsim.control.protection); NaN without."""
    if "protection_trips" not in d:
        return float("nan")
    trips = d["protection_trips"].to_numpy()[win]
    new = np.flatnonzero(trips > trips[0])
    if len(new) == 0:
        return float("nan")
    return float(d["time"].to_numpy()[win][new[0]] - te)


def nearest_mode(frequency: float, mode_frequencies) -> int | None:
    """The article's number (1-based, 1 = rigid mode) of the mode whose eigenfrequency [Hz]
    lies nearest to ``frequency`` [Hz]; None if the frequency is not finite."""
    if not math.isfinite(frequency):
        return None
    return int(np.argmin(np.abs(np.asarray(mode_frequencies) - frequency))) + 1


def _working_point(
    result, wheel: str, before: np.ndarray, slip_before: float
) -> tuple[float, float]:
    """(slip before the change over the slip at the adhesion maximum of the rail then [-],
    tangential force before the change over that maximum [-]); NaN without a contact profile."""
    nan = float("nan")
    if result.profile is None:
        return nan, nan
    d = result.data
    i = int(np.flatnonzero(before)[-1])  # the last sample before the change
    t, x = float(d["time"].iloc[i]), float(d["position"].iloc[i])
    speed = float(d["vehicle_speed"].iloc[i])
    law, c1 = result.profile.lookup(WHEELS.index(wheel), t, x)
    law = _at_load(law, d, i)
    w = np.linspace(0.0, 3.0, 3001)
    forces = law.force_array(w, speed, c1)
    k = int(np.argmax(forces))
    if k == 0 or forces[k] <= 0:
        return nan, nan
    force_before = float(d[f"force_{wheel}"].to_numpy()[before].mean())
    return slip_before / float(w[k]), force_before / float(forces[k])


def _at_load(law, d: pd.DataFrame, i: int):
    """``law`` at the wheel load of sample ``i`` where the result has one (axle-load
    transfer: coupling.ScaledLaw, the law as the simulation used it), else ``law``."""
    if "wheel_load" not in d:
        return law
    from torsim.model.contact.scaling import load_factor
    from torsim.run.coupling import ScaledLaw

    return ScaledLaw(law, load_factor(float(d["wheel_load"].iloc[i]), law.patch.load))


def _energy_estimate(
    result, dtp: DriveTrain, wheel: str, te: float, slips: tuple[float, float], modal
) -> float:
    """Limit-cycle amplitude of the dynamic torque [Nm] after the event (energy balance) on
    the wheelset's drive train ``dtp``."""
    veh = result.vehicle
    names = modal.coordinates
    mode = wheelset_mode(modal, dtp)  # the wheelset torsion mode (article: mode 3)
    raw = dict(zip(names, modal.mode_shapes[mode], strict=True))
    ref = raw[(dtp.right_wheel, dtp.left_wheel)[WHEELS.index(wheel)]]
    if ref == 0 or result.profile is None:
        return 0.0
    phi = {n: v / ref for n, v in raw.items()}  # mode shape, event wheel = 1
    omega = 2 * math.pi * modal.frequencies_hz[mode]
    _, _, _, damp = chain_matrices(dtp)
    vec = np.array([phi[n] for n in names])
    c_modal = float(vec @ damp @ vec)  # modal damping coefficient [Nm s/rad]
    x = float(np.interp(te, result.data["time"], result.data["position"]))
    speed = float(np.interp(te, result.data["time"], result.data["vehicle_speed"]))
    i = min(int(np.searchsorted(result.data["time"].to_numpy(), te)), len(result.data) - 1)
    laws = tuple(
        (_at_load(law, result.data, i), c1)
        for law, c1 in (result.profile.lookup(k, te + 1e-9, x) for k in (0, 1))
    )
    amps = (abs(phi[dtp.right_wheel]), abs(phi[dtp.left_wheel]))
    v_hat = energy_balance_amplitude(laws, slips, speed, omega, c_modal, amps, veh.wheel.radius)
    end_a, end_b, k_axle, _ = dtp.reflected_springs()[dtp.axle]
    twist = v_hat / (veh.wheel.radius * omega) * abs(phi[end_a] - phi[end_b])
    return float(k_axle * twist)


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


@dataclass(frozen=True)
class EventSelection:
    """Which events the measured laws (article Figs. 14 and 15) are about.

    The laws describe the response of a wheelset that is **at its adhesion limit** and
    **torsionally at rest** when the adhesion changes (the article's Section 4 study starts
    from 97–99 % of the maximum and rules out superposition). An event qualifies when the
    event wheel transmits at least ``utilisation_min`` of its rail's adhesion maximum, its slip
    is not right of the maximum (``working_point_max``), and the axle swings by less than
    ``amplitude_before_max_nm`` when the change arrives (about 5 % of the static axle torque of a
    class 120 axle at its limit, ~20 kNm). A value that could not be determined (NaN, e.g. a
    measured ride without a contact model) does not exclude an event.
    """

    utilisation_min: float = 0.97  # [-]
    working_point_max: float = 1.0  # [-]
    amplitude_before_max_nm: float = 1000.0  # [Nm]

    def mask(self, events: pd.DataFrame) -> pd.Series:
        """True for the rows of ``events`` (the database's columns) that qualify."""

        def unknown_or(col, ok):
            values = pd.to_numeric(events[col], errors="coerce")
            return values.isna() | ok(values)

        return (
            unknown_or("utilisation", lambda v: v >= self.utilisation_min)
            & unknown_or("working_point", lambda v: v <= self.working_point_max)
            & unknown_or("amplitude_before_nm", lambda v: v < self.amplitude_before_max_nm)
        )

    def to_dict(self) -> dict:
        return asdict(self)


GROUP_KEYS = ("speed_kmh", "change", "rails", "wheel")


def drop_summary(events: pd.DataFrame, mu: str = "d_mu") -> dict:
    """Every adhesion drop (``change`` 'dry->wet') of ``events`` in one fit, whatever its group
    (the article's Section 4 study is one group): |dμ| over dv_s [s/m] and the dynamic torque
    of the first maximum (M_t there − M_t before) over dt_max [Nm/s] (:func:`linear_fit`),
    dt_max's mean and standard deviation [s] and the number of drops. ``mu``: the dμ column
    (see :func:`mu_column`)."""
    drops = events[events["change"] == "dry->wet"]
    return {
        "d_mu_over_d_vs": linear_fit(drops["d_vs"], drops[mu].abs()),
        "mt_over_dt_max": linear_fit(drops["dt_max"], drops["mt_first_max"] - drops["mt_before"]),
        "dt_max_mean_s": float(drops["dt_max"].mean()) if len(drops) else None,
        "dt_max_std_s": float(drops["dt_max"].std()) if len(drops) > 1 else None,
        "events": int(len(drops)),
    }


def mu_column(events: pd.DataFrame, mu: str = "auto") -> str:
    """The dμ column of ``events`` to fit and plot: ``available`` → ``d_mu``, ``transmitted``
    → ``d_mu_transmitted``, ``auto`` → ``d_mu`` where every event has it (simulations), else
    ``d_mu_transmitted`` for all (a measured ride among them: one definition for every group)."""
    if mu == "available":
        return "d_mu"
    if mu == "transmitted":
        return "d_mu_transmitted"
    if mu != "auto":
        raise ValueError(f"mu must be auto, available or transmitted, got {mu!r}")
    has = pd.to_numeric(events["d_mu"], errors="coerce").notna()
    return "d_mu" if has.all() else "d_mu_transmitted"


def speed_levels(speed_kmh: pd.Series) -> pd.Series:
    """The speed level [km/h] of each run: its speed rounded to whole km/h, so that a measured
    ride at 20.03 km/h (mean of its radar speed) joins the simulated 20 km/h level."""
    return pd.to_numeric(speed_kmh, errors="coerce").round(0)


def group_report(
    events: pd.DataFrame,
    selection: EventSelection | None = None,
    keys: tuple[str, ...] = GROUP_KEYS,
    mu: str = "d_mu",
) -> list[dict]:
    """Per group of ``keys`` (default: speed level, kind of change, rails changed, wheel;
    put ``campaign`` or ``origin`` in front to compare campaigns or measured rides): the
    fits of |dμ| over dv_s [s/m] and of the dynamic torque at the first maximum (M_t there −
    M_t before, article Fig. 15) over dt_max [Nm/s] over the qualifying events
    (``selection``), their dt_max [s], frequency [Hz] and mode, and over *all* events of the
    group the peak total torque (largest |M_t|) [Nm] and how many arrived on a swinging axle.
    ``events``: the database's ``events`` columns plus ``speed_kmh``; ``mu``: the dμ column the
    fits use, ``d_mu`` (the rail's available μ, article Fig. 14) or ``d_mu_transmitted`` (μ =
    F/Q as the wheel feels it: what a measured ride has; see :func:`mu_column`)."""
    selection = selection or EventSelection()
    if events.empty:
        return []
    superposed = pd.to_numeric(events["amplitude_before_nm"], errors="coerce")
    superposed = superposed >= selection.amplitude_before_max_nm
    chosen = selection.mask(events)
    events = events.assign(speed_kmh=speed_levels(events["speed_kmh"]))
    rows = []
    for key, group in events.groupby(list(keys), sort=True):
        fit = group[chosen.loc[group.index]]
        d_mu = fit[mu].abs()
        dt = pd.to_numeric(fit["dt_max"], errors="coerce")
        modes = pd.to_numeric(fit["mode"], errors="coerce").dropna()
        rows.append(
            {
                **dict(zip(keys, key, strict=True)),
                "n_events": int(len(group)),
                "n_fit": int(len(fit)),
                "d_mu_over_d_vs": linear_fit(fit["d_vs"], d_mu),
                "mt_over_dt_max": linear_fit(dt, fit["mt_first_max"] - fit["mt_before"]),
                "d_mu_abs_range": [float(d_mu.min()), float(d_mu.max())] if len(fit) else None,
                "dt_max_mean_s": float(dt.mean()) if dt.notna().any() else None,
                "dt_max_std_s": float(dt.std()) if dt.notna().sum() > 1 else None,
                "frequency_hz_median": float(fit["frequency_hz"].median()) if len(fit) else None,
                "mode": int(modes.mode().iloc[0]) if len(modes) else None,
                "peak_torque_nm": float(group["mt_abs_max"].max()),
                "superposed": int(superposed.loc[group.index].sum()),
            }
        )
    return rows


def oscillation_growth_rate(
    t,
    x,
    frequency: float,
    amplitude_max: float = float("inf"),
    settle: float = 0.1,
    amplitude_min: float = 0.0,
    order: int = 2,
    envelope: np.ndarray | None = None,
) -> float:
    """Exponential growth rate σ [1/s] of the oscillation of x(t) near ``frequency`` [Hz].

    Band-pass ±20 % around the frequency (Butterworth of ``order``, zero phase), Hilbert
    envelope, and a log-linear fit where the envelope lies between ``amplitude_min`` and
    ``amplitude_max`` (the linear range, above the leakage of other modes), leaving out
    ``settle`` seconds at both ends (filter transients). σ > 0 grows, σ < 0 decays.
    ``envelope``: :func:`band_envelope` of x at this frequency and order, if the caller has it.
    """
    t = np.asarray(t, float)
    if envelope is None:
        envelope = band_envelope(t, x, frequency, order)
    sel = (t > t[0] + settle) & (t < t[-1] - settle) & (envelope < amplitude_max)
    sel &= envelope > amplitude_min
    sel &= envelope > 0
    if sel.sum() < 10:
        return float("nan")
    return float(np.polyfit(t[sel], np.log(envelope[sel]), 1)[0])


def band_envelope(t, x, frequency: float, order: int = 2) -> np.ndarray:
    """Envelope of x(t) (uniform t) in a band ±20 % around ``frequency`` [Hz]: Butterworth
    band-pass of ``order`` run forwards and backwards (zero phase), magnitude of the analytic
    signal (Hilbert)."""
    from scipy import signal

    t, x = np.asarray(t, float), np.asarray(x, float)
    nyquist = 0.5 / float(np.median(np.diff(t)))
    # a copy for each call: scipy's filter wants a writeable array, the cached one is shared
    sos = _band_pass(order, 0.8 * frequency / nyquist, 1.2 * frequency / nyquist).copy()
    return np.abs(signal.hilbert(signal.sosfiltfilt(sos, x - np.mean(x))))


@functools.lru_cache(maxsize=64)
def _band_pass(order: int, low: float, high: float) -> np.ndarray:
    """The Butterworth band-pass of ``order`` between ``low`` and ``high`` (fractions of the
    Nyquist frequency) as second-order sections, designed once per band: a ride's events of
    one wheelset share its mode's band (2 ms a design). Second-order sections: a narrow band
    at 1 % of the sample rate in one transfer function of order 8 loses its precision
    (measured: a 4th-order band envelope of a clean swing-up then beats by ±50 %)."""
    from scipy import signal

    return signal.butter(order, [low, high], btype="band", output="sos")


def _wheelset_frequency(modal, drivetrain) -> float:
    """Eigenfrequency [Hz] of the wheelset torsion mode (article: mode 3, 50.76 Hz)."""
    return float(modal.frequencies_hz[wheelset_mode(modal, drivetrain)])
