"""Axle-load transfer in the time domain: each wheel's normal load Q from the forces of the
previous controller sample (torsim/model/load_transfer.py has the pitch balance, its formula
and sources; docs/locomotive.md).

The quasi-static balance is algebraic and linear, Q = Q_static + A F + b Z + c a
(``transfer_matrix``): F the tangential force per wheelset [N], Z the drawbar pull [N], a the
vehicle acceleration [m/s²]. It is evaluated at every controller sample t_k from the contact
forces of the last force evaluation of the step before (the coupling's ``contact_forces``) and
held over the sample (1 ms) like the set value: a lag of one sample, short beside the pitch
motions it stands for (carbody and bogie pitch ≥ ~0.1 s, docs/locomotive.md) — the
quasi-static model itself assumes those are much faster than the traction's changes.

Drawbar pull: Z = Σ F − m_vehicle a − R m_vehicle / m_train (``drawbar_pull``), with the
train's resistance R at the vehicle speed; with a held speed a = 0.
"""

from __future__ import annotations

import numpy as np

from torsim.model.resistance import resistance_coefficients, resistance_force


class AxleLoads:
    """Q per wheelset from the previous sample's forces (module docstring)."""

    def __init__(self, vehicle, scenario, wheelsets):
        from torsim.model.load_transfer import drawbar_pull, transfer_matrix

        self.layout = vehicle.layout
        self.matrix, self.drawbar_gain, self.accel_gain = transfer_matrix(self.layout)
        self.static = np.asarray(wheelsets.loads, dtype=float)
        self.train_mass = vehicle.train.mass
        self.per_axle = resistance_coefficients(vehicle.train, scenario.grade)
        self.axles = vehicle.train.driven_axles
        self._drawbar = drawbar_pull
        self.count = wheelsets.count
        # the per-sample path (``sample_loads``) in plain floats: the values of ``loads`` on
        # numpy's arrays, the sums in an order of its own (its docstring)
        self._static = self.static.tolist()
        self._drawbar_gain = np.broadcast_to(self.drawbar_gain, self.static.shape).tolist()
        self._accel_gain = np.broadcast_to(self.accel_gain, self.static.shape).tolist()
        self._rows = self.matrix.tolist()  # A's rows
        self._share = self.layout.mass / self.train_mass
        self._mass = self.layout.mass
        drawbar_pull(0.0, 0.0, self.layout, self.train_mass, 0.0)  # its mass check, once

    def drawbar(self, total: float, acceleration: float, speed: float) -> float:
        """Z [N] at total tangential force ``total`` [N], a [m/s²], V [m/s]."""
        resistance = resistance_force(speed, *self.per_axle) * self.axles
        return self._drawbar(total, acceleration, self.layout, self.train_mass, resistance)

    def loads(self, traction: np.ndarray, acceleration: float, speed: float) -> np.ndarray:
        """Q per wheelset [N] (each of its two wheels) at tangential forces ``traction``
        per wheelset [N], a [m/s²], V [m/s]."""
        z = self.drawbar(float(traction.sum()), acceleration, speed)
        return (
            self.static
            + self.matrix @ traction
            + self.drawbar_gain * z
            + self.accel_gain * acceleration
        )

    def sample_loads(self, forces: list, acceleration: float, speed: float) -> list[float]:
        """:meth:`loads` at a controller sample from the coupling's ``forces`` per contact [N]
        (two per wheelset, in the contact table's order), as a list of floats.

        Why not numpy: on four-element arrays each numpy operation costs more than the
        arithmetic; the per-sample Python work grows with N (issue 22). The order of the sums
        is fixed here, so that the compiled sample (torsim/run/native/_coupling.cpp,
        ``sample_loads``) repeats it bit for bit: Σ F left to right, as numpy sums four
        elements; each row of A F as two interleaved partial sums (even and odd j, left to
        right) added at the end, as the BLAS numpy ships with (OpenBLAS, two SIMD lanes)
        computes a four-element row — :meth:`loads`' values to the last bit on that build
        (tests/test_sample_loads.py), an order of torsim's own everywhere."""
        traction = [forces[k] + forces[k + 1] for k in range(0, 2 * self.count, 2)]
        total = 0.0
        for f in traction:
            total += f
        resistance = resistance_force(speed, *self.per_axle) * self.axles
        z = total - self._mass * acceleration - resistance * self._share
        out = []
        for s, row, b, c in zip(
            self._static, self._rows, self._drawbar_gain, self._accel_gain, strict=True
        ):
            even = odd = 0.0
            for j in range(0, len(row), 2):
                even += row[j] * traction[j]
            for j in range(1, len(row), 2):
                odd += row[j] * traction[j]
            out.append(s + (even + odd) + b * z + c * acceleration)
        return out


def axle_loads(vehicle, scenario, wheelsets) -> AxleLoads | None:
    """The load update of a vehicle whose layout asks for load transfer, else None."""
    layout = getattr(vehicle, "layout", None)
    if layout is None or layout.load_transfer.model == "off" or wheelsets.count < 2:
        return None
    return AxleLoads(vehicle, scenario, wheelsets)
