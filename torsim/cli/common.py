"""Shared CLI plumbing: clean errors (exit 2, no traceback), JSON output, option parsing."""

from __future__ import annotations

import atexit
import contextlib
import functools
import gc
import json
import math
import os
import signal
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, overload

import typer

from torsim.errors import ResourceExhausted, TorsimInputError

EXIT_BAD_INPUT = 2
EXIT_RESOURCE = 1  # the disk is full, the database server is gone, workers keep dying
EXIT_INTERRUPTED = 130  # 128 + SIGINT (Ctrl-C); SIGTERM: 128 + 15
VEHICLE_HELP = "vehicle: a shipped name (br120) or a TOML file path"
SET_HELP = (
    "override a parameter by dotted path, e.g. drivetrain.springs.wheelset_axle.stiffness=7e6"
)
DB_HELP = "database: SQLAlchemy URL or SQLite file (default TORSIM_DB or ./torsim.db)"
# options several commands take, each written once (typer reads an option's default only)
DB_OPTION = typer.Option(None, "--db", metavar="URL", help=DB_HELP)
WORKERS_OPTION = typer.Option(
    None, "--workers", metavar="N", help="local worker processes (default: cores)"
)
SCHEDULER_OPTION = typer.Option(
    None, "--scheduler", metavar="ADDRESS", help="Dask scheduler address"
)


def flag(name: str, help: str | None = None) -> Any:
    """A boolean option ``name`` (``--fresh``), off unless given."""
    return typer.Option(False, name, help=help)


JSON_OPTION = flag("--json", "print one JSON object")


def check_workers(workers: int | None) -> None:
    """``--workers``: None (the cores) or at least 1."""
    if workers is not None and workers < 1:
        raise TorsimInputError(f"must be at least 1, got {workers}", source="--workers")


def one_line(text: object) -> str:
    """``text`` with every run of whitespace (newlines too) as one space."""
    return " ".join(str(text).split())


def fail(message: str) -> None:
    """Print one line to stderr and exit with code 2."""
    typer.echo(f"torsim: error: {one_line(message)}", err=True)
    raise typer.Exit(EXIT_BAD_INPUT)


def fail_resource(message: str) -> None:
    """Print one line to stderr and exit with code 1: a resource ran out, not bad input."""
    typer.echo(f"torsim: error: {one_line(message)}", err=True)
    raise typer.Exit(EXIT_RESOURCE)


def print_notes(store: Any) -> None:
    """What the store noticed about its file on open (a journal a killed writer left), one
    line each on stderr."""
    for note in getattr(store, "notes", ()):
        typer.echo(f"torsim: note: {one_line(note)}", err=True)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread as Ctrl-C is (:func:`terminated_as_interrupt`), so
    that the same clean-up runs: the workers stopped, what is stored said."""

    exit_code = 128 + signal.SIGTERM


def interrupted_code(exc: KeyboardInterrupt) -> int:
    """The exit code of a command ended by ``exc``: 130 for Ctrl-C, 143 for SIGTERM."""
    return exc.exit_code if isinstance(exc, Terminated) else EXIT_INTERRUPTED


@contextlib.contextmanager
def terminated_as_interrupt() -> Iterator[None]:
    """SIGTERM raises :class:`Terminated` in the main thread while inside (the default action
    ends the process without a word); worker processes set it back (campaigns/runner.py)."""

    def handler(_signum: int, _frame: object) -> None:
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def clean_errors(func: Callable) -> Callable:
    """Turn TorsimInputError — and a file that cannot be written or read (an OSError naming a
    file: no permission) — into one message on stderr and exit code 2; a resource that ran out
    (:class:`ResourceExhausted`: a full disk, a lost database server, dying workers; also an
    OSError ``ENOSPC`` from a writer not routed through :mod:`torsim.files`) into one message
    and exit code 1; Ctrl-C into one line and exit code 130 (SIGTERM inside
    :func:`terminated_as_interrupt`: 143)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        from torsim.files import DiskFull, is_no_space

        try:
            return func(*args, **kwargs)
        except KeyboardInterrupt as exc:  # Ctrl-C: one line, not a traceback
            name = "SIGTERM" if isinstance(exc, Terminated) else "Ctrl-C"
            typer.echo(f"torsim: interrupted ({name})", err=True)
            raise typer.Exit(interrupted_code(exc)) from None
        except TorsimInputError as exc:
            fail(str(exc))
        except ResourceExhausted as exc:
            fail_resource(str(exc))
        except OSError as exc:
            if is_no_space(exc):
                fail_resource(str(DiskFull(exc.filename or ".")))
            if exc.filename is None:  # not a file (a network error, say): not ours to word
                raise
            fail(f"{exc.filename}: {exc.strerror or exc}")

    return wrapper


_FREEZE_AT_EXIT: list[bool] = []  # registered once per process


@contextlib.contextmanager
def collected_after_startup():
    """A command that imports the numerical stack and forks workers (``campaign run``): no
    garbage collection while it starts, then its objects frozen (``gc.freeze``), as Python's
    documentation of ``gc`` advises for a process that forks: disable the collector early,
    freeze before ``fork()``, enable it in the children (the runner does).

    Yields ``started()``, to be called once the start is done (imports, checks, the store
    opened): it freezes what exists then and enables the collector again. Why (measured on the
    2-core machine, ``campaign run adhesion_drop``): the imports (NumPy, pandas, SciPy, Exudyn,
    SQLAlchemy: ~0.3 million objects) ran three full collections, and the interpreter's own
    collections at exit traversed them all once more — together ~0.3 s of a 2.6 s command.
    At exit the objects are frozen again (``atexit``), so the interpreter's last collections
    skip them. An in-process caller (tests) gets its objects unfrozen when the command ends.
    """
    was_enabled, was_frozen = gc.isenabled(), gc.get_freeze_count() > 0
    if not _FREEZE_AT_EXIT:
        atexit.register(gc.freeze)
        _FREEZE_AT_EXIT.append(True)
    gc.disable()

    def started() -> None:
        gc.freeze()
        if was_enabled:
            gc.enable()

    try:
        yield started
    finally:
        if not was_frozen:
            gc.unfreeze()
        if was_enabled:
            gc.enable()


@overload
def output_file(path: Path, option: str) -> Path: ...
@overload
def output_file(path: None, option: str) -> None: ...
def output_file(path: Path | None, option: str) -> Path | None:
    """Check an output file option (``--plot``, ``--csv``) before any work is done: not a
    directory, in a folder that exists and is writable. Nothing is created here."""
    if path is None:
        return None
    path = Path(path)
    if path.is_dir():
        raise TorsimInputError(f"'{path}' is a directory; expected a file path", source=option)
    _writable_folder(path.parent, path, option)
    return path


@overload
def output_dir(path: Path, option: str) -> Path: ...
@overload
def output_dir(path: None, option: str) -> None: ...
def output_dir(path: Path | None, option: str) -> Path | None:
    """Check an output directory option (``--out``): an existing directory, or a new one whose
    parent folder exists (created like ``mkdir``, not ``mkdir -p``, so that a typo in a parent
    does not silently make a tree elsewhere). Nothing is created here."""
    if path is None:
        return None
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise TorsimInputError(
            f"'{path}' exists and is not a directory; expected a directory", source=option
        )
    if path.is_dir():
        _writable_folder(path, path, option)
    else:
        _writable_folder(path.parent, path, option)
    return path


def _writable_folder(folder: Path, path: Path, option: str) -> None:
    folder = folder if str(folder) else Path(".")
    if not folder.is_dir():
        what = "is not a directory" if folder.exists() else "does not exist"
        raise TorsimInputError(f"folder '{folder}' of '{path}' {what}", source=option)
    if not os.access(folder, os.W_OK | os.X_OK):
        raise TorsimInputError(f"folder '{folder}' of '{path}' is not writable", source=option)


@overload
def image_file(path: Path, option: str) -> Path: ...
@overload
def image_file(path: None, option: str) -> None: ...
def image_file(path: Path | None, option: str) -> Path | None:
    """:func:`output_file` for a figure, whose suffix must be a format matplotlib can write
    (no suffix: PNG)."""
    path = output_file(path, option)
    if path is not None and path.suffix:
        from matplotlib.figure import Figure

        formats = Figure().canvas.get_supported_filetypes()
        if path.suffix[1:].lower() not in formats:
            raise TorsimInputError(
                f"cannot write a figure as '{path.suffix}'; expected one of "
                f"{sorted('.' + f for f in formats)}",
                source=option,
            )
    return path


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "item"):  # numpy scalar
        return _jsonable(obj.item())
    return obj


def print_json(data: dict) -> None:
    """One JSON object on stdout, nothing else (NaN/inf become null)."""
    sys.stdout.write(json.dumps(_jsonable(data), indent=2) + "\n")


@dataclass(frozen=True)
class Answer:
    """What a command found, in each form it is given: ``data()`` the JSON object of
    ``--json``, ``draw(path)`` its figure(s) into ``path`` (``--plot``, ``--out``: matplotlib
    imported only then), ``show()`` the table and notes for a person."""

    data: Callable[[], dict]
    draw: Callable[[Path], None]
    show: Callable[[], None]

    def give(self, as_json: bool, figure: Path | None) -> None:
        """The figure first if asked for, then the JSON object or the table."""
        if figure is not None:
            self.draw(figure)
        if as_json:
            print_json(self.data())
        else:
            self.show()


def parse_floats(
    text: str,
    what: str,
    low: float = -math.inf,
    high: float = math.inf,
    unit: str = "",
    low_open: bool = False,
) -> list[float]:
    """'1,2.5,3' → [1.0, 2.5, 3.0]: finite numbers in ``low`` … ``high`` [``unit``] (``low``
    itself excluded if ``low_open``); anything else is a clean error naming the option."""
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise TorsimInputError(
            f"expected comma-separated numbers, got '{text}'", source=what
        ) from None
    if not values:
        raise TorsimInputError("expected at least one number", source=what)
    for v in values:
        below = v <= low if low_open else v < low
        if not math.isfinite(v) or below or v > high:
            lo = f"> {low:g}" if low_open else f">= {low:g}"
            bounds = [b for b, lim in ((lo, low), (f"<= {high:g}", high)) if math.isfinite(lim)]
            expected = " ".join(["expected finite numbers", " and ".join(bounds), unit])
            raise TorsimInputError(f"{one_line(expected)}, got {v:g}", source=what)
    return values


def check_number(value: float, what: str, low: float, high: float, unit: str = "") -> float:
    """A numeric option: finite and in ``low`` … ``high`` [``unit``]."""
    if not (math.isfinite(value) and low <= value <= high):
        raise TorsimInputError(
            f"expected a finite number in {low:g} … {high:g} {unit}".rstrip() + f", got {value}",
            source=what,
        )
    return value


def parse_sets(items: list[str] | None) -> list[tuple[str, Any]]:
    """``--set KEY=VALUE`` items → [(dotted key, value)]."""
    from torsim.config.parameters import split_override

    return [split_override(i) for i in (items or [])]


_SIZE_UNITS = {"": 1, "k": 10**3, "m": 10**6, "g": 10**9, "t": 10**12}


def parse_size(text: str | None, option: str) -> int | None:
    """'1GiB', '512MiB', '2G', '1.5e9' → bytes (KiB/MiB/GiB binary, k/M/G/T and kB/MB/GB
    decimal); None stays None."""
    import re

    if text is None:
        return None
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([kmgtKMGT]?)(i?)[bB]?\s*", text)
    if m is None:
        raise TorsimInputError(
            f"expected a size such as 1GiB, 512MiB or 2G, got '{text}'", source=option
        )
    number, prefix, binary = float(m.group(1)), m.group(2).lower(), m.group(3)
    factor = 1024 ** "kmgt".index(prefix) * 1024 if binary and prefix else _SIZE_UNITS[prefix]
    if binary and not prefix:
        raise TorsimInputError(f"expected a size such as 1GiB, got '{text}'", source=option)
    return int(number * factor)
