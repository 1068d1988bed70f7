"""``torsim study max-torque``: the largest torsional moment of the axle over a test-ride
programme, its confidence, and what the axle and the press fit carry (docs/max_torque.md).

Runs the programme's missing rides under each contact model (resumable; local workers or a
Dask cluster) and its reference campaign, then prints the predicted maxima (or ``--json``) and
writes ``max_torque.html`` (self-contained) and ``max_torque.json`` into ``--out``.
"""

from __future__ import annotations

from pathlib import Path

import typer

from torsim.cli.common import (
    DB_OPTION,
    SCHEDULER_OPTION,
    WORKERS_OPTION,
    check_workers,
    clean_errors,
    flag,
    output_dir,
)
from torsim.cli.progress import console, run_with_progress


@clean_errors
def max_torque(
    programme: str = typer.Option(
        "max_torque", "--programme", help="programme: a shipped name or a TOML file path"
    ),
    db: str = DB_OPTION,
    rides: int = typer.Option(None, "--rides", help="rides per contact model (default: file's)"),
    seed: int = typer.Option(None, "--seed", help="seed of the draws (default: the file's)"),
    return_rides: float = typer.Option(
        1000.0, "--return-rides", help="return period of the predicted maximum [rides]"
    ),
    bootstrap: int = typer.Option(1000, "--bootstrap", help="bootstrap refits per interval"),
    measured: str = typer.Option(
        None, "--measured", help="campaign of imported rides to set against the prediction"
    ),
    workers: int = WORKERS_OPTION,
    scheduler: str = SCHEDULER_OPTION,
    run: bool = typer.Option(True, "--run/--no-run", help="run missing rides first"),
    json_out: bool = flag("--json", "print the numbers as JSON"),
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
    check_workers(workers)
    out = output_dir(out, "--out")

    from torsim.config.parameters import load_vehicle
    from torsim.db.store import Store
    from torsim.studies.maxtorque import reference_spec, study, to_json
    from torsim.studies.programme import (
        check_rides_fill,
        load_programme,
        programme_blocks,
        stored_names,
        with_seed,
    )

    prog = load_programme(programme)
    if seed is not None:
        prog = with_seed(prog, seed)
    check_rides_fill(prog, rides)  # every speed level gets its fit, or nothing runs
    vehicle = load_vehicle(prog.vehicle)  # its [strength] table: checked before anything runs
    err = console(stderr=True)
    if run:
        from torsim.campaigns.spec import expand_cases

        try:  # blocks already stored are reused, full or not
            names = stored_names(Store(db, create=False, readonly=True))
        except TorsimInputError:  # no database yet
            names = []
        blocks = programme_blocks(prog, rides, names)
        refs = [reference_spec(prog, m) for m in prog.contact_models] if prog.reference else []
        # every case checked before the store is opened: a bad draw stores nothing
        jobs = [(b.spec, expand_cases(b.spec)) for b in blocks] + [
            (r, expand_cases(r)) for r in refs
        ]
        store = Store(db, create=True)
        for spec, cases in jobs:  # progress on stderr: a bar, or lines when piped
            report = run_with_progress(
                spec, store, workers=workers, scheduler=scheduler, cases=cases
            )
            if report.failed:
                err.print(f"{spec.name}: {report.failed} case(s) failed", markup=False)
    else:
        store = Store(db, create=False)
    numbers = study(prog, store, vehicle, rides, return_rides, 0.9, bootstrap, measured)
    text = to_json(numbers)
    if out is not None:
        from torsim.studies.report_html import render

        out.mkdir(exist_ok=True)
        (out / "max_torque.json").write_text(text, encoding="utf-8")
        (out / "max_torque.html").write_text(render(numbers), encoding="utf-8")
        err.print(f"wrote {out / 'max_torque.html'} and {out / 'max_torque.json'}", markup=False)
    if json_out:
        typer.echo(text)
        return
    _print_summary(numbers)


def _print_summary(numbers: dict) -> None:
    from rich.markup import escape
    from rich.table import Table

    rr = numbers["return_rides"]
    table = Table(
        title=f"{numbers['programme']['name']}: largest axle torque, {rr:g}-ride "
        f"return level (90 % interval), seed {numbers['seed']}"
    )
    for label in [
        "model",
        "level [km/h]",
        "rides",
        "total GEV [kNm]",
        "largest [kNm]",
        "reference [kNm]",
        "dynamic GEV [kNm]",
        "largest swing [kNm]",
        "Vogel max [kNm]",
        "slip safety [-]",
    ]:
        table.add_column(escape(label), justify="right")  # "[kNm]" is no markup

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
                if not all(r["passes"] for r in s.values()):
                    safety += " FAILS"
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
    out = console(min_width=160)
    out.print(table)
    typer.echo(
        "[low, high]: the 90 % interval; —: no value (no GEV fit: too few rides; no reference "
        "run; slip safety: only at the level the press fit is verified at, with a [strength] "
        "table)"
    )
    for model, data in numbers["models"].items():
        for group, g in data["groups"].items():
            for q, found in g.get("flags", {}).items():
                for note in found:
                    out.print(f"⚠ {model}, {group}, {q}: {note}", highlight=False)
    for model, data in numbers["models"].items():
        if data["verification"]:
            out.print(_strength_table(model, data["verification"]))


def _strength_table(model: str, ver: dict):
    """Axle and press fit at the worst level's return level and the largest ride: shear τ
    beside, EN 13103's σ and its utilisation checked, slip safety checked; every failing row
    marked FAILS with its reason, the verdict (and its [U] inputs) in the caption."""
    from rich.table import Table

    verdict = "PASSES" if ver["passes"] else f"FAILS ({len(ver['failures'])} row(s))"
    if ver["uncertain_inputs"]:
        verdict += " — rests on typical/uncertain [U] inputs: " + ", ".join(ver["uncertain_inputs"])
    table = Table(
        title=f"{model}: axle and press fit at {ver['level_kmh']} km/h — {verdict}",
        caption="σ: EN 13103 equivalent stress (torsion with each load case's bending), "
        "checked against the permissible σ; τ: shear stress, for reference only",
    )
    for label in [
        "torque",
        "M_t [kNm]",
        "τ seat [MPa]",
        "τ body [MPa]",
        "σ seat [MPa]",
        "σ body [MPa]",
        "util. seat [-]",
        "util. body [-]",
        "slip safety [-]",
        "check",
    ]:
        table.add_column(label, justify="right", no_wrap=label != "check")
    sec, fit = ver["sections"], ver["press_fit"]["torques"]
    for label, pf in fit.items():
        ws, bd = sec["wheel_seat"]["torques"][label], sec["body"]["torques"][label]
        fails = [
            tag for tag, r in (("seat σ", ws), ("body σ", bd), ("slip", pf)) if r["passes"] is False
        ]
        table.add_row(
            label.replace("_", " "),
            f"{pf['torque_nm'] / 1e3:.1f}",
            f"{ws['shear_pa'] / 1e6:.1f}",
            f"{bd['shear_pa'] / 1e6:.1f}",
            f"{ws['equivalent_pa'] / 1e6:.1f}",
            f"{bd['equivalent_pa'] / 1e6:.1f}",
            "no limit" if ws["utilisation"] is None else f"{ws['utilisation']:.2f}",
            "no limit" if bd["utilisation"] is None else f"{bd['utilisation']:.2f}",
            f"{pf['slip_safety']:.2f}",
            f"FAILS ({', '.join(fails)})" if fails else "passes",
            style="bold red" if fails else None,
        )
    return table
