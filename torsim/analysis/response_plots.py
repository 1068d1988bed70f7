"""The creep force's frequency response of the three contact models (``torsim contact
response --plot``): amplitude |H| and phase arg H of H = ΔF/Δw over frequency, one column per
operating point (adhesion, the patch's and the steady law's maxima, the falling branch), one
colour per speed, one line style per model (torsim/model/contact/creep_response.py)."""

from __future__ import annotations

from pathlib import Path

from torsim.analysis.plots import _save, plt

STYLES = {"steady": ":", "relaxation": "--", "patch": "-"}


def plot_creep_response(study: dict, path: Path, title: str = "") -> Path:
    """Amplitude [kN s/m] and phase [°] of H over frequency [Hz] (log) per point; phases are
    drawn only where the amplitude is above 1 % of the largest in the panel (at the maximum the
    steady law's slope, and so the relaxation's response, is ~0 and has no phase)."""
    rows = study["rows"]
    points = list(dict.fromkeys(r["point"] for r in rows))
    speeds = list(dict.fromkeys(r["speed_kmh"] for r in rows))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(2, len(points), figsize=(5 * len(points), 7), squeeze=False)
    for col, point in enumerate(points):
        amp_ax, ph_ax = axes[0][col], axes[1][col]
        here = [r for r in rows if r["point"] == point]
        largest = max(r["amplitude_n_s_per_m"] for r in here) or 1.0
        for k, v in enumerate(speeds):
            for model, style in STYLES.items():
                sel = [r for r in here if r["speed_kmh"] == v and r["model"] == model]
                f = [r["freq_hz"] for r in sel]
                amp = [r["amplitude_n_s_per_m"] / 1e3 for r in sel]
                phase = [
                    r["phase_deg"] % 360.0  # 0 … 360: a falling branch's 180 ° does not wrap
                    if r["amplitude_n_s_per_m"] > 0.01 * largest
                    else float("nan")
                    for r in sel
                ]
                colour = colours[k % len(colours)]
                label = f"{model}, {v:g} km/h"
                amp_ax.plot(f, amp, style, color=colour, label=label)
                ph_ax.plot(f, phase, style, color=colour, label=label)
        for ax in (amp_ax, ph_ax):
            ax.set_xscale("log")
            ax.axvline(50.8, color="0.6", lw=0.8)
            ax.grid(True, which="both", alpha=0.3)
        names = {"falling": "on the falling branch", "adhesion": "in adhesion (creepage 2e-4)"}
        amp_ax.set_title(
            names.get(point, f"at the {point}") + (f", {title}" if title else ""), fontsize=10
        )
        amp_ax.set_ylabel("|ΔF/Δw| [kN s/m]")
        ph_ax.set_ylabel("phase of ΔF/Δw [°]")
        ph_ax.set_xlabel("slip oscillation frequency [Hz] (grey: 50.8 Hz)")
        ph_ax.set_ylim(-5, 365)
        ph_ax.set_yticks(range(0, 361, 45))
    axes[0][-1].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.0), ncol=1)
    return _save(fig, path)
