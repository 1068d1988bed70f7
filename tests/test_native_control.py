"""The compiled controller sample (torsim/run/native/control.py, ``control_sample`` in
_coupling.cpp): the built-in controllers and the axle-load balance in C++ give the Python
sample's results bit for bit — Schwartz's slip control through its switches, the speed hold,
the constant torque, one controller per axle and one per bogie (the group's fastest rotor), with
and without load transfer — and every other controller keeps the Python sample.

Both sides run the compiled coupling; ``TORSIM_CONTROL=python`` selects the Python sample
(tests/test_native.py holds the compiled coupling against the Python one, the compiled sample
included)."""

from __future__ import annotations

import pandas as pd
import pytest

from torsim.config.parameters import DATA_DIR, load_vehicle
from torsim.config.scenario import load_scenario
from torsim.control.slip import SchwartzSlipControl
from torsim.run.native import control
from torsim.run.simulation import Simulation

pytest.importorskip("torsim.run.native._coupling", reason="the extension was not built")

SCHWARTZ_STATE = ("branch", "speed_set", "accel", "accel_stored", "peak", "prev_speed", "smooth")


def _both(monkeypatch, vehicle, scenario):
    """(Python sample, compiled sample) of one run: the Results and the simulations."""
    out = []
    for mode in ("python", "compiled"):
        monkeypatch.setenv(control.ENV, mode)
        sim = Simulation(vehicle, scenario)
        out.append((sim.run(), sim))
        assert out[-1][0].metadata["solver"]["coupling"] == "compiled"
    return out


def _per_bogie(tmp_path):
    """br120_loco with one controller per bogie (two motors on one set value)."""
    text = (DATA_DIR / "br120_loco.toml").read_text()
    text = text[: text.index("[layout.drives.ws1]")] + text[text.index("[layout.load_transfer]") :]
    text = text.replace(
        "[layout.load_transfer]",
        '[layout.drives.front]\nwheelsets = ["ws1", "ws2"]\n'
        '[layout.drives.rear]\nwheelsets = ["ws3", "ws4"]\n\n[layout.load_transfer]',
    )
    path = tmp_path / "per_bogie.toml"
    path.write_text(text)
    return load_vehicle(str(path))


@pytest.mark.parametrize("groups", ["per_axle", "per_bogie"])
def test_schwartz_with_load_transfer_is_the_python_sample_bit_for_bit(
    monkeypatch, tmp_path, groups
):
    """The locomotive on the sprayed rail: the slip control switches (both branches), the
    loads follow the forces; every column, the summary and the controllers' final states."""
    veh = load_vehicle("br120_loco") if groups == "per_axle" else _per_bogie(tmp_path)
    (py, py_sim), (cc, cc_sim) = _both(
        monkeypatch, veh, load_scenario("wet_ride", [("duration", 0.6)])
    )
    pd.testing.assert_frame_equal(py.data, cc.data, check_exact=True)
    assert py.summary()["controller_switches"] == cc.summary()["controller_switches"] > 0
    assert len(py_sim.controllers) == (4 if groups == "per_axle" else 2)
    for a, b in zip(py_sim.controllers, cc_sim.controllers, strict=True):
        assert [getattr(a, k) for k in SCHWARTZ_STATE] == [getattr(b, k) for k in SCHWARTZ_STATE]
        assert a.switches == b.switches and type(b.switches) is int


@pytest.mark.parametrize(
    ("vehicle", "settings"),
    [
        ("br120", [("control.kind", "speed_hold")]),
        ("br120", [("control.kind", "constant_torque"), ("control.torque", 20e3)]),
        ("br120", []),  # Schwartz, one wheelset, no load transfer
        ("br120_loco", [("control.kind", "speed_hold")]),
    ],
    ids=["speed_hold", "constant_torque", "schwartz_single", "speed_hold_loco"],
)
def test_each_built_in_controller_is_the_python_sample_bit_for_bit(monkeypatch, vehicle, settings):
    veh = load_vehicle(vehicle, settings)
    (py, _), (cc, _) = _both(monkeypatch, veh, load_scenario("wet_ride", [("duration", 0.3)]))
    pd.testing.assert_frame_equal(py.data, cc.data, check_exact=True)


def test_the_compiled_sample_does_not_call_the_python_controller(monkeypatch):
    """Under the compiled sample Schwartz's Python ``step`` is never called; with
    ``TORSIM_CONTROL=python`` it is called at every sample."""
    calls = []
    original = SchwartzSlipControl.step

    def counted(self, m):
        calls.append(m.time)
        return original(self, m)

    monkeypatch.setattr(SchwartzSlipControl, "step", counted)
    veh, sc = load_vehicle("br120_loco"), load_scenario("wet_ride", [("duration", 0.05)])
    for mode, expected in (("compiled", 0), ("python", 4 * 50)):
        monkeypatch.setenv(control.ENV, mode)
        calls.clear()
        Simulation(veh, sc).run()
        assert len(calls) == expected


def test_other_controllers_keep_the_python_sample():
    """A subclass, a replaced step, the vibration protection around Schwartz: no spec."""
    veh, sc = load_vehicle("br120"), load_scenario("wet_ride", [("duration", 0.05)])
    sim = Simulation(veh, sc)
    assert control.controller_spec(sim.controller) is not None

    class Mine(SchwartzSlipControl):
        pass

    mine = Mine.__new__(Mine)
    mine.__dict__.update(vars(sim.controller))
    assert control.controller_spec(mine) is None
    sim.controller.step = lambda m: 0.0  # replaced on the object
    assert control.controller_spec(sim.controller) is None
    protected = Simulation(load_vehicle("br120", [("control.kind", "vibration_protection")]), sc)
    assert control.controller_spec(protected.controller) is None
