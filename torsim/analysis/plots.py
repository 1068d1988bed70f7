"""The article's figures, from a Result, a modal analysis or the database. PNG, units on axes."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # never a display: these machines have none
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from torsim.files import atomic_path  # noqa: E402

SLIP_LABEL = "slip velocity w = ωr − V [m/s]"  # m/s, as in the tables and options
MU_LABEL = "adhesion coefficient μ = F/Q [-]"


def _finish(
    ax, path: Path, xlabel: str, ylabel: str, title: str, legend_size: float | None = None
) -> Path:
    """Axis labels (with units), title, grid and legend, then save ``ax``'s figure."""
    fig = ax.figure
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    _legend(fig, ax, legend_size)
    return _save(fig, path)


LEGEND_INSIDE = 6  # entries a legend may have inside the axes; more go beside them


def _legend(fig, ax, size: float | None = None) -> None:
    """The legend inside the axes where it is short, else beside them on the right (the figure
    widened by it), so that it covers no data."""
    handles, _ = ax.get_legend_handles_labels()
    if len(handles) <= LEGEND_INSIDE:
        ax.legend(fontsize=size)
        return
    width, height = fig.get_size_inches()
    fig.set_size_inches(width + 4.0, height)
    ax.legend(fontsize=size, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    try:
        with atomic_path(path) as tmp:  # a full disk leaves no truncated PNG under its name
            fig.savefig(tmp, dpi=130, bbox_inches="tight")  # a legend beside the axes
    finally:
        plt.close(fig)
    return path


def plot_mode_shapes(result, path: Path, modes: tuple[int, ...] | None = None) -> Path:
    """Standardised amplitudes per drive-train component, one panel per mode (article Fig. 8)."""
    if modes is None:
        modes = tuple(range(1, len(result.frequencies_hz)))  # skip the rigid-body mode
    fig, axes = plt.subplots(len(modes), 1, figsize=(8, 1.9 * len(modes) + 0.6), sharex=True)
    axes = np.atleast_1d(axes)
    x = np.arange(len(result.coordinates))
    for ax, m in zip(axes, modes, strict=True):
        amp = np.asarray(result.mode_shapes[m])
        colors = ["tab:red" if a < 0 else "tab:blue" for a in amp]
        ax.bar(x, amp, color=colors)
        ax.axhline(0, color="k", lw=0.8)
        ax.set_ylim(-1.15, 1.15)
        ax.set_ylabel("amplitude [-]")
        ax.set_title(
            f"mode {m + 1}: f = {result.frequencies_hz[m]:.2f} Hz, "
            f"ζ = {result.damping_ratios[m]:.4f}",
            fontsize=10,
        )
        ax.grid(axis="y", alpha=0.3)
    axes[-1].set_xticks(x, [c.replace("_", " ") for c in result.coordinates], rotation=15)
    axes[-1].set_xlabel("drive-train component (rotor → left wheel), angles wheel side [rad/rad]")
    return _save(fig, path)


def plot_adhesion_curves(curves, path: Path, title: str = "") -> Path:
    """μ over slip velocity, one line per (law, speed), maxima marked (article Figs. 5 and 9)."""
    fig, ax = plt.subplots(figsize=(8, 5))
    styles = {"polach": "-", "fastsim": "--", "kalker": ":"}
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    speeds = sorted({c.speed_kmh for c in curves})
    ymax = (
        max(max(c.mu_max for c in curves if c.law != "kalker"), 0.05)
        if any(c.law != "kalker" for c in curves)
        else 0.5
    )
    for c in curves:
        color = colors[speeds.index(c.speed_kmh) % len(colors)]
        ax.plot(
            c.slip_velocity_ms,
            c.mu,
            styles.get(c.law, "-"),
            color=color,
            label=f"{c.law}, V = {c.speed_kmh:g} km/h",
        )
        if c.law == "polach":
            ax.plot(c.slip_velocity_at_max_ms, c.mu_max, "o", color=color)
            ax.annotate(
                f"{c.mu_max:.3f}",
                (c.slip_velocity_at_max_ms, c.mu_max),
                textcoords="offset points",
                xytext=(4, 5),
                fontsize=8,
                color=color,
            )
    ax.set_ylim(0, 1.15 * ymax)
    ax.set_xlim(0, max(c.slip_velocity_ms.max() for c in curves))
    return _finish(
        ax,
        path,
        SLIP_LABEL,
        MU_LABEL,
        f"Adhesion characteristics {title}".strip(),
        8,
    )


def _kmh(x):
    return np.asarray(x) * 3.6


def plot_speeds(result, path: Path) -> Path:
    """Rotor (as translational speed, ω_rotor·r) and vehicle speed over time (article Fig. 10)."""
    d = result.data
    r = result.vehicle.wheel.radius
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(d["time"], _kmh(d["rotor_speed"] * r), label="rotor (ω_rotor · r, via gear ratio)")
    ax.plot(d["time"], _kmh(d["vehicle_speed"]), "--", label="vehicle")
    return _finish(ax, path, "time t [s]", "speed [km/h]", "Rotor and vehicle speed")


def plot_mu_over_slip(result, path: Path) -> Path:
    """Utilised adhesion μ = F/Q over slip velocity, both wheels (article Fig. 11)."""
    d = result.data
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for side in ("right", "left"):
        ax.plot(
            d[f"slip_velocity_{side}"],
            d[f"mu_{side}"],
            lw=0.7,
            alpha=0.8,
            label=f"{side} wheel",
        )
    ax.set_xlim(left=min(0.0, ax.get_xlim()[0]))
    return _finish(
        ax,
        path,
        SLIP_LABEL,
        MU_LABEL,
        "Adhesion coefficient over slip velocity",
    )


def plot_forces(result, path: Path) -> Path:
    """Tangential forces over time: each wheel and the locomotive total (article Fig. 12)."""
    d = result.data
    n = result.vehicle.train.driven_axles
    fig, ax = plt.subplots(figsize=(8, 4.5))
    total = (d["force_right"] + d["force_left"]) * n / 1e3
    ax.plot(d["time"], total, label=f"locomotive total ({n} × quarter model)")
    ax.plot(d["time"], d["force_right"] * n / 1e3, lw=0.6, alpha=0.7, label=f"right wheels ({n} ×)")
    ax.plot(d["time"], d["force_left"] * n / 1e3, lw=0.6, alpha=0.7, label=f"left wheels ({n} ×)")
    set_value = result.scenario.traction_force / 1e3
    ax.axhline(set_value, color="k", ls=":", label=f"traction set value {set_value:.0f} kN")
    return _finish(
        ax, path, "time t [s]", "tangential force [kN]", "Transmitted tangential forces", 8
    )


def plot_adhesion_step(result, events, path: Path, wheel: str | None = None) -> Path:
    """μ, slip velocity and dynamic torque around the first adhesion change (article Fig. 13),
    with dμ, dv_s and dt_max marked. ``events``: the run's events as the caller found them
    (``analysis.torsional_events(result)``), drawn as given; ``wheel``: only that wheel's."""
    if wheel is not None:
        events = [e for e in events if e.wheel == wheel]
    d = result.data
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    if not events:
        axes[0].set_title("no adhesion change in this run")
        return _save(fig, path)
    e = events[0]
    t0, t1 = e.time_s - 0.05, min(e.time_s + 0.35, d["time"].iloc[-1])
    sel = (d["time"] >= t0) & (d["time"] <= t1)
    t = d["time"][sel]
    ax = axes[0]
    ax.plot(t, d[f"mu_available_{e.wheel}"][sel], label="dynamic adhesion coefficient μ0·C1·C3")
    ax.plot(t, d[f"mu_{e.wheel}"][sel], lw=0.8, label="utilised μ = F/Q")
    before = float(d[f"mu_available_{e.wheel}"][d["time"] < e.time_s].iloc[-1])
    ax.annotate(
        "",
        (e.time_s, before + e.d_mu),
        (e.time_s, before),
        arrowprops={"arrowstyle": "<->", "color": "k"},
    )
    ax.text(e.time_s + 0.005, before + e.d_mu / 2, f"dμ = {e.d_mu:.3f}")
    ax.set_ylabel("μ [-]")
    where = f"{e.wheelset}, " if getattr(e, "wheelset", None) else ""  # a vehicle of several
    ax.set_title(f"{where}{e.wheel} wheel: adhesion change at t = {e.time_s:.3f} s")
    ax.legend(fontsize=8)
    ax = axes[1]
    ax.plot(t, d[f"slip_velocity_{e.wheel}"][sel], label=f"{e.wheel} wheel")
    other = "right" if e.wheel == "left" else "left"
    ax.plot(t, d[f"slip_velocity_{other}"][sel], lw=0.8, alpha=0.7, label=f"{other} wheel")
    ax.axhline(e.slip_before, color="k", ls=":", lw=0.8)
    ax.axhline(e.slip_before + e.d_vs, color="k", ls=":", lw=0.8)
    ax.text(t1, e.slip_before + e.d_vs, f"dv_s = {e.d_vs:.3f} m/s ", ha="right", va="bottom")
    ax.set_ylabel("slip velocity [m/s]")
    ax.legend(fontsize=8)
    ax = axes[2]
    ax.plot(t, d["axle_torque"][sel] / 1e3)
    ax.plot(e.time_s + e.dt_max, e.mt_first_max / 1e3, "ro")
    ax.annotate(
        "",
        (e.time_s + e.dt_max, e.mt_first_max / 1e3),
        (e.time_s, e.mt_first_max / 1e3),
        arrowprops={"arrowstyle": "<->", "color": "r"},
    )
    ax.text(
        e.time_s + e.dt_max,
        e.mt_first_max / 1e3,
        f"  dt_max = {e.dt_max * 1e3:.1f} ms, M_t = {e.mt_first_max / 1e3:.1f} kNm",
        color="r",
        va="bottom",
    )
    ax.set_ylabel("axle torque M_t, total [kNm]")
    ax.set_xlabel("time t [s]")
    for a in axes:
        a.axvline(e.time_s, color="grey", lw=0.8)
        a.grid(alpha=0.3)
    return _save(fig, path)


MARKERS = ("o", "^", "v", "s", "D", "P", "X", "*")


def _groups(frame, selection, fits: dict):
    """(label, colour, marker, rows, qualifying mask, group report) per speed level, campaign
    (where the frame holds several), rails changed and wheel: colours by speed (viridis),
    markers by the rest. ``fits``: :func:`_drop_fits`."""
    from torsim.analysis.events import EventSelection, speed_levels

    chosen = (selection or EventSelection()).mask(frame)
    frame = frame.assign(speed_kmh=speed_levels(frame["speed_kmh"]))
    speeds = sorted(frame["speed_kmh"].dropna().unique())
    campaigns = list(dict.fromkeys(frame["campaign"])) if "campaign" in frame else [None]
    wheels = sorted(frame["wheel"].dropna().unique(), key=lambda w: w != "left")
    styles = [(c, r, w) for c in campaigns for r in ("one", "both") for w in wheels]
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, max(len(speeds), 1)))
    for speed, colour in zip(speeds, colours, strict=True):
        for k, (campaign, rails, wheel) in enumerate(styles):
            sel = (frame["speed_kmh"] == speed) & (frame["rails"] == rails)
            sel &= frame["wheel"] == wheel
            if campaign is not None:
                sel &= frame["campaign"] == campaign
            rows = frame[sel]
            if len(rows):
                label = f"{speed:g} km/h, {wheel} wheel, {rails} rail{'s' * (rails == 'both')}"
                if len(campaigns) > 1:
                    label = f"{campaign}: {label}"
                marker = MARKERS[k % len(MARKERS)]
                fit = fits.get((campaign, speed, rails, wheel), {})
                yield label, colour, marker, rows, chosen.loc[rows.index].to_numpy(), fit


def _drop_fits(frame, selection, mu: str, groups: list[dict] | None) -> dict:
    """The adhesion drops' rows of ``analysis.group_report`` by (campaign or None, speed level,
    rails, wheel): the fits a figure draws are the report's, computed once in analysis.
    ``groups``: the caller's group report of ``frame`` (keys ``("campaign", *GROUP_KEYS)`` where
    the frame has a ``campaign`` column, else ``GROUP_KEYS``), computed here if None."""
    from torsim.analysis.events import GROUP_KEYS, group_report

    if groups is None:
        keys = ("campaign", *GROUP_KEYS) if "campaign" in frame else GROUP_KEYS
        groups = group_report(frame, selection, keys, mu)
    return {
        (g.get("campaign"), g["speed_kmh"], g["rails"], g["wheel"]): g
        for g in groups
        if g["change"] == "dry->wet"
    }


def _zoom(ax, xs, ys):
    """Axes on the qualifying events (the law); events beyond them are left out of view."""
    x, y = np.concatenate(xs), np.concatenate(ys)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if len(x):
        ax.set_xlim(min(0.0, x.min()), 1.15 * x.max())
        ax.set_ylim(0.0, 1.15 * y.max())


def _drops(frame):
    """The adhesion drops (the rail getting wet) of an events frame."""
    return frame[frame["change"] == "dry->wet"]


def _scatter_with_fit(ax, x, y, ok, colour, marker, label, unit, fit, x_scale=1.0, y_scale=1.0):
    """Qualifying events filled, the others hollow; ``fit`` (``analysis.linear_fit`` of the
    qualifying ones, in SI) drawn as a line. x and y are in the figure's units: SI times
    ``x_scale`` and ``y_scale``."""
    ax.plot(x[ok], y[ok], marker, color=colour, ls="none", ms=6)
    ax.plot(x[~ok], y[~ok], marker, color=colour, mfc="none", ls="none", ms=5, alpha=0.6)
    slope = fit.get("slope", float("nan")) * y_scale / x_scale
    n = fit.get("n", 0)
    if np.isfinite(slope):
        xx = np.linspace(np.nanmin(x[ok]), np.nanmax(x[ok]), 20)
        label += f": {slope:.3g} {unit}, R² {fit['r2']:.3f}, n {n}"
        line = slope * xx + fit["intercept"] * y_scale
        ax.plot(xx, line, "-", color=colour, lw=1.2, label=label)
    else:
        ax.plot([], [], marker, color=colour, ls="none", label=f"{label} (n {n})")


def plot_dmu_over_dvs(
    frame, path: Path, selection=None, title: str = "", mu: str = "d_mu", groups=None
) -> Path:
    """|dμ| over dv_s of the adhesion drops (article Fig. 14), coloured by speed level, marked
    by wheel and rails changed; filled: the events the law is about
    (``analysis.EventSelection``: at the adhesion limit, axle at rest), each group with the fit
    line of ``analysis.group_report``; hollow: the others (superposed, or not at the limit).
    The axes show the filled ones. ``frame``: events; ``mu``: the dμ column (``d_mu``:
    available, ``d_mu_transmitted``); ``groups``: the group report, see :func:`_drop_fits`."""
    fits = _drop_fits(frame, selection, mu, groups)
    fig, ax = plt.subplots(figsize=(8.5, 5.5))
    xs, ys = [], []
    for label, colour, marker, rows, ok, g in _groups(_drops(frame), selection, fits):
        x, y = rows["d_vs"].to_numpy(float), rows[mu].abs().to_numpy(float)
        fit = g.get("d_mu_over_d_vs", {})
        _scatter_with_fit(ax, x, y, ok, colour, marker, label, "s/m", fit)
        xs.append(x[ok])
        ys.append(y[ok])
    _zoom(ax, xs, ys)
    return _finish(
        ax,
        path,
        "change of slip velocity dv_s [m/s]",
        "change of adhesion coefficient |dμ| [-]"
        + (" (transmitted μ = F/Q)" if mu == "d_mu_transmitted" else ""),
        title or "Adhesion drops: |dμ| over dv_s (hollow: superposed or not at the limit)",
        7,
    )


# a group whose swing-up times spread less than this has no law M_t(dt_max) to fit: its
# events are one cluster (dt_max is set by a mode of the drive train, not by the drop)
CLUSTER_SPREAD_S = 0.5e-3


def axle_events(frame):
    """One row per axle event: a change on both rails at one instant is one event of the axle
    (its torque, dt_max and first maximum are the axle's, identical in the rows of both
    wheels), kept as the left (indirectly driven) wheel's row; one-rail events as they are."""
    keys = [c for c in ("campaign", "run_id", "wheelset", "time_s") if c in frame]
    order = frame.assign(_right=frame["wheel"] != "left").sort_values("_right", kind="stable")
    both = order[order["rails"] == "both"].drop_duplicates(keys)
    return frame.loc[sorted([*frame.index[frame["rails"] != "both"], *both.index])]


def plot_mt_over_dtmax(frame, path: Path, selection=None, title: str = "", groups=None) -> Path:
    """The dynamic torque of the first relative maximum over the swing-up time (article
    Fig. 15) for the adhesion drops: y = M_t at the first maximum − M_t before the change (the
    20 ms mean), so negative where the first maximum stays below the level before; one panel
    for changes on one rail, one for both rails (each axle event once, :func:`axle_events`);
    coloured by speed level, filled: the events the law is about (``analysis.EventSelection``),
    hollow: the others. A group whose dt_max spreads by more than ``CLUSTER_SPREAD_S`` gets its
    fit line (``analysis.group_report``); one whose dt_max is a single value up to that spread —
    the usual case: the swing-up time is a mode's (one-rail: ≈ one period of the wheelset mode,
    50.8 Hz; both rails: ≈ one period of the 21.3 Hz drive mode, docs/analysis.md) — is drawn as
    a cluster, its mean with ± one standard deviation, and no line."""
    fits = _drop_fits(frame, selection, "d_mu", groups)  # no dμ in this figure
    drops = axle_events(_drops(frame))
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5), sharey=True)
    panel = {"one": axes[0], "both": axes[1]}
    xs: dict = {"one": [], "both": []}
    ys = []
    # one pass over every group: a speed level has one colour in both panels
    for label, colour, marker, rows, ok, g in _groups(drops, selection, fits):
        rails = rows["rails"].iloc[0]
        ax = panel[rails]
        dt = rows["dt_max"].to_numpy(float) * 1e3
        mt = (rows["mt_first_max"] - rows["mt_before"]).to_numpy(float) / 1e3
        ok = ok & np.isfinite(dt)
        if rails == "both":  # one axle event, not a wheel's
            label = re.sub(r", \w+ wheel, both rails", "", label)
        mean, std = g.get("dt_max_mean_s"), g.get("dt_max_std_s")
        spread = "—" if mean is None else f"{mean * 1e3:.1f} ± {(std or 0.0) * 1e3:.1f} ms"
        cluster = ok.sum() > 0 and (std or 0.0) < CLUSTER_SPREAD_S
        fit = {"n": int(ok.sum())} if cluster else g.get("mt_over_dt_max", {})
        if cluster:
            ax.errorbar(
                dt[ok].mean(),
                mt[ok].mean(),
                xerr=dt[ok].std(),
                yerr=mt[ok].std(),
                color=colour,
                capsize=4,
                lw=1.5,
            )
            label += f", cluster {spread}, {mt[ok].min():.1f} … {mt[ok].max():.1f} kNm"
        else:
            label += f", {spread}"
        _scatter_with_fit(ax, dt, mt, ok, colour, marker, label, "kNm/ms", fit, 1e3, 1e-3)
        xs[rails].append(dt[ok])
        ys.append(mt[ok])
    for rails, ax in panel.items():
        x = np.concatenate(xs[rails]) if xs[rails] else np.array([])
        x = x[np.isfinite(x)]
        if len(x):
            ax.set_xlim(0.0, 1.15 * x.max())
        ax.axhline(0.0, color="0.3", lw=0.8)
        ax.set_xlabel("swing-up time to the first relative maximum dt_max [ms]")
        ax.set_title(f"change on {'one rail' if rails == 'one' else 'both rails'}", fontsize=10)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="lower left")
        else:
            ax.text(0.5, 0.5, "no such event", ha="center", transform=ax.transAxes)
    y = np.concatenate(ys) if ys else np.array([])
    y = y[np.isfinite(y)]
    if len(y):
        pad = 0.15 * max(np.ptp(y), np.abs(y).max(), 0.1)
        axes[0].set_ylim(min(0.0, y.min()) - pad, max(0.0, y.max()) + pad)
    axes[0].set_ylabel("dynamic torque at the first maximum, M_t − M_t,before [kNm]")
    fig.suptitle(
        title
        or "Adhesion drops: dynamic torque of the first relative maximum over dt_max "
        "(hollow: superposed or not at the limit)",
        fontsize=11,
    )
    return _save(fig, path)


def plot_peak_torque_over_speed(events, path: Path, title: str = "") -> Path:
    """Peak total axle torque (largest |M_t|, static level included) over the vehicle speed,
    per kind of change and rails changed (all events: the number an axle designer looks for
    first)."""
    fig, ax = plt.subplots(figsize=(8, 5))
    ax.plot(
        events["speed_kmh"],
        events["mt_abs_max"] / 1e3,
        ".",
        color="0.7",
        label="events: largest |M_t| in the window",
    )
    styles = {"dry->wet": ("tab:blue", "rail getting wet"), "wet->dry": ("tab:red", "rail drying")}
    from torsim.analysis.events import speed_levels

    several = "campaign" in events and events["campaign"].nunique() > 1
    keys = ["campaign", "change", "rails"] if several else ["change", "rails"]
    for k, (key, group) in enumerate(events.groupby(keys)):
        change, rails = key[-2:]
        colour, what = styles.get(change, ("tab:gray", change))
        peak = group.groupby(speed_levels(group["speed_kmh"]))["mt_abs_max"].max() / 1e3
        label = f"peak, {what}, {rails} rail{'s' * (rails == 'both')}"
        ax.plot(
            peak.index,
            peak.to_numpy(),
            "-" if rails == "one" else "--",
            marker=MARKERS[k % len(MARKERS)] if several else ("o" if rails == "one" else "^"),
            color=colour,
            label=f"{key[0]}: {label}" if several else label,
        )
    ax.set_ylim(bottom=0)
    return _finish(
        ax,
        path,
        "vehicle speed V [km/h]",
        "largest total axle torque |M_t| [kNm]",
        f"{title}: peak total axle torque over speed".strip(": "),
        8,
    )


def plot_stability(
    frame, maxima: dict, critical: dict, mode: str, path: Path, title: str = ""
) -> Path:
    """Damping ratio of ``mode`` over slip velocity, one curve per speed, the adhesion maximum
    marked and the zero crossing labelled."""
    fig, ax = plt.subplots(figsize=(8, 5))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (kmh, g) in enumerate(frame[frame["mode"] == mode].groupby("speed_kmh")):
        color = colors[k % len(colors)]
        g = g.sort_values("slip_velocity")
        ax.plot(
            g["slip_velocity"],
            g["damping_ratio"] * 100,
            color=color,
            label=f"V = {kmh:g} km/h",
        )
        w_max = maxima[kmh][0]
        ax.axvline(w_max, color=color, ls=":", lw=1)
        w_c = critical.get(kmh)
        if w_c is not None:
            ax.plot(w_c, 0, "o", color=color)
            ax.annotate(
                f"ζ = 0 at w0 = {w_c:.3f} m/s",
                (w_c, 0),
                xytext=(w_c + 0.33, 5.5 - 1.3 * k),
                fontsize=8,
                color=color,
                arrowprops={"arrowstyle": "-", "color": color, "lw": 0.6},
            )
    ax.axhline(0, color="k", lw=0.8)
    ax.set_ylim(-5, 10)
    return _finish(
        ax,
        path,
        "steady slip velocity w0 [m/s]  (dotted: adhesion maximum)",
        f"damping ratio of the wheelset mode ({mode}) [%]",
        title or "Stability of the wheelset torsion mode over the adhesion curve",
        8,
    )


def plot_critical_slip(critical: dict, maxima: dict, path: Path, title: str = "") -> Path:
    """Critical slip velocity (zero damping of the wheelset mode) over vehicle speed."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    speeds = sorted(critical)
    crit = [critical[v] if critical[v] is not None else np.nan for v in speeds]
    ax.plot(speeds, crit, "o-", label="critical slip velocity (ζ = 0)")
    ax.plot(speeds, [maxima[v][0] for v in speeds], "s--", label="adhesion maximum")
    ax.set_ylim(bottom=0)
    return _finish(
        ax,
        path,
        "vehicle speed V [km/h]",
        "slip velocity [m/s]",
        title or "Where the wheelset mode becomes unstable",
        8,
    )


WORKING_POINT_LABEL = "working point w / w(μ_max): slip over the slip at the adhesion maximum [-]"


def plot_working_point(table, curves, per_speed: dict, path: Path, title: str = "") -> Path:
    """The first open question: peak axle torque (top) and the wheelset mode's growth rate
    (bottom) over the working point, per speed; on the bottom the stability map's growth rate
    (lines) and on both its critical slip (dashed) — campaign ``working_point``."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 7.5), sharex=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (kmh, g) in enumerate(table.groupby("speed_kmh")):
        c = colours[k % len(colours)]
        info = per_speed.get(float(kmh), {})
        top.plot(
            g["working_point"], g["peak_torque_nm"] / 1e3, "o-", color=c, label=f"{kmh:g} km/h"
        )
        top.plot(g["working_point"], g["static_nm"] / 1e3, ":", color=c, lw=1)
        curve = curves[curves["speed_kmh"] == kmh]
        # the growth rate over the working point: the map's line, the simulations' points
        for rows, fmt, style, what in (
            (curve, "-", {"lw": 1.2}, "stability map"),
            (g, "o", {"ms": 7, "mfc": "none"}, "simulation"),
        ):
            label = f"{what}, {kmh:g} km/h"
            bottom.plot(
                rows["working_point"], rows["growth_rate"], fmt, color=c, label=label, **style
            )
        crit, w_max = info.get("critical_slip_ms"), info.get("adhesion_max_slip_ms")
        if crit is not None and w_max:
            for ax in (top, bottom):
                ax.axvline(crit / w_max, color=c, ls="--", lw=1)
    bottom.axhline(0.0, color="k", lw=0.8)
    for ax in (top, bottom):
        ax.axvline(1.0, color="grey", lw=0.8)
        ax.grid(alpha=0.3)
    top.set_ylabel("peak |M_t| of the run [kNm] (dotted: static)")
    top.set_title(
        title
        or "working point: swing-up after a 0.1 % adhesion drop (dashed: the map's critical slip)",
        fontsize=10,
    )
    top.legend(fontsize=8)
    bottom.set_ylabel("growth rate σ of the wheelset mode [1/s]")
    bottom.set_xlabel(WORKING_POINT_LABEL)
    bottom.legend(fontsize=7, ncol=2)
    lo = float(np.nanmin(table["growth_rate"]))
    bottom.set_ylim(min(lo * 1.3, -1.0), float(np.nanmax(table["growth_rate"])) * 1.5 + 1.0)
    return _save(fig, path)


def plot_protection(table, path: Path, title: str = "") -> Path:
    """The second open question: per speed level and protection setting the peak total torque
    (top) and the traction over the event windows (bottom) — campaign ``protection``."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    settings = list(dict.fromkeys(table["setting"]))
    speeds = sorted(table["speed_kmh"].unique())
    x = np.arange(len(speeds))
    width = 0.8 / max(len(settings), 1)
    for k, setting in enumerate(settings):
        g = table[table["setting"] == setting].set_index("speed_kmh").reindex(speeds)
        label = "without protection" if setting == "off" else f"threshold {setting}"
        off = (k - (len(settings) - 1) / 2) * width
        top.bar(x + off, g["peak_torque_nm"] / 1e3, width, label=label)
        bottom.bar(x + off, g["traction_n"] / 1e3, width, label=label)
    top.set_ylabel("peak total axle torque |M_t| [kNm]")
    top.set_title(
        title or "protection: peak total axle torque and traction per speed level", fontsize=10
    )
    bottom.set_ylabel("mean tangential force of the axle\nover the event windows [kN]")
    bottom.set_xticks(x, [f"{s:g}" for s in speeds])
    bottom.set_xlabel("speed level [km/h]")
    for ax in (top, bottom):
        ax.grid(axis="y", alpha=0.3)
    top.legend(fontsize=8)  # the same colours below
    return _save(fig, path)


def plot_peak_torque_by_wheelset(events, path: Path, title: str = "") -> Path:
    """The highest |M_t| of each wheelset's events over the speed level, one colour per
    wheelset (a whole vehicle's campaign: which wheelset carries the highest (total) axle torque at
    each speed, torsim.analysis.wheelset_report); solid: the rail getting wet, dashed: drying."""
    from torsim.analysis.events import speed_levels
    from torsim.analysis.wheelset_report import wheelset_names

    fig, ax = plt.subplots(figsize=(8, 5))
    names = wheelset_names(events)
    colours = plt.cm.tab10(np.arange(len(names)) % 10)
    speed = speed_levels(events["speed_kmh"])
    torque = events["mt_abs_max"].astype(float) / 1e3
    for name, colour in zip(names, colours, strict=True):
        for change, style, what in (("dry->wet", "-", "wet"), ("wet->dry", "--", "drying")):
            sel = (events["wheelset"] == name) & (events["change"] == change)
            peak = torque[sel].groupby(speed[sel]).max()
            if len(peak):
                ax.plot(
                    peak.index, peak.to_numpy(), style, marker="o", color=colour,
                    label=f"{name}, rail {what}",
                )  # fmt: skip
    ax.set_ylim(bottom=0)
    return _finish(
        ax,
        path,
        "vehicle speed V [km/h]",
        "peak total axle torque |M_t| [kNm]",
        title or "Peak total axle torque per wheelset over speed",
        8,
    )
