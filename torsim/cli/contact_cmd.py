"""``torsim contact curves`` (filled in by the contact module)."""

import typer

app = typer.Typer(no_args_is_help=True)
