"""The per-sample load update on floats (AxleLoads.sample_loads) against the array form
(AxleLoads.loads): the same wheel loads to the last bit (the sampler's speed-up must not
change a result)."""

from __future__ import annotations

import numpy as np

from torsim.config.parameters import load_vehicle
from torsim.config.scenario import load_scenario
from torsim.model.axle_loads import axle_loads
from torsim.model.wheelsets import vehicle_wheelsets


def test_sample_loads_are_the_array_loads_bit_for_bit():
    veh, sc = load_vehicle("br120_loco"), load_scenario("acceleration")
    transfer = axle_loads(veh, sc, vehicle_wheelsets(veh))
    assert transfer is not None and transfer.count == 4
    rng = np.random.default_rng(7)
    for _ in range(2000):
        forces = (rng.normal(size=8) * 10.0 ** rng.uniform(1, 5, size=8)).tolist()
        accel, speed = float(rng.normal()), float(rng.uniform(0, 60))
        traction = np.array([forces[2 * j] + forces[2 * j + 1] for j in range(4)])
        expected = transfer.loads(traction, accel, speed).tolist()
        assert transfer.sample_loads(forces, accel, speed) == expected
