"""Every command's ``--help`` keeps the units its help texts declare (issue 33): a bracketed
unit — ``[s]``, ``[Hz]``, ``[rides]`` — is shown as written, not read as markup and dropped."""

from __future__ import annotations

import re

import typer

from tests.inprocess import invoke
from torsim.cli.main import app

UNIT = re.compile(r"\[[^\[\]]+\]")  # a bracketed unit as help texts write it


def _commands(group, path: tuple[str, ...] = ()):
    """(path, command) of every command and group under ``group`` (typer's click objects),
    ``group`` first."""
    yield path, group
    for name, sub in getattr(group, "commands", {}).items():
        yield from _commands(sub, (*path, name))


def _declared_units(command) -> list[str]:
    texts = [command.help or ""] + [getattr(p, "help", None) or "" for p in command.params]
    return [u for text in texts for u in UNIT.findall(text)]


def test_every_help_shows_every_declared_unit():
    commands = list(_commands(typer.main.get_command(app)))
    assert len(commands) > 20  # the walk reached the subcommands
    declared = 0
    for path, command in commands:
        result = invoke(*path, "--help")
        assert result.exit_code == 0, (path, result.stderr)
        shown = " ".join(result.stdout.split())  # a unit may be wrapped onto the next line
        assert "<bool>" not in shown, path
        for unit in _declared_units(command):
            declared += 1
            assert " ".join(unit.split()) in shown, (path, unit)
    assert declared > 10  # units are declared: the test looks at something


def test_db_query_help_shows_seconds():
    out = " ".join(invoke("db", "query", "--help").stdout.split())
    assert "time limit of the query [s]" in out
