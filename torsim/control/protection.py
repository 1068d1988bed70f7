"""Torsional-vibration protection: a stage around a drive controller that cuts the torque set
value while the wheelset mode swings, and releases it afterwards (article Sections 3.1 and 5:
manufacturers build such a vibration detection into their drive controls; the article asks
whether the drive control can prevent the swing-up).

Signal: **the difference of the two wheel speeds**, ω_R − ω_L, from the wheelset's speed
sensors (every driven axle has them, for slip control and odometry). Why this one:

* the wheelset mode (the article's mode 3, 50.76 Hz) turns the two wheels against each other
  (mode shape: right +1.00, left −0.77, rotor −0.10 — article Fig. 8, ``torsim modal``), so the
  difference sees 1.77× the single wheel's amplitude, while the rigid motion and the 21 Hz mode
  (wheels in phase against the rotor) nearly cancel in it;
* the rotor speed, which the slip control uses, sees the mode at only ~10 % of the wheel
  amplitude, behind the gear's backlash and the rotor's own 21 Hz mode;
* an axle-torque measurement (strain gauges on the rotating axle, with telemetry) sees the mode
  directly, but is fitted for test rides, not in service. It is available as
  ``signal = "axle_torque"`` for comparison.

The speed difference is the rate of the axle twist: M_t = k (φ_R − φ_L) + d (ω_R − ω_L) for the
axle spring k, d between the two wheels, so at the mode's angular frequency Ω a swing of speed
difference amplitude Δω̂ carries the dynamic axle torque M̂ = Δω̂ √((k/Ω)² + d²). The detector
works in that unit: its threshold is an amplitude of dynamic axle torque [Nm].

Detector, per controller sample (math only, no allocation):

1. **Band-pass**: a 2nd-order resonator (bilinear-transformed band-pass biquad with unit gain at
   its centre, Bristow-Johnson's "Audio EQ Cookbook"), centre f0 = √(f1 f2) of the band
   ``band_hz`` = (f1, f2), quality f0/(f2 − f1). It removes the static twist, the slip
   control's slow changes and the 21 Hz and ≥ 181 Hz modes.
2. **Envelope**: the amplitude of the filtered signal y from its last three samples,
   A = √(y_{k−1}² − y_k y_{k−2}) / sin(Ω T_s) (the discrete energy operator of Teager and
   Kaiser; exact for a sinusoid at Ω), held at its peak and decaying with ``envelope_time``.
3. **Trip and release**: when the envelope exceeds ``threshold_nm`` the torque set value is
   capped at once at (1 − ``reduction``) × the set value delivered at the trip; the cap stays
   until the envelope has been below ``release_ratio`` × threshold for ``hold_time``, then rises
   back to the trip's set value over ``release_time`` and is lifted (a new trip during the rise
   cuts again, from the set value then).

Composition: the wrapped controller (``inner``, default the Schwartz slip control) runs
unchanged. If it has a torque limit (an attribute ``limit`` [Nm]: Schwartz's traction set value,
its "release of speed increase" and anti-windup, slip.py item 4), the cap becomes that limit
while it holds, so the slip control keeps working beneath the cap — a wheel that slips on wet
rail under the cap is still slip-controlled; any other controller's output is capped. When the
cap is lifted, the inner controller is started again from the set value the drive delivers
(``start(m, torque)`` of the controller protocol: a bumpless transfer), because the cut has
left its state (Schwartz's branch and stored torque peak) describing a drop it did not make.

What was measured with other compositions (wet_intervals rides at 10 and 20 km/h, threshold
10–20 kNm; peak |M_t| unprotected 126 and 91 kNm): the cap on the output only — the inner set
value stays above the cap, the slipping wheel is no longer slip-controlled, and the limit cycle
went on (147 kNm at 10 km/h); a factor on the output, with the restart — 107 and 78 kNm; without
the restart, Schwartz took the cut for a pass of the adhesion maximum and, at the held speed of
a test ride, wound the torque down to zero over 4 s. The cap as the inner limit with the
restart (this module): 43 and 30 kNm.

The detection delay (adhesion change → first reduction of
the set value) is measured in tests/test_protection.py and stated in docs/open_questions.md.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, model_validator

from torsim.control.base import ControllerParams, Measurement, build_controller, controller_kinds
from torsim.errors import TorsimInputError

KIND = "vibration_protection"


class ProtectionParams(ControllerParams):
    """``[control.params.vibration_protection]``: the protection's parameters (units given)."""

    enabled: bool = Field(
        True,
        description="false: detection only — the detector runs and its trips are counted, the "
        "set value passes unchanged (the drive without protection, with the same records)",
    )
    inner: str = Field("schwartz", description="the controller whose set value is reduced")
    signal: Literal["wheel_speed_difference", "axle_torque"] = Field(
        "wheel_speed_difference",
        description="measured signal: the two wheels' speed difference (speed sensors) or the "
        "axle torque (strain gauges, test rides)",
    )
    band_hz: tuple[float, float] = Field(
        (43.0, 60.0), description="pass band of the resonator [Hz], around the wheelset mode"
    )
    threshold_nm: float = Field(
        10e3, gt=0, description="trip level: detected dynamic axle torque amplitude [Nm]"
    )
    release_ratio: float = Field(
        0.5, gt=0, le=1, description="release level as a fraction of the threshold [-]"
    )
    reduction: float = Field(
        0.3, gt=0, le=1, description="fraction of the set value at the trip taken away [-]"
    )
    hold_time: float = Field(
        0.2, ge=0, description="time below the release level before the release starts [s]"
    )
    release_time: float = Field(
        0.5, gt=0, description="rise of the cap back to the trip's set value [s]"
    )
    envelope_time: float = Field(
        0.02, gt=0, description="decay time constant of the peak-held envelope [s]"
    )

    @model_validator(mode="after")
    def _band(self) -> ProtectionParams:
        low, high = self.band_hz
        if not 0 < low < high:
            raise ValueError(
                f"band_hz must be (low, high) [Hz] with 0 < low < high, got {low, high}"
            )
        return self


class VibrationProtection:
    """The protection stage around ``inner`` (see module docstring)."""

    own_state = ("protection_factor", "detected_amplitude_nm", "protection_trips")

    def __init__(self, inner, params: ProtectionParams, gain: float, use_axle_torque: bool):
        ts = inner.sample_time
        low, high = params.band_hz
        if high >= 0.5 / ts:
            raise TorsimInputError(
                f"band_hz upper edge {high} Hz must lie below the controller's Nyquist frequency "
                f"{0.5 / ts:g} Hz (control.sample_time = {ts} s)",
                key=f"control.params.{KIND}.band_hz",
            )
        self.inner, self.p = inner, params
        self.sample_time = ts
        self.state_names = (*inner.state_names, *self.own_state)
        self.gain = gain  # detected signal amplitude → dynamic axle torque amplitude [Nm]
        self.use_axle_torque = use_axle_torque
        f0 = math.sqrt(low * high)
        w0 = 2.0 * math.pi * f0 * ts
        alpha = math.sin(w0) / (2.0 * f0 / (high - low))
        a0 = 1.0 + alpha
        self.b0 = alpha / a0  # b1 = 0, b2 = −b0
        self.a1, self.a2 = -2.0 * math.cos(w0) / a0, (1.0 - alpha) / a0
        self.teager_scale = 1.0 / math.sin(w0)
        self.decay = math.exp(-ts / params.envelope_time)
        self.ramp = params.reduction * ts / params.release_time  # factor rise per sample [-]
        self.release_level = params.release_ratio * params.threshold_nm
        self.low_factor = 1.0 - params.reduction
        self.x1 = self.x2 = self.y1 = self.y2 = 0.0
        self.envelope, self.factor, self.hold, self.trips = 0.0, 1.0, 0.0, 0
        self.delivered = self.trip_torque = 0.0
        self.driver_limit = getattr(inner, "limit", None)  # Schwartz: the traction set value

    def _signal(self, m: Measurement) -> float:
        if self.use_axle_torque:
            return m.axle_torque
        return m.wheel_speeds[0] - m.wheel_speeds[1]

    def start(self, m: Measurement, torque: float) -> None:
        self.inner.start(m, torque)
        x = self._signal(m)
        self.x1 = self.x2 = x  # the filter at rest on the steady signal: no start transient
        self.y1 = self.y2 = 0.0
        self.envelope, self.factor, self.hold, self.trips = 0.0, 1.0, 0.0, 0
        self.delivered = self.trip_torque = torque

    def step(self, m: Measurement) -> float:
        p = self.p
        reduced = self.factor < 1.0
        cap = self.trip_torque * self.factor if reduced else math.inf
        if self.driver_limit is not None:  # the inner control works under the cap
            self.inner.limit = min(self.driver_limit, cap)
        torque = min(self.inner.step(m), cap)
        # detector: resonator, energy-operator amplitude, peak hold
        x = self._signal(m)
        y = self.b0 * (x - self.x2) - self.a1 * self.y1 - self.a2 * self.y2
        energy = self.y1 * self.y1 - y * self.y2
        self.x2, self.x1, self.y2, self.y1 = self.x1, x, self.y1, y
        amplitude = self.gain * self.teager_scale * math.sqrt(energy) if energy > 0 else 0.0
        held = self.envelope * self.decay
        self.envelope = amplitude if amplitude > held else held
        if self.envelope > p.threshold_nm:
            if self.hold <= 0.0:  # a new trip (from normal operation or during the release)
                self.trips += 1
                if p.enabled:
                    self.trip_torque, self.factor = self.delivered, self.low_factor
                    torque = min(torque, self.trip_torque * self.factor)
            self.hold = p.hold_time + 1e-12
        elif self.hold > 0.0:
            if self.envelope < self.release_level:
                self.hold -= self.sample_time
        elif reduced:
            self.factor = min(1.0, self.factor + self.ramp)
            if self.factor == 1.0:  # released: the inner control goes on from what it delivers
                if self.driver_limit is not None:
                    self.inner.limit = self.driver_limit
                self.inner.start(m, torque)
        self.delivered = torque
        return torque

    def state(self) -> tuple[float, ...]:
        return (*self.inner.state(), self.factor, self.envelope, float(self.trips))

    def describe(self) -> dict | None:
        """The inner controller's description (base.py), if it has one (e.g. an FMU)."""
        inner = getattr(self.inner, "describe", None)
        return None if inner is None else {f"inner_{k}": v for k, v in inner().items()}


def protection_factory(vehicle, scenario, params: ProtectionParams) -> VibrationProtection:
    """The protection around the controller ``params.inner`` of this vehicle."""
    key = f"control.params.{KIND}"
    if params.inner == KIND:
        raise TorsimInputError("the protection cannot wrap itself", key=f"{key}.inner")
    if params.inner not in controller_kinds():
        raise TorsimInputError(
            f"unknown controller '{params.inner}'; expected one of {controller_kinds()}",
            key=f"{key}.inner",
        )
    inner = build_controller(params.inner, vehicle, scenario)
    dt = vehicle.drivetrain
    end_a, end_b, k, d = dt.reflected_springs()[dt.axle]
    if params.signal == "axle_torque":
        return VibrationProtection(inner, params, 1.0, use_axle_torque=True)
    if {end_a, end_b} != {dt.right_wheel, dt.left_wheel}:
        raise TorsimInputError(
            f"the axle spring '{dt.axle}' does not connect the two wheels, so their speed "
            "difference is not its twist rate; use signal = 'axle_torque'",
            key=f"{key}.signal",
        )
    omega = 2.0 * math.pi * math.sqrt(params.band_hz[0] * params.band_hz[1])
    return VibrationProtection(inner, params, math.hypot(k / omega, d), False)
