"""Train resistance and grade (article eq. 6 and 7, after Schwartz), quarter model per axle.

F_roll = m g k_roll, F_air = m g k_air v² (v in km/h), k_air = 0.33e-6 (km/h)⁻² passenger,
0.25e-6 cargo (Strahl's coefficients without wind allowance [L]). The grade is a track slope
(rise over run, positive uphill): F_grade = m g sin(atan(grade)).

Rolling resistance at standstill: it opposes motion, so it is a friction force. It is
regularised as F_roll · tanh(V / v_eps) with v_eps = 0.01 m/s: below 1 cm/s it fades to zero
(a smooth, solver-friendly stand-in for static friction; the error is a creep of the train at
standstill well below 1 mm/s when the traction is below the rolling resistance).
"""

from __future__ import annotations

import math

from torsim.config.parameters import Train

G = 9.81  # gravitational acceleration [m/s^2]
K_AIR = {"passenger": 0.33e-6, "cargo": 0.25e-6}  # [(km/h)^-2], article eq. 7
V_EPS = 0.01  # [m/s] regularisation of the rolling resistance at standstill


def air_factor(train: Train) -> float:
    """k_air [(km/h)^-2]: the train's own value or the article's value for its kind."""
    return K_AIR[train.kind] if train.k_air is None else train.k_air


def resistance_coefficients(train: Train, grade: float = 0.0) -> tuple[float, float, float]:
    """(F_roll [N], c_air [N s²/m²], F_grade [N]) for one axle's share of the train.

    Resistance at speed V [m/s]: F_roll·tanh(V/v_eps) + c_air·V·|V| + F_grade.
    """
    weight = train.mass_per_axle * G
    c_air = weight * air_factor(train) * 3.6**2  # v in km/h → V in m/s
    return weight * train.k_roll, c_air, weight * math.sin(math.atan(grade))


def resistance_force(speed: float, f_roll: float, c_air: float, f_grade: float) -> float:
    """Total resistance [N] opposing traction at vehicle speed ``speed`` [m/s] (math only)."""
    return f_roll * math.tanh(speed / V_EPS) + c_air * speed * abs(speed) + f_grade
