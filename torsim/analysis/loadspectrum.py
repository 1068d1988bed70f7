"""Load spectrum of the axle torque: rainflow cycle counts per ride (ASTM E1049-85 rainflow
counting by the well-kept ``rainflow`` package), binned by torque range, for users who verify
the axle or the press fit in fatigue.

Bins of the cycle range ΔM_t (twice the amplitude) [kNm]: ``RANGE_EDGES_KNM``; a half cycle
counts 0.5 (ASTM E1049). Stored per run as the metric ``axle_torque_rainflow`` — one
``run_metrics`` row per bin, named ``axle_torque_rainflow.<low>-<high>kNm`` — and summed over a
programme's rides by :func:`programme_spectrum`. Ranges below 0.5 kNm are the integrator's and
the controller's ripple, not load cycles, and are left out.
"""

from __future__ import annotations

import numpy as np

RANGE_EDGES_KNM = (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0)


def bin_names() -> list[str]:
    e = RANGE_EDGES_KNM
    return [f"{e[i]:g}-{e[i + 1]:g}kNm" for i in range(len(e) - 1)]


def rainflow_spectrum(torque_nm) -> dict[str, float]:
    """Rainflow cycle counts of the torque series [Nm] per range bin (see module docstring)."""
    import rainflow

    x = np.asarray(torque_nm, float)
    counts = np.zeros(len(RANGE_EDGES_KNM) - 1)
    if len(x) >= 3:
        cycles = np.array([(rng, cnt) for rng, _, cnt, _, _ in rainflow.extract_cycles(x)])
        if len(cycles):
            counts, _ = np.histogram(cycles[:, 0] / 1e3, bins=RANGE_EDGES_KNM, weights=cycles[:, 1])
    return dict(zip(bin_names(), (float(c) for c in counts), strict=True))


def programme_spectrum(rows) -> dict[str, float]:
    """Sum of per-ride spectra (dicts of :func:`rainflow_spectrum`)."""
    total = dict.fromkeys(bin_names(), 0.0)
    for spectrum in rows:
        for k, v in (spectrum or {}).items():
            if k in total and v == v:
                total[k] += v
    return total
