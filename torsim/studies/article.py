"""Studies: series of runs and what they answer.

* :func:`adhesion_step_study` — the article's Section 4 study (Figs. 14, 15): one run per
  adhesion drop, in this process (no database), one row of event metrics per drop.

The article's two open questions (Section 5), answered from the database:

* :func:`working_point_table` — campaign ``working_point``: does the working point on the
  adhesion characteristic decide the swing-up? Each run's measured growth rate of the wheelset
  mode beside the stability map's prediction at the same slip (analysis/stability.py, with the
  rotation-speed P controller and the held speed the runs have).
* :func:`protection_table` — campaign ``protection``: can the drive control prevent it? Per
  speed level and protection setting, the peak dynamic torque, its reduction against the
  unprotected rides, and the traction (mean tangential force) it costs.

Both read only the database (and, for the map, the campaign's stored definition), so a
campaign run on another machine is reported the same way (docs/open_questions.md).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from torsim.errors import TorsimInputError

DROPS = tuple(round(0.05 * k, 2) for k in range(1, 21))  # the article's 5 % … 100 %


def adhesion_step_study(
    vehicle, drops=None, scenario: str = "adhesion_step", progress=None
) -> pd.DataFrame:
    """The article's Section 4 study: one run of ``scenario`` per drop of the left wheel's μ
    (``adhesion_drop``, 0 … 1; Figs. 14, 15), analysed by :func:`torsim.torsional_events`.

    Returns one row per drop: ``drop`` and the metrics of the dropped wheel's event.
    ``drops`` default to :data:`DROPS`; ``progress(drop)`` is called after each run."""
    from torsim.analysis.events import torsional_events
    from torsim.config.scenario import load_scenario
    from torsim.run.simulation import Simulation  # here: Exudyn only for the studies that run

    rows = []
    for drop in DROPS if drops is None else drops:
        sc = load_scenario(scenario, [("adhesion_drop", float(drop))])
        result = Simulation(vehicle, sc).run()
        events = [e for e in torsional_events(result) if e.wheel == sc.adhesion_drop_wheel]
        rows.append({"drop": drop, **events[0].to_dict()})
        if progress is not None:
            progress(drop)
    return pd.DataFrame(rows)


PROTECTION_KEY = "vehicle.control.params.vibration_protection"
WORKING_POINT_KEY = "scenario.initial_working_point"


def _campaign_frames(store, name: str) -> tuple[pd.DataFrame, pd.DataFrame]:
    if not store.has_campaign(name):
        raise TorsimInputError(
            f"campaign '{name}' is not in the database; run it first (torsim study ... runs "
            "it, or torsim campaign run)",
            source="--db",
        )
    runs = store.runs(name)
    runs = runs[runs["status"] == "done"].copy()
    runs["params"] = [json.loads(p) if isinstance(p, str) else p for p in runs["params"]]
    events = store.events(name)
    return runs, events


def campaign_vehicle(store, name: str):
    """The vehicle of the campaign's first case, rebuilt from its stored definition."""
    from torsim.campaigns.spec import CampaignSpec, expand_cases
    from torsim.config.parameters import Vehicle

    spec = CampaignSpec.model_validate(store.campaign_spec(name))
    return Vehicle.model_validate(expand_cases(spec)[0].vehicle)


def working_point_table(
    store, name: str = "working_point", curve_points: int = 160
) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """(one row per run, the map's curves, per speed the adhesion maximum and critical slip).

    Rows: ``speed_kmh``, ``working_point`` (slip before the change over the slip at the
    adhesion maximum [-]), ``slip_ms``, measured ``growth_rate`` and the map's
    ``growth_rate_map`` [1/s], their relative difference, ``swings_up`` (measured σ > 0),
    ``right_of_critical`` (slip above the map's critical slip), ``dt_max_s``, the first
    second's ``mt_abs_max_nm`` and the whole run's ``peak_torque_nm`` [Nm], ``static_nm``.
    Curves: ``speed_kmh``, ``slip_ms``, ``working_point``, ``growth_rate`` of the wheelset mode.
    """
    from torsim.analysis.stability import (
        adhesion_maximum,
        critical_slip,
        stability_map,
        wheelset_mode,
    )

    runs, events = _campaign_frames(store, name)
    vehicle = campaign_vehicle(store, name)
    first = events.sort_values("time_s").groupby("run_id").first().reset_index()
    merged = first.merge(
        runs[["id", "axle_torque_peak_nm"]], left_on="run_id", right_on="id", how="left"
    )
    rows, curves, per_speed = [], [], {}
    for kmh, group in merged.groupby("speed_kmh"):
        w_max = adhesion_maximum(vehicle, kmh)[0]
        slips = np.linspace(0.4 * w_max, 2.2 * w_max, curve_points)
        grid = np.unique(np.concatenate([slips, group["slip_before"].to_numpy()]))
        frame = stability_map(vehicle, [kmh], grid, hold_speed=True, control=True)
        mode = frame[frame["mode"] == wheelset_mode(frame)]
        critical = critical_slip(frame).get(float(kmh))
        per_speed[float(kmh)] = {"adhesion_max_slip_ms": w_max, "critical_slip_ms": critical}
        for w, sigma in zip(mode["slip_velocity"], mode["growth_rate"], strict=True):
            curves.append(
                {"speed_kmh": kmh, "slip_ms": w, "working_point": w / w_max, "growth_rate": sigma}
            )
        for _, e in group.iterrows():
            predicted = float(
                np.interp(e["slip_before"], mode["slip_velocity"], mode["growth_rate"])
            )
            measured = float(e["growth_rate"]) if pd.notna(e["growth_rate"]) else float("nan")
            rows.append(
                {
                    "speed_kmh": float(kmh),
                    "working_point": e["slip_before"] / w_max,
                    "slip_ms": float(e["slip_before"]),
                    "growth_rate": measured,
                    "growth_rate_map": predicted,
                    "relative_difference": (measured - predicted) / abs(predicted),
                    "swings_up": bool(measured > 0),
                    "right_of_critical": bool(critical is not None and e["slip_before"] > critical),
                    "dt_max_s": float(e["dt_max"]) if pd.notna(e["dt_max"]) else float("nan"),
                    "mt_abs_max_nm": float(e["mt_abs_max"]),
                    "peak_torque_nm": float(e["axle_torque_peak_nm"]),
                    "static_nm": float(e["mt_before"]),
                }
            )
    table = pd.DataFrame(rows).sort_values(["speed_kmh", "working_point"], ignore_index=True)
    return table, pd.DataFrame(curves), per_speed


def protection_setting(params: dict) -> str:
    """A run's protection setting as a label: 'off' or the trip threshold in kNm."""
    block = params.get(PROTECTION_KEY) or {}
    if not block.get("enabled", True):
        return "off"
    return f"{block.get('threshold_nm', 10e3) / 1e3:g} kNm"


def protection_table(store, name: str = "protection") -> pd.DataFrame:
    """Per speed level and protection setting: rides, events, the peak dynamic torque
    (largest |M_t| of any event window) [Nm] and its reduction against the unprotected rides
    [-], the traction — the mean tangential force of the axle over all event windows, weighted
    by their lengths [N] — and its loss against the unprotected rides [-] (negative: the
    protected drive transmits more), and the trips with their median delay after the adhesion
    change [s]."""
    runs, events = _campaign_frames(store, name)
    runs["setting"] = [protection_setting(p) for p in runs["params"]]
    events = events.merge(runs[["id", "setting"]], left_on="run_id", right_on="id")
    rows = []
    for (kmh, setting), g in events.groupby(["speed_kmh", "setting"]):
        window = g["window_s"].to_numpy(float)
        delays = pd.to_numeric(g["trip_delay_s"], errors="coerce").dropna()
        rows.append(
            {
                "speed_kmh": float(kmh),
                "setting": setting,
                "rides": int(g["run_id"].nunique()),
                "events": int(len(g)),
                "peak_torque_nm": float(g["mt_abs_max"].max()),
                "mean_ride_peak_nm": float(g.groupby("run_id")["mt_abs_max"].max().mean()),
                "traction_n": float(np.sum(g["traction_mean_n"] * window) / np.sum(window)),
                "trips": int(len(delays)),
                "trip_delay_median_s": float(delays.median()) if len(delays) else float("nan"),
            }
        )
    table = pd.DataFrame(rows)
    if table.empty:
        return table
    off = table[table["setting"] == "off"].set_index("speed_kmh")
    table["peak_reduction"] = [
        1.0 - r.peak_torque_nm / off.loc[r.speed_kmh, "peak_torque_nm"]
        if r.speed_kmh in off.index
        else float("nan")
        for r in table.itertuples()
    ]
    table["traction_lost"] = [
        1.0 - r.traction_n / off.loc[r.speed_kmh, "traction_n"]
        if r.speed_kmh in off.index
        else float("nan")
        for r in table.itertuples()
    ]
    table["_order"] = [-1.0 if s == "off" else float(s.split()[0]) for s in table["setting"]]
    return table.sort_values(["speed_kmh", "_order"], ignore_index=True).drop(columns="_order")
