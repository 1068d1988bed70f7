"""The extreme-value statistics on synthetic maxima from a known GEV (torsim/studies/extremes.py).

Why these counts suffice: 200 synthetic experiments estimate a coverage with a binomial standard
error of √(0.9 · 0.1 / 200) = 0.021, so a correct 90 % interval lands at 0.85 or below with a
probability of about 1 % (2.4 standard errors), while an interval that ignores the shape's
uncertainty (a fixed-ξ or delta-method one) covers the 1000-ride level in 60–75 % of them and
fails clearly. 200 bootstrap refits per experiment place the 5 % and 95 % quantiles to within
about ±1.5 percentage points of probability — noise on each interval's ends that averages out
over the experiments. 75 maxima per experiment: a speed level of a few-hundred-ride programme.
All seeds are fixed: the test is deterministic; about 2 s.
"""

import numpy as np
import pytest
from scipy import stats

from torsim.studies.extremes import (
    TooFewMaxima,
    anderson_darling,
    convergence,
    fit_extremes,
    gev_quantile,
    pwm_gev,
    pwm_gumbel,
)

MU, SIGMA, XI = 100e3, 15e3, -0.1  # Nm; a bounded upper tail, as a torque capped by adhesion
RIDES = 1000


def _sample(n, rng, xi=XI):
    return stats.genextreme.rvs(-xi, MU, SIGMA, size=n, random_state=rng)


def test_fit_recovers_the_parameters_within_their_intervals():
    rng = np.random.default_rng(11)
    f = fit_extremes(_sample(300, rng), RIDES, level=0.9, bootstrap=1000, seed=1)
    assert f.gev_mu.covers(MU)
    assert f.gev_sigma.covers(SIGMA)
    assert f.gev_xi.covers(XI)
    true_level = gev_quantile(1 - 1 / RIDES, MU, SIGMA, XI)
    assert f.gev_return_level.covers(true_level)
    # the interval is informative, not the whole line
    assert f.gev_return_level.high - f.gev_return_level.low < 0.3 * true_level
    # the MLE beside it lands near the PWM estimate
    assert f.mle["xi"] == pytest.approx(f.gev_xi.estimate, abs=0.1)


def test_return_level_interval_covers_the_true_value_in_200_experiments():
    true_level = gev_quantile(1 - 1 / RIDES, MU, SIGMA, XI)
    rng = np.random.default_rng(7)
    hits = {"level": 0, "mu": 0, "sigma": 0, "xi": 0}
    for k in range(200):
        f = fit_extremes(_sample(75, rng), RIDES, 0.9, bootstrap=200, seed=k, with_mle=False)
        hits["level"] += f.gev_return_level.covers(true_level)
        hits["mu"] += f.gev_mu.covers(MU)
        hits["sigma"] += f.gev_sigma.covers(SIGMA)
        hits["xi"] += f.gev_xi.covers(XI)
    coverage = {k: v / 200 for k, v in hits.items()}
    assert coverage["level"] >= 0.85, coverage
    # each parameter's own 90 % interval too (a real check of the bootstrap, not only the level)
    assert min(coverage.values()) >= 0.85, coverage
    # and the intervals are not trivially wide: they miss now and then
    assert coverage["level"] <= 0.97, coverage


def test_pwm_estimators_against_closed_forms():
    # L-moments of a Gumbel: λ1 = μ + γσ, λ2 = σ ln 2 — a huge sample recovers μ, σ
    rng = np.random.default_rng(3)
    x = stats.gumbel_r.rvs(50.0, 4.0, size=200_000, random_state=rng)
    mu, sigma = pwm_gumbel(x)
    assert mu == pytest.approx(50.0, abs=0.05) and sigma == pytest.approx(4.0, abs=0.05)
    mu, sigma, xi = pwm_gev(x)
    assert xi == pytest.approx(0.0, abs=0.01)
    # ξ = 0 in the GEV quantile is Gumbel's: μ − σ ln(−ln p)
    p = 1 - 1 / RIDES
    assert gev_quantile(p, 1.0, 2.0, 0.0) == pytest.approx(1.0 - 2.0 * np.log(-np.log(p)))
    # GEV quantile against Coles eq. 3.4: μ − σ/ξ [1 − (−ln p)^−ξ]
    z = MU - SIGMA / XI * (1 - (-np.log(p)) ** (-XI))
    assert gev_quantile(p, MU, SIGMA, XI) == pytest.approx(z, rel=1e-12)


def test_anderson_darling_p_value_separates_gev_from_a_mixture():
    rng = np.random.default_rng(5)
    good = fit_extremes(_sample(150, rng), RIDES, bootstrap=400, seed=2, with_mle=False)
    assert good.gev_ad_p > 0.05 and good.gev_pp_r > 0.99
    # two clusters of maxima (e.g. two speed levels pooled) are no single GEV
    mixture = np.concatenate([rng.normal(40e3, 2e3, 75), rng.normal(150e3, 5e3, 75)])
    bad = fit_extremes(mixture, RIDES, bootstrap=400, seed=2, with_mle=False)
    assert bad.gev_ad_p < 0.01 and bad.gumbel_ad_p < 0.01
    # A² of a perfect fit's plotting positions is small, of a shifted CDF large
    u = (np.arange(1, 101) - 0.5) / 100
    assert anderson_darling(u, u) < 0.1 < anderson_darling(u, u**3)


def test_convergence_over_n_narrows_the_interval():
    rng = np.random.default_rng(9)
    rows = convergence(_sample(320, rng), rides=RIDES, bootstrap=300, seed=0)
    assert [r["n"] for r in rows] == [20, 40, 80, 160, 320]
    widths = [r["gev"]["high"] - r["gev"]["low"] for r in rows]
    assert widths[-1] < 0.7 * widths[0] and widths[-1] < widths[1]


def test_too_few_maxima_are_refused():
    with pytest.raises(TooFewMaxima):
        fit_extremes([1.0, 2.0, 3.0])
    with pytest.raises(TooFewMaxima):
        fit_extremes(np.ones(50))


def test_same_seed_same_numbers():
    x = _sample(60, np.random.default_rng(1))
    assert fit_extremes(x, seed=4, bootstrap=200) == fit_extremes(x, seed=4, bootstrap=200)


def test_the_reported_coverage_is_the_benchmark_result_file():
    """The report's coverage figures (torsim.studies.extremes.COVERAGE) are those of the
    study's result file, cell by cell: a rerun of benchmarks/coverage.py that moves them
    fails here."""
    import json
    from pathlib import Path

    from torsim.studies.extremes import COVERAGE

    path = Path(__file__).parents[1] / "benchmarks" / "results" / "coverage.json"
    cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
    assert [(c["n"], c["xi"], c["union"]) for c in cells] == list(COVERAGE)
    assert len(cells) == 16 and all(c["experiments"] == 200 for c in cells)


def test_reduced_coverage_grid_the_union_interval_holds():
    """Two cells of the coverage study, 60 experiments each (the full grid: benchmarks/
    coverage.py): the hardest for each method alone — a heavy tail at n = 20 (the bootstrap's)
    and a bounded one at n = 20 (the profile likelihood's). With 60 experiments the fraction's
    standard error is ≈ 0.035, so 0.80 is ~3.5 of them below the nominal 0.90."""
    from benchmarks.coverage import cell

    for n, xi in [(20, 0.2), (20, -0.3)]:
        r = cell(n, xi, 60, seed=7)
        assert r["union"] >= 0.80, r
        assert r["union"] >= max(r["profile"], r["bootstrap"]), r
