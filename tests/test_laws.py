"""Contact laws as plug-ins: FASTSIM and Kalker's linear law in the time simulation, a user's own
law through the API and by registration, and the errors of a wrong law."""

from __future__ import annotations

import math
import types

import numpy as np
import pandas as pd
import pytest

from torsim.config.parameters import load_vehicle
from torsim.config.scenario import Scenario
from torsim.errors import TorsimInputError
from torsim.model.contact import laws
from torsim.model.contact.creep_laws import CreepageLaw, FastsimLaw, KalkerLinearLaw
from torsim.model.contact.laws import STEADY_PARTS, make_contact_law
from torsim.model.contact.patch import PolachLaw, contact_patch, fastsim_force, load_condition
from torsim.run.simulation import Simulation

from .conftest import rigid_constant_torque_vehicle
from .inprocess import assert_clean_error, invoke

ARTICLE = load_condition("article")


@pytest.fixture(scope="module")
def patch(br120):
    return contact_patch(br120.wheel)


def polach_initial_slope(patch, condition) -> float:
    """∂F/∂s of Polach's closed form at vanishing creepage [N] (its own code path)."""
    law, s, v = PolachLaw(patch, condition, v_min=1e-9), 1e-8, 10.0
    return law.force(s * v, v) / s


def acceleration_series(tmp_path, law: str, duration: float) -> tuple[dict, pd.DataFrame]:
    """``torsim simulate acceleration --set contact.law=LAW`` for ``duration`` s: its JSON
    summary and time series."""
    import json

    result = invoke(
        "simulate",
        "acceleration",
        "--set",
        f"contact.law={law}",
        "--set",
        f"scenario.duration={duration}",
        "--json",
        "--out",
        tmp_path,
    )
    assert result.exit_code == 0, result.stderr
    return json.loads(result.stdout), pd.read_parquet(tmp_path / "timeseries.parquet")


# ----------------------------------------------------------------------------- FASTSIM table


@pytest.mark.parametrize("pressure,tolerance", [("parabolic", 5e-6), ("hertz", 1e-4)])
def test_fastsim_table_against_direct_fastsim(br120, patch, pressure, tolerance):
    """The tabulated law gives direct FASTSIM's force within ``tolerance`` · μQ over the whole
    range (both signs, the adhesion area, the transition and full sliding, C1 ≠ 1), and its
    slopes are the derivative of the same interpolant."""
    law = FastsimLaw(patch, ARTICLE, br120.contact.v_min, 24, pressure)
    reduction = 0.5 * (ARTICLE.k_a + ARTICLE.k_s)
    rng = np.random.default_rng(7)
    for c1 in (1.0, 0.45):
        mu = ARTICLE.mu0 * c1
        s_sat = law.table.x[-1] * mu * patch.load / law.stiffness
        s = np.concatenate([rng.uniform(-1.3, 1.3, 300) * s_sat, [0.0, 1e-7, -1e-7]])
        direct = fastsim_force(patch, s, mu, grid=24, reduction=reduction, pressure=pressure)
        table = np.array([law.fast_creep_force(x, 0.0, c1) for x in s])
        assert np.max(np.abs(table - direct)) < tolerance * mu * patch.load
        assert np.allclose(law.creep_force_array(s, 0.0 * s, c1), table, rtol=0, atol=1e-6)
        h = 1e-9
        numeric = [
            (law.fast_creep_force(x + h, 0, c1) - law.fast_creep_force(x - h, 0, c1)) / 2 / h
            for x in s[:50]
        ]
        analytic = [law.fast_creep_slopes(x, 0.0, c1)[0] for x in s[:50]]
        assert np.allclose(analytic, numeric, rtol=1e-5, atol=1e-6 * law.stiffness)


def test_steady_slopes_of_every_builtin_law(br120, patch):
    """fast_slopes is the derivative of fast_force in w and in V (central differences), for
    each registered law: what the analytic Jacobian of the coupling relies on."""
    for name in ("polach", "fastsim", "kalker"):
        law = make_contact_law(name, patch, ARTICLE, br120.contact)
        for w, v, c1 in ((0.02, 5.0, 1.0), (-0.3, 12.0, 0.7), (0.004, 0.05, 1.0), (1.5, 20.0, 1.0)):
            hw, hv = 1e-7, 1e-6
            f_w = (law.fast_force(w + hw, v, c1) - law.fast_force(w - hw, v, c1)) / (2 * hw)
            f_v = (law.fast_force(w, v + hv, c1) - law.fast_force(w, v - hv, c1)) / (2 * hv)
            a_w, a_v = law.fast_slopes(w, v, c1)
            scale = abs(f_w) + law.patch.kalker_stiffness * 1e-6
            assert a_w == pytest.approx(f_w, abs=1e-4 * scale), (name, w, v)
            assert a_v == pytest.approx(f_v, abs=1e-4 * (abs(f_v) + scale)), (name, w, v)
            assert law.force(w, v, c1) == pytest.approx(law.fast_force(w, v, c1), rel=1e-12)
            assert float(law.force_array(w, v, c1)) == pytest.approx(law.force(w, v, c1), rel=1e-12)


# ----------------------------------------------------------------------------- time runs


def test_acceleration_run_with_fastsim(tmp_path, br120, patch):
    """``--set contact.law=fastsim``: the run's forces are FASTSIM's (direct, not the table)
    at every output sample; at small creepage they rise with Polach's initial slope (T4,
    within 2 %); there is no falling branch — the force never decreases with the creepage and
    stays below μ0 Q."""
    summary, d = acceleration_series(tmp_path, "fastsim", 2.5)
    assert d["time"].iloc[-1] == pytest.approx(2.5)
    q, reduction = patch.load, 0.5 * (ARTICLE.k_a + ARTICLE.k_s)
    for side in ("right", "left"):
        s, f = d[f"creepage_{side}"].to_numpy(), d[f"force_{side}"].to_numpy()
        direct = fastsim_force(patch, s, ARTICLE.mu0, grid=24, reduction=reduction)
        assert np.max(np.abs(f - direct)) < 5e-6 * ARTICLE.mu0 * q
        small = (np.abs(s) > 1e-7) & (np.abs(s) * reduction * patch.kalker_stiffness < 0.01 * q)
        assert small.sum() >= 3, "the start passes small creepages"
        slope = f[small] / s[small]
        assert np.allclose(slope, polach_initial_slope(patch, ARTICLE), rtol=0.02)
        order = np.argsort(s)
        assert np.all(np.diff(f[order]) >= -1e-6 * q)  # no falling branch
        assert np.all(np.abs(f) <= ARTICLE.mu0 * q * 1.002)  # FASTSIM's grid-24 plateau
        assert np.allclose(d[f"mu_available_{side}"], ARTICLE.mu0)  # constant friction
    assert summary["speed_end_kmh"] > 0.0


def test_acceleration_run_with_kalker(tmp_path, patch):
    """``--set contact.law=kalker``: F = C s exactly at every output sample, C = (kA + kS)/2 ·
    G a b c11 from the patch (Kalker's linear law has no saturation)."""
    summary, d = acceleration_series(tmp_path, "kalker", 2.0)
    stiffness = 0.5 * (ARTICLE.k_a + ARTICLE.k_s) * patch.shear_modulus * patch.a * patch.b
    stiffness *= patch.c11
    for side in ("right", "left"):
        s, f = d[f"creepage_{side}"].to_numpy(), d[f"force_{side}"].to_numpy()
        assert np.allclose(f, stiffness * s, rtol=1e-12, atol=1e-9)
        assert np.abs(s).max() > 0  # the run did load the contact
    assert summary["max_total_tangential_force_kn"] > 0.0


def test_transient_creep_with_kalker_is_the_steady_law_in_steady_state(patch):
    """Transient creep runs with another law too: on a held speed under a constant torque
    Kalker's force is C ξ of the creepage state, which follows ξ = w / V_reg."""
    veh = load_vehicle(
        "br120",
        [
            ("contact.law", "kalker"),
            ("contact.transient", True),
            ("control.kind", "constant_torque"),
            ("control.torque", 5e3),
        ],
    )
    sc = Scenario(duration=1.0, initial_speed_kmh=20.0, hold_speed=True, output_step=1e-3)
    d = Simulation(veh, sc).run().data
    law = KalkerLinearLaw(patch, ARTICLE, veh.contact.v_min)
    xi, f = d["creepage_left"].to_numpy(), d["force_left"].to_numpy()
    assert np.allclose(f, law.stiffness * xi, rtol=1e-12)
    w, v = d["slip_velocity_left"].iloc[-1], sc.initial_speed
    assert xi[-1] == pytest.approx(w / math.hypot(v, veh.contact.v_min), rel=1e-3)
    # the drive train swings at 21 Hz about the torque the wheels carry: on average M = F r
    late = d["time"] > 0.5
    carried = (d["force_left"] + d["force_right"])[late].mean() * veh.wheel.radius
    assert carried == pytest.approx(5e3, rel=0.03)


# ----------------------------------------------------------------------------- a user's law


class TanhLaw(CreepageLaw):
    """A saturating law of one's own: F = μ Q tanh(C s / (μ Q)), μ = μ0 C1, C = G a b c11."""

    def __init__(self, patch, condition, contact):
        self.mu_q = condition.mu0 * patch.load
        self.stiffness = patch.kalker_stiffness
        super().__init__(patch, contact.v_min)

    def creep_force(self, s, w, c1=1.0):
        mu_q = self.mu_q * c1
        return mu_q * math.tanh(self.stiffness * s / mu_q)

    def mu(self, w, c1=1.0):
        return self.mu_q * c1 / self.patch.load


def test_callable_law_through_the_api():
    """A user's factory passed to Simulation: a constant-torque start below the law's
    saturation follows the momentum balance, and the run's forces are the user's law of the
    run's creepages (so it is that law that ran, not Polach)."""
    torque = 20e3
    veh = rigid_constant_torque_vehicle(torque)
    v0, duration = 10 / 3.6, 1.0
    sc = Scenario(duration=duration, initial_speed_kmh=v0 * 3.6, output_step=1e-3)
    sim = Simulation(veh, sc, contact_law=TanhLaw)
    assert isinstance(sim.default_law, TanhLaw)
    d = sim.run().data
    r = veh.wheel.radius
    m_eff = veh.train.mass_per_axle + sum(veh.drivetrain.reflected_inertias().values()) / r**2
    v_end = v0 + torque * (duration - veh.motor.t_i) / r / m_eff  # PT2: impulse M (T − T_I)
    assert d["vehicle_speed"].iloc[-1] == pytest.approx(v_end, rel=5e-3)
    patch = sim.patch
    mu_q = ARTICLE.mu0 * patch.load
    expected = mu_q * np.tanh(patch.kalker_stiffness * d["creepage_right"] / mu_q)
    assert np.allclose(d["force_right"], expected, rtol=1e-12, atol=1e-9)
    # steady rolling at the end: both wheels at the slip the tanh law gives for M / (2 r)
    s_end = math.atanh(torque / (2 * r) / mu_q) * mu_q / patch.kalker_stiffness
    assert d["creepage_left"].iloc[-1] == pytest.approx(s_end, rel=0.02)


def test_registered_law_by_name(monkeypatch):
    """register_contact_law makes a name valid for contact.law (vehicle files, --set,
    campaigns) and the factory builds the law of each rail condition of the run."""
    monkeypatch.setitem(laws._REGISTRY, "tanh", TanhLaw)
    veh = load_vehicle("br120", [("contact.law", "tanh")])
    sc = Scenario(
        duration=0.01,
        initial_speed_kmh=20.0,
        sections=[{"start": 0.0, "end": 100.0, "wheel": "left", "condition": "wet"}],
    )
    sim = Simulation(veh, sc)
    (right, _), (left, _) = (sim.profile.lookup(k, 0.0, 1.0) for k in (0, 1))
    assert isinstance(right, TanhLaw) and isinstance(left, TanhLaw)
    assert right.mu_q == pytest.approx(ARTICLE.mu0 * sim.patch.load)
    assert left.mu_q == pytest.approx(load_condition("wet").mu0 * sim.patch.load)


# ----------------------------------------------------------------------------- errors


@pytest.mark.parametrize("command", [["simulate", "acceleration"], ["stability"]])
def test_unknown_law_is_one_clear_line(command):
    result = invoke(*command, "--set", "contact.law=fastsimm")
    assert_clean_error(result, "contact.law", "fastsimm", "'fastsim', 'kalker', 'polach'")


def test_incomplete_user_law_is_refused(patch, br120):
    polach = PolachLaw(patch, ARTICLE, br120.contact.v_min)

    def no_slopes(patch_, condition, contact):
        return types.SimpleNamespace(**{n: getattr(polach, n) for n in STEADY_PARTS[:3]})

    with pytest.raises(TorsimInputError, match="lacks fast_slopes") as info:
        make_contact_law(no_slopes, patch, ARTICLE, br120.contact)
    assert info.value.key == "contact.law"

    def steady_only(patch_, condition, contact):
        return types.SimpleNamespace(**{n: getattr(polach, n) for n in STEADY_PARTS})

    veh = load_vehicle("br120", [("contact.transient", True)])
    with pytest.raises(TorsimInputError, match="transient creep needs a law with"):
        Simulation(veh, Scenario(duration=0.01), contact_law=steady_only)


def test_working_point_needs_a_law_with_a_maximum():
    """Kalker's linear law rises without bound: a start 'at 1.2 × the adhesion maximum's slip'
    has nothing to refer to and is refused in one line naming the key; FASTSIM's plateau
    begins at a slip that serves as its maximum."""
    sc = Scenario(duration=0.01, initial_speed_kmh=20.0, hold_speed=True, initial_working_point=1.2)
    kalker = load_vehicle("br120", [("contact.law", "kalker")])
    with pytest.raises(TorsimInputError, match="has no adhesion maximum") as info:
        Simulation(kalker, sc).initial_torque()
    assert info.value.key == "scenario.initial_working_point"
    fastsim = Simulation(load_vehicle("br120", [("contact.law", "fastsim")]), sc)
    w_max, force = fastsim._adhesion_maximum()
    assert 0.0 < w_max < 0.2
    assert force == pytest.approx(2 * ARTICLE.mu0 * fastsim.patch.load, rel=2e-3)
