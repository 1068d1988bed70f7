"""``torsim stability``: damping of the drive-train modes over the adhesion curve."""

from __future__ import annotations

from pathlib import Path

import typer

from torsim.cli.common import (
    JSON_OPTION,
    SET_HELP,
    VEHICLE_HELP,
    Answer,
    clean_errors,
    flag,
    image_file,
    parse_floats,
    parse_sets,
)
from torsim.cli.progress import Progress, console
from torsim.errors import TorsimInputError

MAX_POINTS = 5000  # slip velocities per speed: each is a linearisation and an eigenproblem


def parse_range(text: str):
    """'A:B:N' → N slip velocities from A to B [m/s] (an array), 0 <= A < B <= 100,
    2 <= N <= 5000."""
    import numpy as np

    try:
        low, high, count = text.split(":")
        a, b, n = float(low), float(high), int(count)
    except ValueError:
        raise TorsimInputError(
            f"expected A:B:N (m/s, m/s, count), got '{text}'", source="--slip-range"
        ) from None
    if not (0 <= a < b <= 100 and 2 <= n <= MAX_POINTS):
        raise TorsimInputError(
            f"expected 0 <= A < B <= 100 m/s and 2 <= N <= {MAX_POINTS}, got '{text}'",
            source="--slip-range",
        )
    return np.linspace(a, b, n)


def _peaked(slip: float) -> bool:
    """Whether an adhesion maximum at slip velocity ``slip`` [m/s] is one: a law without a
    falling branch (Kalker's linear law, FASTSIM) has its "maximum" at the end of the searched
    range (5 m/s, ``adhesion_maximum``'s ``w_max``): there is no adhesion maximum to report."""
    return slip < 0.999 * 5.0


def _speed_json(kmh: float, maximum: tuple[float, float], critical: float | None) -> dict:
    """One speed's JSON entry: the adhesion maximum (slip velocity [m/s], μ [-]; None where
    the law has none, :func:`_peaked`) and the critical slip velocity [m/s] (None: stable)."""
    peaked = _peaked(maximum[0])
    return {
        "speed_kmh": kmh,
        "adhesion_max_slip_ms": maximum[0] if peaked else None,
        "mu_max": maximum[1] if peaked else None,
        "critical_slip_ms": critical,
    }


def _speed_cells(maximum: tuple[float, float], critical: float | None) -> tuple[str, str, str]:
    """The table's cells of :func:`_speed_json`: adhesion maximum's slip, μ_max, ζ = 0 at w."""
    peaked = _peaked(maximum[0])
    return (
        f"{maximum[0]:.3f}" if peaked else "none (μ rises up to 5 m/s)",
        f"{maximum[1]:.3f}" if peaked else "—",
        "stable over the range" if critical is None else f"{critical:.3f}",
    )


def _footnote(wheelsets: bool = False) -> None:
    """What the stability tables' words and empty cells mean."""
    typer.echo(
        "w: slip velocity; ζ = 0: the mode's damping ratio crosses zero (right of it the mode "
        "grows: self-excited); none/— under μ_max: the law has no adhesion maximum below 5 m/s"
        + ("; Q there: the wheel load at ζ = 0 (— if stable over the range)" if wheelsets else "")
    )


def _map_with_progress(veh, kmh: list[float], slips, condition, control: bool, hold_speed: bool):
    """:func:`torsim.analysis.stability.stability_map`, one speed at a time for the progress on
    stderr (the map tracks its modes per speed from the reference shapes: the same rows)."""
    import pandas as pd

    from torsim.analysis.stability import stability_map

    with Progress("stability map", unit="speeds", count_failed=False) as progress:
        progress.start(len(kmh))
        frames = []
        for v in kmh:
            frames.append(stability_map(veh, [v], slips, condition, control, hold_speed))
            progress.advance()
    return pd.concat(frames, ignore_index=True)


def _critical_png(plot: Path) -> Path:
    """The critical-slip figure next to ``plot``: <stem>_critical.png."""
    return Path(plot).with_name(Path(plot).stem + "_critical.png")


@clean_errors
def stability(
    vehicle: str = typer.Option("br120", "--vehicle", metavar="NAME|FILE", help=VEHICLE_HELP),
    sets: list[str] = typer.Option(None, "--set", metavar="KEY=VALUE", help=SET_HELP),
    condition: str = typer.Option(None, "--condition", help="adhesion condition name or TOML"),
    speeds: str = typer.Option(
        "10,20,40,60", "--speeds", help="vehicle speeds [km/h], comma-separated"
    ),
    slip_range: str = typer.Option(
        "0.005:2.0:200", "--slip-range", help="FROM:TO:COUNT slip velocities [m/s]"
    ),
    no_control: bool = flag("--no-control", "open loop: no speed P loop"),
    hold_speed: bool = flag("--hold-speed", "vehicle speed held constant"),
    as_json: bool = JSON_OPTION,
    plot: Path = typer.Option(None, "--plot", help="PNG of ζ over slip (+ _critical.png)"),
) -> None:
    """Linearise about each steady operating point; damping of every mode, tracked by shape."""
    from torsim.config.parameters import load_vehicle

    plot = image_file(plot, "--plot")
    # > 0: the contact is linearised at V
    kmh = parse_floats(speeds, "--speeds", 0.0, 600.0, "km/h", low_open=True)
    slips = parse_range(slip_range)
    veh = load_vehicle(vehicle, parse_sets(sets))
    # SciPy and pandas once the input is known to be good (_map_with_progress, the answers)
    frame = _map_with_progress(veh, kmh, slips, condition, not no_control, hold_speed)
    if veh.layout is not None and len(veh.layout.wheelsets) > 1:
        answer = _wheelsets_answer(veh, frame, kmh, condition, hold_speed)
    else:
        answer = _wheelset_answer(veh, frame, kmh, condition)
    answer.give(as_json, plot)


def _wheelset_answer(veh, frame, kmh, condition) -> Answer:
    """The table, JSON and figures of a vehicle of one wheelset: its torsion mode's critical
    slip and the adhesion maximum per speed."""
    from rich.table import Table

    from torsim.analysis.stability import adhesion_maximum, critical_slip, wheelset_mode

    mode = wheelset_mode(frame)
    crit = critical_slip(frame, mode)
    maxima = {v: adhesion_maximum(veh, v, condition) for v in kmh}

    def draw(path: Path) -> None:
        from torsim.analysis import plots

        plots.plot_stability(frame, maxima, crit, mode, path)
        plots.plot_critical_slip(crit, maxima, _critical_png(path))

    def data() -> dict:
        return {
            "wheelset_mode": mode,
            "speeds": [_speed_json(v, maxima[v], crit.get(v)) for v in kmh],
            "points": frame.to_dict(orient="records"),
        }

    def show() -> None:
        table = Table(title=f"Wheelset torsion mode ({mode}): where its damping crosses zero")
        for col in (
            "V \\[km/h]",
            "adhesion max at w \\[m/s]",
            "μ_max \\[-]",
            "ζ = 0 at w \\[m/s]",
        ):
            table.add_column(col, justify="right")
        for v in kmh:
            table.add_row(f"{v:g}", *_speed_cells(maxima[v], crit.get(v)))
        console().print(table)
        _footnote()

    return Answer(data, draw, show)


def _wheelsets_answer(veh, frame, kmh, condition, hold_speed) -> Answer:
    """The table, JSON and figures of a vehicle of N > 1 wheelsets: per wheelset its torsion
    mode's critical slip and adhesion maximum at the map's operating point (stability.py)."""
    from rich.table import Table

    from torsim.analysis.stability import (
        OPERATING_POINT,
        critical_slip,
        wheel_load_at,
        wheelset_adhesion_maxima,
        wheelset_modes,
    )

    names = list(veh.layout.wheelsets)
    modes = wheelset_modes(frame, names)
    crit = {w: critical_slip(frame, m) for w, m in modes.items()}
    per_speed = {v: wheelset_adhesion_maxima(veh, v, condition, hold_speed) for v in kmh}
    maxima = {w: {v: per_speed[v][j] for v in kmh} for j, w in enumerate(names)}
    loads = {
        w: {v: wheel_load_at(frame, m, v, crit[w].get(v)) for v in kmh} for w, m in modes.items()
    }

    def draw(path: Path) -> None:
        from torsim.analysis import stability_plots

        stability_plots.plot_wheelset_stability(frame, modes, maxima, crit, path)
        stability_plots.plot_wheelset_critical_slip(crit, maxima, _critical_png(path))

    def data() -> dict:
        return {
            "operating_point": OPERATING_POINT,
            "load_transfer": veh.layout.load_transfer.model,
            "wheelset_modes": modes,
            "wheelsets": [
                {
                    "wheelset": w,
                    "mode": m,
                    "speeds": [
                        {
                            **_speed_json(v, maxima[w][v], crit[w].get(v)),
                            "wheel_load_at_critical_n": loads[w][v],
                        }
                        for v in kmh
                    ],
                }
                for w, m in modes.items()
            ],
            "points": frame.to_dict(orient="records"),
        }

    def show() -> None:
        table = Table(
            title=f"Wheelset torsion modes of {veh.name} ({len(names)} wheelsets): where each "
            f"one's damping crosses zero",
            caption=f"operating point: {OPERATING_POINT} (load transfer: "
            f"{veh.layout.load_transfer.model})",
        )
        for col in (
            "V \\[km/h]",
            "wheelset",
            "mode",
            "adhesion max at w \\[m/s]",
            "μ_max \\[-]",
            "ζ = 0 at w \\[m/s]",
            "Q there \\[kN]",
        ):
            table.add_column(col, justify="right")
        for v in kmh:
            for w, m in modes.items():
                q = loads[w][v]
                table.add_row(
                    f"{v:g}",
                    w,
                    m,
                    *_speed_cells(maxima[w][v], crit[w].get(v)),
                    "—" if q is None else f"{q / 1e3:.1f}",
                )
        console().print(table)
        _footnote(wheelsets=True)

    return Answer(data, draw, show)
