"""``torsim study max-torque``: the largest torsional moment of the axle over a test-ride
programme, its confidence, and what the axle and the press fit carry (docs/max_torque.md).

Runs the programme's missing rides under each contact model (resumable; local workers or a
Dask cluster) and its reference campaign, then prints the predicted maxima (or ``--json``) and
writes ``max_torque.html`` (self-contained) and ``max_torque.json`` into ``--out``.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

import typer

from torsim.cli.common import DB_HELP, clean_errors, output_dir


@clean_errors
def max_torque(
    programme: str = typer.Option(
        "max_torque", "--programme", help="programme: a shipped name or a TOML file path"
    ),
    db: str = typer.Option(None, "--db", help=DB_HELP),
    rides: int = typer.Option(None, "--rides", help="rides per contact model (default: file's)"),
    seed: int = typer.Option(None, "--seed", help="seed of the draws (default: the file's)"),
    return_rides: float = typer.Option(
        1000.0, "--return-rides", help="return period of the predicted maximum [rides]"
    ),
    bootstrap: int = typer.Option(1000, "--bootstrap", help="bootstrap refits per interval"),
    measured: str = typer.Option(
        None, "--measured", help="campaign of imported rides to set against the prediction"
    ),
    workers: int = typer.Option(None, "--workers", help="local worker processes (default: cores)"),
    scheduler: str = typer.Option(None, "--scheduler", help="Dask scheduler address"),
    run: bool = typer.Option(True, "--run/--no-run", help="run missing rides first"),
    json_out: bool = typer.Option(False, "--json", help="print the numbers as JSON"),
    out: Path = typer.Option(None, "--out", help="folder for max_torque.html and .json"),
) -> None:
    """The maximum dynamic and total torsional load of the axle over a random test-ride
    programme: GEV/Gumbel return level with bootstrap interval per speed level and contact
    model, against the reference campaign, Vogel, and the axle's and press fit's capacity."""
    from torsim.errors import TorsimInputError
    from torsim.studies.programme import check_rides

    check_rides(rides)
    if seed is not None and seed < 0:
        raise TorsimInputError(f"must be ≥ 0, got {seed}", source="--seed")
    if not return_rides > 1:
        raise TorsimInputError(f"must exceed 1 ride, got {return_rides}", source="--return-rides")
    if not 50 <= bootstrap <= 100_000:
        raise TorsimInputError(f"must be within 50 … 100000, got {bootstrap}", source="--bootstrap")
    if workers is not None and workers < 1:
        raise TorsimInputError(f"must be at least 1, got {workers}", source="--workers")
    out = output_dir(out, "--out")

    from rich.console import Console

    from torsim.config.parameters import load_vehicle
    from torsim.db.store import Store
    from torsim.studies.maxtorque import reference_spec, study, to_json
    from torsim.studies.programme import load_programme, programme_blocks, with_seed

    prog = load_programme(programme)
    if seed is not None:
        prog = with_seed(prog, seed)
    vehicle = load_vehicle(prog.vehicle)  # its [strength] table: checked before anything runs
    console = Console(stderr=True)
    if run:
        from torsim.campaigns.runner import run_campaign
        from torsim.campaigns.spec import expand_cases

        blocks = programme_blocks(prog, rides)
        refs = [reference_spec(prog, m) for m in prog.contact_models] if prog.reference else []
        # every case checked before the store is opened: a bad draw stores nothing
        jobs = [(b.spec, expand_cases(b.spec)) for b in blocks] + [
            (r, expand_cases(r)) for r in refs
        ]
        store = Store(db, create=True)

        def say_start(name: str, todo: int, skipped: int) -> None:
            console.print(f"{name}: {todo} case(s) to run, {skipped} stored")

        for spec, cases in jobs:
            report = run_campaign(
                spec,
                store,
                workers=workers,
                scheduler=scheduler,
                cases=cases,
                on_start=partial(say_start, spec.name),
            )
            if report.failed:
                console.print(f"{spec.name}: {report.failed} case(s) failed")
    else:
        store = Store(db, create=False)
    numbers = study(prog, store, vehicle, rides, return_rides, 0.9, bootstrap, measured)
    text = to_json(numbers)
    if out is not None:
        from torsim.studies.report_html import render

        out.mkdir(exist_ok=True)
        (out / "max_torque.json").write_text(text, encoding="utf-8")
        (out / "max_torque.html").write_text(render(numbers), encoding="utf-8")
        console.print(f"wrote {out / 'max_torque.html'} and {out / 'max_torque.json'}")
    if json_out:
        typer.echo(text)
        return
    _print_summary(numbers)


def _print_summary(numbers: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    rr = numbers["return_rides"]
    table = Table(
        title=f"{numbers['programme']['name']}: largest axle torque, {rr:g}-ride "
        f"return level (90 % interval), seed {numbers['seed']}"
    )
    for label in [
        "model",
        "level",
        "rides",
        "total GEV [kNm]",
        "largest [kNm]",
        "reference [kNm]",
        "dynamic GEV [kNm]",
        "largest swing [kNm]",
        "Vogel max [kNm]",
        "slip safety [-]",
    ]:
        table.add_column(label, justify="right")

    def k(x):
        return "—" if x is None else f"{x / 1e3:.1f}"

    for model, data in numbers["models"].items():
        ver = data["verification"]
        for group, g in data["groups"].items():
            t, d = g["total"], g["dynamic"]
            rl, drl = t.get("gev", {}).get("return_level"), d.get("gev", {}).get("return_level")
            safety = "—"
            if ver and group == ver["level_kmh"]:
                s = ver["press_fit"]["torques"]
                safety = (
                    f"{s['return_level']['slip_safety']:.2f} "
                    f"[{s['return_level_high']['slip_safety']:.2f}, "
                    f"{s['return_level_low']['slip_safety']:.2f}]"
                )
            table.add_row(
                model,
                group,
                str(g["rides"]),
                f"{k(rl['estimate'])} [{k(rl['low'])}, {k(rl['high'])}]" if rl else "—",
                k(t.get("largest")),
                k(g["reference"]["total_nm"]),
                f"{k(drl['estimate'])} [{k(drl['low'])}, {k(drl['high'])}]" if drl else "—",
                k(d.get("largest")),
                k(g["largest_vogel_nm"]),
                safety,
            )
    Console(width=max(Console().width, 160)).print(table)
