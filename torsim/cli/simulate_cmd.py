"""``torsim simulate SCENARIO|FILE``: one run, its summary, time series and figures."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path

import typer

from torsim.cli.common import (
    JSON_OPTION,
    SET_HELP,
    VEHICLE_HELP,
    clean_errors,
    flag,
    one_line,
    output_dir,
    parse_sets,
    print_json,
)
from torsim.cli.progress import console


def split_sets(sets: list[str] | None):
    """``--set`` items → (vehicle overrides, scenario overrides without the prefix)."""
    pairs = parse_sets(sets)
    vehicle = [(k, v) for k, v in pairs if not k.startswith("scenario.")]
    scenario = [(k.removeprefix("scenario."), v) for k, v in pairs if k.startswith("scenario.")]
    return vehicle, scenario


def run_with_progress(sim, label: str, quiet: bool = False):
    """Run ``sim`` with a rich progress bar on stderr (simulated time)."""
    if quiet:
        return sim.run()
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    duration = sim.scenario.end_time
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.1f}/{task.total:.1f} s simulated"),
        TimeRemainingColumn(),
        console=console(stderr=True),
        transient=True,
    ) as bar:
        task = bar.add_task(label, total=duration)
        return sim.run(progress=lambda t: bar.update(task, completed=min(t, duration)))


@clean_errors
def simulate(
    scenario: str = typer.Argument(..., help="built-in scenario name or a scenario TOML file"),
    vehicle: str = typer.Option("br120", "--vehicle", metavar="NAME|FILE", help=VEHICLE_HELP),
    sets: list[str] = typer.Option(
        None, "--set", metavar="KEY=VALUE", help=SET_HELP + "; scenario.KEY=VALUE too"
    ),
    out: Path = typer.Option(None, "--out", help="directory for time series and figures"),
    csv: bool = flag("--csv", "also write the time series as CSV"),
    as_json: bool = JSON_OPTION,
) -> None:
    """Simulate one scenario in the time domain (drive train + contact + motor + control)."""
    from torsim.config.parameters import load_vehicle
    from torsim.config.scenario import load_scenario
    from torsim.errors import SimulationFailed

    out = output_dir(out, "--out")
    vehicle_sets, scenario_sets = split_sets(sets)
    veh = load_vehicle(vehicle, vehicle_sets)
    scen = load_scenario(scenario, scenario_sets)
    # Exudyn, SciPy and pandas once the input is known to be good: bad input is reported fast
    from torsim.analysis.events import torsional_events
    from torsim.run.simulation import Simulation

    sim = Simulation(veh, scen)
    try:
        result = run_with_progress(sim, f"simulate {scen.name}", quiet=as_json)
    except SimulationFailed as exc:
        typer.echo(f"torsim: simulation failed: {one_line(exc)}", err=True)
        raise typer.Exit(1) from None
    summary = result.summary()
    found = torsional_events(result)
    events = [e.to_dict() for e in found]
    summary["events"] = events
    if out is not None:
        write_outputs(result, out, csv, found)
        summary["out"] = str(out)
    if as_json:
        print_json(summary)
        return
    shown = console()
    for key, value in summary.items():
        if key not in ("events", "axle_torque_rainflow"):
            shown.print(f"{key:32s} {value}")
    for e in events:
        # total M_t at the first maximum beside the dynamic swing of the first half-period,
        # and Vogel's law beside the swing only: both are amplitudes (docs/analysis.md)
        shown.print(
            f"event {e['wheelset'] + ' ' if 'wheelset' in e else ''}{e['wheel']} wheel at "
            f"{e['time_s']:.3f} s: dμ = {e['d_mu']:.3f}, "
            f"dv_s = {e['d_vs']:.3f} m/s, dt_max = {e['dt_max'] * 1e3:.1f} ms, "
            f"total M_t at first max = {e['mt_first_max'] / 1e3:.1f} kNm, "
            f"dynamic swing = {e['mt_dynamic'] / 1e3:.1f} kNm (Vogel "
            f"{e['vogel_mt'] / 1e3:.1f} kNm, ratio {e['vogel_ratio']:.2f})"
        )


def write_outputs(result, out: Path, csv: bool = False, events=None) -> None:
    """Time series (Parquet, CSV on request) and the article's figures for this run;
    ``events``: its torsional events (``analysis.torsional_events``), found here if not given.

    Each file is written whole or not at all (:func:`torsim.files.atomic_path`); a full disk
    stops with :class:`~torsim.files.DiskFull` saying which files were written before."""
    from torsim.analysis import plots
    from torsim.analysis.events import torsional_events
    from torsim.files import DiskFull, atomic_path

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written: list[str] = []

    def saved(path: Path, write: Callable[[Path], object]) -> Path:
        with atomic_path(path) as tmp:
            write(tmp)
        return path

    data = result.data
    steps: list[Callable[[], Path]] = [partial(saved, out / "timeseries.parquet", data.to_parquet)]
    if csv:
        steps.append(partial(saved, out / "timeseries.csv", partial(data.to_csv, index=False)))
    changes = bool(result.scenario.all_steps() or result.scenario.all_sections())
    if changes and events is None:
        events = torsional_events(result)
    names = result.wheelset_names
    for j, name in enumerate(names):  # a vehicle of several: each wheelset's figures
        one, prefix = result.wheelset(j), f"{name}_" if len(names) > 1 else ""
        # partial binds this wheelset's values (the steps run after the loop)
        steps += [
            partial(plots.plot_speeds, one, out / f"{prefix}fig10_speeds.png"),
            partial(plots.plot_mu_over_slip, one, out / f"{prefix}fig11_mu_over_slip.png"),
            partial(plots.plot_forces, one, out / f"{prefix}fig12_forces.png"),
        ]
        if changes:
            own = [e for e in events if getattr(e, "wheelset", None) in (None, name)]
            steps.append(
                partial(
                    plots.plot_adhesion_step, one, own, out / f"{prefix}fig13_adhesion_step.png"
                )
            )
    for step in steps:
        try:
            written.append(step().name)
        except DiskFull as exc:
            before = f"written before it: {', '.join(written)}" if written else "nothing written"
            raise exc.stating(f"{before}; no incomplete file left") from None
