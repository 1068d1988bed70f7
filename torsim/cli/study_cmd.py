"""``torsim study working-point|protection``: the article's open questions (Section 5).

Each command runs its campaign where cases are missing (resumable, like ``torsim campaign
run``; ``--no-run`` only reads the database), then prints the answer as a table (or ``--json``)
and draws its figure into ``--out``. docs/open_questions.md explains the numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import typer

from torsim.cli import maxtorque_cmd
from torsim.cli.common import (
    DB_OPTION,
    WORKERS_OPTION,
    Answer,
    check_workers,
    clean_errors,
    flag,
)
from torsim.cli.progress import console, run_with_progress

app = typer.Typer(no_args_is_help=True)
RUN_OPTION = typer.Option(True, "--run/--no-run", help="run missing cases first")
app.command("max-torque")(maxtorque_cmd.max_torque)  # torsim/cli/maxtorque_cmd.py
# the protection table: its columns (of protection_table, scaled for display) and their labels
PROTECTION_COLUMNS = {
    "speed_kmh": "V [km/h]",
    "setting": "setting",
    "rides": "rides",
    "events": "events",
    "peak_knm": "peak |M_t| [kNm]",
    "reduction_pct": "reduction [%]",
    "traction_kn": "traction [kN]",
    "lost_pct": "lost [%]",
    "trips": "trips",
    "delay_ms": "delay [ms]",
}


def _run(name: str, db: str | None, workers: int | None, run: bool):
    from torsim.db.store import Store

    check_workers(workers)
    store = Store(db, create=run)
    if run:
        from torsim.campaigns.spec import load_campaign

        # progress on stderr: a bar, or lines when piped
        report = run_with_progress(load_campaign(name), store, workers=workers)
        if report.failed:
            console(stderr=True).print(
                f"{name}: {report.failed} case(s) failed (see torsim campaign status)", markup=False
            )
    return store


def _table(title: str, frame, columns: dict[str, str]) -> None:
    # Readable at 80 columns (piped: at its natural width, cli/progress.py): headers break at spaces
    # (labels carry their unit on a line of their own), no value is cut — a long word or
    # number folds onto the next line instead of ending in "…".
    from rich import box
    from rich.markup import escape
    from rich.table import Table

    table = Table(  # one space between columns (the box's), none at the edges
        title=title, box=box.SIMPLE_HEAD, padding=(0, 0), pad_edge=False, show_edge=False
    )
    rows = [[_fmt(row[c]) for c in columns] for _, row in frame.iterrows()]
    for k, label in enumerate(columns.values()):
        words = [w for text in (label, *(r[k] for r in rows)) for w in text.split()]
        table.add_column(
            escape(label).replace(" \\[", "\n\\["),  # the unit on a line of its own
            justify="right",
            overflow="fold",
            min_width=max(map(len, words), default=1),  # break at spaces, not inside a word
        )
    for r in rows:
        table.add_row(*r)
    console().print(table)


def _fmt(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "—" if value != value else f"{value:.3g}"
    return str(value)


def _study(campaign: str, figure: str) -> Callable[[Callable[..., Answer]], Callable]:
    """Register ``torsim study <campaign>`` (dashes for underscores): its campaign run where
    cases are missing (``--no-run``: only read), then the decorated function's answer of the
    store — its figure ``figure`` into ``--out``, the JSON or the table. The function's
    docstring is the command's help."""

    def register(answer: Callable[..., Answer]) -> Callable:
        def command(
            db: str = DB_OPTION,
            workers: int = WORKERS_OPTION,
            run: bool = RUN_OPTION,
            json_out: bool = flag("--json", "print JSON"),
            out: Path = typer.Option(None, "--out", help=f"folder for the figure {figure}"),
        ) -> None:
            found = answer(_run(campaign, db, workers, run))
            found.give(json_out, None if out is None else Path(out) / figure)

        command.__name__, command.__doc__ = answer.__name__, answer.__doc__
        return app.command(campaign.replace("_", "-"))(clean_errors(command))

    return register


@_study("working_point", "working_point.png")
def working_point(store) -> Answer:
    """Does the working point decide the swing-up? Growth rate and peak torque against the
    stability map, per speed (campaign working_point)."""
    from torsim.studies.article import working_point_table

    table, curves, per_speed = working_point_table(store)
    checks = []
    for kmh, g in table.groupby("speed_kmh"):
        checks.append(
            {
                "speed_kmh": float(kmh),
                **per_speed[float(kmh)],
                "sides_agree": bool((g["swings_up"] == g["right_of_critical"]).all()),
                "largest_relative_difference": float(g["relative_difference"].abs().max()),
            }
        )

    def draw(path: Path) -> None:
        from torsim.analysis.plots import plot_working_point

        plot_working_point(table, curves, per_speed, path)

    def show() -> None:
        _table(
            "working point: the wheelset mode after a 0.1 % adhesion drop",
            table.assign(peak_knm=table["peak_torque_nm"] / 1e3, dt_max_ms=table["dt_max_s"] * 1e3),
            {
                "speed_kmh": "V [km/h]",
                "working_point": "w/w(μmax) [-]",
                "growth_rate": "σ sim [1/s]",
                "growth_rate_map": "σ map [1/s]",
                "relative_difference": "Δσ/σ [-]",
                "right_of_critical": "right of critical",
                "swings_up": "swings up",
                "dt_max_ms": "dt_max [ms]",
                "peak_knm": "peak |M_t| [kNm]",
            },
        )
        for c in checks:
            typer.echo(
                f"{c['speed_kmh']:g} km/h: adhesion maximum at {c['adhesion_max_slip_ms']:.3f} "
                f"m/s, critical slip {c['critical_slip_ms']:.3f} m/s; sides agree: "
                f"{'yes' if c['sides_agree'] else 'NO'}; largest |Δσ/σ| "
                f"{c['largest_relative_difference']:.3f}"
            )

    return Answer(lambda: {"runs": table.to_dict(orient="records"), "speeds": checks}, draw, show)


@_study("protection", "protection.png")
def protection(store) -> Answer:
    """Can the drive control prevent the swing-up? Peak total axle torque, its reduction and the
    traction lost per speed and protection setting (campaign protection)."""
    from torsim.studies.article import protection_table

    table = protection_table(store)

    def draw(path: Path) -> None:
        from torsim.analysis.plots import plot_protection

        plot_protection(table, path)

    def show() -> None:
        shown = table.assign(
            peak_knm=table["peak_torque_nm"] / 1e3,
            reduction_pct=100 * table["peak_reduction"],
            traction_kn=table["traction_n"] / 1e3,
            lost_pct=100 * table["traction_lost"],
            delay_ms=1e3 * table["trip_delay_median_s"],
        )
        _table(
            "protection: wet_intervals rides without and with the vibration protection",
            shown,
            PROTECTION_COLUMNS,
        )
        typer.echo(
            "traction [kN]: mean tangential force of the axle over the event windows; trips: "
            "events followed by a trip (with the protection off: by a detection); delay [ms]: "
            "median time change → trip; lost [%]: traction lost; peak |M_t| [kNm]: largest "
            "dynamic axle torque"
        )

    return Answer(lambda: {"rows": table.to_dict(orient="records")}, draw, show)
