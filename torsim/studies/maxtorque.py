"""The maximum torsional load of the axle over a test-ride programme, its confidence, and what
the axle and the press fit carry (``torsim study max-torque``; docs/max_torque.md).

From the rides of a programme (torsim/studies/programme.py) under each contact model:

* per ride the largest |M_t| of the axle — the **total** torque (static level included; what
  the axle and the press fit carry) — and its **dynamic** part, the largest swing: the largest
  |M_t| of an event window minus |M_t| before that change (the README's ``swing_nm``);
* per speed level (and over the whole programme) GEV and Gumbel fits of these ride maxima, the
  return level for ``return_rides`` rides with its bootstrap interval, the fit's check and the
  convergence over the number of rides (torsim/studies/extremes.py);
* beside it the largest simulated value, the deterministic reference campaign's peak (the
  programme's ``reference``, ``wet_intervals``, run under the same contact model) and the
  largest Vogel amplitude of the same rides (set beside the *dynamic* maxima: Vogel's law
  predicts a swing, not a total torque);
* the axle's shear and combined stresses and the press fit's slip safety at the predicted
  maximum (estimate and interval ends) and at the largest simulated value (model/strength.py).

In the class 120's quarter model both wheels' press fits carry the axle torque M_t (the hollow
shaft drives the right wheel's disc, the axle passes M_t to the left wheel's seat), so one
verification holds for both; a vehicle whose wheels see different torques needs one per fit.

Everything here reads the database and the definitions; the same rides and seed give the same
numbers (bootstrap generators seeded from the programme's seed).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pandas as pd

from torsim.errors import TorsimInputError
from torsim.studies.extremes import TooFewMaxima, convergence, fit_extremes, gev_cdf

QUANTITIES = {"total": "peak_total_nm", "dynamic": "peak_dynamic_nm"}
ALL = "all"  # the group of every speed level (a mixture: see the fit's check)


def reference_name(programme, model: str) -> str:
    return f"{programme.reference}.{model}"


def reference_spec(programme, model: str):
    """The reference campaign (``programme.reference``) with the contact model's overrides."""
    from torsim.campaigns.spec import CampaignSpec, load_campaign

    base = load_campaign(programme.reference)
    data = base.model_dump()
    data["name"] = reference_name(programme, model)
    data["description"] = f"{base.description} — contact model {model} (torsim study max-torque)"
    data["set"] = {**data["set"], **programme.contact_models[model]}
    return CampaignSpec.model_validate(data)


def speed_level(programme, speed_kmh: pd.Series) -> pd.Series:
    """Each ride's speed level: the nearest value of the speed draw's ``values`` (a ``cycle``
    or ``choice`` with scatter), else the speed rounded to 1 km/h."""
    draw = programme.draws.get("scenario.initial_speed_kmh")
    if draw is not None and draw.values:
        levels = np.asarray(draw.values, float)
        idx = np.abs(speed_kmh.to_numpy()[:, None] - levels[None, :]).argmin(axis=1)
        return pd.Series(levels[idx], index=speed_kmh.index)
    return speed_kmh.round(0)


def reference_peaks(store, name: str) -> pd.DataFrame:
    """Per speed level of a reference campaign: the largest total |M_t| and dynamic swing."""
    if not store.has_campaign(name):
        return pd.DataFrame(columns=["speed_kmh", "total_nm", "dynamic_nm"])
    runs = store.runs(name)
    runs = runs[runs["status"] == "done"]
    events = store.events(name)
    swing = (events["mt_abs_max"] - events["mt_before"].abs()).groupby(events["speed_kmh"]).max()
    total = runs.groupby("speed_kmh")["axle_torque_peak_nm"].max()
    return pd.DataFrame(
        {
            "speed_kmh": total.index.astype(float),
            "total_nm": total.values,
            "dynamic_nm": swing.reindex(total.index).values,
        }
    )


def _interval_dict(iv) -> dict | None:
    return None if iv is None else {"estimate": iv.estimate, "low": iv.low, "high": iv.high}


def flags(entry: dict, quantity: str = "total") -> list[str]:
    """What an assessor must know before reading a group's return level: a level below the
    largest simulated ride or below the same model's reference peak (the fit does not describe
    that tail), a bounded tail whose end lies below the largest ride, a likelihood fit at the
    shape's clip, an interval with no upper end. Empty where the fit has none of these."""
    q = entry[quantity]
    gev = q.get("gev")
    if gev is None:
        return []
    rl, largest = gev["return_level"], q["largest"]
    ref = entry["reference"][f"{quantity}_nm"]
    out = []
    if rl["estimate"] < largest:
        out.append(
            f"level {rl['estimate'] / 1e3:.1f} kNm below the largest simulated ride "
            f"{largest / 1e3:.1f} kNm"
        )
    if ref is not None and rl["estimate"] < ref:
        out.append(
            f"level {rl['estimate'] / 1e3:.1f} kNm below the same model's reference peak "
            f"{ref / 1e3:.1f} kNm"
        )
    end = gev["upper_end"]
    if end is not None and math.isfinite(end) and end < largest:
        out.append(
            f"bounded tail (ξ < 0) ends at {end / 1e3:.1f} kNm, below the largest ride: the "
            "level is the fitted bound, not an extrapolation"
        )
    if gev["profile_at_clip"]:
        out.append("the likelihood fit's ξ sits at its bound: its interval is the clip's")
    if rl["high"] is None or not math.isfinite(rl["high"]):
        out.append("no upper end: the rides do not bound the level (heavy tail)")
    return out


def _fit_row(values: np.ndarray, return_rides: float, level: float, bootstrap: int, seed: int):
    try:
        fit = fit_extremes(values, return_rides, level, bootstrap, seed)
    except TooFewMaxima as exc:
        return {"error": str(exc)}
    return {
        "n": fit.n,
        "largest": fit.largest,
        "gev": {
            "mu": _interval_dict(fit.gev_mu),
            "sigma": _interval_dict(fit.gev_sigma),
            "xi": _interval_dict(fit.gev_xi),
            "return_level": _interval_dict(fit.gev_return_level),
            "return_level_bootstrap": _interval_dict(fit.gev_level_bootstrap),
            "return_level_profile": _interval_dict(fit.gev_level_profile),
            "profile_at_clip": fit.gev_profile_at_clip,
            "bootstrap_refits_at_clip": fit.bootstrap_at_clip,
            "upper_end": fit.gev_upper_end,
            "anderson_darling": fit.gev_ad,
            "ad_p_value": fit.gev_ad_p,
            "pp_correlation": fit.gev_pp_r,
            "mle": fit.mle,
        },
        "gumbel": {
            "mu": _interval_dict(fit.gumbel_mu),
            "sigma": _interval_dict(fit.gumbel_sigma),
            "return_level": _interval_dict(fit.gumbel_return_level),
            "anderson_darling": fit.gumbel_ad,
            "ad_p_value": fit.gumbel_ad_p,
            "pp_correlation": fit.gumbel_pp_r,
        },
    }


def study(
    programme,
    store,
    vehicle,
    rides: int | None = None,
    return_rides: float = 1000.0,
    level: float = 0.9,
    bootstrap: int = 1000,
    measured: str | None = None,
) -> dict:
    """Every number of the report (JSON-able); ``vehicle`` gives the strength inputs;
    ``measured``: a campaign of imported rides (``torsim ride import``) whose maxima are set
    against the predicted distribution of their speed level."""
    import torsim
    from torsim.studies.programme import ride_table

    table = ride_table(programme, store, rides)
    if table.empty:
        raise TorsimInputError(
            "no ride of the programme is stored; run it first (without --no-run)", source="--db"
        )
    table["level_kmh"] = speed_level(programme, table["speed_kmh"])
    done = table[table["status"] == "done"]
    seed = programme.seed
    models: dict[str, Any] = {}
    for model in programme.contact_models:
        rows = done[done["model"] == model].sort_values("ride")
        refs = (
            reference_peaks(store, reference_name(programme, model))
            if programme.reference
            else pd.DataFrame(columns=["speed_kmh", "total_nm", "dynamic_nm"])
        )
        groups: dict[str, Any] = {}
        levels = sorted(rows["level_kmh"].unique())
        for lv in [*levels, ALL]:
            g = rows if lv == ALL else rows[rows["level_kmh"] == lv]
            entry: dict[str, Any] = {
                "rides": int(len(g)),
                "failed": int(
                    (
                        (table["model"] == model)
                        & (table["status"] != "done")
                        & ((table["level_kmh"] == lv) if lv != ALL else True)
                    ).sum()
                ),
                "largest_vogel_nm": float(g["vogel_nm"].max()) if len(g) else math.nan,
            }
            for q, col in QUANTITIES.items():
                values = g[col].to_numpy(float)
                entry[q] = _fit_row(values, return_rides, level, bootstrap, seed)
                entry[q]["convergence"] = (
                    convergence(
                        values,
                        bootstrap=max(200, bootstrap // 4),
                        rides=return_rides,
                        level=level,
                        seed=seed,
                    )
                    if len(values) >= 20
                    else []
                )
            ref = refs[np.isclose(refs["speed_kmh"].astype(float), lv)] if lv != ALL else refs
            entry["reference"] = {
                "total_nm": float(ref["total_nm"].max()) if len(ref) else None,
                "dynamic_nm": float(ref["dynamic_nm"].max()) if len(ref) else None,
            }
            entry["flags"] = {q: flags(entry, q) for q in QUANTITIES}
            groups["all" if lv == ALL else f"{lv:g}"] = entry
        from torsim.model.loadspectrum import programme_spectrum

        spectra = [r for r in rows["rainflow"] if r]
        models[model] = {
            "groups": groups,
            "verification": _verify(vehicle, groups),
            "rainflow": {"rides": len(spectra), "counts": programme_spectrum(spectra)},
        }
    rides_out = [
        {
            "model": r.model,
            "ride": int(r.ride),
            "status": r.status,
            "speed_kmh": r.speed_kmh,
            "level_kmh": r.level_kmh,
            "peak_total_nm": r.peak_total_nm,
            "peak_dynamic_nm": r.peak_dynamic_nm,
            "vogel_nm": r.vogel_nm,
            "events": int(r.events),
            "rainflow": r.rainflow,
            "params": r.params,
        }
        for r in table.itertuples()
    ]
    return {
        "measured": _measured(programme, store, measured, models) if measured else [],
        "programme": programme.model_dump(mode="json"),
        "programme_source": programme._source,
        "rides_requested": rides or programme.rides,
        "return_rides": return_rides,
        "level": level,
        "bootstrap": bootstrap,
        "seed": seed,
        "torsim_version": torsim.__version__,
        "vehicle": vehicle.name,
        "strength_inputs": vehicle.strength.model_dump(mode="json") if vehicle.strength else None,
        "models": models,
        "rides": rides_out,
    }


def _measured(programme, store, name: str, models: dict) -> list[dict]:
    """Each measured ride's largest |M_t| against every model's fitted GEV of its speed level:
    the probability F that a programme ride stays below it, and its return period 1/(1 − F)."""
    if not store.has_campaign(name):
        raise TorsimInputError(f"campaign '{name}' is not in the database", source="--measured")
    runs = store.runs(name)
    runs = runs[(runs["status"] == "done") & (runs["origin"] == "measured")]
    if runs.empty:
        raise TorsimInputError(f"campaign '{name}' holds no measured ride", source="--measured")
    levels = speed_level(programme, runs["speed_kmh"].astype(float))
    out = []
    for (_, run), lv in zip(runs.iterrows(), levels, strict=True):
        peak = float(run["axle_torque_peak_nm"])
        per_model: dict[str, dict[str, float]] = {}
        row = {
            "run_id": int(run["id"]),
            "speed_kmh": float(run["speed_kmh"]),
            "level_kmh": float(lv),
            "peak_total_nm": peak,
            "models": per_model,
        }
        for model, data in models.items():
            gev = data["groups"].get(f"{lv:g}", {}).get("total", {}).get("gev")
            if gev is None:
                continue
            mu, sigma, xi = (gev[k]["estimate"] for k in ("mu", "sigma", "xi"))
            f = float(gev_cdf(peak, mu, sigma, xi))
            per_model[model] = {
                "non_exceedance": f,
                "return_period_rides": 1.0 / (1.0 - f) if f < 1.0 else math.inf,
            }
        out.append(row)
    return out


def _verify(vehicle, groups: dict) -> dict | None:
    """Stresses and safeties at the worst speed level's total-torque return level (estimate
    and interval) and at the largest simulated total torque of the programme."""
    if vehicle.strength is None:
        return None
    from torsim.model.strength import verification

    fitted = {k: v for k, v in groups.items() if k != "all" and "gev" in v["total"]}
    if not fitted:
        return None
    worst = max(fitted, key=lambda k: fitted[k]["total"]["gev"]["return_level"]["estimate"])
    rl = fitted[worst]["total"]["gev"]["return_level"]
    largest = max(v["total"].get("largest", 0.0) for v in groups.values())
    torques = {
        "return_level_low": rl["low"],
        "return_level": rl["estimate"],
        "return_level_high": rl["high"],
        "largest_simulated": largest,
    }
    return {"level_kmh": worst, **verification(vehicle.strength, torques)}


def to_json(numbers: dict) -> str:
    """The numbers as JSON (NaN and inf as null: standard JSON has neither)."""

    def clean(x):
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {str(k): clean(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        if isinstance(x, np.floating | np.integer):
            return clean(x.item())
        return x

    return json.dumps(clean(numbers), indent=1, sort_keys=True)
