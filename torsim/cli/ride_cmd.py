"""``torsim ride import|fit-adhesion``: measured test rides into the campaign database."""

from __future__ import annotations

from pathlib import Path

import typer

from torsim.cli.common import DB_OPTION, JSON_OPTION, VEHICLE_HELP, clean_errors, print_json
from torsim.cli.progress import Progress, console
from torsim.errors import TorsimInputError

app = typer.Typer(no_args_is_help=True)
MAP_HELP = "channel map TOML: which channel is which quantity, units, scale (docs/rides.md)"


@app.command("import")
@clean_errors
def import_(
    files: list[Path] = typer.Argument(
        ..., help="ride files: ASAM MDF 4 (.mf4), CSV or Parquet; one run each"
    ),
    campaign: str = typer.Option(..., "--campaign", help="campaign the rides are stored in"),
    channels: Path = typer.Option(..., "--channels", help=MAP_HELP),
    vehicle: str = typer.Option("br120", "--vehicle", metavar="NAME|FILE", help=VEHICLE_HELP),
    db: str = DB_OPTION,
    as_json: bool = typer.Option(
        False, "--json", help='print one JSON object (several files: {"rides": [one each]})'
    ),
) -> None:
    """Import measured rides: their torsional events into the database (origin 'measured').

    The same event analysis as simulated runs; a file already stored is not stored again.
    Each file is stored as it is read, so the files before a bad one stay stored; progress
    on stderr when several are given."""
    from torsim.config.parameters import load_vehicle
    from torsim.rides.importer import import_ride

    veh = load_vehicle(vehicle)
    shown = console()
    rides = []
    with Progress(f"ride import {campaign}", unit="files", count_failed=False) as progress:
        if len(files) > 1:
            progress.start(len(files))
        for file in files:
            out = import_ride(file, channels, campaign, veh, db)
            rides.append(out)
            if not as_json:
                with progress.writing():  # between the progress lines, whole
                    _say_imported(shown, file, campaign, out)
            progress.advance()
    if as_json:
        print_json(rides[0] if len(rides) == 1 else {"rides": rides})


def _say_imported(shown, file: Path, campaign: str, out: dict) -> None:
    """The lines of one imported ride: its run and each event."""
    if not out["stored"]:
        shown.print(
            f"{file}: already stored as run {out['run_id']} of campaign '{out['campaign']}' "
            "(same file content): not stored again",
            markup=False,
        )
        return
    shown.print(
        f"{file}: run {out['run_id']} of campaign '{campaign}', {out['speed_kmh']:.1f} km/h, "
        f"peak axle torque {out['axle_torque_peak_nm'] / 1e3:.1f} kNm, "
        f"{len(out['events'])} event(s) found from the {out['criterion']} signal",
        markup=False,
    )
    for e in out["events"]:
        # a measurement has no available μ of the rail: its dμ is the transmitted one (F/Q)
        d_mu = (
            f"dμ transmitted = {e['d_mu_transmitted']:.3f}"
            if e["d_mu"] != e["d_mu"]
            else f"dμ = {e['d_mu']:.3f} (transmitted {e['d_mu_transmitted']:.3f})"
        )
        speed = e.get("speed_kmh_event")
        at = f" at {speed:.1f} km/h" if speed is not None and speed == speed else ""
        shown.print(
            f"  {e['wheel']:5s} wheel at {e['time_s']:.3f} s{at}: {d_mu}, "
            f"dv_s = {e['d_vs']:.3f} m/s, dt_max = {e['dt_max'] * 1e3:.1f} ms, "
            f"total M_t at first max = {e['mt_first_max'] / 1e3:.1f} kNm, "
            f"largest total |M_t| = {e['mt_abs_max'] / 1e3:.1f} kNm",
            markup=False,
        )


@app.command("fit-adhesion")
@clean_errors
def fit_adhesion(
    file: Path = typer.Argument(..., help="ride file with a slow slip sweep"),
    channels: Path = typer.Option(..., "--channels", help=MAP_HELP),
    out: Path = typer.Option(None, "--out", help="condition TOML to write (contact.condition)"),
    t_from: float = typer.Option(None, "--from", help="start of the sweep [s] (file time)"),
    t_to: float = typer.Option(None, "--to", help="end of the sweep [s] (file time)"),
    rail: str = typer.Option(
        None,
        "--rail",
        help="dry, wet or all: the samples to fit where the file has a spraying channel "
        "(default dry); without one every sample is fitted",
    ),
    stride: float = typer.Option(5e-3, "--stride", help="one sample per this time [s]"),
    vehicle: str = typer.Option("br120", "--vehicle", metavar="NAME|FILE", help=VEHICLE_HELP),
    as_json: bool = JSON_OPTION,
) -> None:
    """Fit Polach's μ0, k_A, k_S, A, B to measured creep force over slip (a slip sweep).

    The left wheel's force; --out writes a condition TOML usable as contact.condition."""
    from torsim.config.parameters import load_vehicle
    from torsim.model.contact.patch import contact_patch
    from torsim.rides.channels import load_channel_map
    from torsim.rides.fit import fit_polach, write_condition
    from torsim.rides.measured import derived_frame
    from torsim.rides.reader import read_ride

    if not stride > 0:
        raise TorsimInputError(f"must be > 0 s, got {stride}", source="--stride")
    veh = load_vehicle(vehicle)
    cmap = load_channel_map(channels)
    series = read_ride(file, cmap, veh.wheel.radius, veh.drivetrain.gear_ratio)
    d = derived_frame(series, veh)
    t = d["time"].to_numpy()
    lo = t[0] if t_from is None else t_from
    hi = t[-1] if t_to is None else t_to
    if not hi > lo:
        raise TorsimInputError(f"--to ({hi} s) must be after --from ({lo} s)", source="--to")
    if rail not in (None, "dry", "wet", "all"):
        raise TorsimInputError(f"expected dry, wet or all, got '{rail}'", source="--rail")
    in_sweep = (d["time"] >= lo) & (d["time"] <= hi)
    window = in_sweep
    spraying = cmap.channels.spraying  # the column is there only where this channel is mapped
    if spraying is not None and "spraying" in d:  # fit one rail condition, not wet and dry
        from torsim.rides.measured import wet_under_wheel

        rail = rail or "dry"
        wet = wet_under_wheel(d, spraying.lead)
        if rail != "all":
            window = in_sweep & (wet if rail == "wet" else ~wet)
        what = (
            f"spraying channel: fitted the {rail} rail ({int(window.sum())} of "
            f"{int(in_sweep.sum())} samples; --rail dry|wet|all)"
        )
    else:
        if rail in ("dry", "wet"):
            raise TorsimInputError(
                f"the file has no spraying channel: cannot tell {rail} from the rest",
                source="--rail",
            )
        what = "no spraying channel: fitted every sample of the sweep"
    if not window.any():
        raise TorsimInputError(f"no sample of the {rail} rail in the sweep", source="--rail")
    step = max(1, int(round(stride * series.rate_hz)))
    sel = d[window].iloc[::step]
    fit = fit_polach(
        sel["slip_velocity_left"],
        sel["vehicle_speed"],
        sel["force_left"],
        contact_patch(veh.wheel),
        veh.contact.v_min,
    )
    if out is not None:
        write_condition(fit, out, str(file))
    report = {**fit.to_dict(), "out": str(out) if out else None, "samples": what}
    if as_json:
        print_json(report)
        return
    shown = console()
    shown.print(what)
    shown.print(
        f"{fit.n} samples, slip {fit.slip_range[0]:.3f} … {fit.slip_range[1]:.3f} m/s, "
        f"{fit.mean_speed * 3.6:.1f} km/h; residual rms {fit.residual_rms:.2e} "
        f"(max {fit.residual_max:.2e}) in units of μ"
    )
    for k, v in fit.values.items():
        lo_ci, hi_ci = fit.ci95[k]
        flag = "  at a bound" if k in fit.at_bound else ""
        shown.print(f"  {k:9s} {v:.4f}  95 % [{lo_ci:.4f}, {hi_ci:.4f}]{flag}")
    if out is not None:
        shown.print(f"written: {out}")


@app.command("example")
@clean_errors
def example(
    out: Path = typer.Argument(..., help="folder for the ride file and its channel map"),
    scenario: str = typer.Option("wet_ride", "--scenario", help="scenario to simulate"),
    vehicle: str = typer.Option("br120", "--vehicle", metavar="NAME|FILE", help=VEHICLE_HELP),
    sets: list[str] = typer.Option(
        None, "--set", metavar="KEY=VALUE", help="KEY=VALUE override; scenario.KEY too"
    ),
    rate_hz: float = typer.Option(
        None,
        "--rate-hz",
        help="measurement sample rate [Hz] (default: 2000, or the run's rate if it is lower)",
    ),
    seed: int = typer.Option(1, "--seed", help="seed of the sensor noise"),
    fmt: str = typer.Option("mf4", "--format", help="mf4, csv or parquet"),
) -> None:
    """Write a torsim-made test ride and its channel map (to try ride import).

    A simulated run with sensor noise and a torque offset (torsim/rides/synthetic.py), not a
    measurement."""
    from torsim.cli.simulate_cmd import run_with_progress, split_sets
    from torsim.config.parameters import load_vehicle
    from torsim.config.scenario import load_scenario
    from torsim.errors import SimulationFailed
    from torsim.files import write_text
    from torsim.rides.synthetic import (
        DEFAULT_RATE_HZ,
        channel_map_text,
        check_rate,
        output_rate_hz,
        synthetic_ride,
        write_ride,
    )
    from torsim.run.simulation import Simulation

    if fmt not in ("mf4", "csv", "parquet"):
        raise TorsimInputError(f"expected mf4, csv or parquet, got '{fmt}'", source="--format")
    vehicle_sets, scenario_sets = split_sets(sets)
    veh = load_vehicle(vehicle, vehicle_sets)
    scen = load_scenario(scenario, scenario_sets)
    # the rate against the run's before anything is simulated
    sim_rate = output_rate_hz(scen)
    rate_hz = check_rate(min(DEFAULT_RATE_HZ, sim_rate) if rate_hz is None else rate_hz, sim_rate)
    try:
        result = run_with_progress(Simulation(veh, scen), f"simulate {scen.name}")
    except SimulationFailed as exc:
        typer.echo(f"torsim: simulation failed: {exc}", err=True)
        raise typer.Exit(1) from None
    frame = synthetic_ride(result, rate_hz, seed)
    out.mkdir(parents=True, exist_ok=True)
    ride = write_ride(frame, out / f"ride.{fmt}")
    write_text(out / "channels.toml", channel_map_text(result, frame))
    console().print(
        f"written: {ride} ({len(frame)} samples at {rate_hz:g} Hz), {out}/channels.toml"
    )
