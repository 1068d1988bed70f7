"""Axle-load transfer (torsim/model/load_transfer.py): the quasi-static pitch balance against a
closed form written out here from the free bodies, the weight, the conserved sum, the worked
case of docs/locomotive.md and which wheelsets are unloaded."""

from __future__ import annotations

import numpy as np
import pytest

from torsim.config.layout import GRAVITY, Layout
from torsim.config.parameters import load_vehicle
from torsim.model.load_transfer import drawbar_pull, transfer_matrix, wheel_loads
from torsim.model.resistance import G


@pytest.fixture(scope="module")
def loco() -> Layout:
    return load_vehicle("br120_loco").layout


def bo_bo(pivot_distance=10.0, wheelbase=2.8, h_p=0.5, h_c=1.06, h_cg=1.8, m_c=50e3, load=105e3):
    """A symmetric Bo'Bo' with the given dimensions (all wheel loads ``load``)."""
    half, a = pivot_distance / 2, wheelbase / 2
    positions = [half + a, half - a, -half + a, -half - a]
    return Layout.model_validate(
        {
            "mass": 8 * load / GRAVITY,
            "carbody": {"mass": m_c, "cg_height": h_cg, "coupler_height": h_c},
            "bogies": {
                "front": {"pivot": half, "traction_height": h_p},
                "rear": {"pivot": -half, "traction_height": h_p},
            },
            "wheelsets": {
                f"ws{i + 1}": {"bogie": "front" if i < 2 else "rear", "position": x, "load": load}
                for i, x in enumerate(positions)
            },
        }
    )


def closed_form_bo_bo(F, Z, acc, L, a_b, h_p, h_c, h_cg, m_c, Q0):
    """Wheel loads of a symmetric Bo'Bo', written out from moment balances, not from the module.

    Front bogie, moments about its rear contact (x2) at rail level: the rails' forces there have
    no arm; the front contact's load change dQ1 (arm a_b), the pivot's load change dPf (arm
    a_b/2, downward) and the carbody's backward pull F_f at h_p:
        dQ1 a_b - dPf a_b/2 + F_f h_p = 0          ->  dQ1 = dPf/2 - F_f h_p / a_b
    and its vertical balance dQ2 = dPf - dQ1. The same for the rear bogie with dPr.
    Carbody, moments about the rear pivot at rail level: the front pivot's change dPf (arm L),
    the bogies' forward pushes at h_p, the drawbar Z and the inertia m_c a backward:
        dPf L - (F_f + F_r) h_p + Z h_c + m_c a h_cg = 0,      dPr = -dPf.
    Each wheel carries half its wheelset's change."""
    F_f, F_r = F[0] + F[1], F[2] + F[3]
    dPf = ((F_f + F_r) * h_p - Z * h_c - m_c * acc * h_cg) / L
    dPr = -dPf
    dQ1 = dPf / 2 - F_f * h_p / a_b
    dQ3 = dPr / 2 - F_r * h_p / a_b
    dQ = np.array([dQ1, dPf - dQ1, dQ3, dPr - dQ3])
    return Q0 + dQ / 2


def test_gravity_is_the_resistance_models():
    assert GRAVITY == G


def test_static_loads_add_up_to_the_weight(loco):
    assert 2 * loco.static_loads.sum() == pytest.approx(loco.mass * G, rel=5e-3)
    q = wheel_loads(loco, np.zeros(4), 0.0)
    np.testing.assert_array_equal(q, loco.static_loads)


@pytest.mark.parametrize("acc", [0.0, 0.35, -0.2])
def test_loads_equal_the_closed_form_pitch_balance(acc):
    """Unequal traction per wheelset, a drawbar pull and an acceleration: 1e-9 relative."""
    dims = dict(pivot_distance=10.2, wheelbase=2.8, h_p=0.45, h_c=1.06, h_cg=1.75, m_c=48e3)
    layout = bo_bo(**dims, load=103e3)
    F = np.array([70e3, 82e3, 64e3, 90e3])
    Z = F.sum() - 84e3 * acc - 9e3
    got = wheel_loads(layout, F, Z, acc)
    want = closed_form_bo_bo(
        F, Z, acc, 10.2, 2.8, dims["h_p"], dims["h_c"], dims["h_cg"], dims["m_c"], 103e3
    )
    print(f"a = {acc} m/s^2: wheel loads [kN] {np.round(got / 1e3, 6)}")
    print(f"             closed form  [kN] {np.round(want / 1e3, 6)}")
    print(f"             max rel diff {np.max(np.abs(got / want - 1)):.2e}")
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=0)


def test_sum_of_loads_conserved_and_the_whole_vehicle_balance(loco):
    """For any forces: sum Q unchanged, and about rail level the whole vehicle's load moment
    sum_j 2 dQ_j x_j balances Z h_c + m_c a h_cg (rail-level forces have no arm)."""
    rng = np.random.default_rng(7)
    body = loco.carbody
    for _ in range(20):
        F = rng.uniform(-100e3, 100e3, 4)
        Z, acc = rng.uniform(-300e3, 300e3), rng.uniform(-1, 1)
        dq = 2 * (wheel_loads(loco, F, Z, acc) - loco.static_loads)
        assert abs(dq.sum()) < 1e-9 * 1e5
        moment = Z * body.coupler_height + body.mass * acc * body.cg_height
        assert dq @ loco.positions == pytest.approx(-moment, rel=1e-12, abs=1e-6)


def test_worked_case_of_the_reference():
    """Z = 300 kN, h_c = 1.06 m, h_p = 0.5 m, L_p = 10 m, a_b = 2.8 m, a = 0: 16.8 kN per pivot,
    +-26.8 kN per wheelset from bogie pitch, the leading wheelset ~17 % of 105 kN per wheel."""
    layout = bo_bo(pivot_distance=10.0, wheelbase=2.8, h_p=0.5, h_c=1.06, load=105e3)
    q = wheel_loads(layout, np.full(4, 75e3), 300e3)
    dq_wheelset = 2 * (q - 105e3)
    assert dq_wheelset[0] + dq_wheelset[1] == pytest.approx(-16.8e3, rel=1e-12)  # front pivot
    assert dq_wheelset[2] + dq_wheelset[3] == pytest.approx(16.8e3, rel=1e-12)
    assert (dq_wheelset[1] - dq_wheelset[0]) / 2 == pytest.approx(26.79e3, rel=1e-3)
    assert (105e3 - q[0]) / 105e3 == pytest.approx(0.168, abs=1e-3)


def test_leading_wheelsets_and_front_bogie_unloaded(loco):
    """Traction forward: ws1 least loaded, then ws3 (leading in the rear bogie); the front bogie
    carries less than the rear one; the trailing wheelset of the rear bogie the most."""
    q = wheel_loads(loco, np.full(4, 80e3), 310e3, 0.1)
    assert q[0] < q[1] and q[2] < q[3]
    assert q[0] + q[1] < q[2] + q[3]
    assert list(np.argsort(q)) == [0, 2, 1, 3]
    # braking (forces backward, the train pushes): the other way round
    qb = wheel_loads(loco, np.full(4, -80e3), -310e3, -0.1)
    assert qb[0] > qb[1] and qb[0] + qb[1] > qb[2] + qb[3]


def test_model_off_and_single_layout_keep_static_loads(loco):
    off = Layout.model_validate({**loco.model_dump(), "load_transfer": {"model": "off"}})
    np.testing.assert_array_equal(wheel_loads(off, np.full(4, 9e4), 3e5, 0.4), off.static_loads)
    single = Layout.single(103e3)
    assert wheel_loads(single, np.array([5e4]), 5e4)[0] == 103e3


def test_transfer_matrix_is_the_same_map(loco):
    A, b, c = transfer_matrix(loco)
    F, Z, acc = np.array([61e3, 77e3, 70e3, 85e3]), 250e3, 0.27
    np.testing.assert_allclose(
        A @ F + b * Z + c * acc, wheel_loads(loco, F, Z, acc) - loco.static_loads, rtol=1e-9
    )


def test_three_axle_bogies_satisfy_both_balances():
    """Co'Co' (statically indeterminate, load changes linear in position): each bogie's vertical
    and moment balance and the carbody's hold."""
    xs = [8.0, 6.0, 4.0, -4.0, -6.0, -8.0]
    layout = Layout.model_validate(
        {
            "mass": 12 * 100e3 / GRAVITY,
            "carbody": {"mass": 80e3, "cg_height": 1.7, "coupler_height": 1.06},
            "bogies": {
                "front": {"pivot": 6.0, "traction_height": 0.4},
                "rear": {"pivot": -6.0, "traction_height": 0.4},
            },
            "wheelsets": {
                f"ws{i + 1}": {"bogie": "front" if i < 3 else "rear", "position": x, "load": 100e3}
                for i, x in enumerate(xs)
            },
        }
    )
    F = np.array([50e3, 60e3, 55e3, 58e3, 52e3, 61e3])
    Z, acc = 300e3, 0.2
    dq = 2 * (wheel_loads(layout, F, Z, acc) - 100e3)
    x = np.array(xs)
    dP = []
    for on, pivot in ((slice(0, 3), 6.0), (slice(3, 6), -6.0)):
        dP.append(dq[on].sum())
        assert dq[on] @ (x[on] - pivot) == pytest.approx(-0.4 * F[on].sum(), rel=1e-12)
    assert dP[0] == pytest.approx(-dP[1], rel=1e-12)
    carbody = 0.4 * F.sum() - Z * 1.06 - 80e3 * acc * 1.7
    assert 6.0 * dP[0] - 6.0 * dP[1] == pytest.approx(carbody, rel=1e-12)


def test_drawbar_pull(loco):
    """Z = sum F - m a - R m / m_train; with sum F = m_train a + R the trailing train's own
    balance: Z = (m_train - m) a + R (m_train - m) / m_train."""
    m_train, R, acc = 500e3, 12e3, 0.4
    total = m_train * acc + R
    Z = drawbar_pull(total, acc, loco, m_train, R)
    trailing = m_train - loco.mass
    assert Z == pytest.approx(trailing * acc + R * trailing / m_train, rel=1e-12)
    with pytest.raises(ValueError, match="below"):
        drawbar_pull(total, acc, loco, 50e3, R)


@pytest.mark.parametrize("traction", [280e3, 340e3])
def test_class_120_at_full_traction_unloads_ws1_by_10_to_20_percent(loco, traction):
    """The article's 280 kN at the rail and the 120's 340 kN starting effort, 500 t train,
    rolling resistance at low speed: ws1 loses 10-20 % of its wheel load (the issue's range;
    docs/locomotive.md: -15.8 % and -19.3 %), ws4 gains as much."""
    m_train = 500e3
    resistance = m_train * G * 1.5e-3
    acc = (traction - resistance) / m_train
    z = drawbar_pull(traction, acc, loco, m_train, resistance)
    change = wheel_loads(loco, np.full(4, traction / 4), z, acc) / loco.static_loads - 1
    print(
        f"{traction / 1e3:.0f} kN: wheel-load change per wheelset [%] {np.round(100 * change, 2)}"
    )
    assert -0.20 < change[0] < -0.10 and change[3] == pytest.approx(-change[0], rel=1e-9)
