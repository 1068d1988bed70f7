"""A whole-vehicle test ride per wheelset under test: the traction demand that holds one
wheelset at its adhesion limit, at rest, until its water arrives.

Why (measured on br120_loco, docs/vehicle_simulation.md, "The campaign loco_wet_intervals"):
on dry rail Schwartz's slip control does not rest at the adhesion maximum — its ramp
(k_P Δa / r ≈ 5.9 kNm/s) carries the wheelset past the maximum within ~0.5 s of reaching 97 %,
and on the falling branch of the dry rail's curve the axle swings up to ~50 kNm within a second
(the single wheelset as well: the wet_ride scenario therefore lets the water arrive 0.25 s after
the start). A wheelset rests at its limit only where the driver's traction set value caps the
controller's set value just below its maximum (the release of speed increase, torsim/control/
slip.py, item 4). On the locomotive the axle-load transfer gives each wheelset a maximum of its
own (−16 … +16 % of the static load at full traction), and the water sprayed ahead of
wheelset 1 reaches wheelset k seconds later, so one traction demand holds one wheelset at its
limit: the ride is run once per wheelset under test, with the traction demand set for it — as
a test engineer sets the tractive effort so that the instrumented (measurement) wheelset works
at its adhesion limit.

The demand is ``utilisation`` × the wheelset's adhesion maximum at the wheel load it has when
its water arrives: the wheelsets ahead of it are then on the first wet section (each carrying
its adhesion maximum there: directly driven wheel's rail dry, the sprayed rail at the first
interval's wetness), those behind it on dry rail at the demand or at their own maximum,
whichever is lower. Why that load: traction lost in the water ahead lowers the drawbar pull
and, in the rear bogie, the bogie's pitch moment, so a rear wheelset's load — and its maximum —
falls by up to ~3 % before its own water arrives (measured: at 98 % of its maximum at the
start, wheelset 4 passed its maximum before its water); held to its maximum at that load, it
rests until then.

The water is the spraying's ``wetness`` on the first interval (scatter applied); a spraying
with a named ``condition`` or a ``rolled_over_recovery`` is not modelled here (the wheelsets
ahead are then taken at the first interval's wetness as sprayed).
"""

from __future__ import annotations

import numpy as np

from torsim.config.parameters import Vehicle
from torsim.config.scenario import Scenario, wetness_factor
from torsim.model.contact.patch import adhesion_maximum
from torsim.run.coupling import ScaledLaw
from torsim.run.simulation import Simulation

UTILISATION = 0.975  # [-] inside the selection's 0.97 … 1.0 (torsim.analysis.events.EventSelection)


def traction_demand_at_limit(
    vehicle: Vehicle, scenario: Scenario, wheelset: int, utilisation: float = UTILISATION
) -> float:
    """The driver's traction set value [N] (the scenario's ``traction_force``, for the
    vehicle's ``train.driven_axles``) that holds ``wheelset`` (index, 0 = wheelset 1) at
    ``utilisation`` of its adhesion maximum when the first wet section reaches it (module
    docstring: the loads at that moment, the fixed point of the loads and the forces)."""
    sim = Simulation(vehicle, scenario)
    ws, v0, patch = sim.wheelsets, scenario.initial_speed, sim.patch
    sides = _first_interval_c1(scenario)

    def maxima(forces: np.ndarray, wet: np.ndarray) -> np.ndarray:
        loads = (
            sim.axle_loads.loads(forces, 0.0, v0)
            if sim.axle_loads is not None
            else np.asarray(ws.loads, dtype=float)
        )
        out = []
        for j in range(ws.count):
            laws = sim._initial_laws(j)
            if wet[j]:
                laws = [(law, c1 * sides[k]) for k, (law, c1) in enumerate(laws)]
            scaled = [(ScaledLaw(law, loads[j] / patch.load), c1) for law, c1 in laws]
            out.append(adhesion_maximum(scaled, v0, refine=True)[1])
        return np.array(out)

    wet = np.arange(ws.count) < wheelset  # the wheelsets ahead are in the water
    forces = np.full(ws.count, scenario.traction_force / vehicle.train.driven_axles)
    demand = 0.0
    for _ in range(50):
        fmax = maxima(forces, wet)
        new = utilisation * fmax[wheelset]
        forces = np.where(wet, fmax, np.minimum(fmax, new))
        if abs(new - demand) <= 1e-6 * new:
            break
        demand = new
    return float(new * vehicle.train.driven_axles)


def _first_interval_c1(scenario: Scenario) -> tuple[float, float]:
    """C1 [-] of the (right, left) rail on the first wet section of the spraying."""
    sp = scenario.spraying
    if sp is None:
        return (1.0, 1.0)
    levels = sp.wetness_levels()
    right, left = (
        wetness_factor(levels[rail][0]) if rail in levels else 1.0 for rail in ("right", "left")
    )
    return (right, left)
