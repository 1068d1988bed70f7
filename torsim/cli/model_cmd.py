"""``torsim modal`` and ``torsim identify``: the levitating drive train."""

from __future__ import annotations

import math
from pathlib import Path

import typer

from torsim.cli.common import (
    JSON_OPTION,
    SET_HELP,
    VEHICLE_HELP,
    check_number,
    clean_errors,
    image_file,
    parse_floats,
    parse_sets,
    print_json,
)
from torsim.cli.progress import console
from torsim.errors import TorsimInputError


def register(app: typer.Typer) -> None:
    app.command("modal")(modal)
    app.command("identify")(identify)


@clean_errors
def modal(
    vehicle: str = typer.Option("br120", "--vehicle", metavar="NAME|FILE", help=VEHICLE_HELP),
    sets: list[str] = typer.Option(None, "--set", metavar="KEY=VALUE", help=SET_HELP),
    as_json: bool = JSON_OPTION,
    plot: Path = typer.Option(None, "--plot", help="write the mode shapes to this PNG"),
) -> None:
    """Eigenfrequencies, damping ratios and mode shapes of the levitating drive train."""
    from rich import box
    from rich.table import Table

    from torsim.config.parameters import load_vehicle

    plot = image_file(plot, "--plot")
    veh = load_vehicle(vehicle, parse_sets(sets))
    from torsim.model.modal import modal_analysis  # Exudyn and SciPy once the input is good

    layout = getattr(veh, "layout", None)
    if layout is not None and len(layout.wheelsets) > 1:
        _vehicle_modal(veh, as_json)
        return
    result = modal_analysis(veh.drivetrain)
    if plot is not None:
        from torsim.analysis.plots import plot_mode_shapes

        plot_mode_shapes(result, plot)
    if as_json:
        print_json(result.to_dict())
        return
    shown = console()
    table = Table(title=f"Levitating drive train: {veh.name}")
    for col in ("mode", "f \\[Hz]", "|λ|/2π \\[Hz]", "f_d \\[Hz]", "zeta \\[-]"):
        table.add_column(col, justify="right")
    for i, (f, fd, z) in enumerate(
        zip(result.frequencies_hz, result.damped_frequencies_hz, result.damping_ratios, strict=True)
    ):
        natural = fd / math.sqrt(1.0 - z * z) if 0.0 <= z < 1.0 else math.nan
        table.add_row(str(i + 1), f"{f:.2f}", f"{natural:.2f}", f"{fd:.2f}", f"{z:.4f}")
    shown.print(table)
    shown.print(
        "f: undamped eigenfrequency. |λ|/2π, f_d = Im λ/2π and ζ = −Re λ/|λ| belong to the "
        "damped mode matched to it (λ its eigenvalue). The damping sits in the couplings, not "
        "in proportion to mass or stiffness, so the damped modes are not the undamped ones: "
        "damping shifts |λ| away from 2πf, and f_d = |λ|/2π · √(1 − ζ²) can exceed f.",
        highlight=False,
    )
    shapes = Table(  # one space between columns: 80 columns hold six modes
        title="Mode shapes (standardised amplitudes, wheel side)",
        box=box.SIMPLE_HEAD,
        padding=(0, 0),
        show_edge=False,
    )
    shapes.add_column("component", min_width=max(map(len, result.coordinates)))
    for i, f in enumerate(result.frequencies_hz):
        shapes.add_column(f"mode {i + 1}\n{f:.1f} Hz", justify="right", min_width=8)
    for k, name in enumerate(result.coordinates):
        shapes.add_row(name, *[f"{m[k]:+.3f}" for m in result.mode_shapes])
    shown.print(shapes)
    if plot is not None:
        shown.print(f"mode shapes written to {plot}")


def _vehicle_modal(veh, as_json: bool) -> None:
    """``torsim modal`` of a vehicle with several wheelsets: every mode of its levitating drive
    trains, each assigned to its wheelset by shape, the wheelset torsion modes marked."""
    from rich.table import Table

    from torsim.model.modal import vehicle_modes
    from torsim.model.wheelsets import vehicle_wheelsets

    ws = vehicle_wheelsets(veh)
    modes = vehicle_modes(veh)
    if as_json:
        print_json({"vehicle": veh.name, "modes": [m.to_dict() for m in modes]})
        return
    table = Table(title=f"Levitating drive trains of {veh.name}: {ws.count} wheelsets")
    for col in (
        "mode",
        "f \\[Hz]",
        "wheelset",
        "kinetic energy in it \\[-]",
        "axle strain energy \\[-]",
        "kind",
    ):
        table.add_column(col, justify="right")
    for i, m in enumerate(modes):
        kind = (
            "wheelset torsion" if m.wheelset_torsion else ("rigid" if m.frequency_hz == 0 else "")
        )
        table.add_row(
            str(i + 1),
            f"{m.frequency_hz:.2f}",
            m.wheelset,
            f"{m.share:.3f}",
            f"{m.axle_energy_share:.3f}",
            kind,
        )
    shown = console(min_width=120)
    shown.print(table)
    shown.print(
        "kinetic energy in it: the mode's share in that wheelset; axle strain energy: the share "
        "of its strain energy in the wheelset axles; kind empty: neither a wheelset's torsion "
        "nor rigid",
        markup=False,
    )


@clean_errors
def identify(
    targets: str = typer.Option(
        ..., "--targets", help="measured non-zero eigenfrequencies [Hz], comma-separated"
    ),
    vehicle: str = typer.Option("br120", "--vehicle", metavar="NAME|FILE", help=VEHICLE_HELP),
    sets: list[str] = typer.Option(None, "--set", metavar="KEY=VALUE", help=SET_HELP),
    starts: int = typer.Option(60, "--starts", help="multi-start count of the search"),
    as_json: bool = JSON_OPTION,
) -> None:
    """Fit the inertias (equal wheels) to measured eigenfrequencies; list every exact solution."""
    from rich.table import Table

    from torsim.config.parameters import load_vehicle

    target_hz = parse_floats(targets, "--targets", 0.0, 1e5, "Hz", low_open=True)
    check_number(starts, "--starts", 1, 10_000)
    veh = load_vehicle(vehicle, parse_sets(sets))
    from torsim.model.modal import choose_physical, identify_inertias  # once the input is good

    try:
        solutions = identify_inertias(veh.drivetrain, target_hz, starts=starts)
    except ValueError as exc:
        raise TorsimInputError(str(exc), source="--targets") from None
    chosen = choose_physical(solutions)
    reason = (
        "the physical family: the rotor carries the largest reflected inertia (at least twice any "
        "other); of several such, the one with the largest rotor"
    )
    if as_json:
        print_json(
            {
                "targets_hz": target_hz,
                "solutions": [s.__dict__ for s in solutions],
                "chosen": None if chosen is None else solutions.index(chosen),
                "reason": reason,
            }
        )
        return
    shown = console()
    names = list(veh.drivetrain.inertias)
    table = Table(title="Inertia sets \\[kg m^2, wheel side] reproducing " + targets + " Hz")
    table.add_column("inertia")
    for i, s in enumerate(solutions):
        table.add_column(f"#{i}" + (" chosen" if s is chosen else ""), justify="right")
    for n in names:
        table.add_row(n, *[f"{s.inertias[n]:.6g}" for s in solutions])
    table.add_row("max |res| \\[Hz]", *[f"{s.max_abs_residual_hz:.1e}" for s in solutions])
    table.add_row("physical", *["yes" if s.physical else "no" for s in solutions])
    shown.print(table)
    if chosen is None:
        shown.print("no physical solution found (rotor is never the largest inertia)")
    else:
        shown.print(f"chosen: #{solutions.index(chosen)} — {reason}")
