"""Shared CLI plumbing: clean errors (exit 2, no traceback), JSON output, option parsing."""

from __future__ import annotations

import functools
import json
import math
import sys
from collections.abc import Callable
from typing import Any

import typer

from torsim.errors import TorsimInputError
from torsim.model.parameters import split_override

EXIT_BAD_INPUT = 2


def fail(message: str) -> None:
    """Print one line to stderr and exit with code 2."""
    typer.echo(f"torsim: error: {message}", err=True)
    raise typer.Exit(EXIT_BAD_INPUT)


def clean_errors(func: Callable) -> Callable:
    """Turn TorsimInputError into one message on stderr and exit code 2."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except TorsimInputError as exc:
            fail(str(exc))

    return wrapper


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


def parse_floats(text: str, what: str) -> list[float]:
    """'1,2.5,3' → [1.0, 2.5, 3.0]; anything else is a clean error naming the option."""
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise TorsimInputError(
            f"expected comma-separated numbers, got '{text}'", source=what
        ) from None
    if not values:
        raise TorsimInputError("expected at least one number", source=what)
    return values


def parse_sets(items: list[str] | None) -> list[tuple[str, Any]]:
    """``--set KEY=VALUE`` items → [(dotted key, value)]."""
    return [split_override(i) for i in (items or [])]
