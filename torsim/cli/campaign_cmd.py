"""``torsim campaign run|list|status|plot|report`` and ``torsim db query|upgrade``."""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from functools import partial
from pathlib import Path

import typer

from torsim.campaigns import check_worker_options
from torsim.cli.common import (
    DB_HELP,
    clean_errors,
    collected_after_startup,
    output_dir,
    parse_size,
    print_json,
)
from torsim.errors import TorsimInputError

app = typer.Typer(no_args_is_help=True)
db_app = typer.Typer(no_args_is_help=True)


@app.command("run")
@clean_errors
def run(
    campaign: str = typer.Argument(..., help="built-in campaign name or a campaign TOML file"),
    db: str = typer.Option(None, "--db", help=DB_HELP),
    workers: int = typer.Option(None, "--workers", help="local worker processes (default: cores)"),
    scheduler: str = typer.Option(None, "--scheduler", help="Dask scheduler address"),
    fresh: bool = typer.Option(
        False, "--fresh", help="delete this campaign's runs first and store its new definition"
    ),
    worker_memory: str = typer.Option(
        None,
        "--worker-memory",
        help="cap each worker process's memory (address space), e.g. 1GiB: a case needing more "
        "is stored as failed with a MemoryError (README 'Database')",
    ),
) -> None:
    """Run every case of a campaign that is not stored yet; store peak torques and events."""
    with collected_after_startup() as startup_done, contextlib.ExitStack() as stack:
        _run(campaign, db, workers, scheduler, fresh, worker_memory, startup_done, stack)


def _run(
    campaign: str,
    db: str | None,
    workers: int | None,
    scheduler: str | None,
    fresh: bool,
    worker_memory: str | None,
    startup_done: Callable[[], None],
    stack: contextlib.ExitStack,
) -> None:
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    from torsim.campaigns.spec import load_campaign

    if workers is not None and workers < 1:
        raise TorsimInputError(f"must be at least 1, got {workers}", source="--workers")
    memory = parse_size(worker_memory, "--worker-memory")
    check_worker_options(workers, memory, scheduler, shown=worker_memory or "")
    spec = load_campaign(campaign)
    # pandas, Exudyn and SciPy once the definition is known to be good; the workers (forked)
    # find them imported
    from torsim.campaigns.runner import local_workers, run_campaign
    from torsim.campaigns.spec import expand_cases

    cases = expand_cases(spec)  # every case checked before the database is opened or created
    # the workers start now and import the rest of what a case needs while this process
    # imports SQLAlchemy and opens the database; ended at the stack's exit if left unused
    pool = stack.enter_context(local_workers(workers, memory, len(cases), scheduler))
    from torsim.db.store import Store

    store = Store(db)
    console = Console(stderr=True)
    if store.upgraded_from is not None:
        console.print(
            f"database upgraded in place: schema {store.upgraded_from} -> {store.version}"
        )
    state = {"failed": 0, "bar": False}
    # no auto-refresh thread: worker processes are forked while the bar is shown. The bar
    # starts once the campaign is checked (definition, scheduler), so a refusal is one line.
    bar = Progress(
        TextColumn(f"[bold]{spec.name}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("failed: {task.fields[failed]}"),
        TimeRemainingColumn(),
        console=console,
        auto_refresh=False,
    )
    task = bar.add_task(spec.name, total=None, failed=0)

    def started(todo: int, skipped: int) -> None:
        bar.start()
        state["bar"] = True
        bar.update(task, total=todo)
        bar.refresh()
        if skipped:
            console.print(f"{skipped} case(s) already stored: skipped")

    def stop_bar() -> None:  # a bar never started would print an empty line
        if state["bar"]:
            bar.stop()
            state["bar"] = False

    def finished(result: dict) -> None:
        if result["status"] != "done":
            state["failed"] += 1
            console.print(  # one line, however long: not wrapped at the terminal's width
                f"case {result['case_index']} failed: {result.get('error', '').splitlines()[0]}",
                soft_wrap=True,
            )
        bar.update(task, advance=1, failed=state["failed"])
        bar.refresh()

    startup_done()  # the start is done: what it built is frozen, shared with the forked workers
    try:
        report = run_campaign(
            spec,
            store,
            workers=workers,
            scheduler=scheduler,
            fresh=fresh,
            on_start=started,
            on_result=finished,
            cases=cases,
            worker_memory=memory,
            pool=pool,
        )
    except KeyboardInterrupt:
        stop_bar()
        console.print("interrupted: finished cases are stored; run again to resume")
        raise typer.Exit(130) from None
    finally:
        stop_bar()
    if report.stored_elsewhere:
        console.print(
            f"{report.stored_elsewhere} case(s) were stored meanwhile by another run of "
            f"{report.name}: kept once"
        )
    Console().print(
        f"campaign {report.name}: {report.total} cases, {report.skipped} already stored, "
        f"{report.done} done, {report.failed} failed in {report.wall_time_s:.1f} s "
        f"-> {store.url}"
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
    if not store.has_campaign(name):
        raise TorsimInputError(
            f"no campaign '{name}' in {store.url}; run it first", source="campaign"
        )
    return store


@app.command("status")
@clean_errors
def status(
    name: str = typer.Argument(...),
    db: str = typer.Option(None, "--db", help=DB_HELP),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Runs stored for a campaign, by status, against the campaign's number of cases."""
    from torsim.campaigns.spec import CampaignSpec, expand_cases
    from torsim.config.parameters import validate

    store = _open(db, name)
    counts = store.status(name)
    stored = sum(counts.values())
    spec = store.campaign_spec(name)
    if (spec or {}).get("origin") == "measured":  # imported rides: no cases to run
        total = stored
    else:
        source = f"campaign '{name}' in {store.url}"
        spec = validate(CampaignSpec, spec, source)
        total = len(expand_cases(spec, check_runnable=False))
    data = {"campaign": name, "cases": total, **counts, "missing": max(total - stored, 0)}
    if as_json:
        print_json(data)
        return
    for key, value in data.items():
        typer.echo(f"{key:10s} {value}")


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
    """The stored events of one or more campaigns, with a ``campaign`` column."""
    import pandas as pd

    frames = []
    for name in dict.fromkeys(names):
        events = _open(db, name).events(name)
        frames.append(events.assign(campaign=name))
    return pd.concat(frames, ignore_index=True)


@app.command("report")
@clean_errors
def report(
    names: list[str] = typer.Argument(..., help="one campaign, or several to compare"),
    db: str = typer.Option(None, "--db", help=DB_HELP),
    mu: str = typer.Option("auto", "--mu", help=MU_HELP),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Per speed level, kind of change, rails and wheel (and campaign, where several are
    given): the fits of |dμ| over dv_s and M_t over dt_max (events at the adhesion limit on a
    resting axle), dt_max, mode and peak torque."""
    import pandas as pd
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from torsim.analysis.events import GROUP_KEYS, EventSelection, drop_summary, group_report
    from torsim.analysis.wheelset_report import arrival_delays, has_wheelsets, peak_by_speed

    events = _events(db, names)
    column = _mu_column(events, mu)
    name = " + ".join(dict.fromkeys(names))
    several = events["campaign"].nunique() > 1
    by_wheelset = has_wheelsets(events)  # a whole vehicle: every group per wheelset too
    keys = ("campaign",) * several + ("wheelset",) * by_wheelset + GROUP_KEYS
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
    columns = ("campaign",) * several + ("wheelset",) * by_wheelset
    columns += ("V [km/h]", "change", "rails", "wheel", "fit/all")
    columns += ("|dμ|/|dv_s| [s/m]", "R²")
    columns += ("dt_max [ms]", "f [Hz]", "mode", "peak |M_t| [kNm]", "superposed")
    for col in columns:
        table.add_column(escape(col), justify="right")
    for g in groups:
        fit = g["d_mu_over_d_vs"]
        dt = _number(None if g["dt_max_mean_s"] is None else g["dt_max_mean_s"] * 1e3, ".1f")
        if g["dt_max_std_s"] is not None:  # a spread needs two events
            dt += f" ± {g['dt_max_std_s'] * 1e3:.1f}"
        table.add_row(
            *((g["campaign"],) if several else ()),
            *((g["wheelset"],) if by_wheelset else ()),
            f"{g['speed_kmh']:g}",
            g["change"],
            g["rails"],
            g["wheel"],
            f"{g['n_fit']}/{g['n_events']}",
            # |dμ| is fitted over the signed dv_s, and a group is one kind of change (dry->wet:
            # dv_s > 0, wet->dry: dv_s < 0), so the magnitude is the slope over |dv_s|
            _number(abs(fit["slope"]), ".3f"),
            _number(fit["r2"], ".3f") if fit["n"] > 2 else MISSING,  # 2 points: R² = 1 always
            dt,
            _number(g["frequency_hz_median"], ".1f"),
            str(g["mode"] or MISSING),
            _number(g["peak_torque_nm"] / 1e3, ".1f"),
            str(g["superposed"]),
        )
    console = Console(width=160)
    console.print(table)
    delays = data.get("arrival_delays", {})
    if delays.get("max_deviation_s") is not None:
        console.print(
            f"water arrival: {len(delays['rows'])} delays of a wheelset's first event after "
            "wheelset 1's against distance / speed, largest deviation "
            f"{delays['max_deviation_s'] * 1e3:.2f} ms"
        )
    for p in data.get("peak_by_speed", []):
        why = [f"wheel load {p['load_ratio']:.0%} of the mean"] if p["load_ratio"] else []
        why += ["its first contact with water"] * p["first_water"]
        why += ["on a swinging axle (superposed)"] * p["superposed"]
        console.print(
            f"{p['speed_kmh']:g} km/h: highest axle torque |M_t| {p['peak_torque_nm'] / 1e3:.1f} "
            f"kNm on {p['wheelset']} ({p['wheel']} wheel, {p['change']} at {p['time_s']:.2f} s"
            f"{'; ' + ', '.join(why) if why else ''}); per wheelset "
            + ", ".join(f"{k} {v / 1e3:.1f}" for k, v in p["peak_by_wheelset_nm"].items())
        )
        if (q := p.get("selected")) is not None:  # among the events the laws are about
            console.print(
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
    typer.echo(f"{MISSING}: no value (a fit needs 2 events with different dv_s; R² 3 or more)")


MISSING = "—"  # the one mark of a missing value in the tables


def _number(value: float | None, spec: str) -> str:
    """``value`` formatted, or the missing mark for None and NaN."""
    if value is None or value != value:
        return MISSING
    return format(value, spec)


@app.command("plot")
@clean_errors
def plot(
    names: list[str] = typer.Argument(..., help="one campaign, or several to overlay"),
    db: str = typer.Option(None, "--db", help=DB_HELP),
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
    db: str = typer.Option(None, "--db", help=DB_HELP),
    fmt: str = typer.Option("table", "--format", help="table | csv | json"),
    timeout: float = typer.Option(30.0, "--timeout", help="time limit of the query [s]"),
) -> None:
    """Run one read-only SQL statement (SELECT, WITH, VALUES, EXPLAIN) on the database."""
    from rich.console import Console
    from rich.table import Table

    from torsim.db.store import Store

    if fmt not in ("table", "csv", "json"):
        raise TorsimInputError(
            f"unknown format '{fmt}'; expected table, csv or json", source="--format"
        )
    frame = Store(db, readonly=True).query(sql, timeout=timeout)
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
        Console(width=200).print(table)


@db_app.command("upgrade")
@clean_errors
def upgrade(db: str = typer.Option(None, "--db", help=DB_HELP)) -> None:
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
