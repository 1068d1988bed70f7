"""Type information of the compiled transient patch (_patch.cpp's PYBIND11_MODULE), for mypy.

The extension is built by the install (setup.py) and may be absent. Keep it in step with the
``m.def`` lines of _patch.cpp (torsim/model/contact/compiled_patch.py calls them).
"""

import numpy as np

def run(
    u: np.ndarray,
    phase: np.ndarray,
    elements: int,
    element_length: np.ndarray,
    edge_shape: np.ndarray,
    strip_width: float,
    flexibility: float,
    pressure_peak: float,
    hertzian: bool,
    mu0: float,
    a_inf: float,
    b: float,
    w: np.ndarray,
    speed: np.ndarray,
    h: float,
    c1: float,
    /,
) -> np.ndarray: ...
