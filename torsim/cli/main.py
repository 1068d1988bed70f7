"""``torsim``: modal, identify, contact, simulate, campaign, db."""

from __future__ import annotations

import typer

from torsim.cli import contact_cmd, model_cmd, simulate_cmd

app = typer.Typer(
    help="torsim — torsional vibration of driven railway wheelsets (Exudyn + Polach + slip "
    "control).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
model_cmd.register(app)
app.add_typer(contact_cmd.app, name="contact", help="Wheel-rail contact: adhesion curves.")
app.command("simulate")(simulate_cmd.simulate)

if __name__ == "__main__":  # pragma: no cover
    app()
