"""Coverage of the return-level intervals of torsim/studies/extremes.py (intervals that hold):
for each sample size n and GEV shape ξ, ``experiments`` samples of n ride maxima are drawn from
a known GEV (μ = 50 kNm, σ = 5 kNm), each gets its 1000-ride return level with a 90 %
interval, and the fraction of intervals holding the true level is counted. Two methods:

* ``profile``: maximum likelihood with the profile-likelihood interval
  (:func:`torsim.studies.extremes.profile_return_levels`);
* ``bootstrap``: PWM with the parametric percentile bootstrap (the study's former interval,
  :func:`torsim.studies.extremes.fit_extremes`'s, here with ``BOOTSTRAP`` refits);
* ``union``: the smallest interval holding both (lower of the low ends, higher of the high
  ends) — what the max-torque study reports.

Beside each: the fraction of fits whose ξ sits at a clip (profile: ``XI_BOUNDS``; bootstrap:
the mean fraction of refits at ±0.95) and of profile intervals with no upper end (inf).

    .venv/bin/python -m benchmarks.coverage            # the full grid, ~15 min on 2 cores
    .venv/bin/python -m benchmarks.coverage --quick    # 2 cells × 40 experiments

The full grid is written to benchmarks/results/coverage.json; a cell below ``HOLDS`` (0.85)
is named in the file's ``failing`` list (the max-torque report reads it).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from scipy import stats

from torsim.studies.extremes import gev_quantile, profile_return_levels, pwm_gev

RESULT = Path(__file__).parent / "results" / "coverage.json"
SIZES = (20, 40, 75, 150)
SHAPES = (-0.3, -0.1, 0.1, 0.2)
MU, SIGMA, RIDES, LEVEL = 50e3, 5e3, 1000.0, 0.9
BOOTSTRAP = 500
HOLDS = 0.85


def cell(n: int, xi: float, experiments: int, seed: int) -> dict:
    """Coverage of both methods for one (n, ξ) (see module docstring)."""
    rng = np.random.default_rng([seed, n, int(round(xi * 100)) + 100])
    p = 1.0 - 1.0 / RIDES
    true = float(gev_quantile(p, MU, SIGMA, xi))
    x = stats.genextreme.ppf(rng.random((experiments, n)), -xi, loc=MU, scale=SIGMA)
    prof = profile_return_levels(x, p, LEVEL)
    boot_hits, union_hits, boot_clip = 0, 0, 0.0
    for row, plo, phi in zip(x, prof["low"], prof["high"], strict=True):
        mu, sigma, k = (float(v) for v in pwm_gev(row))
        smp = stats.genextreme.ppf(rng.random((BOOTSTRAP, n)), -k, loc=mu, scale=sigma)
        b_mu, b_sigma, b_xi = pwm_gev(smp)
        lo, hi = np.nanquantile(gev_quantile(p, b_mu, b_sigma, b_xi), [0.05, 0.95])
        boot_hits += bool(lo <= true <= hi)
        union_hits += bool(min(lo, plo) <= true <= max(hi, phi))
        boot_clip += float(np.mean(np.abs(b_xi) >= 0.95 - 1e-9))
    return {
        "n": n,
        "xi": xi,
        "experiments": experiments,
        "true_level_nm": true,
        "profile": float(np.mean((prof["low"] <= true) & (true <= prof["high"]))),
        "profile_at_clip": float(np.mean(prof["at_clip"])),
        "profile_no_upper_end": float(np.mean(np.isinf(prof["high"]))),
        "bootstrap": boot_hits / experiments,
        "union": union_hits / experiments,
        "bootstrap_refits_at_clip": boot_clip / experiments,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 cells × 40 experiments")
    ap.add_argument("--experiments", type=int, default=200)
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args()
    grid = [(20, 0.2), (75, -0.1)] if args.quick else [(n, s) for n in SIZES for s in SHAPES]
    experiments = 40 if args.quick else args.experiments
    rows, start = [], time.perf_counter()
    for n, xi in grid:
        rows.append(cell(n, xi, experiments, args.seed))
        r = rows[-1]
        print(
            f"n {n:4d} ξ {xi:+.1f}: profile {r['profile']:.3f} (clip {r['profile_at_clip']:.3f},"
            f" no upper end {r['profile_no_upper_end']:.3f}), bootstrap {r['bootstrap']:.3f} "
            f"(refits at clip {r['bootstrap_refits_at_clip']:.4f}), union {r['union']:.3f}  "
            f"[{time.perf_counter() - start:.0f} s]",
            flush=True,
        )
    if args.quick:
        return
    failing = {
        m: [[r["n"], r["xi"]] for r in rows if r[m] < HOLDS]
        for m in ("profile", "bootstrap", "union")
    }
    out = {
        "description": "coverage of 90 % intervals of the 1000-ride GEV return level "
        f"(μ = {MU:g} Nm, σ = {SIGMA:g} Nm), {experiments} experiments per cell; "
        "benchmarks/coverage.py",
        "holds": HOLDS,
        "seed": args.seed,
        "machine_note": "2 cores shared with other jobs (timings not part of the result)",
        "cells": rows,
        "failing": failing,
    }
    RESULT.write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    print(f"failing cells (< {HOLDS}): {failing}\n-> {RESULT}")


if __name__ == "__main__":
    main()
