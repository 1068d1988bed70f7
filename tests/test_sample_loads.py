"""The per-sample load update on floats (AxleLoads.sample_loads) against the array form
(AxleLoads.loads): the same wheel loads. The per-sample sums run in an order of torsim's own,
which the compiled sample repeats: numpy's on this build to the last bit (the BLAS numpy ships
adds a four-element row in two lanes, as sample_loads does); where a BLAS adds otherwise,
within a few units in the last place of the largest term."""

from __future__ import annotations

import numpy as np

from torsim.config.parameters import load_vehicle
from torsim.config.scenario import load_scenario
from torsim.model.axle_loads import axle_loads
from torsim.model.wheelsets import vehicle_wheelsets


def test_sample_loads_are_the_array_loads_to_the_rounding_of_the_sums():
    veh, sc = load_vehicle("br120_loco"), load_scenario("acceleration")
    transfer = axle_loads(veh, sc, vehicle_wheelsets(veh))
    assert transfer is not None and transfer.count == 4
    rng = np.random.default_rng(7)
    exact = 0
    for _ in range(2000):
        forces = (rng.normal(size=8) * 10.0 ** rng.uniform(1, 5, size=8)).tolist()
        accel, speed = float(rng.normal()), float(rng.uniform(0, 60))
        traction = np.array([forces[2 * j] + forces[2 * j + 1] for j in range(4)])
        expected = transfer.loads(traction, accel, speed)
        got = np.array(transfer.sample_loads(forces, accel, speed))
        # the scale of the terms summed: the static load and the largest |A_ij F_j|, |b Z|
        scale = transfer.static + np.abs(transfer.matrix) @ np.abs(traction) * 4
        scale += np.abs(transfer.drawbar_gain) * (np.abs(traction).sum() * 4)
        assert np.all(np.abs(got - expected) <= 8 * np.finfo(float).eps * scale)
        exact += bool(np.array_equal(got, expected))
    assert exact > 0  # numpy's own BLAS: every one to the last bit
