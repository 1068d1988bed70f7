"""torsim — torsional vibration of driven railway wheelsets.

One way through the package: parameters → model → simulation → result → metrics → database →
figures. See ``docs/`` and the README.
"""

__all__ = ["__version__"]


def __getattr__(name: str) -> str:
    """``torsim.__version__``, looked up on first use: importlib.metadata costs every start of
    the command line ~30 ms, and only runs and stored results need the version."""
    if name != "__version__":
        raise AttributeError(f"module 'torsim' has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    try:
        value = version("torsim")
    except PackageNotFoundError:  # running from a source tree without installation
        value = "0.0.0+unknown"
    globals()["__version__"] = value
    return value
