"""``torsim ride import``: read, analyse and store one measured ride.

Everything is read and checked before the database is touched, so a broken file or map stores
nothing. A run of a measured ride has ``origin = 'measured'``, ``source_hash`` (SHA-256 of the
file) and the columns simulated runs have where they mean the same: ``speed_kmh`` the mean
vehicle speed, ``speed_end_kmh``, ``axle_torque_peak_nm``; its events the same columns as
simulated events (``d_mu`` the transmitted-μ change, see :mod:`torsim.rides.measured`).
"""

from __future__ import annotations

import time
from pathlib import Path

import torsim
from torsim.config.parameters import Vehicle, stable_hash
from torsim.db.store import Store
from torsim.rides.channels import load_channel_map
from torsim.rides.measured import measured_events, measured_result
from torsim.rides.reader import read_ride


def analyse_ride(path: str | Path, channels: str | Path, vehicle: Vehicle):
    """(Result, events, criterion, series) of one ride file with its channel map."""
    cmap = load_channel_map(channels)
    series = read_ride(path, cmap, vehicle.wheel.radius, vehicle.drivetrain.gear_ratio)
    spraying = cmap.channels.spraying
    lead, rails = (spraying.lead, spraying.rails) if spraying else (0.0, "both")
    result, criterion = measured_result(series, vehicle, lead, rails)
    return result, measured_events(result, criterion), criterion, series, cmap


def import_ride(
    path: str | Path, channels: str | Path, campaign: str, vehicle: Vehicle, db: str | None = None
) -> dict:
    """Read, analyse and store one measured test ride (``torsim ride import``).

    Parameters
    ----------
    path : str or Path
        The ride file: ASAM MDF 4 (``.mf4``), CSV or Parquet.
    channels : str or Path
        The channel map (TOML): which channel is which quantity, with units (docs/rides.md).
    campaign : str
        The campaign the ride is stored in (``origin = 'measured'``).
    vehicle : Vehicle
        The vehicle that was measured (wheel radius [m], gear ratio [-]).
    db : str, optional
        The database (see :class:`torsim.Store`), opened only once the ride has been read
        and analysed: a bad file stores nothing.

    Returns
    -------
    dict
        What was stored (or found stored): the run's id, ``speed_kmh`` [km/h],
        ``axle_torque_peak_nm`` [Nm], ``events`` (as :class:`torsim.Event` dicts).
    """
    start = time.perf_counter()
    result, events, criterion, series, cmap = analyse_ride(path, channels, vehicle)
    d = result.data
    speed = d["vehicle_speed"]
    params = {
        "source_file": Path(path).name,
        "format": series.file_format,
        "vehicle": vehicle.name,
        "criterion": criterion,
        "rate_hz": series.rate_hz,
        "duration_s": float(d["time"].iloc[-1] - d["time"].iloc[0]),
        "lowpass_hz": float(cmap.lowpass_hz),
    }
    record = {
        "param_hash": stable_hash(
            {
                "source_hash": series.source_hash,
                "channels": cmap.model_dump(mode="json"),
                "vehicle": vehicle.param_hash(),
            }
        ),
        "source_hash": series.source_hash,
        "params": params,
        "speed_kmh": float(speed.mean() * 3.6),
        "summary": {
            "speed_end_kmh": float(speed.iloc[-1] * 3.6),
            "axle_torque_peak_nm": float(d["axle_torque"].abs().max()),
        },
        "events": [e.to_dict() for e in events],
        "torsim_version": torsim.__version__,
        "exudyn_version": "",
    }
    record["wall_time_s"] = time.perf_counter() - start
    store = Store(db)
    stored = store.add_measured_run(campaign, record, description="measured test rides")
    return {
        **stored,
        "source": str(path),
        "source_hash": series.source_hash,
        "criterion": criterion,
        "speed_kmh": record["speed_kmh"],
        "axle_torque_peak_nm": record["summary"]["axle_torque_peak_nm"],
        "events": record["events"],
    }
