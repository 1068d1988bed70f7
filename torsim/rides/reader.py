"""Read a measured ride (ASAM MDF 4, CSV, Parquet) onto one uniform time base, in SI.

Every mapped channel is checked (present, numeric and finite, its time base strictly
increasing, its unit the map's) before anything is computed, and any problem is one
:class:`~torsim.errors.TorsimInputError` naming the file and the channel.

Resampling is a library's: MDF 4 channels through asammdf's own ``Signal.interp`` (linear for
floats, the previous sample for integer flags such as a spraying valve), CSV and Parquet columns
through ``scipy.interpolate.interp1d`` (linear; the spraying signal takes the previous sample).
The common time base runs at ``rate_hz`` (default: the axle torque's own rate) over the span all
channels cover. Interpolation does not low-pass: choose ``rate_hz`` no lower than the file's
torque rate (the wheelset mode at ~51 Hz needs ≳ 1 kHz for its peaks to within 1 %).

Then, zero-phase (``scipy.signal.sosfiltfilt``, 4th-order Butterworth, so no time shift):
torques and wheel speeds at ``lowpass_hz`` (default 150 Hz: sensor noise off, the wheelset mode
kept — the filter's gain at 51 Hz is 1 − 2e-4), the vehicle speed at
``vehicle_speed_lowpass_hz`` (default 2 Hz: a train's speed cannot change faster, and every
slip velocity inherits the vehicle speed's noise).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import signal
from scipy.interpolate import interp1d

from torsim.errors import TorsimInputError
from torsim.rides.channels import ChannelMap, unit_factor

FORMATS = {".mf4": "mdf", ".mdf": "mdf", ".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}
FILTERED = ("axle_torque", "wheel_speed_right", "wheel_speed_left", "motor_torque")


@dataclass
class RawChannel:
    """One channel as read: time [s], values (raw), the file's unit ('' if it records none)."""

    time: np.ndarray
    values: np.ndarray
    unit: str
    source: Any = None  # the asammdf Signal, for its own resampling


@dataclass
class MeasuredSeries:
    """A ride on one uniform time base, SI units (columns as in ``torsim.Result``)."""

    data: pd.DataFrame  # time [s], axle_torque [Nm], wheel_speed_* [rad/s], vehicle_speed [m/s],
    # motor_torque [Nm, wheel side] and spraying [0/1] where mapped
    source: Path
    source_hash: str  # SHA-256 of the file's bytes
    file_format: str
    rate_hz: float


def file_hash(path: Path) -> str:
    """SHA-256 of the file's bytes (an import is stored once per file content)."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def file_format(path: Path) -> str:
    fmt = FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise TorsimInputError(
            f"unknown file type '{path.suffix}'; expected one of {sorted(FORMATS)}",
            source=str(path),
        )
    return fmt


def read_ride(path: str | Path, cmap: ChannelMap, wheel_radius: float, gear_ratio: float):
    """The mapped channels of ``path`` resampled, converted to SI and filtered.

    ``wheel_radius`` [m] converts circumferential wheel speeds to rad/s, ``gear_ratio`` (motor /
    wheel speed) motor-side torques to the wheel side.
    """
    path = Path(path)
    if not path.is_file():
        raise TorsimInputError("file not found", source=str(path))
    fmt = file_format(path)
    wanted = cmap.channels.mapped()
    raw = _read_mdf(path, cmap) if fmt == "mdf" else _read_table(path, fmt, cmap)
    for quantity, ch in wanted.items():
        _check_channel(path, quantity, ch, raw[quantity])
    rate = cmap.rate_hz or _native_rate(raw["axle_torque"].time)
    start = max(r.time[0] for r in raw.values())
    end = min(r.time[-1] for r in raw.values())
    n = int(np.floor((end - start) * rate + 1e-9)) + 1
    if n < 64:
        raise TorsimInputError(
            f"the mapped channels overlap for {max(end - start, 0):.3f} s only", source=str(path)
        )
    grid = start + np.arange(n) / rate
    data = {"time": grid}
    for quantity, ch in wanted.items():
        values = _resample(raw[quantity], grid, step=quantity == "spraying")
        data[quantity] = (ch.scale * values + ch.offset) * unit_factor(ch.unit)
    for side in ("right", "left"):
        if wanted[f"wheel_speed_{side}"].unit in ("m/s", "km/h"):
            data[f"wheel_speed_{side}"] = data[f"wheel_speed_{side}"] / wheel_radius
    channels = cmap.channels  # a quantity is in ``data`` only if its channel is mapped
    if "motor_current" in data and channels.motor_current is not None:  # linear torque constant
        current = data.pop("motor_current")
        data["motor_torque"] = current * channels.motor_current.torque_constant * gear_ratio
    elif (
        "motor_torque" in data
        and channels.motor_torque is not None
        and channels.motor_torque.side == "motor"
    ):
        data["motor_torque"] = data["motor_torque"] * gear_ratio
    if "spraying" in data and channels.spraying is not None:
        data["spraying"] = (data["spraying"] > channels.spraying.threshold).astype(float)
    _lowpass(data, rate, cmap)
    return MeasuredSeries(pd.DataFrame(data), path, file_hash(path), fmt, float(rate))


# ----------------------------------------------------------------------------- formats


def _read_mdf(path: Path, cmap: ChannelMap) -> dict[str, RawChannel]:
    try:
        from asammdf import MDF
    except ImportError:
        raise TorsimInputError(
            "reading MDF 4 needs asammdf: pip install 'torsim[rides]'", source=str(path)
        ) from None
    try:
        mdf = MDF(path)
    except Exception as exc:  # asammdf raises several types for a file that is not MDF
        raise TorsimInputError(f"not a readable MDF file ({exc})", source=str(path)) from None
    out = {}
    with mdf:
        available = set(mdf.channels_db)
        for quantity, ch in cmap.channels.mapped().items():
            if ch.name not in available:
                raise TorsimInputError(
                    f"channel '{ch.name}' is not in the file (it has {len(available)} channels, "
                    f"e.g. {sorted(available)[:8]})",
                    source=str(path),
                    key=f"channels.{quantity}",
                )
            occurrences = list(mdf.channels_db[ch.name])  # (group, index) pairs
            if ch.group is not None:
                occurrences = [o for o in occurrences if o[0] == ch.group]
            if len(occurrences) != 1:
                groups = sorted({g for g, _ in mdf.channels_db[ch.name]})
                raise TorsimInputError(
                    f"channel '{ch.name}' is in data group(s) {groups}; give the one to read "
                    "as group = N",
                    source=str(path),
                    key=f"channels.{quantity}",
                )
            sig = mdf.get(ch.name, *occurrences[0])
            if not (np.issubdtype(sig.samples.dtype, np.number) or sig.samples.dtype == bool):
                raise TorsimInputError(
                    f"channel '{ch.name}' holds {sig.samples.dtype} samples, not numbers",
                    source=str(path),
                    key=f"channels.{quantity}",
                )
            unit = sig.unit if isinstance(sig.unit, str) else ""
            out[quantity] = RawChannel(
                np.asarray(sig.timestamps, float), np.asarray(sig.samples), unit, sig
            )
    return out


def _read_table(path: Path, fmt: str, cmap: ChannelMap) -> dict[str, RawChannel]:
    if cmap.time is None:
        raise TorsimInputError(
            'a CSV or Parquet ride needs the time column in the channel map (time = "...")',
            source=str(path),
            key="time",
        )
    try:
        frame = pd.read_csv(path) if fmt == "csv" else pd.read_parquet(path)
    except Exception as exc:  # pandas / pyarrow parser errors
        raise TorsimInputError(f"cannot read the {fmt} file ({exc})", source=str(path)) from None
    columns = [str(c) for c in frame.columns]
    if cmap.time not in frame:
        raise TorsimInputError(
            f"time column '{cmap.time}' is not in the file (columns: {columns})",
            source=str(path),
            key="time",
        )
    time = _numeric(frame[cmap.time], path, "time") * unit_factor(cmap.time_unit)
    _check_increasing(time, f"time column '{cmap.time}'", "data row", path, "time")
    out = {}
    for quantity, ch in cmap.channels.mapped().items():
        if ch.name not in frame:
            raise TorsimInputError(
                f"channel '{ch.name}' is not in the file (columns: {columns})",
                source=str(path),
                key=f"channels.{quantity}",
            )
        out[quantity] = RawChannel(time, _numeric(frame[ch.name], path, f"channels.{quantity}"), "")
    return out


def _numeric(column: pd.Series, path: Path, key: str) -> np.ndarray:
    values = pd.to_numeric(column, errors="coerce").to_numpy(float)
    bad = ~np.isfinite(values)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise TorsimInputError(
            f"column '{column.name}' has {int(bad.sum())} non-numeric or non-finite value(s), "
            f"the first in data row {k + 1} ({column.iloc[k]!r})",
            source=str(path),
            key=key,
        )
    return values


# ----------------------------------------------------------------------------- checks


def _check_increasing(time: np.ndarray, what: str, unit: str, path: Path, key: str) -> None:
    """``time`` [s] strictly increasing, else one message naming ``what`` and the first
    sample that is not, counted from 1 as ``unit`` ("data row", "sample")."""
    steps = np.diff(time)
    if not np.all(steps > 0):
        k = int(np.flatnonzero(~(steps > 0))[0])
        raise TorsimInputError(
            f"{what} is not strictly increasing: {unit} {k + 2} (t = {time[k + 1]:.9g} s) "
            f"follows {unit} {k + 1} (t = {time[k]:.9g} s)",
            source=str(path),
            key=key,
        )


def _check_channel(path: Path, quantity: str, ch, raw: RawChannel) -> None:
    key = f"channels.{quantity}"
    t = raw.time
    if len(t) < 2:
        raise TorsimInputError(f"channel '{ch.name}' has fewer than 2 samples", str(path), key)
    _check_increasing(t, f"time base of channel '{ch.name}'", "sample", path, key)
    values = np.asarray(raw.values, float)
    if not np.all(np.isfinite(values)):
        raise TorsimInputError(f"channel '{ch.name}' has non-finite samples", str(path), key)
    file_unit = raw.unit.strip()
    if file_unit and not ch.rescaled and file_unit != ch.unit:
        raise TorsimInputError(
            f"channel '{ch.name}' is stored in '{file_unit}', the channel map says '{ch.unit}' "
            "(give the file's unit, or scale/offset to convert it)",
            str(path),
            f"{key}.unit",
        )


def _native_rate(t: np.ndarray) -> float:
    """Sample rate [Hz] of a time base, to 1e-6 Hz (timestamps carry rounding errors)."""
    return round(float(1.0 / np.median(np.diff(t))), 6)


def _resample(raw: RawChannel, grid: np.ndarray, step: bool) -> np.ndarray:
    if raw.source is not None:  # asammdf's own resampling
        return np.asarray(raw.source.interp(grid).samples, float)
    kind = "previous" if step else "linear"
    values = np.asarray(raw.values, float)
    # the grid's last point may pass the common end by a rounding error: hold the end value
    ends = (values[0], values[-1])
    return interp1d(
        raw.time, values, kind=kind, assume_sorted=True, bounds_error=False, fill_value=ends
    )(grid)


def _lowpass(data: dict, rate: float, cmap: ChannelMap) -> None:
    nyquist = 0.5 * rate
    for key, cutoff, columns in (
        ("lowpass_hz", cmap.lowpass_hz, FILTERED),
        ("vehicle_speed_lowpass_hz", cmap.vehicle_speed_lowpass_hz, ("vehicle_speed",)),
    ):
        if cutoff == 0:
            continue
        if cutoff >= nyquist:
            raise TorsimInputError(
                f"{cutoff} Hz must be below half the sample rate ({nyquist:g} Hz)", key=key
            )
        sos = signal.butter(4, cutoff / nyquist, output="sos")
        for col in columns:
            if col in data:
                data[col] = signal.sosfiltfilt(sos, data[col])
