"""The ``torsim`` command line: a thin typer face over the Python API."""
