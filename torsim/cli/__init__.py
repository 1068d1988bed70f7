"""The ``torsim`` command line: a thin typer face over the Python API.

Every command module imports at its top only typer, :mod:`torsim.cli.common` and
:mod:`torsim.errors`; a command imports what it needs (numpy, pandas, scipy, Exudyn, SQLAlchemy,
matplotlib, rich's tables and bars) in its own body, so that ``torsim --help``, a command's
``--help`` and ``torsim campaign list`` start in ~0.2 s instead of loading the numerical stack
(tests/test_architecture.py checks it in a fresh interpreter).
"""
