"""The stability map of a whole vehicle (N wheelsets, analysis/stability.py): one path with the
single wheelset, the consistency case, Exudyn's linearisation, the operating point's loads and
the most unloaded wheelset."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from torsim.analysis.stability import (
    critical_slip,
    exudyn_vehicle_eigenvalues,
    operating_point,
    stability_map,
    state_index,
    state_matrix,
    vehicle_law,
    wheelset_adhesion_maxima,
    wheelset_modes,
)
from torsim.config.parameters import load_vehicle
from torsim.model.contact.laws import contact_creep_forces, contact_forces
from torsim.model.load_transfer import drawbar_pull, wheel_loads
from torsim.model.resistance import resistance_coefficients, resistance_force
from torsim.run.coupling import ScaledLaw

from .conftest import run_cli

SLIPS = np.linspace(0.05, 1.0, 96)  # 0.01 m/s apart
NO_TRANSFER = [("layout.load_transfer.model", "off")]
V20 = 20 / 3.6


def _without_layout(vehicle):
    """The same vehicle as one wheelset (today's N = 1 path)."""
    return vehicle.model_copy(update={"layout": None})


@pytest.fixture(scope="module")
def loco():
    return load_vehicle("br120_loco")


@pytest.fixture(scope="module")
def identical():
    return load_vehicle("br120_loco", NO_TRANSFER)


def _torsion(frame, mode):
    return frame[frame["mode"] == mode].sort_values("slip_velocity")


def test_each_wheelset_block_is_the_single_wheelset_matrix_bit_for_bit(identical):
    """One path: held speed, no load transfer, one controller per axle — the vehicle's matrix
    is block-diagonal and each wheelset's block is the single wheelset's, entry for entry."""
    single = _without_layout(identical)
    law = vehicle_law(identical)
    for sigma in (None, law.patch.relaxation_length):
        one, labels = state_matrix(single, law, V20, 0.3, hold_speed=True, relaxation_length=sigma)
        whole, _ = state_matrix(identical, law, V20, 0.3, hold_speed=True, relaxation_length=sigma)
        idx = state_index(identical, True, sigma is not None)
        n = idx.coordinates // 4
        for j in range(4):
            rows = list(range(j * n, (j + 1) * n))
            rows += [idx.coordinates + i for i in rows]
            if sigma is not None:
                rows += [idx.creep[2 * j], idx.creep[2 * j + 1]]
            rows += [idx.motor[j], idx.motor[j] + 1]
            block = whole[np.ix_(rows, rows)]
            assert np.array_equal(block, one)
            others = np.setdiff1d(np.arange(idx.size), rows)
            assert not whole[np.ix_(rows, others)].any()
        assert labels[-2:] == ["M", "dM"]


def test_four_identical_wheelsets_on_a_held_speed_are_the_single_map(identical):
    """Load transfer off, speed held: every wheelset's torsion mode is the single wheelset's
    mode 3 (an exactly fourfold eigenvalue, localised by shape): damping and critical slip to
    1e-9 (the eigen-solver's rounding on a 4x larger matrix)."""
    single = stability_map(_without_layout(identical), [20.0], SLIPS, hold_speed=True)
    whole = stability_map(identical, [20.0], SLIPS, hold_speed=True)
    modes = wheelset_modes(whole, ["ws1", "ws2", "ws3", "ws4"])
    assert list(modes.values()) == ["mode 9", "mode 10", "mode 11", "mode 12"]
    ref = _torsion(single, "mode 3")
    w_ref = critical_slip(single, "mode 3")[20.0]
    for ws, mode in modes.items():
        g = _torsion(whole, mode)
        assert (g["wheelset"] == ws).all() and (g["wheelset_share"] > 1 - 1e-9).all()
        np.testing.assert_allclose(g["growth_rate"], ref["growth_rate"], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(g["frequency_hz"], ref["frequency_hz"], rtol=1e-9)
        assert critical_slip(whole, mode)[20.0] == pytest.approx(w_ref, rel=1e-9)


def test_four_identical_wheelsets_with_free_vehicle_mass(identical):
    """With the vehicle mass free the wheelsets couple through V: the in-phase motion is the
    single wheelset's (free) map, the three out-of-phase ones see a held speed. Each
    wheelset's own (localised) mode lies between the two, and the coupling is weak: the
    critical slips agree with the single map to 1e-7 (not 1e-9, for that reason)."""
    single = _without_layout(identical)
    free = _torsion(stability_map(single, [20.0], SLIPS), "mode 3")
    held = _torsion(stability_map(single, [20.0], SLIPS, hold_speed=True), "mode 3")
    whole = stability_map(identical, [20.0], SLIPS)
    w_ref = critical_slip(stability_map(single, [20.0], SLIPS), "mode 3")[20.0]
    lo = np.minimum(free["growth_rate"].to_numpy(), held["growth_rate"].to_numpy())
    hi = np.maximum(free["growth_rate"].to_numpy(), held["growth_rate"].to_numpy())
    for mode in wheelset_modes(whole).values():
        g = _torsion(whole, mode)["growth_rate"].to_numpy()
        assert (g >= lo - 1e-9).all() and (g <= hi + 1e-9).all()
        assert critical_slip(whole, mode)[20.0] == pytest.approx(w_ref, rel=1e-7)


def _fd_slopes(law, factors, slip, speed, h=1e-6):
    """(∂F/∂w, ∂F/∂V) per contact by central differences of the simulation's load-scaled law
    (coupling.ScaledLaw), independent of laws.contact_forces."""
    out = []
    for lam in factors:
        s = ScaledLaw(law, float(lam))
        out.append(
            [
                (s.force(slip + h, speed) - s.force(slip - h, speed)) / (2 * h),
                (s.force(slip, speed + h) - s.force(slip, speed - h)) / (2 * h),
            ]
        )
    return np.array(out)


def test_kernel_is_the_simulations_load_scaled_law(loco):
    law = vehicle_law(loco)
    lam = np.array([0.85, 1.0, 1.15])
    f, f_w, f_v = contact_forces(law, np.full(3, 0.3), V20, 1.0, lam)
    assert f == pytest.approx([ScaledLaw(law, x).force(0.3, V20) for x in lam], rel=1e-12)
    assert f[1] == law.fast_force(0.3, V20, 1.0)  # λ = 1: the law itself, bit for bit
    np.testing.assert_allclose(np.column_stack([f_w, f_v]), _fd_slopes(law, lam, 0.3, V20), 1e-6)
    xi = 0.3 / np.hypot(V20, law.v_min)
    g, g_xi, _ = contact_creep_forces(law, np.full(3, xi), np.full(3, 0.3), 1.0, lam)
    np.testing.assert_allclose(g, f, rtol=1e-12)  # the steady state of transient creep
    h = 1e-9
    g_plus = contact_creep_forces(law, np.full(3, xi + h), np.full(3, 0.3), 1.0, lam)[0]
    np.testing.assert_allclose(g_xi, (g_plus - g) / h, rtol=1e-4)


@pytest.mark.parametrize("hold", [True, False])
def test_whole_vehicle_state_matrix_matches_exudyn(loco, hold):
    """Open loop, load transfer on: the state matrix's mechanical eigenvalues against Exudyn's
    linearisation of the four drive trains (and the vehicle node) with the contacts' slopes
    taken by finite differences of the simulation's load-scaled law."""
    law = vehicle_law(loco)
    for slip in (0.1, 0.4):
        point = operating_point(loco, law, V20, slip, hold)
        assert point.loads.std() > 5e3  # the loads differ: a real test of the per-contact rows
        a, _ = state_matrix(loco, law, V20, slip, control=False, hold_speed=hold, point=point)
        end = state_index(loco, hold, False).motor[0]  # the PT2s decouple in open loop
        ours = scipy.linalg.eigvals(a[:end, :end])
        slopes = _fd_slopes(law, point.factors, slip, V20)
        theirs = exudyn_vehicle_eigenvalues(loco, V20, slopes, hold)
        if not hold:  # the vehicle position: one more zero eigenvalue in Exudyn
            theirs = np.delete(theirs, np.argmin(np.abs(theirs)))
        dist = np.abs(ours[:, None] - theirs[None, :])
        rows, cols = linear_sum_assignment(dist)
        err = dist[rows, cols] / np.maximum(np.abs(ours[rows]), 1.0)
        assert len(ours) == len(theirs) and err.max() < 1e-7


def test_operating_point_loads_are_the_pitch_balance(loco):
    """Every wheel at one slip: the loads equal the closed-form pitch balance under the forces
    the wheelsets then carry (load_transfer.wheel_loads), the forces the simulation's law at
    those loads; traction unloads the leading wheelset of each bogie and the front bogie."""
    law = vehicle_law(loco)
    train = loco.train
    for hold in (True, False):
        p = operating_point(loco, law, V20, 0.2, hold)
        traction = p.forces[0::2] + p.forces[1::2]
        per_axle = resistance_force(V20, *resistance_coefficients(train))
        accel = 0.0 if hold else (traction.sum() - 4 * per_axle) / (4 * train.mass_per_axle)
        z = drawbar_pull(traction.sum(), accel, loco.layout, train.mass, per_axle * 4)
        expected = wheel_loads(loco.layout, traction, z, accel)
        np.testing.assert_allclose(p.loads, expected, rtol=1e-9)
        assert p.acceleration == pytest.approx(accel, rel=1e-9, abs=1e-12)
        assert p.loads.sum() == pytest.approx(loco.layout.static_loads.sum(), rel=1e-12)
        for k, lam in enumerate(p.factors):
            assert p.forces[k] == pytest.approx(ScaledLaw(law, lam).force(0.2, V20), rel=1e-12)
        assert np.argmin(p.loads) == 0 and p.loads[0] < p.loads[1] and p.loads[2] < p.loads[3]


def test_most_unloaded_wheelset_goes_unstable_first_where_its_load_says(loco):
    """Load transfer on, speed held: ws1, the most unloaded, reaches its adhesion maximum and
    its critical slip first. Where: a single wheelset with ws1's wheel load there (its own
    Hertz patch, not the scaled law) has its critical slip at the same place — up to the grid
    (0.01 m/s) interpolating a damping whose load changes with the slip in the vehicle."""
    whole = stability_map(loco, [20.0], SLIPS, hold_speed=True)
    modes = wheelset_modes(whole, list(loco.layout.wheelsets))
    crit = {ws: critical_slip(whole, m)[20.0] for ws, m in modes.items()}
    maxima = wheelset_adhesion_maxima(loco, 20.0, hold_speed=True)
    assert min(crit, key=crit.get) == "ws1"
    assert min(range(4), key=lambda j: maxima[j][0]) == 0
    g = _torsion(whole, modes["ws1"])
    q1 = float(np.interp(crit["ws1"], g["slip_velocity"], g["wheel_load"]))
    assert q1 < 0.9 * loco.layout.static_loads[0]  # traction unloads it by > 10 %
    alone = load_vehicle("br120", [("wheel.load", q1)])
    single = stability_map(alone, [20.0], SLIPS, hold_speed=True)
    assert crit["ws1"] == pytest.approx(critical_slip(single, "mode 3")[20.0], rel=1e-5)
    static = stability_map(load_vehicle("br120"), [20.0], SLIPS, hold_speed=True)
    assert crit["ws1"] < critical_slip(static, "mode 3")[20.0] - 1e-3  # earlier than at 103 kN


def test_cli_stability_per_wheelset(tmp_path):
    png = tmp_path / "loco.png"
    args = ("stability", "--vehicle", "br120_loco", "--speeds", "20", "--slip-range", "0.05:1:40")
    proc = run_cli(*args, "--json", "--plot", str(png))
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert "same slip velocity" in data["operating_point"]
    assert data["wheelset_modes"] == {f"ws{j + 1}": f"mode {j + 9}" for j in range(4)}
    speeds = [w["speeds"][0] for w in data["wheelsets"]]
    assert all(s["critical_slip_ms"] > s["adhesion_max_slip_ms"] for s in speeds)
    assert min(range(4), key=lambda j: speeds[j]["critical_slip_ms"]) == 0  # ws1 first
    assert png.stat().st_size > 20_000
    assert (tmp_path / "loco_critical.png").stat().st_size > 10_000
    table = run_cli(*args)
    assert table.returncode == 0 and "ws4" in table.stdout and "mode 12" in table.stdout
