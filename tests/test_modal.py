"""Drive train and modal analysis: article Table 3 / Fig. 8 and closed-form checks."""

from __future__ import annotations

import json
import math

import exudyn as exu
import numpy as np
import pytest

from torsim.config.parameters import DriveTrain
from torsim.model.drivetrain import build_levitating, chain_matrices
from torsim.model.modal import frequencies_scipy, identify_inertias, modal_analysis

from .conftest import run_cli

TABLE3_HZ = [0.0, 21.28, 50.76, 181.77, 238.28, 307.24]


def two_mass(j1=400.0, j2=160.0, k=7.06e6, side="wheel", ratio=4.0) -> DriveTrain:
    return DriveTrain.model_validate(
        {
            "gear_ratio": ratio,
            "motor": "a",
            "right_wheel": "a",
            "left_wheel": "b",
            "axle": "s",
            "inertias": {"a": {"inertia": j1, "side": side}, "b": {"inertia": j2}},
            "springs": {"s": {"between": ["a", "b"], "stiffness": k, "damping": 0.0}},
        }
    )


def test_table3_frequencies(br120):
    result = modal_analysis(br120.drivetrain)
    assert len(result.frequencies_hz) == 6
    for f, target in zip(result.frequencies_hz, TABLE3_HZ, strict=True):
        assert abs(f - target) < 0.05, (f, target)


def test_wheelset_mode_shape(br120):
    result = modal_analysis(br120.drivetrain)
    shape = dict(zip(result.coordinates, result.mode_shapes[2], strict=True))
    right, left = shape["right_wheel"], shape["left_wheel"]
    assert right * left < 0, "wheels must be in antiphase in the 50.76 Hz mode"
    assert abs(shape["rotor"]) < 0.15 * max(abs(right), abs(left))


def test_two_inertia_closed_form():
    j1, j2, k = 400.0, 160.0, 7.06e6
    result = modal_analysis(two_mass(j1, j2, k))
    expected = math.sqrt(k * (1 / j1 + 1 / j2)) / (2 * math.pi)
    assert result.frequencies_hz[0] == pytest.approx(0.0, abs=1e-6)
    assert result.frequencies_hz[1] == pytest.approx(expected, rel=1e-9)


def test_gear_reflected_inertia():
    ratio = 4.818
    motor_side = two_mass(j1=20.0, side="motor", ratio=ratio)
    wheel_side = two_mass(j1=20.0 * ratio**2, side="wheel", ratio=ratio)
    assert motor_side.reflected_inertias()["a"] == pytest.approx(20.0 * ratio**2)
    f_m = modal_analysis(motor_side).frequencies_hz[1]
    f_w = modal_analysis(wheel_side).frequencies_hz[1]
    assert f_m == pytest.approx(f_w, rel=1e-12)


def test_exudyn_matrices_and_eigenvalues_agree_with_scipy(br120):
    _, mbs, handles = build_levitating(br120.drivetrain)
    names, mass, stiff, damp = chain_matrices(br120.drivetrain)
    idx = [handles.ode2[n] for n in names]
    m_exu, k_exu, d_exu = exu.solver.ComputeLinearizedSystem(mbs)[:3]
    sub = np.ix_(idx, idx)
    assert np.allclose(m_exu[sub], mass) and np.allclose(k_exu[sub], stiff)
    assert np.allclose(d_exu[sub], damp)
    w2, _ = exu.solver.ComputeODE2Eigenvalues(mbs)
    f_exu = np.sort(np.sqrt(np.clip(w2, 0, None))) / (2 * math.pi)
    f_sci = frequencies_scipy(mass, stiff)
    assert np.allclose(f_exu, f_sci, rtol=1e-9, atol=1e-4)


def test_identify_reproduces_shipped_inertias(br120):
    solutions = identify_inertias(br120.drivetrain, TABLE3_HZ[1:])
    physical = [s for s in solutions if s.physical]
    assert len(solutions) >= 3 and len(physical) >= 1
    chosen = physical[0].inertias
    for name, inertia in br120.drivetrain.inertias.items():
        assert chosen[name] == pytest.approx(inertia.inertia, rel=5e-5), name
    assert all(s.max_abs_residual_hz < 1e-6 for s in solutions)


def test_cli_modal_json():
    proc = run_cli("modal", "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert set(data) >= {
        "frequencies_hz",
        "damped_frequencies_hz",
        "damping_ratios",
        "mode_shapes",
        "coordinates",
    }
    assert data["coordinates"][0] == "rotor"
    assert np.allclose(data["frequencies_hz"], TABLE3_HZ, atol=0.05)


def test_cli_modal_plot(tmp_path):
    png = tmp_path / "modes.png"
    proc = run_cli("modal", "--plot", str(png))
    assert proc.returncode == 0, proc.stderr
    assert png.stat().st_size > 10_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
