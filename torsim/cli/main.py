"""``torsim``: modal, identify, contact, simulate, campaign, db, study."""

from __future__ import annotations

import typer

from torsim.cli import (
    campaign_cmd,
    contact_cmd,
    model_cmd,
    ride_cmd,
    simulate_cmd,
    stability_cmd,
    study_cmd,
)

app = typer.Typer(
    help="torsim — torsional vibration of driven railway wheelsets (Exudyn + Polach + slip "
    "control).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # help as written: with typer's default ("rich") every "[s]", "[Hz]", "[rides]" of a help
    # text is read as Rich markup and vanishes. None (given here, it holds for every command
    # and group below) is click's own plain help: no markup read, no "<bool>" type tags.
    rich_markup_mode=None,
)
model_cmd.register(app)
app.add_typer(contact_cmd.app, name="contact", help="Wheel-rail contact: adhesion curves.")
app.command("simulate")(simulate_cmd.simulate)
app.command("stability")(stability_cmd.stability)
app.add_typer(campaign_cmd.app, name="campaign", help="Parameterised campaigns (test rides).")
app.add_typer(campaign_cmd.db_app, name="db", help="Query the campaign database.")
app.add_typer(ride_cmd.app, name="ride", help="Measured test rides: import, fit adhesion.")
app.add_typer(study_cmd.app, name="study", help="The article's open questions, by campaign.")

if __name__ == "__main__":  # pragma: no cover
    app()
