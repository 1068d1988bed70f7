"""Measured test rides: import (MDF 4, CSV, Parquet), the same event analysis, Polach fit.

* :mod:`torsim.rides.channels` — the channel map (which channel is which quantity, units).
* :mod:`torsim.rides.reader` — reading, checking, resampling and filtering a ride file.
* :mod:`torsim.rides.measured` — the ride as a ``Result``: slip, forces, μ, adhesion changes,
  ``torsional_events``.
* :mod:`torsim.rides.fit` — Polach's five parameters fitted to measured creep force over slip.

See docs/rides.md.
"""
