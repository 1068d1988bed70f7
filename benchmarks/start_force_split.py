"""Figure for docs/contact.md: the right/left force split of open-loop starts over rolled distance."""
import numpy as np, matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from torsim.model.parameters import load_vehicle
from torsim.scenario import load_scenario
from torsim.simulation import Simulation
from torsim.model.contact import contact_patch
fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
for ax, tr in zip(axes, (False, True)):
    for T, col in ((10e3, "C0"), (20e3, "C1"), (30e3, "C2"), (35e3, "C3")):
        veh = load_vehicle('br120', [('control.kind', 'constant_torque'), ('control.torque', T), ('contact.transient', tr)])
        d = Simulation(veh, load_scenario('acceleration', [('duration', 10.0), ('output_step', 1e-3)])).run().data
        mean = 0.5 * (d.force_right + d.force_left)
        ax.plot(d.position, (d.force_right - d.force_left) / mean, col, lw=0.8, label=f"{T/1e3:.0f} kNm")
        if T == 10e3:
            x = d.position.to_numpy(); sel = (x > 0.2) & (x < 1.0)
            y = ((d.force_right - d.force_left) / mean).to_numpy()
            print(tr, 'fitted L', -1/np.polyfit(x[sel], np.log(np.abs(y[sel])), 1)[0])
    p = contact_patch(veh.wheel); r = veh.wheel.radius; k = veh.drivetrain.springs['wheelset_axle'].stiffness
    L = (p.relaxation_length if tr else 0) + r * r * 0.54 * p.kalker_stiffness / (2 * k)
    xs = np.linspace(0, 2, 200)
    ax.plot(xs, np.exp(-xs / L), 'k--', lw=1.2, label=f"exp(−x/L), L = {L*1e3:.0f} mm")
    ax.axhspan(-0.05, 0.05, color='0.85', zorder=0)
    ax.set_xlim(0, 2); ax.set_ylim(-1, 2)
    ax.set_xlabel("rolled distance x [m]"); ax.set_ylabel("(F_R − F_L) / mean")
    ax.set_title("transient creep" if tr else "steady law")
    ax.legend(fontsize=8)
fig.suptitle("Open-loop starts from halt (article rail): the axle's wind-up spreads over both wheels by rolling")
fig.tight_layout()
fig.savefig("docs/figures/start_force_split.png", dpi=110)
