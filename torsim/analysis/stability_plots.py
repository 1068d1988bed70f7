"""Figures of the stability map of a vehicle with N wheelsets (``torsim stability --vehicle
br120_loco --plot``): the damping of each wheelset's torsion mode over slip, one panel per
speed, and the critical slip per wheelset over speed. One colour per wheelset, the same in both
figures (the single wheelset's figures: analysis/plots.py plot_stability, plot_critical_slip)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # never a display: these machines have none
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _colours(names) -> dict[str, str]:
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return {w: cycle[k % len(cycle)] for k, w in enumerate(names)}


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_wheelset_stability(frame, modes: dict, maxima: dict, critical: dict, path: Path) -> Path:
    """Damping ratio [%] of each wheelset's torsion mode (``modes`` {wheelset: mode}) over the
    common slip velocity, one panel per speed; dotted: each wheelset's adhesion maximum
    (``maxima`` {wheelset: {speed: (w, μ)}}), dots: its zero crossing (``critical``)."""
    speeds = sorted(frame["speed_kmh"].unique())
    cols = min(2, len(speeds))
    rows = math.ceil(len(speeds) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.5 * cols, 4.2 * rows), squeeze=False)
    colour = _colours(modes)
    for ax, kmh in zip(axes.flat, speeds, strict=False):
        g = frame[frame["speed_kmh"] == kmh]
        for w, mode in modes.items():
            m = g[g["mode"] == mode].sort_values("slip_velocity")
            c = colour[w]
            ax.plot(m["slip_velocity"], m["damping_ratio"] * 100, color=c, label=f"{w} ({mode})")
            ax.axvline(maxima[w][kmh][0], color=c, ls=":", lw=1)
            w_c = critical[w].get(kmh)
            if w_c is not None:
                ax.plot(w_c, 0, "o", color=c, ms=4)
        ax.axhline(0, color="k", lw=0.8)
        ax.set_ylim(-5, 10)
        ax.set_title(f"V = {kmh:g} km/h", fontsize=10)
        ax.set_xlabel("slip velocity w0 of every wheel [m/s]  (dotted: adhesion maxima)")
        ax.set_ylabel("damping ratio of the torsion mode [%]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for ax in list(axes.flat)[len(speeds) :]:
        ax.set_visible(False)
    fig.suptitle("Stability of each wheelset's torsion mode (whole vehicle, one slip velocity)")
    return _save(fig, path)


def plot_wheelset_critical_slip(critical: dict, maxima: dict, path: Path) -> Path:
    """Top: critical slip velocity (zero damping of its torsion mode, solid) and adhesion
    maximum (dashed) per wheelset over vehicle speed. Bottom: each critical slip minus the
    wheelsets' mean at that speed [mm/s] — they lie within a few mm/s of each other, which the
    top panel cannot show."""
    fig, (top, bottom) = plt.subplots(
        2, 1, figsize=(7.5, 7.0), sharex=True, gridspec_kw={"height_ratios": [3, 2]}
    )
    colour = _colours(critical)
    speeds = sorted(next(iter(critical.values())))
    table = np.array(
        [[c[v] if c[v] is not None else np.nan for v in speeds] for c in critical.values()]
    )
    mean = np.nanmean(table, axis=0) if np.isfinite(table).any() else np.zeros(len(speeds))
    for (w, _), crit in zip(critical.items(), table, strict=True):
        c = colour[w]
        top.plot(speeds, crit, "o-", color=c, label=f"{w}: critical slip (ζ = 0)")
        top.plot(
            speeds,
            [maxima[w][v][0] for v in speeds],
            "s--",
            color=c,
            ms=4,
            lw=1,
            label=f"{w}: adhesion maximum",
        )
        bottom.plot(speeds, (crit - mean) * 1e3, "o-", color=c, label=w)
    top.set_ylim(bottom=0)
    top.set_ylabel("slip velocity [m/s]")
    top.set_title("Where each wheelset's torsion mode becomes unstable")
    top.legend(fontsize=8, ncol=2)
    bottom.axhline(0, color="k", lw=0.8)
    bottom.set_xlabel("vehicle speed V [km/h]")
    bottom.set_ylabel("critical slip − mean of all [mm/s]")
    bottom.legend(fontsize=8, ncol=4)
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    return _save(fig, path)
