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


def plot_mode_growth(maps: dict[str, dict], path: Path, title: str = "") -> Path:
    """The wheelset mode's growth rate Re λ [1/s] over slip velocity [m/s], one panel per
    speed, per contact model (torsim/analysis/response_growth.py; ``maps``: calibration name →
    the result of ``python -m benchmarks.patch_growth``, whose steady and relaxation curves are
    the same in each and drawn once). Dotted verticals: the law's and each patch's maximum."""
    first = next(iter(maps.values()))
    speeds = [s["speed_kmh"] for s in first["speeds"]]
    fig, axes = plt.subplots(1, len(speeds), figsize=(4.2 * len(speeds), 4.2), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for col, kmh in enumerate(speeds):
        ax = axes[0][col]
        curves: list[tuple[str, str, str, list, list, float | None]] = []
        for k, (name, result) in enumerate(maps.items()):
            here = next(s for s in result["speeds"] if s["speed_kmh"] == kmh)
            w = [r["slip_velocity_ms"] for r in here["rows"]]
            models = ("steady", "relaxation", "patch") if k == 0 else ("patch",)
            for model in models:
                label = f"patch ({name})" if model == "patch" else model
                g = [r[model]["growth_rate_per_s"] for r in here["rows"]]
                maximum = here["patch_maximum_ms"] if model == "patch" else None
                curves.append((label, STYLES[model], colours[len(curves)], w, g, maximum))
            if k == 0:
                ax.axvline(here["law_maximum_ms"], color="0.5", ls=":", lw=0.8)
        for label, style, colour, w, g, maximum in curves:
            ax.plot(w, g, style, marker=".", color=colour, label=label)
            if maximum is not None:
                ax.axvline(maximum, color=colour, ls=":", lw=0.8)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylim(-30, 20)
        ax.set_xlabel("slip velocity w of every wheel [m/s]")
        ax.set_title(f"{kmh:g} km/h" + (f", {title}" if title else ""), fontsize=10)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("growth rate of the wheelset mode Re λ [1/s] (> 0 grows)")
    axes[0][-1].legend(fontsize=8, loc="lower right")
    return _save(fig, path)
