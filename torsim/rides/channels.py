"""The channel map: which channel of a measurement file is which quantity, in which unit.

A channel map is a TOML file validated by :class:`ChannelMap` (example: docs/rides.md)::

    time = "t"             # CSV/Parquet: the time column; MDF 4 channels carry their own
    time_unit = "s"        # s or ms
    rate_hz = 2000         # common time base [Hz]; default: the axle torque's own sample rate
    lowpass_hz = 150       # zero-phase low-pass of torques and wheel speeds [Hz]; 0 = none
    vehicle_speed_lowpass_hz = 2

    [channels.axle_torque]        # strain gauges on the axle, between the wheels
    name = "MT_axle"
    unit = "kNm"
    scale = 1.0                   # physical value in `unit` = scale · raw + offset
    offset = -0.8

    [channels.wheel_speed_right]  # directly driven wheel (drive side)
    [channels.wheel_speed_left]   # indirectly driven wheel
    [channels.vehicle_speed]      # radar, GPS or a non-driven axle
    [channels.motor_torque]       # optional; side = "motor" (× gear ratio) or "wheel"
    [channels.motor_current]      # optional instead of motor_torque; torque_constant [Nm/A]
    [channels.spraying]           # optional; on where scale·raw + offset > threshold;
                                  # rails = "both", "right" or "left"; lead [m]

The value in SI is (scale · raw + offset) · factor(unit). Where the file itself records a unit
(MDF 4 does) and the channel is not rescaled (scale 1, offset 0), that unit must be the map's:
a map saying kNm for a channel the file stores in Nm is refused rather than read 1000× off.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import ClassVar, Literal

from pydantic import Field, field_validator, model_validator

from torsim.config.parameters import _Strict, load_toml

# unit → factor to SI, per kind of quantity. "circumferential" wheel speeds (v = ω r) are
# divided by the wheel radius when read.
TORQUE_UNITS = {"Nm": 1.0, "kNm": 1e3}
ANGULAR_UNITS = {"rad/s": 1.0, "rpm": 2 * math.pi / 60, "1/min": 2 * math.pi / 60}
CIRCUMFERENTIAL_UNITS = {"m/s": 1.0, "km/h": 1 / 3.6}
SPEED_UNITS = CIRCUMFERENTIAL_UNITS
CURRENT_UNITS = {"A": 1.0, "kA": 1e3}
FLAG_UNITS = {"-": 1.0, "": 1.0}
TIME_UNITS = {"s": 1.0, "ms": 1e-3}
ALIASES = {"N·m": "Nm", "N m": "Nm", "kN·m": "kNm", "kN m": "kNm", "U/min": "rpm"}


def _check_unit(unit: str, allowed: dict[str, float]) -> str:
    unit = ALIASES.get(unit, unit)
    if unit not in allowed:
        raise ValueError(f"unit '{unit}' is not one of {sorted(k for k in allowed if k)}")
    return unit


class Channel(_Strict):
    """One measured channel: its name in the file, unit and linear calibration."""

    name: str = Field(min_length=1, description="channel (or column) name in the file")
    unit: str = Field(description="unit of scale · raw + offset")
    scale: float = Field(1.0, description="calibration factor on the raw value")
    offset: float = Field(0.0, description="added after scaling, in `unit` (zero balance)")
    group: int | None = Field(
        None, ge=0, description="MDF 4 data group, where the name occurs in several"
    )

    # the units a kind of channel may be in (unit → factor to SI); None: not checked
    units: ClassVar[dict[str, float] | None] = None

    @field_validator("unit")
    @classmethod
    def _unit(cls, v: str) -> str:
        return v if cls.units is None else _check_unit(v, cls.units)

    @field_validator("scale", "offset")
    @classmethod
    def _finite(cls, v: float) -> float:
        if not math.isfinite(v):
            raise ValueError("must be a finite number")
        return v

    @property
    def rescaled(self) -> bool:
        return self.scale != 1.0 or self.offset != 0.0


class TorqueChannel(Channel):
    units: ClassVar[dict[str, float]] = TORQUE_UNITS


class WheelSpeedChannel(Channel):
    """Angular speed (rad/s, rpm) or circumferential speed ω r (m/s, km/h) of one wheel."""

    units: ClassVar[dict[str, float]] = {**ANGULAR_UNITS, **CIRCUMFERENTIAL_UNITS}


class VehicleSpeedChannel(Channel):
    units: ClassVar[dict[str, float]] = SPEED_UNITS


class MotorTorqueChannel(TorqueChannel):
    side: Literal["motor", "wheel"] = Field(
        "motor", description="'motor': air-gap torque on the motor shaft (× gear ratio)"
    )


class MotorCurrentChannel(Channel):
    units: ClassVar[dict[str, float]] = CURRENT_UNITS
    torque_constant: float = Field(
        gt=0, description="motor torque per ampere on the motor shaft [Nm/A] (linear range)"
    )


class SprayingChannel(Channel):
    units: ClassVar[dict[str, float]] = FLAG_UNITS
    unit: str = "-"
    threshold: float = Field(0.5, description="spraying is on where the value exceeds this")
    lead: float = Field(
        0.0,
        ge=0,
        description="distance the nozzle runs ahead of the measured wheelset [m]: the rail "
        "wetted when the nozzle switches reaches the wheels this much later",
    )
    rails: Literal["both", "right", "left"] = Field(
        "both", description="the rail(s) the nozzles spray: whose wheels see the changes"
    )


class Channels(_Strict):
    axle_torque: TorqueChannel
    wheel_speed_right: WheelSpeedChannel
    wheel_speed_left: WheelSpeedChannel
    vehicle_speed: VehicleSpeedChannel
    motor_torque: MotorTorqueChannel | None = None
    motor_current: MotorCurrentChannel | None = None
    spraying: SprayingChannel | None = None

    @model_validator(mode="after")
    def _one_motor_signal(self) -> Channels:
        if self.motor_torque is not None and self.motor_current is not None:
            raise ValueError("give motor_torque or motor_current, not both")
        return self

    def mapped(self) -> dict[str, Channel]:
        """Quantity → channel, the present ones only."""
        return {k: getattr(self, k) for k in type(self).model_fields if getattr(self, k)}


class ChannelMap(_Strict):
    """Which file channel is which quantity (see module docstring)."""

    description: str = ""
    time: str | None = Field(None, description="time column of a CSV/Parquet file")
    time_unit: str = Field("s", description="unit of the time column: s or ms")
    rate_hz: float | None = Field(None, gt=0, description="common sample rate [Hz]")
    lowpass_hz: float = Field(
        150.0,
        ge=0,
        description="zero-phase low-pass of torques and wheel speeds [Hz] (0: none): removes "
        "sensor noise, keeps the 50 Hz wheelset mode",
    )
    vehicle_speed_lowpass_hz: float = Field(
        2.0, ge=0, description="zero-phase low-pass of the vehicle speed [Hz] (0: none)"
    )
    channels: Channels

    @field_validator("time_unit")
    @classmethod
    def _time_unit(cls, v: str) -> str:
        return _check_unit(v, TIME_UNITS)


def load_channel_map(path: str | Path) -> ChannelMap:
    """Read and validate a channel map TOML; any problem is one TorsimInputError."""
    return load_toml(ChannelMap, path)


def unit_factor(unit: str) -> float:
    """Factor from ``unit`` to SI (circumferential speeds: to m/s)."""
    for table in (
        TORQUE_UNITS,
        ANGULAR_UNITS,
        CIRCUMFERENTIAL_UNITS,
        CURRENT_UNITS,
        FLAG_UNITS,
        TIME_UNITS,
    ):
        if unit in table:
            return table[unit]
    raise KeyError(unit)
