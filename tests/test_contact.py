"""Wheel–rail contact against closed forms: Hertz tables, Kalker's table and linear law,
Kalker's simplified theory, and the article's Figure 9 trend."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from torsim.errors import TorsimInputError
from torsim.model.contact.laws import make_contact_law
from torsim.model.contact.patch import (
    AdhesionCondition,
    PolachLaw,
    adhesion_curve,
    contact_patch,
    fastsim_force,
    hertz_coefficients,
    hertz_ellipse,
    kalker_coefficients,
    load_condition,
)

from .conftest import run_cli
from .inprocess import assert_clean_error, invoke

LAW_NAMES = ("polach", "fastsim", "kalker")
LINEAR = AdhesionCondition("linear-check", mu0=0.36, k_a=1.0, k_s=1.0, polach_a=1.0, polach_b=0.0)


@pytest.fixture(scope="module")
def patch(br120):
    return contact_patch(br120.wheel)


@pytest.mark.parametrize("theta,m,n", [(30, 2.731, 0.493), (60, 1.486, 0.717), (90, 1.0, 1.0)])
def test_hertz_table(theta, m, n):
    c = math.cos(math.radians(theta))
    ratio = (1 + c) / (1 - c)  # B/A from cos θ = (B − A)/(B + A)
    mm, nn, _ = hertz_coefficients(ratio)
    assert mm == pytest.approx(m, rel=5e-3)
    assert nn == pytest.approx(n, rel=5e-3)


def test_hertz_worked_case(patch):
    assert patch.a == pytest.approx(8.42e-3, rel=0.01)
    assert patch.b == pytest.approx(5.17e-3, rel=0.01)
    assert patch.hertz.p0 == pytest.approx(1130e6, rel=0.01)
    assert (patch.c11, patch.c22, patch.c23) == pytest.approx((4.85, 4.52, 2.22), rel=0.01)
    assert patch.shear_stiffness_c == pytest.approx(1.77e13, rel=0.01)
    assert patch.kalker_stiffness == pytest.approx(17.3e6, rel=0.01)


def test_hertz_load_scaling():
    # a, b ∝ N^(1/3): a closed-form property of Hertz contact
    h1 = hertz_ellipse(0.625, 0.3, 100e3, 210e9, 0.28)
    h8 = hertz_ellipse(0.625, 0.3, 800e3, 210e9, 0.28)
    assert h8.a / h1.a == pytest.approx(2.0, rel=1e-9)
    assert h8.b / h1.b == pytest.approx(2.0, rel=1e-9)


def test_kalker_table_nodes():
    assert kalker_coefficients(1.0, 1.0, 0.25) == pytest.approx((4.12, 3.67, 1.47))
    assert kalker_coefficients(1.0, 0.6, 0.25) == pytest.approx((4.78, 4.50, 2.23))
    assert kalker_coefficients(1.0, 0.5, 0.25) == pytest.approx((5.10, 4.90, 2.62))
    # the parabola in 1/c passes through all three tabulated ν
    assert kalker_coefficients(0.5, 1.0, 0.0) == pytest.approx((2.88, 2.88, 0.827))
    assert kalker_coefficients(0.5, 1.0, 0.5) == pytest.approx((4.83, 3.14, 1.07))


def test_kalker_out_of_table():
    with pytest.raises(TorsimInputError, match="outside"):
        kalker_coefficients(1.0, 0.05, 0.25)


def test_polach_small_creep_is_kalker_linear(patch):
    law = PolachLaw(patch, LINEAR, v_min=1e-9)
    for s in (1e-6, 1e-5, 1e-4):
        v = 10.0
        assert law.force(s * v, v) == pytest.approx(patch.kalker_stiffness * s, rel=0.01)


def test_polach_initial_slope_with_reductions(patch):
    cond = load_condition("article")
    law = PolachLaw(patch, cond, v_min=1e-9)
    s, v = 1e-7, 10.0
    expected = 0.5 * (cond.k_a + cond.k_s) * patch.kalker_stiffness * s
    assert law.force(s * v, v) == pytest.approx(expected, rel=1e-3)


def test_fastsim_small_creep(patch):
    f = fastsim_force(patch, [1e-6], mu=0.36, grid=24)[0]
    assert f == pytest.approx(patch.kalker_stiffness * 1e-6, rel=0.02)


def simplified_theory(patch, s, mu):
    """Kalker's simplified theory for pure longitudinal creep, integrated strip by strip.

    In a strip of half-length l the traction grows as (s/L1)(l − x) from the leading edge until
    it meets μ p_z = μ p0 (l² − x²)/a², at x_s = d − l with d = s a²/(L1 μ p0); the rest
    slides. Closed form per strip, quadrature across y: independent of FASTSIM's marching.
    """
    from scipy.integrate import quad

    a, b = patch.a, patch.b
    l1 = 8 * a / (3 * patch.shear_modulus * patch.c11)
    p0 = 2 * patch.load / (math.pi * a * b)
    out = []
    for si in np.atleast_1d(s):
        d = si * a**2 / (l1 * mu * p0)

        def strip(y, si=si, d=d):
            length = a * math.sqrt(max(0.0, 1 - (y / b) ** 2))
            if d >= 2 * length:
                return mu * p0 / a**2 * 4 / 3 * length**3
            x_s = d - length
            slide = mu * p0 / a**2 * ((length**2 * x_s - x_s**3 / 3) + 2 / 3 * length**3)
            return si / l1 * (length - x_s) ** 2 / 2 + slide

        out.append(quad(strip, -b, b, epsabs=0, epsrel=1e-10, limit=200)[0])
    return np.array(out)


def test_fastsim_matches_simplified_theory(patch):
    s = np.geomspace(1e-6, 0.05, 30)
    f = fastsim_force(patch, s, mu=0.36, grid=48)
    assert np.allclose(f, simplified_theory(patch, s, 0.36), rtol=0.01)


def test_fastsim_within_5_percent_of_polach_up_to_saturation(patch):
    # Polach's closed form assumes the Hertzian pressure: with it FASTSIM agrees within 1 %
    law = PolachLaw(patch, LINEAR, v_min=1e-9)
    v = 10.0
    s = np.geomspace(1e-6, 0.03, 40)  # up to full sliding
    polach = law.force_array(s * v, v)
    hertz = fastsim_force(patch, s, 0.36, grid=48, pressure="hertz")
    assert np.all(np.abs(hertz / polach - 1) < 0.01)
    # Kalker's parabolic pressure (the simplified theory) differs in the transition by up to
    # 7.4 % (F/μQ = 0.349 against 0.376 at G a b c11 s/μQ = 0.4) and agrees at both ends
    parabolic = fastsim_force(patch, s, 0.36, grid=48)
    ratio = parabolic / polach
    assert np.all(np.abs(ratio - 1) < 0.08) and np.max(np.abs(ratio - 1)) > 0.05
    assert abs(ratio[0] - 1) < 0.01 and abs(ratio[-1] - 1) < 0.01
    assert fastsim_force(patch, [1e-6], 0.36, grid=48, pressure="hertz")[0] == pytest.approx(
        patch.kalker_stiffness * 1e-6, rel=0.02
    )


def test_fig5_equal_initial_slope(br120, patch):
    cond = load_condition("article")
    polach, fastsim = (make_contact_law(n, patch, cond, br120.contact) for n in LAW_NAMES[:2])
    w = np.array([1e-5, 2e-5])
    p = adhesion_curve(polach, "polach", 36.0, w)
    f = adhesion_curve(fastsim, "fastsim", 36.0, w)
    assert f.mu[0] == pytest.approx(p.mu[0], rel=0.02)
    # and beyond the maximum Polach falls while FASTSIM saturates
    w = np.linspace(0, 5, 200)
    p = adhesion_curve(polach, "polach", 36.0, w)
    f = adhesion_curve(fastsim, "fastsim", 36.0, w)
    assert p.mu[-1] < 0.8 * p.mu_max
    assert f.mu[-1] == pytest.approx(cond.mu0, rel=3e-3)


def test_scalar_and_vector_paths_agree(patch):
    rng = np.random.default_rng(3)
    w = np.concatenate([rng.normal(0, 2, 300), [0.0, -0.0, 1e-12, -50.0, 50.0]])
    v = np.concatenate([rng.uniform(-5, 60, 300), [0.0, 0.0, 0.0, 0.0, 1e-9]])
    c1 = rng.uniform(0, 1.2, w.size)
    for cond in (load_condition("article"), load_condition("wet"), LINEAR):
        law = PolachLaw(patch, cond)
        vec = law.force_array(w, v, c1)
        for i in range(w.size):
            assert abs(law.force(w[i], v[i], c1[i]) - vec[i]) <= 1e-12 * max(1.0, abs(vec[i]))
            assert abs(law.fast_force(w[i], v[i], c1[i]) - vec[i]) <= 1e-12 * max(1.0, abs(vec[i]))
            f, _, _ = law.force_and_slopes(w[i], v[i], c1[i])
            assert abs(f - vec[i]) <= 1e-12 * max(1.0, abs(vec[i]))


def test_analytic_slopes_match_finite_differences(patch):
    for name in ("article", "wet", "dry"):
        law = PolachLaw(patch, load_condition(name))
        for w in (-2.0, -0.3, 0.001, 0.05, 0.2, 1.0, 4.0):
            for v in (0.0, 0.05, 1.0, 10.0, 50.0):
                _, f_w, f_v = law.force_and_slopes(w, v, 0.8)
                h = 1e-6
                n_w = (law.force(w + h, v, 0.8) - law.force(w - h, v, 0.8)) / (2 * h)
                n_v = (law.force(w, v + h, 0.8) - law.force(w, v - h, 0.8)) / (2 * h)
                assert f_w == pytest.approx(n_w, rel=1e-5, abs=1.0)
                assert f_v == pytest.approx(n_v, rel=1e-5, abs=1.0)


def test_standstill_regularisation(patch):
    law = PolachLaw(patch, load_condition("article"), v_min=0.1)
    # finite and continuous through V = 0, odd in w
    speeds = np.linspace(-0.05, 0.05, 101)
    f = law.force_array(0.01, speeds)
    assert np.all(np.isfinite(f)) and np.max(np.abs(np.diff(f))) < 1e-3 * np.max(np.abs(f))
    assert law.force(0.01, 0.0) == pytest.approx(-law.force(-0.01, 0.0))
    assert law.force(0.0, 0.0) == 0.0
    for w in (-1e6, -1.0, 0.0, 1e-300, 1e6):
        for v in (-1e3, 0.0, 1e3):
            assert math.isfinite(law.force(w, v))


def test_conditions_named_and_invalid():
    assert load_condition("article").mu0 == 0.36
    assert load_condition("dry").k_a == 1.0 and load_condition("wet").polach_b == 0.2
    with pytest.raises(TorsimInputError, match="k_s <= k_a"):
        AdhesionCondition("bad", mu0=0.3, k_a=0.3, k_s=0.5, polach_a=0.4, polach_b=0.2)
    with pytest.raises(TorsimInputError, match="unknown adhesion condition 'moist'"):
        load_condition("moist")
    with pytest.raises(TorsimInputError, match="wheel load"):
        hertz_ellipse(0.625, 0.3, -1.0, 210e9, 0.28)


def test_user_condition_file(tmp_path):
    path = tmp_path / "leaves.toml"
    path.write_text("mu0 = 0.1\nk_a = 0.2\nk_s = 0.1\npolach_a = 0.5\npolach_b = 0.3\n")
    assert load_condition(str(path)).mu0 == 0.1


def test_cli_curves_json_and_plot(tmp_path):
    png, csv = tmp_path / "fig9.png", tmp_path / "fig9.csv"
    proc = run_cli(
        "contact",
        "curves",
        "--condition",
        "article",
        "--speeds",
        "10,20,36,200",
        "--json",
        "--plot",
        str(png),
        "--csv",
        str(csv),
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    maxima = [c["mu_max"] for c in data["curves"]]
    assert [c["speed_kmh"] for c in data["curves"]] == [10, 20, 36, 200]
    assert all(a > b for a, b in zip(maxima, maxima[1:], strict=False))
    assert all(0.2 < m < 0.36 for m in maxima)
    assert len(data["curves"][0]["points"][0]) == 2
    assert png.stat().st_size > 10_000 and csv.stat().st_size > 1000


@pytest.mark.parametrize(
    "args,needles",
    [
        (["--law", "hertz"], ["hertz", "polach"]),
        (["--condition", "moist"], ["moist", "article"]),
        (["--set", "wheel.load=-5"], ["wheel.load", "greater than or equal to 1000", "[N]"]),
        (["--set", "contact.k_s=0.9"], ["k_s <= k_a"]),
        (["--speeds", "ten"], ["--speeds"]),
    ],
)
def test_cli_bad_contact_input(args, needles):
    assert_clean_error(invoke("contact", "curves", *args), *needles)


# ----------------------------------------------------------------------------- transient creep


def test_relaxation_length_of_the_class_120_patch(patch):
    """σ = G a b c11 / k_t with Mindlin's k_t = 4 G √(ab)/(2 − ν): G cancels, so
    σ = c11 (2 − ν) √(ab) / 4 — about 14 mm, 1.6 a (the worked case of docs/contact.md)."""
    assert patch.tangential_stiffness == pytest.approx(1.26e9, rel=0.01)
    expected = patch.c11 * (2.0 - 0.28) * math.sqrt(patch.a * patch.b) / 4.0
    assert patch.relaxation_length == pytest.approx(expected, rel=1e-12)
    assert 0.012 < patch.relaxation_length < 0.016
    assert patch.relaxation_length / patch.a == pytest.approx(1.6, abs=0.1)


@pytest.mark.parametrize("condition", ["article", "dry", "wet"])
def test_transient_force_in_steady_state_is_the_steady_law(patch, condition):
    """With the creepage state at its steady value ξ = w/V_reg and the patch's slip V_reg ξ,
    the transient path gives Polach's steady force, and its slopes are the derivatives of it
    (central differences), and their sum along the steady state is the steady ∂F/∂w."""
    law = PolachLaw(patch, load_condition(condition), 0.1)
    rng = np.random.default_rng(14)
    for w, v in zip(rng.uniform(-3, 3, 40), rng.uniform(0, 60, 40), strict=True):
        v_reg = math.hypot(v, 0.1)
        xi = w / v_reg
        assert law.fast_creep_force(xi, w) == pytest.approx(law.force(w, v), rel=1e-12)
        f_xi, f_w = law.fast_creep_slopes(xi, w)
        h = 1e-6 * max(abs(xi), 1e-6)
        num_xi = (law.fast_creep_force(xi + h, w) - law.fast_creep_force(xi - h, w)) / (2 * h)
        num_w = (law.fast_creep_force(xi, w + 1e-7) - law.fast_creep_force(xi, w - 1e-7)) / 2e-7
        assert f_xi == pytest.approx(num_xi, rel=1e-5, abs=1e-3)
        assert f_w == pytest.approx(num_w, rel=1e-5, abs=1e-3)
        assert f_xi / v_reg + f_w == pytest.approx(law.fast_slopes(w, v)[0], rel=1e-9, abs=1e-6)
    xi = np.linspace(-0.05, 0.05, 101)
    w = 5.0 * xi
    expected = [law.fast_creep_force(a, b) for a, b in zip(xi, w, strict=True)]
    assert np.allclose(law.creep_force_array(xi, w), expected, rtol=1e-12, atol=1e-9)
