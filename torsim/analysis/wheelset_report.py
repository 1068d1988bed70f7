"""Campaign reports of a whole vehicle: which wheelset carried the highest (total) axle torque at
each speed, and what the stored columns say about why.

The events of a vehicle with N > 1 wheelsets carry their ``wheelset`` (torsim.analysis.events.Event)
and, with axle-load transfer, the wheel load before the event (``wheel_load_n``). Three causes
make one wheelset's torque the highest (issue 22), each read from a stored column:

* **load transfer** — traction unloads the leading wheelset of each bogie and the front
  bogie: ``load_ratio`` = its wheel load before the event over the mean of all the run's
  events' (< 1: unloaded, nearer its adhesion limit);
* **first contact with water** — ``first_water``: the event is its wheelset's first dry→wet
  change in the run (the rail has not been rolled over wet before);
* **superposition** — ``superposed``: the change arrived on an axle still swinging
  (``amplitude_before_nm`` ≥ the selection's limit, torsim.analysis.events.EventSelection).
"""

from __future__ import annotations

from typing import Any

import pandas as pd

from torsim.analysis.events import EventSelection, speed_levels


def has_wheelsets(events: pd.DataFrame) -> bool:
    """True if the events come from vehicles of more than one wheelset."""
    return "wheelset" in events and events["wheelset"].dropna().nunique() > 1


def wheelset_names(events: pd.DataFrame) -> list[str]:
    """The wheelsets of ``events``, in their natural order (ws1, ws2, …)."""
    names = events["wheelset"].dropna().unique()
    return sorted(names, key=lambda n: (len(n), n))


def peak_by_speed(events: pd.DataFrame, selection: EventSelection | None = None) -> list[dict]:
    """Per speed level [km/h]: the event with the largest |M_t| in its window (``mt_abs_max``,
    the report's peak torque), its wheelset, wheel, change and time, the peak of every
    wheelset, and the columns that say why (module docstring); under ``selected`` the same
    among the events the laws are about (``selection``: at the limit, at rest), or None."""
    if events.empty or not has_wheelsets(events):
        return []
    selection = selection or EventSelection()
    ev = events.assign(speed_level=speed_levels(events["speed_kmh"]))
    ev["mt_abs_max"] = pd.to_numeric(ev["mt_abs_max"], errors="coerce")
    ev["time_s"] = pd.to_numeric(ev["time_s"], errors="coerce")
    drops = ev[ev["change"] == "dry->wet"].sort_values("time_s")
    first = drops.groupby(["run_id", "wheelset"])["time_s"].transform("min")
    ev["first_water"] = False
    ev.loc[drops.index, "first_water"] = (drops["time_s"] == first).to_numpy()
    if "wheel_load_n" in ev:
        load = pd.to_numeric(ev["wheel_load_n"], errors="coerce")
        ev["load_ratio"] = load / load.groupby(ev["run_id"]).transform("mean")
    amplitude = pd.to_numeric(ev["amplitude_before_nm"], errors="coerce")
    ev["superposed"] = amplitude >= selection.amplitude_before_max_nm
    # a column not stored (an older file, a measured ride) excludes nothing (EventSelection)
    known = ev.reindex(columns=[*ev.columns, *{"utilisation", "working_point"} - set(ev)])
    ev["selected"] = selection.mask(known)
    out = []
    for speed, group in ev.groupby("speed_level", sort=True):
        top = group.loc[group["mt_abs_max"].idxmax()]
        ratio = top.get("load_ratio")
        out.append(
            {
                **_peak_row(speed, top, ratio),
                "peak_by_wheelset_nm": {
                    str(k): float(v)
                    for k, v in group.groupby("wheelset")["mt_abs_max"].max().items()
                },
                # the same among the events the laws are about (at the limit, at rest): which
                # wheelset swings up highest from the article's initial state
                "selected": _selected_peak(group[group["selected"]]),
            }
        )
    return out


def _peak_row(speed: float, top: pd.Series, ratio) -> dict:
    """The columns of :func:`peak_by_speed` of the event ``top``."""
    return {
        "speed_kmh": float(speed),
        "peak_torque_nm": float(top["mt_abs_max"]),
        "wheelset": str(top["wheelset"]),
        "wheel": str(top["wheel"]),
        "change": str(top["change"]),
        "time_s": float(top["time_s"]),
        "run_id": int(top["run_id"]),
        "load_ratio": None if ratio is None or pd.isna(ratio) else float(ratio),
        "first_water": bool(top["first_water"]),
        "superposed": bool(top["superposed"]),
    }


def _selected_peak(group: pd.DataFrame) -> dict | None:
    """The highest |M_t| among the qualifying events of one speed level, its wheelset and the
    columns that say why; None if none qualifies."""
    if group.empty:
        return None
    top = group.loc[group["mt_abs_max"].idxmax()]
    row = _peak_row(top["speed_level"], top, top.get("load_ratio"))
    row["peak_by_wheelset_nm"] = {
        str(k): float(v) for k, v in group.groupby("wheelset")["mt_abs_max"].max().items()
    }
    return row


def arrival_delays(events: pd.DataFrame, wheelsets: pd.DataFrame) -> dict:
    """How the water reached the wheelsets, from the stored columns alone: per run and
    wheelset the delay of its first event (the first wet section's start) after wheelset 1's,
    against the distance over the speed, −offset_m / V. Returns the largest deviation [s]
    and the rows (run, wheelset, speed [km/h], delay [s], expected [s])."""
    if events.empty or wheelsets.empty or not has_wheelsets(events):
        return {"max_deviation_s": None, "rows": []}
    first = (
        events.assign(time_s=pd.to_numeric(events["time_s"], errors="coerce"))
        .groupby(["run_id", "wheelset"])
        .agg(first_s=("time_s", "min"), speed_kmh=("speed_kmh", "first"))
        .reset_index()
    )
    merged = first.merge(
        wheelsets.rename(columns={"name": "wheelset"}), on=["run_id", "wheelset"], how="inner"
    )
    rows: list[dict[str, Any]] = []
    for run_id, group in merged.groupby("run_id"):
        lead = group.loc[group["position"].idxmin()]
        speed = float(lead["speed_kmh"]) / 3.6
        for _, w in group.iterrows():
            if w["position"] == lead["position"]:
                continue
            rows.append(
                {
                    "run_id": int(run_id),
                    "wheelset": str(w["wheelset"]),
                    "speed_kmh": float(lead["speed_kmh"]),
                    "delay_s": float(w["first_s"] - lead["first_s"]),
                    "expected_s": float((lead["offset_m"] - w["offset_m"]) / speed),
                }
            )
    deviation = max((abs(r["delay_s"] - r["expected_s"]) for r in rows), default=None)
    return {"max_deviation_s": deviation, "rows": rows}
