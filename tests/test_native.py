"""The compiled coupling (torsim/native): Exudyn calls it without Python, and it gives the
Python coupling's results bit for bit — every built-in law, steady and transient creep, with a
moving and a held vehicle, on a track with sections and C1 steps.

Why bit-identity can be asked for: the C++ functions do the Python closures' floating-point
operations in the same order and call the same C library functions (exp, atan, sqrt, tanh, cos,
sin; CPython's math module calls them too), built without fused multiply-adds."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
import pytest

from torsim.config.parameters import load_vehicle
from torsim.config.scenario import Scenario, load_scenario
from torsim.control.motor import PT2Motor
from torsim.errors import SimulationFailed
from torsim.model.contact.laws import make_contact_law
from torsim.model.contact.patch import PolachLaw, contact_patch, resolve_condition
from torsim.run import native
from torsim.run.coupling import coupling_layout
from torsim.run.native.coupling import NativeCoupling, law_spec
from torsim.run.simulation import Simulation

ext = pytest.importorskip("torsim.run.native._coupling", reason="the extension was not built")


def test_exudyn_calls_the_compiled_function_itself():
    """Called from Python, the slot functions refuse (MainSystem is no registered type), so a
    solve that succeeds with them has not gone through Python; the probe's solve matches the
    same system with a Python function (torsim.run.native.status does exactly this)."""
    with pytest.raises(TypeError):
        ext.coupling_forces(None, 0.0, 0, [0.0] * 4, [0.0] * 4)
    with pytest.raises(TypeError):
        ext.coupling_jacobian(None, 0.0, 0, [0.0] * 4, [0.0] * 4, 0.0, 1.0)
    with pytest.raises(TypeError):
        ext.gate_pre_step(None, 0.0)
    assert native._probe(ext) is None
    assert native.status() == (True, "compiled")


def test_a_run_takes_the_compiled_forces_jacobian_and_gate():
    """In a run, the compiled forces and Jacobian are evaluated (their counters grow while
    Exudyn solves, read from the gate's progress call) and the coupling is reported in the
    metadata."""
    counts = []
    sim = Simulation(load_vehicle(), load_scenario("acceleration", [("duration", 0.25)]))
    result = sim.run(progress=lambda t: counts.append((ext.evaluations(), ext.jacobians())))
    assert result.metadata["solver"]["coupling"] == "compiled"
    (forces, _), (forces_end, jacobians) = counts[0], counts[-1]
    assert len(counts) >= 2 and forces > 0 and forces_end > forces
    assert forces_end / (0.2 / 1e-4) > 2.0  # Newton's ~3 evaluations a step, all compiled
    assert jacobians > 0  # Exudyn's Jacobian (renewed rarely in this quiet start): compiled


def _pair(vehicle, scenario):
    py = Simulation(vehicle, scenario, coupling="python").run()
    cc = Simulation(vehicle, scenario).run()
    assert py.metadata["solver"]["coupling"] == "python"
    assert cc.metadata["solver"]["coupling"] == "compiled"
    return py, cc


def _sections(scenario: Scenario) -> Scenario:
    """``scenario`` with a wet section on the left rail and an adhesion step on the right: the
    track lookup's sections (by position) and steps (by time) both act."""
    data = scenario.model_dump()
    data["sections"] = [
        {"start": 0.02, "end": 0.2, "wheel": "left", "condition": "wet", "mu_factor": 1.0},
        {"start": 0.2, "end": 9.0, "wheel": "both", "mu_factor": 0.8},
    ]
    data["adhesion_drop"], data["adhesion_drop_time"] = 0.2, 0.1
    data["adhesion_drop_wheel"] = "right"
    return Scenario.model_validate(data)


DURATION_REDUCED = 0.2  # [s]: two reductions at the nominal step by then

CASES = [
    pytest.param(law, transient, held, id=f"{law}-{'transient' if transient else 'steady'}-{held}")
    for law in ("polach", "fastsim", "kalker")
    for transient in (False, True)
    for held in ("moving", "held")
]


@pytest.mark.parametrize(("law", "transient", "held"), CASES)
def test_compiled_results_are_the_python_results_bit_for_bit(law, transient, held):
    veh = load_vehicle("br120", [("contact.law", law), ("contact.transient", transient)])
    if held == "moving":  # from 1 m/s, so that the train passes the sections
        base = load_scenario("acceleration", [("duration", 0.3), ("initial_speed_kmh", 3.6)])
    else:
        base = load_scenario("adhesion_step", [("duration", 0.3)])
    py, cc = _pair(veh, _sections(base))
    pd.testing.assert_frame_equal(py.data, cc.data, check_exact=True)
    assert py.metadata["solver"]["step_reductions"] == cc.metadata["solver"]["step_reductions"]
    assert py.data["position"].iloc[-1] > 0.2  # the sections were passed


@pytest.mark.parametrize("transient", [False, True], ids=["steady", "transient"])
@pytest.mark.parametrize("scenario", ["acceleration", "wet_ride"])
def test_four_wheelsets_with_load_transfer_are_identical(scenario, transient):
    """The class 120 locomotive (four wheelsets, two controller groups, axle-load transfer:
    each contact's law scaled to its load, the loads from the last compiled forces): moving on
    a dry rail, and held on the sprayed sections that reach each wheelset at its offset."""
    veh = load_vehicle("br120_loco", [("contact.transient", transient)])
    py, cc = _pair(veh, load_scenario(scenario, [("duration", 0.3)]))
    pd.testing.assert_frame_equal(py.data, cc.data, check_exact=True)
    assert py.summary() == {**cc.summary(), "wall_time_s": py.summary()["wall_time_s"]}


def test_four_wheelsets_on_their_own_rails_are_identical():
    """Each wheelset finds the rail as the ones before it left it (rolled-over recovery: one
    adhesion profile per wheelset, two tracks each in the extension)."""
    veh = load_vehicle("br120_loco")
    sc = load_scenario("wet_ride", [("duration", 0.5), ("spraying.rolled_over_recovery", 0.5)])
    py, cc = _pair(veh, sc)
    pd.testing.assert_frame_equal(py.data, cc.data, check_exact=True)


def test_the_wet_ride_and_a_step_reduction_are_identical():
    """The test ride's sprayed sections on a held vehicle, and a start at standstill where
    Newton needs the step reduction (the compiled gate counts the retries as Python does)."""
    veh = load_vehicle()
    py, cc = _pair(veh, load_scenario("wet_ride", [("duration", 0.6)]))
    pd.testing.assert_frame_equal(py.data, cc.data, check_exact=True)
    # 30 kNm at standstill: Newton fails at the adhesion limit (tests/test_simulation.py)
    veh = load_vehicle("br120", [("control.kind", "constant_torque"), ("control.torque", 30e3)])
    py, cc = _pair(veh, load_scenario("acceleration", [("duration", DURATION_REDUCED)]))
    pd.testing.assert_frame_equal(py.data, cc.data, check_exact=True)
    reductions = py.metadata["solver"]["step_reductions"]
    assert reductions > 0 and cc.metadata["solver"]["step_reductions"] == reductions


JACOBIAN_CASES = [
    pytest.param(vehicle, law, transient, held, id=f"{vehicle}-{law}-{transient}-{held}")
    for vehicle in ("br120", "br120_loco")
    for law in ("polach", "fastsim", "kalker")
    for transient in ("steady", "transient")
    for held in ("moving", "held")
]


@pytest.mark.parametrize(("vehicle", "law", "transient", "held"), JACOBIAN_CASES)
def test_the_compiled_jacobian_is_the_python_jacobian_element_by_element(
    vehicle, law, transient, held
):
    """The compiled Jacobian (and forces) against the Python coupling's, matrix element by
    matrix element, at many random states: slips of both signs up to gross sliding, creepage
    states, speeds down to standstill, times and positions across the C1 steps and sections
    (each contact's law looked up at its offset), Exudyn's factor f_qt; on the locomotive with
    random wheel loads (λ, κ per contact: the load-scaled laws), on br120 at the static load."""
    veh = load_vehicle(
        vehicle, [("contact.law", law), ("contact.transient", transient == "transient")]
    )
    base = "acceleration" if held == "moving" else "adhesion_step"
    sim = Simulation(veh, _sections(load_scenario(base, [("duration", 0.1)])), coupling="python")
    model = sim._build()
    python = model.coupling
    sc, ws = sim.scenario, sim.wheelsets
    layout = coupling_layout(ws.offsets, bool(sc.hold_speed), sim.creep is not None)
    hold = sc.initial_speed if sc.hold_speed else None
    compiled = NativeCoupling(
        veh.wheel.radius, sim.profiles, model.motors, model.resistance, layout, hold, sim.creep,
        model.wheel_loads,
    )  # fmt: skip
    assert native.claim()
    try:
        compiled.install()
        assert compiled.functions.jacobian is ext.coupling_jacobian
        rng = np.random.default_rng(7)
        loads, static = model.wheel_loads, sim._patch_loads()
        n, r = layout.size, veh.wheel.radius
        for sample in range(300):
            if loads is not None and sample % 10 == 0:  # new loads, as at a controller sample
                loads.set(static * rng.uniform(0.7, 1.3, len(static)), static)
                compiled.set_loads()
            t = float(rng.choice([0.0, 0.05, 0.099, 0.1, 0.1001, 0.5])) + 1e-4 * sample
            speed = float(rng.choice([0.0, 1e-3, 0.3, 1.0, 8.0, 30.0]))
            q = rng.uniform(-1.0, 1.0, n)
            q_t = speed / r + rng.normal(0.0, rng.choice([1e-3, 0.05, 2.0, 30.0]), n)
            if layout.vehicle >= 0:
                q[layout.vehicle] = rng.uniform(-0.5, 10.0)  # across the sections
                q_t[layout.vehicle] = speed
            for c in layout.contacts.creep:  # creepage states, small to saturated
                if c >= 0:
                    q_t[c] = rng.normal(0.0, rng.choice([1e-4, 5e-3, 0.2]))
            f_qt = float(rng.choice([1.0, 0.37, 2.5e3]))
            qs, qts = q.tolist(), q_t.tolist()
            want = np.array(python.jacobian(None, t, 0, qs, qts, 0.0, f_qt))
            got = ext.jacobian(t, qs, qts, f_qt)
            assert got.shape == want.shape == (n, n)
            mismatch = np.argwhere(~((got == want) | (np.isnan(got) & np.isnan(want))))
            assert mismatch.size == 0, f"entries {mismatch[:5].tolist()} differ at t={t}"
            assert ext.forces(t, qs, qts) == python.forces(None, t, 0, qs, qts)
    finally:
        native.release()


@pytest.mark.parametrize("name", ["polach", "fastsim", "kalker"])
def test_each_compiled_law_is_the_python_closure_bit_for_bit(name):
    """The law kernels alone, over slip, speed, creepage and C1 (zero, both signs, beyond
    FASTSIM's table), against the closures the Python coupling calls."""
    veh = load_vehicle()
    patch = contact_patch(veh.wheel)
    law = make_contact_law(name, patch, resolve_condition(veh.contact), veh.contact)
    ext.configure(
        4, 3, math.inf, 0.625, (1.0, 2.0, 3.0), 0.01, None, [law_spec(law)],
        [([-math.inf], [0], [1.0], [-math.inf], [1.0])] * 2,
        [(1, -1, 0, 0.0, 0), (2, -1, 1, 0.0, 0)], [(0, 1.0, 1.0)],
    )  # fmt: skip
    rng = np.random.default_rng(1)
    slips = np.concatenate([[0.0, -0.0, 1e-9, -1e-9, 40.0, -40.0], rng.normal(0, 0.5, 300)])
    speeds = np.concatenate([[0.0, 0.1, 60.0], rng.uniform(-5, 40, 50)])
    for c1 in (1.0, 0.35, 0.0):
        for v in speeds:
            for w in slips:
                assert ext.law_steady(0, w, v, c1) == law.fast_force(w, v, c1)
                xi = w / math.sqrt(v * v + 0.01)
                assert ext.law_creep(0, xi, w, c1) == law.fast_creep_force(xi, w, c1)
    for v in speeds:
        assert ext.resistance(v) == 1.0 * math.tanh(v / 0.01) + 2.0 * v * abs(v) + 3.0
    ext.release()


def test_the_compiled_pt2_sample_is_the_python_pt2_bit_for_bit():
    """The controller sample's PT2 work in the extension (the state at t_k evaluated once for
    the measured torque and the new set value) against PT2Motor's torque and set_value, over a
    random sequence of samples and set values; the final state is the Python motor's."""
    veh = load_vehicle()
    motor = PT2Motor(veh.motor, 12e3)
    law = make_contact_law(
        "polach", contact_patch(veh.wheel), resolve_condition(veh.contact), veh.contact
    )
    ext.configure(
        4, 3, math.inf, 0.625, (0.0, 0.0, 0.0), 0.01, None, [law_spec(law)],
        [([-math.inf], [0], [1.0], [-math.inf], [1.0])] * 2,
        [(1, -1, 0, 0.0, 0), (2, -1, 1, 0.0, 0)], [(0, motor.sigma, motor.wd)],
    )  # fmt: skip
    ext.set_motor(0, motor.t0, motor.m_set, motor.c_cos, motor.c_sin)
    rng = np.random.default_rng(3)
    for k in range(1, 2000):
        t_k = k * 1e-3 + float(rng.choice([0.0, 3e-5]))  # on the grid, and after a reduction
        assert ext.sample_motors(t_k) == [motor.torque(t_k)]
        value = float(rng.choice([0.0, -5e3, 30e3, rng.uniform(-40e3, 40e3)]))
        motor.set_value(t_k, value)
        assert ext.set_values(t_k, [value]) == [motor.c_cos, motor.c_sin]
        assert ext.motor_torque(0, t_k + 4e-4) == motor.torque(t_k + 4e-4)
    assert ext.motor_states() == [(motor.t0, motor.m_set, motor.c_cos, motor.c_sin)]
    ext.release()


def test_a_run_away_is_reported_alike_by_either_coupling():
    """The compiled sensors' run-away check names the same wheel at the same time and slip as
    the Python one (60 kNm on every axle of the locomotive exceeds what the rails carry)."""
    veh = load_vehicle(
        "br120_loco", [("control.kind", "constant_torque"), ("control.torque", 60e3)]
    )
    sc = load_scenario("acceleration", [("duration", 1.5)])
    messages = []
    for coupling in ("python", "auto"):
        with pytest.raises(SimulationFailed, match="wheel ran away at t = ") as failed:
            Simulation(veh, sc, coupling=coupling).run()
        messages.append(str(failed.value))
    assert messages[0] == messages[1] and messages[0].startswith("ws1 right wheel")


def test_an_extension_from_older_sources_runs_the_python_coupling(monkeypatch):
    """A build without one of the functions torsim calls (an editable install whose sources
    were updated, not rebuilt) is not used: the Python coupling runs and the reason says so."""
    monkeypatch.setattr(native, "_status", None)
    monkeypatch.delattr(ext, "coupling_jacobian")
    ok, reason = native.status()
    assert not ok and reason == "its compiled coupling is out of date (no coupling_jacobian)"


def test_a_law_of_ones_own_runs_the_python_coupling_without_a_word():
    veh = load_vehicle()

    class Mine(PolachLaw):  # a subclass may change anything: not a built-in
        pass

    sc = load_scenario("acceleration", [("duration", 0.05)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = Simulation(veh, sc, contact_law=lambda p, c, k: Mine(p, c, k.v_min)).run()
    assert result.metadata["solver"]["coupling"] == "python"


def test_unavailable_compiled_coupling_runs_python_and_says_so_once(monkeypatch):
    monkeypatch.setattr(native, "_status", (False, "its compiled coupling is not built"))
    monkeypatch.setattr(native, "_said", False)
    veh, sc = load_vehicle(), load_scenario("acceleration", [("duration", 0.05)])
    with pytest.warns(RuntimeWarning, match="Python coupling: its compiled coupling is not built"):
        first = Simulation(veh, sc).run()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        second = Simulation(veh, sc).run()
    assert {first.metadata["solver"]["coupling"], second.metadata["solver"]["coupling"]} == {
        "python"
    }


def test_an_error_in_the_controller_under_the_compiled_gate_is_raised():
    """An exception in the Python controller, called from the compiled gate, stops the solve
    and is raised as it would be from the Python preStep."""
    veh, sc = load_vehicle(), load_scenario("acceleration", [("duration", 0.05)])
    sim = Simulation(veh, sc)

    def broken(m):
        raise ZeroDivisionError("controller")

    sim.controller.step = broken
    with pytest.raises(ZeroDivisionError, match="controller"):
        sim.run()
    assert native.claim()  # the slot was given back
    native.release()
