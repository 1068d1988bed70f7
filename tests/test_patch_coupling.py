"""The transient patch as the coupled run's contact model (``contact.model =
"transient_patch"``, torsim/run/patch_contacts.py): steady state, an independent integration,
bad input, the commit per accepted step, and the parameter hash of a vehicle without it.

Grid 10 × 20 (not the default) to keep each run short: these tests hold the coupling, not the
patch's discretisation (tests/test_transient_patch.py does that).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import fsolve

import torsim
from torsim.control.slip import ConstantTorque
from torsim.model.contact.patch import contact_patch, load_condition
from torsim.model.contact.patch_rail import PatchRail
from torsim.model.drivetrain import chain_matrices
from torsim.run.patch_contacts import PatchContacts

from .inprocess import assert_clean_error, invoke

GRID = [("contact.model", "transient_patch"), ("contact.patch_strips", 10)]
GRID += [("contact.patch_elements", 20)]


def _vehicle():
    return torsim.load_vehicle("br120", GRID)


def _constant_torque_run(factor: float, scenario_set: list):
    """A held-speed run of br120 with the patch under a constant motor torque of ``factor`` ×
    the initial torque (97 % of the patch's adhesion maximum at 20 km/h)."""
    vehicle = _vehicle()
    scenario = torsim.load_scenario("adhesion_step", scenario_set)
    m0 = torsim.Simulation(vehicle, scenario).initial_torque()
    sim = torsim.Simulation(vehicle, scenario, controller=ConstantTorque(factor * m0, 1e-3))
    return sim, sim.run(), m0


def test_held_speed_settles_to_the_patch_steady_force():
    """After a torque step down to 80 % (0.8 s: the drive train's 14 Hz swing decays to
    < 0.1 %), each wheel carries the patch's steady force (FASTSIM's state,
    TransientPatch.steady_force) at its own slip, and the two together the motor torque.
    Tolerance 0.3 %: the steady force is taken with the elements at FASTSIM's centres, the
    run's at any phase of their passage (the ripple of a few 0.1 % at 10 × 20)."""
    sim, result, m0 = _constant_torque_run(
        0.8, [("scenario.duration", 0.8), ("scenario.adhesion_drop", 0.0)]
    )
    end = result.data.iloc[-1]
    speed, r = sim.scenario.initial_speed, sim.vehicle.wheel.radius
    assert end["slip_velocity_right"] < 0.6 * result.data["slip_velocity_right"].iloc[0]
    for side in ("right", "left"):
        steady = sim.default_law.force(end[f"slip_velocity_{side}"], speed)
        assert end[f"force_{side}"] == pytest.approx(steady, rel=3e-3)
    total = (end["force_right"] + end["force_left"]) * r
    assert total == pytest.approx(0.8 * m0, rel=3e-3)


def _implicit_euler(sim, m0: float, h: float, drop_time: float, c1_left: float) -> np.ndarray:
    """The same drive train (its M, K, D) under a constant motor torque m0 [Nm], integrated
    by implicit Euler at the step h [s] with two standalone patches (the wheels' contacts),
    each advanced over every step at the step's end slip; the left rail's C1 falls to
    ``c1_left`` at ``drop_time``. Rows (t [s], F_right [N], F_left [N])."""
    vehicle, scenario = sim.vehicle, sim.scenario
    dtp = vehicle.drivetrain
    names, mass, stiff, damp = chain_matrices(dtp)
    angles, omega0, _ = sim._steady_state(m0)
    q = np.array([angles[n] for n in names])
    omega = np.full(len(names), omega0)
    wheels = (names.index(dtp.right_wheel), names.index(dtp.left_wheel))
    motor = names.index(dtp.motor)
    r, speed = vehicle.wheel.radius, scenario.initial_speed
    rail = PatchRail(
        contact_patch(vehicle.wheel), load_condition("article"), 10, 20, vehicle.contact.v_min
    )
    start = [rail.steady_state(omega0 * r - speed, speed) for _ in wheels]
    states = [state for state, _ in start]
    rows = [(0.0, *(force for _, force in start))]

    def residual(o, omega, q, c1):
        tau = np.zeros(len(names))
        tau[motor] = m0
        for k, i in enumerate(wheels):
            tau[i] -= r * rail.advance(states[k].copy(), o[i] * r - speed, speed, h, c1[k])
        return (mass @ (o - omega) / h + damp @ o + stiff @ (q + h * o) - tau) / 1e4

    for n in range(1, int(round(scenario.duration / h)) + 1):
        t = n * h
        c1 = (1.0, c1_left if t >= drop_time else 1.0)
        omega = fsolve(residual, omega, args=(omega, q, c1), xtol=1e-10)
        q = q + h * omega
        forces = [
            rail.advance(states[k], omega[i] * r - speed, speed, h, c1[k])
            for k, i in enumerate(wheels)
        ]
        rows.append((t, *forces))
    return np.array(rows)


def test_coupled_run_agrees_with_an_independent_implicit_euler():
    """A 70 % drop of the left rail at 5 ms under a constant torque (30 ms): the coupled run
    (Exudyn's generalized-α, the patch implicit through its trial step) against the drive
    train integrated here by implicit Euler at the same step with standalone patches. Both
    take the patch's step over h at the step's end slip; they differ in the drive train's
    integrator (generalized-α, ρ∞ = 0.9, against implicit Euler's O(h) damping of the
    180–307 Hz modes): measured 0.14 % (left) and 0.7 % (right wheel) of the left force's
    25 kN fall; tolerance 1.5 %."""
    drop = [("scenario.adhesion_drop", 0.7), ("scenario.adhesion_drop_time", 0.005)]
    sim, result, m0 = _constant_torque_run(1.0, [("scenario.duration", 0.03), *drop])
    ref = _implicit_euler(sim, m0, sim.scenario.step_size, 0.005, 0.3)
    data = result.data
    assert np.allclose(data["time"], ref[:, 0], atol=1e-9)
    fall = data["force_left"].iloc[0] - data["force_left"].min()
    assert fall > 0.5 * data["force_left"].iloc[0]  # the drop took the left wheel into sliding
    for column, i in (("force_right", 1), ("force_left", 2)):
        assert np.max(np.abs(data[column].to_numpy() - ref[:, i])) < 0.015 * fall, column


def test_patch_with_relaxation_is_one_clean_error():
    result = invoke(
        "simulate", "adhesion_step", "--set", "contact.model=transient_patch",
        "--set", "contact.transient=true",
    )  # fmt: skip
    assert_clean_error(result, "br120.toml", "contact.model", "contact.transient = false")


def test_stability_map_refuses_the_patch():
    """No state matrix of the patch (docs/contact.md): a clean refusal, not the law's map."""
    result = invoke("stability", "--set", "contact.model=transient_patch")
    assert_clean_error(result, "contact.model", "expected contact.model = 'law'")


def test_state_committed_once_per_accepted_step():
    """Every step evaluates the force several times (Newton, the Jacobian's differences) and
    commits once: after each accepted step but the last (no preStep follows it)."""
    sim, result, _ = _constant_torque_run(1.0, [("scenario.duration", 0.02)])
    contact, solver = result.metadata["contact"], result.metadata["solver"]
    assert solver["coupling"] == "python"
    assert solver["step_reductions"] == 0
    assert contact["patch_commits"] == solver["steps"] - 1
    assert contact["patch_recomputed"] == 0  # Newton's last evaluation is the accepted state


def test_commit_ignores_a_retried_step_and_recomputes_an_unmatched_one():
    """A retry (preStep again with the same start) commits nothing; a commit at a state no
    trial evaluated recomputes the step from the committed state."""
    rail = PatchRail(contact_patch(_vehicle().wheel), load_condition("article"), 10, 20)
    state, force = rail.steady_state(0.01, 5.0)
    patch = PatchContacts([state], [force])
    f, _ = patch.kernel(rail, 0)
    patch.begin(1e-4)
    trial = f(0.02, 5.0, 1.0)
    assert patch.states[0].u.tolist() == state.u.tolist()  # a trial leaves S_n alone
    patch.commit(1e-4, [0.02], 5.0)
    patch.commit(1e-4, [0.02], 5.0)  # a retried step starts at the same time
    assert (patch.commits, patch.recomputed) == (1, 0)
    patch.begin(2e-4)
    f(0.03, 5.0, 1.0)
    patch.commit(2e-4, [0.025], 5.0)  # accepted elsewhere than the last trial
    assert (patch.commits, patch.recomputed) == (2, 1)
    expected = rail.steady_state(0.01, 5.0)[0]
    rail.advance(expected, 0.02, 5.0, 1e-4, 1.0)
    assert patch.records[1][1] == trial
    assert rail.advance(expected, 0.025, 5.0, 1e-4, 1.0) == patch.records[2][1]


def test_vehicle_hash_leaves_the_patch_keys_out_unless_the_patch_runs():
    """A vehicle without the patch dumps (and hashes) as before the keys existed; with it the
    keys are in the tree, so its cases hash apart."""
    plain = torsim.load_vehicle("br120")
    assert not {"model", "patch_strips", "patch_elements"} & set(
        plain.model_dump(mode="json")["contact"]
    )
    assert {"model", "patch_strips"} <= set(plain.model_dump()["contact"])  # --set finds them
    other_grid = torsim.load_vehicle("br120", [("contact.patch_strips", 12)])
    assert other_grid.param_hash() == plain.param_hash()  # unused without the patch
    patch = _vehicle()
    assert patch.model_dump(mode="json")["contact"]["patch_elements"] == 20
    assert patch.param_hash() != plain.param_hash()


def test_four_wheelsets_each_carry_the_single_wheelset_patch():
    """br120_loco without load transfer at a held speed: four identical wheelsets on one rail,
    each its own patches (8 contacts in the table) — each wheelset's forces are the one
    wheelset's of br120 (the same drive train, load and controller) through the drop."""
    scenario = [("scenario.duration", 0.27), ("scenario.adhesion_drop", 0.7)]
    loco = torsim.load_vehicle("br120_loco", [("layout.load_transfer.model", "off"), *GRID])
    run = torsim.Simulation(loco, torsim.load_scenario("adhesion_step", scenario)).run()
    single = torsim.Simulation(_vehicle(), torsim.load_scenario("adhesion_step", scenario)).run()
    assert run.metadata["contact"]["patch_commits"] == run.metadata["solver"]["steps"] - 1
    for j in range(1, 5):
        for side in ("right", "left"):
            np.testing.assert_allclose(
                run.data[f"force_{side}.ws{j}"], single.data[f"force_{side}"], rtol=1e-6, atol=1e-3
            )
