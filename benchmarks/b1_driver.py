"""B1 in a process of its own (benchmarks/trees.py): the tree under test is the one on
``PYTHONPATH``. Prints ``torsim.__file__``, then times the whole ``Simulation(...).run()`` of
the 20 s acceleration scenario once per line read from stdin, one JSON line each.

Only the public API both the current code and a baseline have is used: ``load_vehicle``,
``load_scenario``, ``Simulation(vehicle, scenario).run()`` and ``result.summary()``.
"""

import json
import sys
import time

import torsim
from torsim import Simulation, load_scenario, load_vehicle  # the public names: in every tree


def main() -> None:
    vehicle = load_vehicle()
    # lazy imports and first-run costs of the process, outside the timing
    Simulation(vehicle, load_scenario("acceleration", [("duration", 0.05)])).run()
    print(json.dumps({"torsim_file": torsim.__file__}), flush=True)
    scenario = load_scenario("acceleration")
    for _ in sys.stdin:
        start = time.perf_counter()
        result = Simulation(vehicle, scenario).run()
        wall = time.perf_counter() - start
        s = result.summary()
        keys = ("speed_end_kmh", "max_total_tangential_force_kn", "controller_switches")
        out = {
            "wall_s": wall,
            **{k: s[k] for k in keys},
            "torque_peak_nm": s["axle_torque_peak_nm"],
        }
        print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
