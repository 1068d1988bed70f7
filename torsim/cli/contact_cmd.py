"""``torsim contact curves``: adhesion characteristics μ(w) per vehicle speed (Figs. 5 and 9);
``torsim contact response``: the creep force's frequency response of the three contact models."""

from __future__ import annotations

from pathlib import Path

import typer

from torsim.cli.common import (
    JSON_OPTION,
    check_number,
    clean_errors,
    image_file,
    output_file,
    parse_floats,
    parse_sets,
    print_json,
)
from torsim.cli.progress import console
from torsim.errors import TorsimInputError

app = typer.Typer(no_args_is_help=True)


@app.command("curves")
@clean_errors
def curves(
    speeds: str = typer.Option(
        "10,20,36,200", "--speeds", help="vehicle speeds [km/h], comma-separated"
    ),
    condition: str = typer.Option(None, "--condition", help="adhesion condition name or TOML"),
    law: str = typer.Option(
        None, "--law", help="polach|fastsim|kalker, comma-separated; default contact.law"
    ),
    max_slip: float = typer.Option(5.0, "--max-slip", help="largest slip velocity [m/s]"),
    vehicle: str = typer.Option("br120", "--vehicle", help="vehicle name or TOML file"),
    sets: list[str] = typer.Option(
        None, "--set", metavar="KEY=VALUE", help="parameter override KEY=VALUE"
    ),
    as_json: bool = JSON_OPTION,
    plot: Path = typer.Option(None, "--plot", help="write the curves to this PNG"),
    csv: Path = typer.Option(None, "--csv", help="write the curves to this CSV"),
) -> None:
    """Adhesion coefficient over slip velocity for each vehicle speed."""
    # imported here, not at the top: scipy's import costs every other command ~0.4 s
    import numpy as np
    from rich.table import Table

    from torsim.config.parameters import load_vehicle
    from torsim.model.contact.laws import contact_law_names, make_contact_law
    from torsim.model.contact.patch import adhesion_curve, contact_patch, resolve_condition

    plot, csv = image_file(plot, "--plot"), output_file(csv, "--csv")
    kmh = parse_floats(speeds, "--speeds", 0.0, 600.0, "km/h")
    check_number(max_slip, "--max-slip", 1e-3, 100.0, "m/s")
    veh = load_vehicle(vehicle, parse_sets(sets))
    law = veh.contact.law if law is None else law
    laws = [x.strip() for x in law.split(",") if x.strip()]
    known = contact_law_names()
    if not laws:
        raise TorsimInputError(f"expected one or more of {known}", source="--law")
    for name in laws:
        if name not in known:
            raise TorsimInputError(f"unknown law '{name}'; expected one of {known}", source="--law")
    cond = resolve_condition(veh.contact, condition)
    patch = contact_patch(veh.wheel)
    grid = max_slip * np.linspace(0.0, 1.0, 400) ** 2
    built = {name: make_contact_law(name, patch, cond, veh.contact) for name in laws}
    result = [adhesion_curve(built[name], name, v, grid) for name in laws for v in kmh]
    if plot is not None:
        from torsim.analysis.plots import plot_adhesion_curves

        plot_adhesion_curves(result, plot, title=f"condition '{cond.name}'")
    if csv is not None:
        import pandas as pd

        frames = [
            pd.DataFrame(
                {
                    "law": c.law,
                    "speed_kmh": c.speed_kmh,
                    "slip_velocity_ms": c.slip_velocity_ms,
                    "mu": c.mu,
                }
            )
            for c in result
        ]
        from torsim.files import atomic_path

        with atomic_path(csv) as tmp:  # whole or not at all
            pd.concat(frames).to_csv(tmp, index=False)
    if as_json:
        print_json(
            {
                "condition": cond.__dict__,
                "curves": [
                    {
                        "law": c.law,
                        "speed_kmh": c.speed_kmh,
                        "mu_max": c.mu_max,
                        "slip_velocity_at_max_ms": c.slip_velocity_at_max_ms,
                        "points": np.column_stack([c.slip_velocity_ms, c.mu]).tolist(),
                    }
                    for c in result
                ],
            }
        )
        return
    table = Table(title=f"Adhesion maxima, condition '{cond.name}'")
    for col in ("law", "V \\[km/h]", "mu_max \\[-]", "w at max \\[m/s]"):
        table.add_column(col, justify="right")
    for c in result:
        table.add_row(
            c.law, f"{c.speed_kmh:g}", f"{c.mu_max:.4f}", f"{c.slip_velocity_at_max_ms:.3f}"
        )
    console().print(table)


@app.command("response")
@clean_errors
def response(
    speeds: str = typer.Option(
        "10,20,40,60", "--speeds", metavar="KMH,...", help="vehicle speeds [km/h]"
    ),
    freqs: str = typer.Option(
        ",".join(f"{f:g}" for f in (5, 7, 10, 14, 20, 30, 40, 50.8, 60, 80, 100, 140, 200)),
        "--freqs",
        metavar="HZ,...",
        help="frequencies of the slip oscillation [Hz]",
    ),
    amplitude: float = typer.Option(
        0.005, "--amplitude", help="amplitude of the slip oscillation [m/s]"
    ),
    strips: int = typer.Option(20, "--strips", metavar="N", help="strips of the transient patch"),
    elements: int = typer.Option(
        40, "--elements", metavar="N", help="elements per strip of the patch"
    ),
    condition: str = typer.Option(None, "--condition", help="adhesion condition name or TOML"),
    vehicle: str = typer.Option(
        "br120", "--vehicle", metavar="NAME|FILE", help="vehicle name or TOML file"
    ),
    sets: list[str] = typer.Option(None, "--set", metavar="KEY=VALUE", help="parameter override"),
    as_json: bool = JSON_OPTION,
    plot: Path = typer.Option(None, "--plot", help="write the response to this PNG"),
) -> None:
    """Creep force's response ΔF/Δw to a slip oscillation: steady law, relaxation, patch."""
    from rich.table import Table

    from torsim.analysis.stability import relaxation_length
    from torsim.config.parameters import load_vehicle
    from torsim.model.contact.creep_laws import initial_reduction
    from torsim.model.contact.creep_response import response_study
    from torsim.model.contact.patch import PolachLaw, contact_patch, resolve_condition
    from torsim.model.contact.transient_patch import TransientPatch

    plot = image_file(plot, "--plot")
    kmh = parse_floats(speeds, "--speeds", 0.0, 600.0, "km/h", low_open=True)
    hz = parse_floats(freqs, "--freqs", 0.0, 5000.0, "Hz", low_open=True)
    check_number(amplitude, "--amplitude", 1e-6, 1.0, "m/s")
    check_number(strips, "--strips", 1, 400)
    check_number(elements, "--elements", 1, 400)
    veh = load_vehicle(vehicle, parse_sets(sets))
    cond = resolve_condition(veh.contact, condition)
    patch = contact_patch(veh.wheel)
    law = PolachLaw(patch, cond, veh.contact.v_min)
    model = TransientPatch(patch, cond, strips, elements, reduction=initial_reduction(cond))
    sigma = relaxation_length(veh, patch, True)
    assert sigma is not None  # transient=True: always a length
    study = response_study(law, model, sigma, kmh, hz, amplitude)
    study["condition"] = cond.__dict__
    if plot is not None:
        from torsim.analysis.response_plots import plot_creep_response

        plot_creep_response(study, plot, title=f"condition '{cond.name}'")
    if as_json:
        print_json(study)
        return
    table = Table(title=f"Creep force at 50.8 Hz (wheelset mode), condition '{cond.name}'")
    for col in ("V \\[km/h]", "point", "w0 \\[m/s]", "model"):
        table.add_column(col, justify="right", no_wrap=col in ("point", "model"))
    for col in ("|H| \\[kN s/m]", "Re H \\[kN s/m]", "phase \\[°]", "lag \\[°]"):
        table.add_column(col, justify="right")
    for r in study["phase_at_50_8_hz"]:
        lag = "—" if r["lag_deg"] is None else f"{r['lag_deg'] + 0.0:.1f}"  # no "-0.0"
        table.add_row(
            f"{r['speed_kmh']:g}",
            r["point"],
            f"{r['slip_velocity_ms']:.3f}",
            r["model"],
            f"{r['amplitude_n_s_per_m'] / 1e3:.2f}",
            f"{r['re_n_s_per_m'] / 1e3:.2f}",
            f"{r['phase_deg']:.1f}",
            lag,
        )
    console().print(table)
