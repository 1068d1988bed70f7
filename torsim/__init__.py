"""torsim — torsional vibration of driven railway wheelsets.

One way through the package: parameters → model → simulation → result → metrics → database →
figures. See ``docs/`` and the README.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("torsim")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
