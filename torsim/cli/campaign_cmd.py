"""``torsim campaign run|list|status|plot|report`` and ``torsim db query|upgrade``."""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import typer

from torsim.campaigns import check_worker_options
from torsim.cli.common import (
    DB_OPTION,
    SCHEDULER_OPTION,
    WORKERS_OPTION,
    check_workers,
    clean_errors,
    collected_after_startup,
    flag,
    interrupted_code,
    output_dir,
    parse_sets,
    parse_size,
    print_json,
    print_notes,
    terminated_as_interrupt,
)
from torsim.cli.progress import Progress, console, run_with_progress
from torsim.errors import TorsimInputError

app = typer.Typer(no_args_is_help=True)
db_app = typer.Typer(no_args_is_help=True)


RUN_SET_HELP = (
    "override a parameter of every case, validated like simulate --set: vehicle.KEY=VALUE or "
    "KEY=VALUE (the vehicle), scenario.KEY=VALUE; e.g. vehicle.contact.transient=true. Part of "
    "each case's hash: the campaign's runs with other overrides (or none) stay, a run again with "
    "the same ones resumes; campaign report shows each set of overrides apart"
)


@dataclass(frozen=True)
class _RunRequest:
    """What ``campaign run`` was asked for, as given on the command line."""

    campaign: str
    db: str | None
    sets: list[str] | None
    workers: int | None
    scheduler: str | None
    fresh: bool
    worker_memory: str | None
    retry_failed: bool
    retry_for: float  # [s]


@app.command("run")
@clean_errors
def run(
    campaign: str = typer.Argument(..., help="built-in campaign name or a campaign TOML file"),
    db: str = DB_OPTION,
    sets: list[str] = typer.Option(None, "--set", metavar="KEY=VALUE", help=RUN_SET_HELP),
    workers: int = WORKERS_OPTION,
    scheduler: str = SCHEDULER_OPTION,
    fresh: bool = flag(
        "--fresh",
        "delete this campaign's runs first (those with any --set too) and store its new definition",
    ),
    worker_memory: str = typer.Option(
        None,
        "--worker-memory",
        help="cap each worker process's memory (address space), e.g. 1GiB: a case needing more "
        "is stored as failed with a MemoryError (README 'Database')",
    ),
    retry_failed: bool = flag(
        "--retry-failed",
        "run again the cases stored as failed by their own physics (diverged, ran away); "
        "those failed for an outside reason (a dead worker, the memory cap) run again anyway",
    ),
    retry_for: float = typer.Option(
        60.0,
        "--retry-for",
        help="how long to wait for a lost database server [s] (a restart, a failover) before "
        "the campaign stops; the cases stored stay",
    ),
) -> None:
    """Run every case of a campaign that is not stored yet; store peak torques and events.

    Progress goes to stderr: a bar on a terminal, otherwise (a pipe, a log file) a plain line
    at the start, at every 5 % of the cases or 8 s, and at the end."""
    request = _RunRequest(
        campaign, db, sets, workers, scheduler, fresh, worker_memory, retry_failed, retry_for
    )
    with collected_after_startup() as startup_done, contextlib.ExitStack() as stack:
        stack.enter_context(terminated_as_interrupt())  # SIGTERM: say what is stored
        _run(request, startup_done, stack)


def _run(
    request: _RunRequest, startup_done: Callable[[], None], stack: contextlib.ExitStack
) -> None:
    from torsim.campaigns.spec import load_campaign, overrides_text, with_run_overrides

    workers, scheduler, sets = request.workers, request.scheduler, request.sets
    check_workers(workers)
    memory = parse_size(request.worker_memory, "--worker-memory")
    check_worker_options(workers, memory, scheduler, shown=request.worker_memory or "")
    spec = load_campaign(request.campaign)
    if sets:
        spec = with_run_overrides(spec, parse_sets(sets))
    # pandas, Exudyn and SciPy once the definition is known to be good; the workers (forked)
    # find them imported
    from torsim.campaigns.runner import local_workers
    from torsim.campaigns.spec import expand_cases

    cases = expand_cases(spec)  # every case checked before the database is opened or created
    # the workers start now and import the rest of what a case needs while this process
    # imports SQLAlchemy and opens the database; ended at the stack's exit if left unused
    pool = stack.enter_context(local_workers(workers, memory, len(cases), scheduler))
    from torsim.db.store import Store

    store = Store(request.db, retry_for=request.retry_for)
    label = " ".join([spec.name, *(["--set", overrides_text(spec.overrides)] if sets else [])])
    # started once the campaign is checked (definition, scheduler), so a refusal is one line
    progress = stack.enter_context(Progress(label))
    store.on_wait = progress.say  # a lost server: the waiting, line by line
    if store.upgraded_from is not None:
        progress.say(f"database upgraded in place: schema {store.upgraded_from} -> {store.version}")

    startup_done()  # the start is done: what it built is frozen, shared with the forked workers
    try:
        report = run_with_progress(
            spec,
            store,
            progress,
            workers=workers,
            scheduler=scheduler,
            fresh=request.fresh,
            retry_failed=request.retry_failed,
            cases=cases,
            worker_memory=memory,
            pool=pool,
        )
    except KeyboardInterrupt as exc:
        progress.stop()
        how = "terminated (SIGTERM)" if interrupted_code(exc) != 130 else "interrupted"
        progress.say(f"{how}: {progress.stored_text(len(cases))}")
        raise typer.Exit(interrupted_code(exc)) from None
    progress.stop()
    if report.stored_elsewhere:
        progress.say(
            f"{report.stored_elsewhere} case(s) were stored meanwhile by another run of "
            f"{report.name}: kept once"
        )
    console().print(
        f"campaign {label}: {report.total} cases, {report.skipped} already stored, "
        f"{report.done} done, {report.failed} failed in {report.wall_time_s:.1f} s "
        f"-> {store.url}",
        markup=False,
    )


@app.command("list")
def list_campaigns() -> None:
    """The built-in campaigns, one line each."""
    from torsim.campaigns.spec import builtin_campaigns, load_campaign

    for name in builtin_campaigns():
        spec = load_campaign(name)
        typer.echo(f"{name:16s} {spec.description}")


def _open(db: str | None, name: str):
    from torsim.db.store import Store

    store = Store(db, readonly=True)  # status, report, plot: never write to the database
    print_notes(store)
    if not store.has_campaign(name):
        raise TorsimInputError(
            f"no campaign '{name}' in {store.url}; run it first", source="campaign"
        )
    return store


@app.command("status")
@clean_errors
def status(
    name: str = typer.Argument(...),
    db: str = DB_OPTION,
    sets: list[str] = typer.Option(
        None,
        "--set",
        metavar="KEY=VALUE",
        help="the runs made with these campaign run --set overrides (default: none)",
    ),
    as_json: bool = flag("--json"),
) -> None:
    """Runs stored for a campaign, by status, against the campaign's number of cases; those
    made with other --set overrides are counted apart."""
    from collections import Counter

    from torsim.campaigns.spec import (
        CampaignSpec,
        expand_cases,
        override_finder,
        overrides_text,
        with_run_overrides,
    )
    from torsim.config.parameters import validate

    store = _open(db, name)
    definition = store.campaign_spec(name)
    runs = store.runs(name)
    found = override_finder(definition)
    texts = [overrides_text(found(_params(p))) for p in runs["params"]]
    if (definition or {}).get("origin") == "measured":  # imported rides: no cases to run
        wanted, total = "", len(runs)
    else:
        spec = validate(CampaignSpec, definition, f"campaign '{name}' in {store.url}")
        spec = with_run_overrides(spec, parse_sets(sets))
        wanted, total = (
            overrides_text(spec.overrides),
            len(expand_cases(spec, check_runnable=False)),
        )
    mine = [t == wanted for t in texts]
    counts = dict(Counter(runs["status"][mine]))
    data = {"campaign": name, "cases": total, **counts, "missing": max(total - sum(mine), 0)}
    if wanted:
        data["set"] = wanted
    others = Counter(t for t, m in zip(texts, mine, strict=True) if not m)
    if others:  # runs of the same campaign with other overrides (or none)
        data["other_overrides"] = {t or "none": n for t, n in sorted(others.items())}
    if counts.get("failed"):  # outside: a plain rerun runs them again; own: --retry-failed
        kinds = store.failure_kinds(name)
        data.update(failed_outside=kinds["outside"], failed_own=kinds["own"])
    if as_json:
        print_json(data)
        return
    for key, value in data.items():
        if key != "other_overrides":
            typer.echo(f"{key:14s} {value}{_STATUS_NOTES.get(key, '')}")
    for text, n in data.get("other_overrides", {}).items():
        typer.echo(
            f"also stored: {n} run(s) with --set {text}"
            if text != "none"
            else f"also stored: {n} run(s) without --set"
        )


def _params(stored) -> dict:
    """A run's varied values as stored (``runs.params``: JSON text, or a dict)."""
    import json

    return json.loads(stored) if isinstance(stored, str) else stored or {}


_STATUS_NOTES = {
    "failed_outside": "  (a dead worker, the memory cap: a plain rerun runs them again)",
    "failed_own": "  (their own physics or input: run again with --retry-failed)",
}


MU_HELP = (
    "dμ of the fits: available (the rail's μ, article Fig. 14), transmitted (μ = F/Q, what a "
    "measured ride has), or auto (available unless a measured ride is among the campaigns)"
)


def _mu_column(events, mu: str) -> str:
    from torsim.analysis.events import mu_column

    try:
        return mu_column(events, mu)
    except ValueError as exc:
        raise TorsimInputError(str(exc), source="--mu") from None


def _events(db: str | None, names: list[str]):
    """The stored events of one or more campaigns, with a ``campaign`` column and an
    ``overrides`` one: the ``--set`` overrides of the event's run as typed ("" for none)."""

    import pandas as pd

    from torsim.campaigns.spec import override_finder, overrides_text

    frames = []
    for name in dict.fromkeys(names):
        store = _open(db, name)
        events = store.events(name)
        found = override_finder(store.campaign_spec(name))
        texts = [overrides_text(found(_params(p))) for p in events["params"]]
        frames.append(events.assign(campaign=name, overrides=texts))
    return pd.concat(frames, ignore_index=True)


@app.command("report")
@clean_errors
def report(
    names: list[str] = typer.Argument(..., help="one campaign, or several to compare"),
    db: str = DB_OPTION,
    mu: str = typer.Option("auto", "--mu", help=MU_HELP),
    as_json: bool = flag("--json"),
) -> None:
    """Per speed level, kind of change, rails and wheel (and campaign, where several are
    given): the fits of |dμ| over dv_s and M_t over dt_max (events at the adhesion limit on a
    resting axle), dt_max, mode and peak torque."""
    import pandas as pd
    from rich.markup import escape
    from rich.table import Table

    from torsim.analysis.events import GROUP_KEYS, EventSelection, drop_summary, group_report
    from torsim.analysis.wheelset_report import arrival_delays, has_wheelsets, peak_by_speed

    events = _events(db, names)
    column = _mu_column(events, mu)
    name = " + ".join(dict.fromkeys(names))
    several = events["campaign"].nunique() > 1
    overridden = bool(events["overrides"].any())  # runs with --set: their groups apart
    by_wheelset = has_wheelsets(events)  # a whole vehicle: every group per wheelset too
    front = ("campaign",) * several + ("overrides",) * overridden + ("wheelset",) * by_wheelset
    keys = front + GROUP_KEYS
    selection = EventSelection()
    groups = group_report(events, selection, keys, column)
    data = {
        "campaign": name,
        "selection": selection.to_dict(),
        "mu": column,
        "groups": groups,
        **drop_summary(events, column),  # every drop in one fit, whatever its group
    }
    if by_wheelset:
        data["peak_by_speed"] = peak_by_speed(events, selection)
        layouts = pd.concat([_open(db, n).wheelsets(n) for n in dict.fromkeys(names)])
        data["arrival_delays"] = arrival_delays(events, layouts)
    if as_json:
        print_json(data)
        return
    table = Table(
        title=f"campaign {name}: {len(events)} events; fits over events at ≥ "
        f"{selection.utilisation_min:.0%} of the adhesion maximum on a resting axle"
        + ("; dμ of the transmitted μ = F/Q" if column == "d_mu_transmitted" else "")
    )
    columns = ("campaign",) * several + ("--set",) * overridden + ("wheelset",) * by_wheelset
    columns += ("V [km/h]", "change", "rails", "wheel", "events fit/all")
    columns += ("|dμ|/|dv_s| [s/m]", "R² [-]")
    columns += ("dt_max [ms]", "f [Hz]", "mode", "peak |M_t| [kNm]", "superposed [events]")
    for col in columns:
        table.add_column(escape(col), justify="right")
    for g in groups:
        fit = g["d_mu_over_d_vs"]
        dt = _number(None if g["dt_max_mean_s"] is None else g["dt_max_mean_s"] * 1e3, ".1f")
        if g["dt_max_std_s"] is not None:  # a spread needs two events
            dt += f" ± {g['dt_max_std_s'] * 1e3:.1f}"
        table.add_row(
            *((g["campaign"],) if several else ()),
            *((g["overrides"] or "none",) if overridden else ()),
            *((g["wheelset"],) if by_wheelset else ()),
            f"{g['speed_kmh']:g}",
            g["change"],
            g["rails"],
            g["wheel"],
            f"{g['n_fit']}/{g['n_events']}",
            _law(fit),
            _number(fit["r2"], ".3f") if fit["n"] > 2 else MISSING,  # 2 points: R² = 1 always
            dt,
            _number(g["frequency_hz_median"], ".1f"),
            str(g["mode"] or MISSING),
            _number(g["peak_torque_nm"] / 1e3, ".1f"),
            str(g["superposed"]),
        )
    out = console(min_width=160)
    out.print(table)
    delays = data.get("arrival_delays", {})
    if delays.get("max_deviation_s") is not None:
        out.print(
            f"water arrival: {len(delays['rows'])} delays of a wheelset's first event after "
            "wheelset 1's against distance / speed, largest deviation "
            f"{delays['max_deviation_s'] * 1e3:.2f} ms"
        )
    for p in data.get("peak_by_speed", []):
        why = [f"wheel load {p['load_ratio']:.0%} of the mean"] if p["load_ratio"] else []
        why += ["its first contact with water"] * p["first_water"]
        why += ["on a swinging axle (superposed)"] * p["superposed"]
        out.print(
            f"{p['speed_kmh']:g} km/h: highest axle torque |M_t| {p['peak_torque_nm'] / 1e3:.1f} "
            f"kNm on {p['wheelset']} ({p['wheel']} wheel, {p['change']} at {p['time_s']:.2f} s"
            f"{'; ' + ', '.join(why) if why else ''}); per wheelset "
            + ", ".join(f"{k} {v / 1e3:.1f}" for k, v in p["peak_by_wheelset_nm"].items())
        )
        if (q := p.get("selected")) is not None:  # among the events the laws are about
            out.print(
                f"  at the limit, at rest: {q['peak_torque_nm'] / 1e3:.1f} kNm on {q['wheelset']}"
                f" ({q['change']}, wheel load {q['load_ratio'] or float('nan'):.0%} of the mean);"
                " per wheelset "
                + ", ".join(f"{k} {v / 1e3:.1f}" for k, v in q["peak_by_wheelset_nm"].items())
            )
    if mu == "auto" and column == "d_mu_transmitted":
        typer.echo(
            "dμ: the transmitted μ = F/Q for every group — --mu auto switched to it because a "
            "measured ride is among the campaigns (--mu available: the rail's μ of simulations)"
        )
    typer.echo(
        f"no law (n, R²): fewer than {LAW_MIN_EVENTS} events or R² below {LAW_MIN_R2} — the "
        "fit is no linear law of |dμ| over dv_s; superposed: events on a still swinging axle"
    )
    if overridden:
        typer.echo("--set: the overrides the group's runs were made with (campaign run --set)")
    typer.echo(f"{MISSING}: no value (a fit needs 2 events with different dv_s; R² 3 or more)")


MISSING = "—"  # the one mark of a missing value in the tables
# a fit of |dμ| over dv_s that is a law: over this many events at least, with this R² at least
LAW_MIN_EVENTS = 4
LAW_MIN_R2 = 0.9


def _law(fit: dict) -> str:
    """The slope |dμ|/|dv_s| [s/m] of a group's fit, or "no law (n, R²)" where the fit is
    none: fewer than ``LAW_MIN_EVENTS`` events or R² below ``LAW_MIN_R2``. |dμ| is fitted
    over the signed dv_s, and a group is one kind of change (dry->wet: dv_s > 0, wet->dry:
    dv_s < 0), so the magnitude is the slope over |dv_s|."""
    slope, r2, n = fit["slope"], fit["r2"], fit["n"]
    if slope != slope:  # no fit at all (fewer than 2 distinct dv_s)
        return MISSING
    if n < LAW_MIN_EVENTS or not r2 >= LAW_MIN_R2:
        return f"no law ({n}, {_number(r2, '.2f') if n > 2 else MISSING})"
    return f"{abs(slope):.3f}"


def _number(value: float | None, spec: str) -> str:
    """``value`` formatted, or the missing mark for None and NaN."""
    if value is None or value != value:
        return MISSING
    return format(value, spec)


@app.command("plot")
@clean_errors
def plot(
    names: list[str] = typer.Argument(..., help="one campaign, or several to overlay"),
    db: str = DB_OPTION,
    out: Path = typer.Option(Path("figures"), "--out", help="directory for the PNGs"),
    mu: str = typer.Option("auto", "--mu", help=MU_HELP),
) -> None:
    """Figures 14 and 15 by group (and peak torque over speed) from the database alone;
    several campaigns are overlaid in one figure each."""
    from torsim.analysis import plots
    from torsim.analysis.events import GROUP_KEYS, EventSelection, group_report
    from torsim.analysis.wheelset_report import has_wheelsets, wheelset_names
    from torsim.files import DiskFull

    out = output_dir(out, "--out")  # before any figure is drawn
    events = _events(db, names)
    if events["overrides"].any():  # runs with --set overrides: a series of their own each
        marks = (" --set " + events["overrides"]).where(events["overrides"] != "", "")
        events = events.assign(campaign=events["campaign"] + marks)
    name = "_vs_".join(dict.fromkeys(names))
    if events.empty:
        raise TorsimInputError(f"campaign '{name}' has no stored events to plot", source="campaign")
    out = Path(out)
    column = _mu_column(events, mu)
    steps: list[Callable[[], Path]] = []
    parts = [(name, events)]
    if has_wheelsets(events):  # a whole vehicle: Figs. 14/15 per wheelset, peaks of all
        parts = [
            (f"{name}_{ws}", events[events["wheelset"] == ws]) for ws in wheelset_names(events)
        ]
        steps.append(
            lambda: plots.plot_peak_torque_by_wheelset(
                events, out / f"{name}_peak_torque_by_wheelset.png"
            )
        )
    for label, frame in parts:
        # the fits of both figures, once, as `campaign report` computes them
        groups = group_report(frame, EventSelection(), ("campaign", *GROUP_KEYS), column)
        title = f"{label}: " if len(parts) > 1 else ""
        steps += [
            # partial binds this part's values (the steps run after the loop)
            partial(
                plots.plot_dmu_over_dvs,
                frame,
                out / f"{label}_fig14_dmu_over_dvs.png",
                mu=column,
                groups=groups,
                title=title and f"{title}|dμ| over dv_s of the adhesion drops",
            ),
            partial(
                plots.plot_mt_over_dtmax,
                frame,
                out / f"{label}_fig15_mt_over_dtmax.png",
                groups=groups,
                title=title and f"{title}M_t over dt_max of the adhesion drops",
            ),
        ]
    if events["speed_kmh"].nunique() > 1:
        steps.append(
            lambda: plots.plot_peak_torque_over_speed(
                events, out / f"{name}_peak_torque_over_speed.png", title=name
            )
        )
    written = []
    for step in steps:
        try:
            written.append(step())
        except DiskFull as exc:  # each figure whole or not at all (torsim.files)
            before = ", ".join(p.name for p in written) or "nothing"
            raise exc.stating(f"written before it: {before}") from None
    for path in written:
        typer.echo(str(path))


@db_app.command("query")
@clean_errors
def query(
    sql: str = typer.Argument(..., help="SQL (read-only)"),
    db: str = DB_OPTION,
    fmt: str = typer.Option("table", "--format", help="table | csv | json"),
    timeout: float = typer.Option(30.0, "--timeout", help="time limit of the query [s]"),
) -> None:
    """Run one read-only SQL statement (SELECT, WITH, VALUES, EXPLAIN) on the database."""
    from rich.table import Table

    from torsim.db.store import Store

    if fmt not in ("table", "csv", "json"):
        raise TorsimInputError(
            f"unknown format '{fmt}'; expected table, csv or json", source="--format"
        )
    store = Store(db, readonly=True, empty_ok=True)  # an empty file: SQL answers on it
    print_notes(store)
    frame = store.query(sql, timeout=timeout)
    if fmt == "csv":
        typer.echo(frame.to_csv(index=False), nl=False)
    elif fmt == "json":
        typer.echo(frame.to_json(orient="records"))
    else:
        table = Table()
        for col in frame.columns:
            table.add_column(str(col))
        for row in frame.itertuples(index=False):
            table.add_row(*[f"{v:.6g}" if isinstance(v, float) else str(v) for v in row])
        console(min_width=200).print(table)


@db_app.command("upgrade")
@clean_errors
def upgrade(db: str = DB_OPTION) -> None:
    """Upgrade the database's schema to this torsim's, in place, in one transaction.

    Nothing stored is changed; writing commands (campaign run, ride import) do the same when
    they open an older database. A database newer than this torsim is refused.
    """
    from torsim.db.store import Store

    store = Store(db, create=False)
    if store.upgraded_from is None:
        typer.echo(f"{store.url}: schema {store.version}, nothing to upgrade")
    else:
        typer.echo(f"{store.url}: upgraded from schema {store.upgraded_from} to {store.version}")
