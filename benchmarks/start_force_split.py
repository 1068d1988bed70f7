"""The figure docs/figures/start_force_split.png (docs/contact.md, "Starting from halt").

Open-loop starts from halt at 10/20/30/35 kNm on the article's rail, steady law and transient
creep: the right/left force split (F_R − F_L)/mean over the rolled distance, beside
exp(−x/L) with L = σ + r² C/(2 k_axle), C = ½(kA + kS) G a b c11 (Polach's initial slope).

    .venv/bin/python -m benchmarks.start_force_split
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

from torsim.config.parameters import load_vehicle
from torsim.config.scenario import load_scenario
from torsim.model.contact.patch import contact_patch, resolve_condition
from torsim.run.simulation import Simulation

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

OUT = Path(__file__).parent.parent / "docs" / "figures" / "start_force_split.png"
TORQUES = (10e3, 20e3, 30e3, 35e3)  # [Nm], wheel side


def decay_length(vehicle, transient: bool) -> float:
    """L = σ + r² C / (2 k_axle) [m] (docs/contact.md)."""
    patch = contact_patch(vehicle.wheel)
    cond = resolve_condition(vehicle.contact)
    slope = 0.5 * (cond.k_a + cond.k_s) * patch.kalker_stiffness
    k_axle = vehicle.drivetrain.springs[vehicle.drivetrain.axle].stiffness
    sigma = patch.relaxation_length if transient else 0.0
    return sigma + vehicle.wheel.radius**2 * slope / (2.0 * k_axle)


def main() -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, transient in zip(axes, (False, True), strict=True):
        for torque in TORQUES:
            sets = [
                ("control.kind", "constant_torque"),
                ("control.torque", torque),
                ("contact.transient", transient),
            ]
            veh = load_vehicle("br120", sets)
            sc = load_scenario("acceleration", [("duration", 10.0), ("output_step", 1e-3)])
            d = Simulation(veh, sc).run().data
            mean = 0.5 * (d["force_right"] + d["force_left"])
            split = (d["force_right"] - d["force_left"]) / mean
            ax.plot(d["position"], split, lw=0.8, label=f"{torque / 1e3:.0f} kNm")
        length = decay_length(veh, transient)
        x = np.linspace(0.0, 2.0, 200)
        ax.plot(
            x, np.exp(-x / length), "k--", lw=1.2, label=f"exp(−x/L), L = {length * 1e3:.0f} mm"
        )
        ax.axhspan(-0.05, 0.05, color="0.85", zorder=0)
        ax.set_xlim(0.0, 2.0)
        ax.set_ylim(-1.0, 2.0)
        ax.set_xlabel("rolled distance x [m]")
        ax.set_ylabel("(F_R − F_L) / mean")
        ax.set_title("transient creep" if transient else "steady law")
        ax.legend(fontsize=8)
    fig.suptitle("Open-loop starts from halt (article rail): the axle's wind-up spreads by rolling")
    fig.tight_layout()
    fig.savefig(OUT, dpi=110)
    print("written to", OUT)


if __name__ == "__main__":
    main()
