"""The self-contained HTML report of ``torsim study max-torque``: tables, every input with its
source, and the figures embedded as base64 PNG (one file to hand over; no network, no files
beside it). The numbers are those of the study's JSON (studies/maxtorque.py); figures are drawn
from the stored ride maxima with the same seeds, so the same rides give the same report.
"""

from __future__ import annotations

import base64
import html
import io
import math

import numpy as np

KNM = 1e3
MPA = 1e6


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    import matplotlib.pyplot as plt

    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def _k(x, digits=1) -> str:
    return (
        "—"
        if x is None or (isinstance(x, float) and not math.isfinite(x))
        else (f"{x / KNM:.{digits}f}")
    )


def _f(x, fmt="{:.3g}") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return fmt.format(x)


def _interval_cell(rl, bold: bool = False) -> str:
    """A return level [kNm] with its interval in brackets; "—" where there is none."""
    if not rl:
        return "—"
    estimate = f"<b>{_k(rl['estimate'])}</b>" if bold else _k(rl["estimate"])
    high = rl["high"]
    end = "∞" if high is None or (isinstance(high, float) and math.isinf(high)) else _k(high)
    return f"{estimate} [{_k(rl['low'])}, {end}]"


def _level_cell(rl, largest) -> str:
    """A return level with its interval, flagged where even its upper end is below the
    largest simulated ride (a fitted upper bound below the data: the fit misses that tail)."""
    if not rl:
        return "—"
    text = _interval_cell(rl, bold=True)
    if largest is not None and rl["high"] < largest:
        text += " <span class='warn'>below the largest ride</span>"
    return text


def _p(p) -> str:
    """A goodness-of-fit p-value, flagged where the fit is rejected at 5 %."""
    text = _f(p, "{:.2f}")
    return f"<span class='warn'>{text} rejected</span>" if p is not None and p < 0.05 else text


def _table(header: list[str], rows: list[list[str]], cls: str = "") -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _maxima(numbers: dict, model: str, group: str, column: str) -> np.ndarray:
    rows = [
        r
        for r in numbers["rides"]
        if r["model"] == model
        and r["status"] == "done"
        and (group == "all" or f"{r['level_kmh']:g}" == group)
    ]
    rows.sort(key=lambda r: r["ride"])
    return np.array([r[column] for r in rows], float)


def _groups(numbers: dict) -> list[str]:
    """Every speed-level group of any model, levels in order, 'all' last."""
    names = {g for d in numbers["models"].values() for g in d["groups"]}
    return sorted((g for g in names if g != "all"), key=float) + (["all"] if "all" in names else [])


def _group(numbers: dict, model: str, group: str) -> dict:
    empty = {"total": {}, "dynamic": {}, "reference": {"total_nm": None, "dynamic_nm": None}}
    return numbers["models"][model]["groups"].get(group, empty)


def fig_return_levels(numbers: dict) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from torsim.studies.extremes import TooFewMaxima, return_level_curve

    models, groups = list(numbers["models"]), _groups(numbers)
    fig, axes = plt.subplots(
        len(models), len(groups), figsize=(3.1 * len(groups), 2.9 * len(models)), squeeze=False
    )
    periods = np.logspace(np.log10(1.5), np.log10(max(numbers["return_rides"], 10) * 3), 60)
    for i, model in enumerate(models):
        for j, group in enumerate(groups):
            ax = axes[i][j]
            x = _maxima(numbers, model, group, "peak_total_nm")
            try:
                c = return_level_curve(x, periods, numbers["level"], 400, numbers["seed"])
            except TooFewMaxima:
                ax.text(0.5, 0.5, "too few rides", ha="center", transform=ax.transAxes)
                continue
            ax.fill_between(
                c["period"],
                c["low"] / KNM,
                c["high"] / KNM,
                color="C0",
                alpha=0.25,
                label=f"{numbers['level']:.0%} band",
            )
            ax.plot(c["period"], c["estimate"] / KNM, "C0", label="GEV")
            ax.plot(c["points_period"], c["points"] / KNM, "k.", ms=3, label="rides")
            ref = _group(numbers, model, group)["reference"]["total_nm"]
            if ref:
                ax.axhline(ref / KNM, color="C3", ls="--", lw=1, label="reference peak")
            ax.axvline(numbers["return_rides"], color="0.5", ls=":", lw=1)
            ax.set_xscale("log")
            ax.set_title(f"{model}, {group if group == 'all' else group + ' km/h'}", fontsize=9)
            ax.set_xlabel("return period [rides]", fontsize=8)
            ax.set_ylabel("total |M_t| [kNm]", fontsize=8)
            ax.tick_params(labelsize=7)
            if i == 0 and j == 0:
                ax.legend(fontsize=6, loc="upper left")
    fig.suptitle("Return level of the ride maximum of the total axle torque", fontsize=10)
    fig.tight_layout()
    return _png(fig)


def fig_histograms(numbers: dict) -> str:
    import matplotlib.pyplot as plt
    from scipy import stats

    models, groups = list(numbers["models"]), _groups(numbers)
    fig, axes = plt.subplots(
        len(models), len(groups), figsize=(3.1 * len(groups), 2.7 * len(models)), squeeze=False
    )
    for i, model in enumerate(models):
        for j, group in enumerate(groups):
            ax = axes[i][j]
            x = _maxima(numbers, model, group, "peak_total_nm") / KNM
            fit = _group(numbers, model, group)["total"]
            if len(x) == 0:
                continue
            ax.hist(
                x,
                bins=min(20, max(5, len(x) // 4)),
                density=True,
                color="0.75",
                edgecolor="0.4",
                label="rides",
            )
            if "gev" in fit:
                grid = np.linspace(x.min() * 0.9, x.max() * 1.1, 200)
                g = fit["gev"]
                ax.plot(
                    grid,
                    stats.genextreme.pdf(
                        grid,
                        -g["xi"]["estimate"],
                        g["mu"]["estimate"] / KNM,
                        g["sigma"]["estimate"] / KNM,
                    ),
                    "C0",
                    label="GEV",
                )
                gu = fit["gumbel"]
                ax.plot(
                    grid,
                    stats.gumbel_r.pdf(
                        grid, gu["mu"]["estimate"] / KNM, gu["sigma"]["estimate"] / KNM
                    ),
                    "C1--",
                    label="Gumbel",
                )
            ax.set_title(f"{model}, {group if group == 'all' else group + ' km/h'}", fontsize=9)
            ax.set_xlabel("ride maximum, total |M_t| [kNm]", fontsize=8)
            ax.set_ylabel("density [1/kNm]", fontsize=8)
            ax.tick_params(labelsize=7)
            if i == 0 and j == 0:
                ax.legend(fontsize=6)
    fig.suptitle("Ride maxima with the fitted densities", fontsize=10)
    fig.tight_layout()
    return _png(fig)


def fig_convergence(numbers: dict) -> str:
    import matplotlib.pyplot as plt

    groups = _groups(numbers)
    fig, axes = plt.subplots(1, len(groups), figsize=(3.1 * len(groups), 2.9), squeeze=False)
    for j, group in enumerate(groups):
        ax = axes[0][j]
        for c, model in enumerate(numbers["models"]):
            conv = _group(numbers, model, group)["total"].get("convergence") or []
            if not conv:
                continue
            n = np.array([r["n"] for r in conv])
            est = np.array([r["gev"]["estimate"] for r in conv]) / KNM
            lo = np.array([r["gev"]["low"] for r in conv]) / KNM
            hi = np.array([r["gev"]["high"] for r in conv]) / KNM
            big = np.array([r["largest"] for r in conv]) / KNM
            ax.errorbar(
                n * (1 + 0.04 * c),
                est,
                yerr=[est - lo, hi - est],
                fmt="o-",
                color=f"C{c}",
                ms=3,
                capsize=2,
                label=f"{model}: GEV level",
            )
            ax.plot(n, big, "x:", color=f"C{c}", ms=4, label=f"{model}: largest so far")
        ax.set_xscale("log")
        ax.minorticks_off()
        sizes = sorted(
            {
                r["n"]
                for m in numbers["models"]
                for r in _group(numbers, m, group)["total"].get("convergence") or []
            }
        )
        if sizes:
            ax.set_xticks(sizes, [str(n) for n in sizes])
        ax.set_title(group if group == "all" else f"{group} km/h", fontsize=9)
        ax.set_xlabel("rides used, N [-]", fontsize=8)
        ax.set_ylabel(f"{numbers['return_rides']:g}-ride level [kNm]", fontsize=8)
        ax.tick_params(labelsize=7)
        if j == 0 and ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6)
        elif not sizes:
            ax.text(0.5, 0.5, "fewer than 20 rides", ha="center", transform=ax.transAxes)
    fig.suptitle("Convergence of the return level with the number of rides", fontsize=10)
    fig.tight_layout()
    return _png(fig)


def fig_strength(numbers: dict) -> str | None:
    import matplotlib.pyplot as plt

    ver = {m: d["verification"] for m, d in numbers["models"].items() if d["verification"]}
    if not ver:
        return None
    from torsim.config.strength import STRESS_UNITS

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.4))
    sections = ("wheel_seat", "body")
    width = 0.8 / len(ver)
    for c, (model, v) in enumerate(ver.items()):
        rows = [v["sections"][sec]["torques"] for sec in sections]
        b = np.array([t["return_level"]["equivalent_pa"] for t in rows]) / MPA
        lo = np.array([t["return_level_low"]["equivalent_pa"] for t in rows]) / MPA
        hi = np.array([t["return_level_high"]["equivalent_pa"] for t in rows]) / MPA
        x = np.arange(len(sections)) + c * width
        ax1.bar(x, b, width, yerr=[b - lo, hi - b], capsize=3, color=f"C{c}", label=model)
        ax1.plot(
            x,
            [t["largest_simulated"]["equivalent_pa"] / MPA for t in rows],
            "x",
            color="k",
            ms=7,
            label="at the largest simulated" if c == 0 else None,
        )
    for j, sec in enumerate(sections):
        lim = next(iter(ver.values()))["sections"][sec]["limit"]
        if lim and lim["unit"] != "-":
            ax1.hlines(
                lim["value"] * STRESS_UNITS[lim["unit"]] / MPA,
                j - width / 2 - 0.05,
                j + 0.8 - width / 2 + 0.05,
                color="k",
                ls="--",
                lw=1,
                label="permissible σ" if j == 0 else None,
            )
    labels = ["wheel seat", "axle body"]
    ax1.set_xticks(np.arange(len(labels)) + 0.4 - width / 2, labels, fontsize=8)
    ax1.set_ylabel("equivalent stress σ (EN 13103) [MPa]", fontsize=8)
    ax1.set_title("Axle σ at the return level (bars: its interval)", fontsize=9)
    has_limit = any(v["sections"][s]["limit"] for v in ver.values() for s in ("wheel_seat", "body"))
    if not has_limit:
        ax1.text(
            0.02,
            0.92,
            "no permissible stress given",
            transform=ax1.transAxes,
            fontsize=8,
            color="C3",
        )
    ax1.legend(fontsize=7)
    for c, (model, v) in enumerate(ver.items()):
        s = v["press_fit"]["torques"]
        est = s["return_level"]["slip_safety"]
        ax2.errorbar(
            [c],
            [est],
            yerr=[
                [est - s["return_level_high"]["slip_safety"]],
                [s["return_level_low"]["slip_safety"] - est],
            ],
            fmt="o",
            color=f"C{c}",
            capsize=4,
            label=f"{model}: at the return level",
        )
        ax2.plot(
            [c],
            [s["largest_simulated"]["slip_safety"]],
            "x",
            color=f"C{c}",
            ms=8,
            label=f"{model}: at the largest simulated",
        )
    ax2.axhline(1.0, color="C3", lw=1, label="slip (S = 1)")
    req = next(iter(ver.values()))["press_fit"]["required_safety"]
    if req:
        ax2.axhline(req["value"], color="k", ls="--", lw=1, label="required")
    else:
        ax2.text(
            0.02, 0.92, "no required safety given", transform=ax2.transAxes, fontsize=8, color="C3"
        )
    top = max(
        1.1,
        *(
            v["press_fit"]["torques"]["return_level_low"]["slip_safety"] * 1.05
            for v in ver.values()
        ),
    )
    ax2.set_ylim(0, top)
    ax2.set_xticks(range(len(ver)), list(ver), fontsize=8)
    ax2.set_xlim(-0.6, len(ver) - 0.4)
    ax2.set_ylabel("press-fit slip safety S = M_hold / M_t [-]", fontsize=8)
    ax2.set_title("Wheel press fit", fontsize=9)
    ax2.legend(fontsize=6, loc="lower right")
    fig.tight_layout()
    return _png(fig)


CSS = """
body{font-family:system-ui,sans-serif;margin:24px;max-width:1280px;color:#222}
h1{font-size:22px}h2{font-size:17px;border-bottom:1px solid #ccc;margin-top:28px}
table{border-collapse:collapse;margin:8px 0;font-size:13px}
td,th{border:1px solid #bbb;padding:3px 7px;text-align:right}
th{background:#eee}td:first-child,th:first-child{text-align:left}
img{max-width:100%;border:1px solid #ddd;margin:6px 0}
.note{font-size:13px;color:#444;max-width:1000px}.warn{color:#a40}
.fail{color:#fff;background:#b00;padding:0 4px}.pass{color:#060}
.verdict{font-size:15px;border-left:5px solid #888;padding:4px 10px;background:#fafafa}
code{background:#f4f4f4;padding:0 3px}
"""


def render(numbers: dict) -> str:
    """The whole report as one HTML string."""
    prog = numbers["programme"]
    e = html.escape
    rr = numbers["return_rides"]
    lvl = f"{numbers['level']:.0%}"
    parts = [
        f"<h1>Maximum torsional load of the axle — programme <code>{e(prog['name'])}</code></h1>",
        '<p class="note">'
        f"vehicle <b>{e(numbers['vehicle'])}</b>, {numbers['rides_requested']} rides per "
        f"contact model, seed <b>{numbers['seed']}</b>, return period <b>{rr:g} rides</b>, "
        f"{lvl} parametric-bootstrap intervals ({numbers['bootstrap']} refits), torsim "
        f"<b>{e(str(numbers['torsim_version']))}</b>. <b>Total</b> torque: the largest |M_t| of "
        "the axle in a ride (static level included — what axle and press fit carry). "
        "<b>Dynamic</b>: the largest swing, |M_t|max of an event window minus |M_t| before "
        "that adhesion change; Vogel's law predicts a swing and stands beside the dynamic "
        "values only.</p>",
    ]
    # summary
    rows = []
    for model, data in numbers["models"].items():
        for group, g in data["groups"].items():
            t, d = g["total"], g["dynamic"]
            rl = t.get("gev", {}).get("return_level")
            drl = d.get("gev", {}).get("return_level")
            rows.append(
                [
                    e(model),
                    e(group if group == "all" else f"{group} km/h"),
                    str(g["rides"]),
                    _level_cell(rl, t.get("largest"))
                    + "".join(
                        f"<br><span class='warn'>⚠ {html.escape(f)}</span>"
                        for f in g.get("flags", {}).get("total", [])
                    ),
                    _k(t.get("gumbel", {}).get("return_level", {}).get("estimate")),
                    _k(t.get("largest")),
                    _k(g["reference"]["total_nm"]),
                    _interval_cell(drl)
                    + "".join(
                        f"<br><span class='warn'>⚠ {html.escape(f)}</span>"
                        for f in g.get("flags", {}).get("dynamic", [])
                    ),
                    _k(d.get("largest")),
                    _k(g["reference"]["dynamic_nm"]),
                    _k(g["largest_vogel_nm"]),
                ]
            )
    ref = e(prog.get("reference") or "none")
    parts += [
        "<h2>1. Predicted maximum per speed level and contact model</h2>",
        _table(
            [
                "contact model",
                "speed level",
                "rides",
                f"total: GEV {rr:g}-ride level [kNm]",
                "Gumbel [kNm]",
                "largest simulated [kNm]",
                f"{ref} peak [kNm]",
                f"dynamic: GEV {rr:g}-ride level [kNm]",
                "largest swing [kNm]",
                f"{ref} swing [kNm]",
                "largest Vogel [kNm]",
            ],
            rows,
        ),
        '<p class="note"><b>Return period.</b> The N-ride return level z_N is the level one '
        "ride at that speed level exceeds with probability 1/N: F(z_N) = 1 − 1/N, z_N = μ − "
        "(σ/ξ)(1 − (−ln(1 − 1/N))<sup>−ξ</sup>) (Coles 2001, eq. 3.4), with the GEV fitted to "
        f"the ride maxima of that level; {rr:g} rides are {rr:g} rides at one speed level of "
        'the programme ("all": programme rides with its mix of levels). <b>Interval.</b> The '
        "smallest holding both the parametric-bootstrap interval of the PWM fit and the "
        "profile-likelihood interval of the maximum-likelihood fit; its coverage, measured "
        "over n = 20 … 150 rides and ξ = −0.3 … 0.2 (benchmarks/coverage.py), "
        + _coverage_note()
        + " ⚠ marks a level an assessor must not take at face value: below the largest ride "
        "or the reference peak, a bounded tail, a fit at the shape's clip, no upper end.</p>",
        f'<p class="note">Brackets: the {lvl} interval. <span class="warn">Below the largest '
        "ride</span>: the fitted GEV's upper bound (ξ &lt; 0) lies below a simulated ride — "
        "the fit does not describe that tail; take the largest simulated value as the lower "
        'bound of the maximum there. "all": every speed level pooled — a '
        "mixture of levels, which a single GEV need not fit (see the Anderson–Darling p-value "
        "below). The reference is the deterministic campaign run under the same contact model; "
        "its peak is the largest |M_t| of the whole ride, as for the programme's rides (the "
        "largest within the event windows, ≤ 1 s after each change, can be lower: a swing "
        "that keeps growing on a long wet section peaks later). The dynamic swing is "
        "measured within the event windows.</p>",
    ]
    parts.append(_models_side_by_side(numbers))
    parts += [
        f'<img alt="return levels" src="{fig_return_levels(numbers)}">',
        f'<img alt="histograms" src="{fig_histograms(numbers)}">',
        f'<img alt="convergence" src="{fig_convergence(numbers)}">',
    ]
    # fit details
    rows = []
    for model, data in numbers["models"].items():
        for group, g in data["groups"].items():
            for q in ("total", "dynamic"):
                f = g[q]
                if "gev" not in f:
                    rows.append([e(model), e(group), q, e(f.get("error", "")), *[""] * 7])
                    continue
                gv, gu = f["gev"], f["gumbel"]
                xi = gv["xi"]
                rows.append(
                    [
                        e(model),
                        e(group),
                        q,
                        f"{xi['estimate']:.3f} [{xi['low']:.3f}, {xi['high']:.3f}]",
                        _k(gv["mu"]["estimate"]),
                        _k(gv["sigma"]["estimate"]),
                        _p(gv["ad_p_value"]),
                        _f(gv["pp_correlation"], "{:.4f}"),
                        _f(gv["mle"].get("xi"), "{:.3f}"),
                        _k(gv["mle"].get("return_level")),
                        _p(gu["ad_p_value"]),
                    ]
                )
    parts += [
        "<h2>2. The fits and their check</h2>",
        _table(
            [
                "model",
                "level",
                "quantity",
                "GEV ξ [interval]",
                "μ [kNm]",
                "σ [kNm]",
                "GEV A² p",
                "GEV PP r",
                "MLE ξ",
                "MLE level [kNm]",
                "Gumbel A² p",
            ],
            rows,
        ),
        '<p class="note">Estimator: probability-weighted moments (Hosking, Wallis and Wood '
        "1985), also inside the bootstrap; the maximum-likelihood fit (scipy) beside it as a "
        "check. Goodness of fit: Anderson–Darling A² with its parametric-bootstrap p-value "
        "(each bootstrap sample against its own refit, so the estimated parameters are "
        "accounted for); <span class='warn'>rejected</span>: p &lt; 0.05, the ride maxima are "
        "no single GEV — typically two regimes mixed, rides whose wheelset swings up and rides "
        "where it does not (a cluster near the static torque in the histograms), so the "
        "extrapolated level is less certain than its interval says. PP r: correlation of the "
        "probability plot. ξ &lt; 0: a bounded upper "
        "tail (the adhesion caps the torque); with few rides ξ is poorly determined — the "
        "Gumbel level (ξ = 0) beside it shows how much rests on it.</p>",
    ]
    parts.append(_measured_section(numbers))
    parts.append(_rainflow_section(numbers))
    parts.append(_strength_section(numbers))
    parts.append(_inputs_section(numbers))
    return (
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>torsim max-torque "
        f"{e(prog['name'])}</title><style>{CSS}</style></head><body>"
        + "".join(parts)
        + "</body></html>"
    )


def _coverage_note() -> str:
    """What the coverage study found for the reported interval (extremes.COVERAGE)."""
    from torsim.studies.extremes import COVERAGE

    if not COVERAGE:
        return "was not measured."
    low = [f"n = {n}, ξ = {xi:+.1f}: {c:.3f}" for n, xi, c in COVERAGE if c < 0.85]
    worst = min(c for _, _, c in COVERAGE)
    if not low:
        return f"is ≥ 0.85 in every cell (nominal 0.90; lowest {worst:.3f})."
    return (
        "is ≥ 0.85 except in the cells <span class='warn'>"
        + html.escape("; ".join(low))
        + "</span>: there the interval is narrower than it says."
    )


def _models_side_by_side(numbers: dict) -> str:
    """The predicted total maximum per speed level under each contact model, side by side."""
    models = list(numbers["models"])
    if len(models) < 2:
        return ""
    rr = numbers["return_rides"]
    rows = []
    for group in _groups(numbers):
        cells = [html.escape(group if group == "all" else f"{group} km/h")]
        for m in models:
            g = _group(numbers, m, group)
            rl = g["total"].get("gev", {}).get("return_level")
            cells.append(_interval_cell(rl))
            cells.append(_k(g["total"].get("largest")))
        rows.append(cells)
    header = ["speed level"]
    for m in models:
        header += [f"{m}: {rr:g}-ride level [kNm]", f"{m}: largest [kNm]"]
    return (
        "<h3>The contact model as an axis: the models side by side</h3>"
        + _table(header, rows)
        + "<p class='note'>Same rides, same draws. The first maximum after a change agrees "
        "between the models; the swing-up that sets the maxima depends on the contact's "
        "dynamics: the relaxation's one lag (σ/V against the 50 Hz mode) damps it at low "
        "speed, the transient patch has no lag on the falling branch and swings up as the "
        "steady law — docs/max_torque.md.</p>"
    )


def _measured_section(numbers: dict) -> str:
    rows = []
    for r in numbers.get("measured") or []:
        for model, m in r["models"].items():
            rows.append(
                [
                    str(r["run_id"]),
                    f"{r['speed_kmh']:.1f}",
                    f"{r['level_kmh']:g}",
                    _k(r["peak_total_nm"]),
                    html.escape(model),
                    _f(m["non_exceedance"], "{:.3f}"),
                    _f(m["return_period_rides"], "{:.3g}"),
                ]
            )
    if not rows:
        return ""
    return (
        "<h2>Measured rides against the prediction</h2>"
        + _table(
            [
                "run",
                "speed [km/h]",
                "level [km/h]",
                "largest |M_t| [kNm]",
                "model",
                "F (programme ride below it)",
                "return period [rides]",
            ],
            rows,
        )
        + "<p class='note'>Each imported ride's largest total |M_t| under the fitted GEV of its "
        "speed level: F near 0.5 is a typical ride of the programme; F near 1 a ride the "
        "model rarely reaches (or one the model under-predicts).</p>"
    )


def _rainflow_section(numbers: dict) -> str:
    models = {
        m: d["rainflow"]
        for m, d in numbers["models"].items()
        if d.get("rainflow") and d["rainflow"]["rides"]
    }
    if not models:
        return ""
    from torsim.model.loadspectrum import bin_names

    bins = bin_names()
    rows = [[html.escape(b), *(_f(models[m]["counts"][b], "{:.1f}") for m in models)] for b in bins]
    rides = ", ".join(f"{m}: {v['rides']}" for m, v in models.items())
    return (
        "<h2>Load spectrum of the axle torque (rainflow)</h2>"
        + _table(["cycle range ΔM_t", *(f"{m}: cycles" for m in models)], rows)
        + "<p class='note'>Rainflow counts (ASTM E1049, package rainflow) of the axle torque of "
        f"every ride, summed over the rides that carry them ({rides} rides; a ride stored "
        "before the metric existed has none); half cycles count 0.5; ranges below 0.5 kNm "
        "(integration and controller ripple) left out. Per ride: the run metric "
        "<code>axle_torque_rainflow.&lt;bin&gt;</code> and the JSON's rides.</p>"
    )


def _verdict(v: dict) -> str:
    """The verdict line of one model's verification: passes or fails (with every failing
    row's reason), and beside it which inputs are typical/uncertain [U] values."""
    e = html.escape
    if v["passes"]:
        text = "<b class='pass'>PASSES</b>: every row's utilisation ≤ 1 and slip safety met"
    else:
        reasons = "".join(f"<li>{e(r)}</li>" for r in v["failures"])
        text = f"<b class='fail'>FAILS</b> ({len(v['failures'])} row(s)):<ul>{reasons}</ul>"
    if v["uncertain_inputs"]:
        text += (
            " <span class='warn'>— this verdict rests on typical/uncertain [U] inputs ("
            + e(", ".join(v["uncertain_inputs"]))
            + "): replace them by the drawing's before signing it.</span>"
        )
    return text


def _utilisation_cell(row: dict) -> str:
    """A section row's σ/σ_perm, marked where it fails; "no limit" where none is given."""
    text = "no limit" if row["utilisation"] is None else _f(row["utilisation"], "{:.2f}")
    return f"<b class='fail'>{text}</b>" if row["passes"] is False else text


def _strength_section(numbers: dict) -> str:
    e = html.escape
    inputs = numbers["strength_inputs"]
    if not inputs:
        return (
            "<h2>3. Axle and press fit</h2><p class='warn'>The vehicle has no [strength] "
            "table: no verification.</p>"
        )
    rows, verdicts = [], []
    for model, data in numbers["models"].items():
        v = data["verification"]
        if not v:
            continue
        verdicts.append(f"<p class='verdict'>{e(model)}: {_verdict(v)}</p>")
        for label in ("return_level_low", "return_level", "return_level_high", "largest_simulated"):
            ws, bd = (
                v["sections"]["wheel_seat"]["torques"][label],
                v["sections"]["body"]["torques"][label],
            )
            pf = v["press_fit"]["torques"][label]
            checks = [c for c in (ws, bd, pf) if c["passes"] is not None]
            fails = [c["reason"] for c in checks if not c["passes"]]
            row_verdict = (
                "<b class='fail'>FAILS</b>: " + e("; ".join(fails))
                if fails
                else ("passes" if checks else "not checked")
            )

            safety = _f(pf["slip_safety"], "{:.2f}")
            rows.append(
                [
                    e(model),
                    f"{v['level_kmh']} km/h",
                    label.replace("_", " "),
                    _k(ws["torque_nm"]),
                    _f(ws["shear_pa"] / MPA, "{:.1f}"),
                    _f(bd["shear_pa"] / MPA, "{:.1f}"),
                    f"{_f(ws['equivalent_pa'] / MPA, '{:.1f}')} ({e(ws['governing'])})",
                    f"{_f(bd['equivalent_pa'] / MPA, '{:.1f}')} ({e(bd['governing'])})",
                    _utilisation_cell(ws),
                    _utilisation_cell(bd),
                    f"<b class='fail'>{safety}</b>" if not pf["passes"] else safety,
                    row_verdict,
                ]
            )
    pf_any = next(
        (d["verification"] for d in numbers["models"].values() if d["verification"]), None
    )
    if pf_any is None:
        return (
            "<h2>3. Axle and press fit</h2><p class='warn'>Not verified: no speed level has a "
            "return level (each needs ≥ 10 rides with some spread; see section 1).</p>"
        )
    p = pf_any["press_fit"]
    req = p["required_safety"]
    head = (
        f"<p class='note'>Press fit: Lamé pressure p = "
        f"{p['pressure_pa'] / MPA:.1f} MPa, holding torque M_hold = "
        f"{p['holding_torque_nm'] / KNM:.1f} kNm; required slip safety: "
        + (
            f"{req['value']:g} ({e(req['source'])})"
            if req
            else "<span class='warn'>none given — checked against 1 (the wheel slips)</span>"
        )
        + ".</p>"
    )
    lim = []
    for sec in ("wheel_seat", "body"):
        li = inputs[sec].get("permissible_stress")
        lim.append(
            f"{sec}: "
            + (
                f"{li['value']:g} {e(li['unit'])} ({e(li['source'])})"
                if li
                else "<span class='warn'>no permissible stress given</span>"
            )
        )
    fig = fig_strength(numbers)
    return (
        "<h2>3. Axle and press fit at the predicted maximum</h2>"
        + "".join(verdicts)
        + head
        + f"<p class='note'>Limits — {'; '.join(lim)}. torsim invents no limit.</p>"
        + _table(
            [
                "model",
                "worst level",
                "torque",
                "M_t [kNm]",
                "shear τ, wheel seat [MPa]",
                "shear τ, body [MPa]",
                "σ wheel seat [MPa]",
                "σ body [MPa]",
                "utilisation seat σ/σ_perm",
                "utilisation body σ/σ_perm",
                "slip safety [-]",
                "check",
            ],
            rows,
        )
        + "<p class='note'>σ is EN 13103-1's equivalent stress, the one compared with the "
        "permissible stress: σ = K·32 M_R d/(π(d⁴ − d_i⁴)), M_R = √(M_x² + M_y² + M_z²) with "
        "the torsion M_y = M_t and the bending moments of each load case given for the "
        "section, the largest of them and of torsion alone (M_R = M_t, σ = 2τ) — in brackets "
        "which governs (EN 13103-1/13104 as quoted in the literature — check against the "
        "standard). The shear stress τ = K·16 M_t d/(π(d⁴ − d_i⁴)) is given beside, for "
        "reference only: it is not compared with a limit. p after Lamé, M_hold = (π/2) μ p "
        "d² L, S = M_hold/M_t, checked against the required value (1 where none is given). "
        "Rows: the worst speed level's return level (its interval's ends and estimate) and the "
        "largest simulated ride. Both wheels' press fits carry the axle torque in this "
        "quarter model.</p>" + (f'<img alt="strength" src="{fig}">' if fig else "")
    )


def _inputs_section(numbers: dict) -> str:
    e = html.escape
    prog = numbers["programme"]
    rows = []
    for key, d in prog["draws"].items():
        params = {k: v for k, v in d.items() if v not in (None, 0.0, 1.0, 6) or k == "low"}
        params.pop("dist", None)
        rows.append(
            [
                f"<code>{e(key)}</code>",
                e(d["dist"]),
                e(", ".join(f"{k} = {v}" for k, v in d.items() if k != "dist" and v is not None)),
            ]
        )
    sets = [[f"<code>{e(k)}</code>", e(str(v))] for k, v in prog["set"].items()]
    cms = [[e(m), e(str(o))] for m, o in prog["contact_models"].items()]
    out = [
        "<h2>4. Inputs</h2>",
        f"<p class='note'>Programme file: <code>{e(numbers['programme_source'])}</code> "
        f"(its comments say why each distribution was chosen); base scenario "
        f"<code>{e(prog['scenario'])}</code>, vehicle <code>{e(prog['vehicle'])}</code>, "
        f"seed {prog['seed']}; ride i draws from numpy default_rng([seed, i]).</p>",
        "<h3>Distributions drawn per ride</h3>",
        _table(["parameter", "distribution", "its parameters"], rows),
        "<h3>Held for every ride</h3>",
        _table(["parameter", "value"], sets),
        "<h3>Contact models (every ride under each)</h3>",
        _table(["model", "overrides"], cms),
    ]
    inputs = numbers["strength_inputs"]
    if inputs:
        srows = []
        for part in ("wheel_seat", "body", "press_fit"):
            for k, v in inputs[part].items():
                if k == "source":
                    continue
                srows.append([e(part), e(k), e(str(v)), e(inputs[part]["source"])])
        for lc in inputs.get("load_cases", []):
            srows.append(
                [
                    e("load case"),
                    e(lc["name"]),
                    e(
                        f"M_x = {lc['bending_x']:g} Nm, M_z = {lc['bending_z']:g} Nm at "
                        f"{lc['section']}"
                    ),
                    e(lc["source"]),
                ]
            )
        out += [
            "<h3>Axle and press-fit inputs (vehicle [strength])</h3>",
            _table(["part", "key", "value (SI)", "source"], srows),
        ]
    return "".join(out)
