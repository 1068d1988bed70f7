"""Extreme values of ride maxima: GEV and Gumbel fits, return levels, bootstrap intervals.

The largest |M_t| of each ride is a block maximum; the generalised extreme value distribution
(GEV, Gumbel its ξ = 0 case) is the limit law of such maxima (Fisher–Tippett–Gnedenko; Coles,
*An Introduction to Statistical Modeling of Extreme Values*, Springer 2001, ch. 3). This module
fits both to a sample of ride maxima, gives the *N-ride return level* — the GEV quantile at
1 − 1/N, the level one ride in N exceeds on average (Coles eq. 3.4) — with a parametric
bootstrap interval, checks the fit, and follows the estimate as the number of rides grows.

Choices (and why):

* **Estimator: probability-weighted moments / L-moments** (Hosking, Wallis and Wood,
  Technometrics 27 (1985) 251–261; Hosking, J. R. Statist. Soc. B 52 (1990) 105–124), for the
  point estimate and inside the bootstrap alike. For the sample sizes of a test-ride programme
  (tens to a few hundred rides per speed level) PWM estimates of GEV quantiles have smaller
  mean-square error than maximum likelihood (Hosking et al. 1985, tables 2–4), they always
  exist (the likelihood of a small sample can be unbounded for ξ > 1 or fail to converge), and
  they are closed-form, so thousands of bootstrap refits are one vectorised numpy pass instead
  of thousands of numerical optimisations (scipy's ``genextreme.fit`` takes ~20 ms each). The
  maximum-likelihood fit (``scipy.stats.genextreme.fit``, Coles ch. 3.3) is reported beside the
  PWM one (:func:`mle_gev`) as a check. No library offers vectorised PWM fitting (``lmoments3``
  fits one sample per call), hence the few lines below. Hosking's rational approximation of the
  shape from the L-skewness τ3 has an error below 9e-4 for −0.5 ≤ k ≤ 0.5; k is clipped to
  ±0.95 (Γ(1 + k) needs k > −1), which only a degenerate bootstrap sample reaches.
* **Sign convention**: scipy's ``genextreme`` shape ``c`` is Hosking's ``k`` = −ξ (Coles' ξ):
  ξ > 0 a heavy upper tail (Fréchet type), ξ < 0 a bounded one (Weibull type). Results carry ξ.
* **Interval: parametric percentile bootstrap** (Coles ch. 3.3.3 names it beside the profile
  likelihood): B samples of the sample's size drawn from the fitted GEV, each refitted; the
  (1 ± level)/2 quantiles of the refitted return levels and parameters are the interval. It
  carries the uncertainty of ξ into the return level, which a delta-method interval on the
  normal approximation understates for long return periods.
* **Goodness of fit: Anderson–Darling** A², which weights the tails (where a return level
  lives) more than Kolmogorov–Smirnov does. Its usual tables assume known parameters; with
  estimated ones they are far too lenient, so the p-value here is the parametric-bootstrap one
  (each bootstrap sample's A² against its own refitted GEV — the same estimation step as the
  data's; Stephens 1977 for the principle). The probability-plot correlation (PP, Coles
  ch. 3.3.3's diagnostic plot as one number) is given beside it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import special, stats

EULER = 0.5772156649015329  # Euler–Mascheroni constant γ
K_CLIP = 0.95
MIN_SAMPLE = 10  # fewer maxima carry no information on a shape parameter


class TooFewMaxima(ValueError):
    """A fit needs at least ``MIN_SAMPLE`` maxima with some spread."""


def _lmoments(sorted_x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample L-moments l1, l2, l3 along the last axis of sorted samples (Hosking 1990, eq. 2.4
    via the unbiased probability-weighted moments b0, b1, b2)."""
    n = sorted_x.shape[-1]
    i = np.arange(n, dtype=float)  # i − 1 for 1-based ranks
    b0 = sorted_x.mean(axis=-1)
    b1 = (sorted_x * (i / (n - 1))).mean(axis=-1)
    b2 = (sorted_x * (i * (i - 1) / ((n - 1) * (n - 2)))).mean(axis=-1)
    return b0, 2 * b1 - b0, 6 * b2 - 6 * b1 + b0


def pwm_gev(x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """GEV location μ, scale σ, shape ξ (Coles' sign) by PWM of each sample along the last axis.

    Hosking, Wallis and Wood (1985), eqs. (13)–(15): c = 2/(3 + τ3) − ln 2/ln 3,
    k ≈ 7.8590 c + 2.9554 c², σ = l2 k / ((1 − 2^−k) Γ(1 + k)), μ = l1 + σ (Γ(1 + k) − 1)/k,
    ξ = −k (the k → 0 limits taken where |k| < 1e-6)."""
    x = np.sort(np.asarray(x, float), axis=-1)
    l1, l2, l3 = _lmoments(x)
    with np.errstate(divide="ignore", invalid="ignore"):
        t3 = l3 / l2
    c = 2.0 / (3.0 + t3) - math.log(2.0) / math.log(3.0)
    k = np.clip(7.8590 * c + 2.9554 * c**2, -K_CLIP, K_CLIP)
    small = np.abs(k) < 1e-6
    ks = np.where(small, 1.0, k)
    g = special.gamma(1.0 + ks)
    sigma = np.where(small, l2 / math.log(2.0), l2 * ks / ((1.0 - 2.0 ** (-ks)) * g))
    mu = np.where(small, l1 - EULER * sigma, l1 + sigma * (g - 1.0) / ks)
    return mu, sigma, -k


def pwm_gumbel(x) -> tuple[np.ndarray, np.ndarray]:
    """Gumbel location μ and scale σ by PWM along the last axis: σ = l2/ln 2, μ = l1 − γ σ
    (Hosking 1990, Table 1)."""
    x = np.sort(np.asarray(x, float), axis=-1)
    l1, l2, _ = _lmoments(x)
    sigma = l2 / math.log(2.0)
    return l1 - EULER * sigma, sigma


def gev_quantile(p, mu, sigma, xi):
    """GEV quantile at non-exceedance probability p (Coles eq. 3.4); ξ = 0 gives Gumbel's."""
    return stats.genextreme.ppf(p, -np.asarray(xi, float), loc=mu, scale=sigma)


def gev_cdf(x, mu, sigma, xi):
    """GEV non-exceedance probability F(x) (Coles eq. 3.2), the inverse of :func:`gev_quantile`;
    ξ = 0 gives Gumbel's."""
    return stats.genextreme.cdf(x, -np.asarray(xi, float), loc=mu, scale=sigma)


def return_period_probability(rides: float) -> float:
    """Non-exceedance probability 1 − 1/N of the N-ride return level."""
    if not rides > 1:
        raise ValueError(f"a return period must exceed 1 ride, got {rides}")
    return 1.0 - 1.0 / rides


def anderson_darling(sorted_x: np.ndarray, cdf: np.ndarray) -> np.ndarray:
    """A² of sorted samples against their CDF values ``cdf`` (same shape), last axis:
    A² = −n − (1/n) Σ (2i − 1) [ln F(x_i) + ln(1 − F(x_{n+1−i}))]."""
    n = sorted_x.shape[-1]
    f = np.clip(cdf, 1e-300, 1.0 - 1e-16)
    i = np.arange(1, n + 1)
    s = ((2 * i - 1) * (np.log(f) + np.log1p(-f[..., ::-1]))).sum(axis=-1)
    return -n - s / n


def pp_correlation(sorted_x: np.ndarray, cdf: np.ndarray) -> float:
    """Correlation of the probability plot: fitted F(x_(i)) against plotting positions
    i/(n + 1) (Coles ch. 3.3.3's PP plot as one number; 1 is a perfect fit)."""
    n = len(sorted_x)
    return float(np.corrcoef(cdf, np.arange(1, n + 1) / (n + 1))[0, 1])


@dataclass
class Interval:
    estimate: float
    low: float
    high: float

    def covers(self, value: float) -> bool:
        return self.low <= value <= self.high


@dataclass
class ExtremeFit:
    """GEV and Gumbel fits of one sample of ride maxima (see module docstring). Units of the
    data (Nm for torques). ``level`` is the interval's coverage (0.9: 5 % … 95 %)."""

    n: int
    rides: float  # the return period N [rides]
    level: float
    bootstrap: int
    seed: int
    largest: float  # the largest value in the sample
    gev_mu: Interval
    gev_sigma: Interval
    gev_xi: Interval
    gev_return_level: Interval
    gumbel_mu: Interval
    gumbel_sigma: Interval
    gumbel_return_level: Interval
    gev_ad: float  # Anderson–Darling A² of the GEV fit
    gev_ad_p: float  # its parametric-bootstrap p-value
    gumbel_ad: float
    gumbel_ad_p: float
    gev_pp_r: float
    gumbel_pp_r: float
    mle: dict = field(default_factory=dict)  # scipy's maximum-likelihood GEV beside the PWM fit

    def to_dict(self) -> dict:
        return asdict(self)


def _interval(estimate, samples, level) -> Interval:
    a = 0.5 * (1.0 - level)
    lo, hi = np.nanquantile(samples, [a, 1.0 - a])
    return Interval(float(estimate), float(lo), float(hi))


def fit_extremes(
    maxima,
    rides: float = 1000.0,
    level: float = 0.9,
    bootstrap: int = 1000,
    seed: int = 0,
    with_mle: bool = True,
) -> ExtremeFit:
    """Fit GEV and Gumbel to ``maxima`` (one value per ride), the ``rides``-ride return level
    of each with a ``level`` parametric-bootstrap interval of ``bootstrap`` refits (generator
    seeded with ``seed``: the same data and seed give the same numbers), and Anderson–Darling
    tests with bootstrap p-values."""
    x = np.sort(np.asarray(maxima, float))
    x = x[np.isfinite(x)]
    n = len(x)
    if n < MIN_SAMPLE or np.ptp(x) <= 0:
        raise TooFewMaxima(f"{n} maxima (need ≥ {MIN_SAMPLE} with some spread)")
    p = return_period_probability(rides)
    rng = np.random.default_rng(seed)
    mu, sigma, xi = (float(v) for v in pwm_gev(x))
    g_mu, g_sigma = (float(v) for v in pwm_gumbel(x))
    # GEV bootstrap: samples from the fitted GEV, refitted by the same estimator
    u = rng.random((bootstrap, n))
    sample = np.sort(stats.genextreme.ppf(u, -xi, loc=mu, scale=sigma), axis=1)
    b_mu, b_sigma, b_xi = pwm_gev(sample)
    b_rl = gev_quantile(p, b_mu, b_sigma, b_xi)
    b_ad = anderson_darling(
        sample, stats.genextreme.cdf(sample, -b_xi[:, None], b_mu[:, None], b_sigma[:, None])
    )
    # Gumbel bootstrap
    ug = rng.random((bootstrap, n))
    gsample = np.sort(stats.gumbel_r.ppf(ug, loc=g_mu, scale=g_sigma), axis=1)
    bg_mu, bg_sigma = pwm_gumbel(gsample)
    bg_rl = stats.gumbel_r.ppf(p, bg_mu, bg_sigma)
    bg_ad = anderson_darling(
        gsample, stats.gumbel_r.cdf(gsample, bg_mu[:, None], bg_sigma[:, None])
    )
    cdf_gev = gev_cdf(x, mu, sigma, xi)
    cdf_gum = stats.gumbel_r.cdf(x, g_mu, g_sigma)
    ad, ad_g = float(anderson_darling(x, cdf_gev)), float(anderson_darling(x, cdf_gum))
    return ExtremeFit(
        n=n,
        rides=float(rides),
        level=level,
        bootstrap=bootstrap,
        seed=seed,
        largest=float(x[-1]),
        gev_mu=_interval(mu, b_mu, level),
        gev_sigma=_interval(sigma, b_sigma, level),
        gev_xi=_interval(xi, b_xi, level),
        gev_return_level=_interval(gev_quantile(p, mu, sigma, xi), b_rl, level),
        gumbel_mu=_interval(g_mu, bg_mu, level),
        gumbel_sigma=_interval(g_sigma, bg_sigma, level),
        gumbel_return_level=_interval(stats.gumbel_r.ppf(p, g_mu, g_sigma), bg_rl, level),
        gev_ad=ad,
        gev_ad_p=float(np.mean(b_ad >= ad)),
        gumbel_ad=ad_g,
        gumbel_ad_p=float(np.mean(bg_ad >= ad_g)),
        gev_pp_r=pp_correlation(x, cdf_gev),
        gumbel_pp_r=pp_correlation(x, cdf_gum),
        mle=mle_gev(x, p) if with_mle else {},
    )


def mle_gev(x, p: float) -> dict:
    """scipy's maximum-likelihood GEV (Coles ch. 3.3) started from the PWM fit: μ, σ, ξ and the
    return level at non-exceedance ``p``; empty where the optimiser fails."""
    mu0, s0, xi0 = (float(v) for v in pwm_gev(x))
    try:
        c, loc, scale = stats.genextreme.fit(x, -xi0, loc=mu0, scale=s0)
    except (RuntimeError, ValueError, FloatingPointError):
        return {}
    if not all(map(math.isfinite, (c, loc, scale))):
        return {}
    return {
        "mu": float(loc),
        "sigma": float(scale),
        "xi": float(-c),
        "return_level": float(stats.genextreme.ppf(p, c, loc, scale)),
    }


def convergence(
    maxima,
    rides: float = 1000.0,
    level: float = 0.9,
    bootstrap: int = 400,
    seed: int = 0,
    sizes=None,
) -> list[dict]:
    """The GEV and Gumbel return levels with intervals from the first n maxima (in ride order)
    for growing n: how the estimate settles as rides are added. ``sizes`` default to
    20, 40, 80, … and the whole sample."""
    x = np.asarray(maxima, float)
    n = len(x)
    if sizes is None:
        sizes, m = [], MIN_SAMPLE * 2
        while m < n:
            sizes.append(m)
            m *= 2
        sizes.append(n)
    out = []
    for m in sizes:
        if m < MIN_SAMPLE:
            continue
        try:
            f = fit_extremes(x[:m], rides, level, bootstrap, seed, with_mle=False)
        except TooFewMaxima:
            continue
        out.append(
            {
                "n": m,
                "largest": f.largest,
                "gev": asdict(f.gev_return_level),
                "gumbel": asdict(f.gumbel_return_level),
                "gev_xi": f.gev_xi.estimate,
            }
        )
    return out


def return_level_curve(
    maxima, periods, level: float = 0.9, bootstrap: int = 1000, seed: int = 0
) -> dict[str, np.ndarray]:
    """GEV return levels over ``periods`` [rides] with the pointwise parametric-bootstrap band
    (the same estimator and generator as :func:`fit_extremes`), and the sample's plotting
    positions: ``period``, ``estimate``, ``low``, ``high``, ``points_period``, ``points``."""
    x = np.sort(np.asarray(maxima, float))
    x = x[np.isfinite(x)]
    n = len(x)
    if n < MIN_SAMPLE or np.ptp(x) <= 0:
        raise TooFewMaxima(f"{n} maxima (need ≥ {MIN_SAMPLE} with some spread)")
    periods = np.asarray(periods, float)
    p = 1.0 - 1.0 / periods
    mu, sigma, xi = (float(v) for v in pwm_gev(x))
    rng = np.random.default_rng(seed)
    sample = stats.genextreme.ppf(rng.random((bootstrap, n)), -xi, loc=mu, scale=sigma)
    b_mu, b_sigma, b_xi = pwm_gev(sample)
    levels = gev_quantile(p[None, :], b_mu[:, None], b_sigma[:, None], b_xi[:, None])
    a = 0.5 * (1.0 - level)
    low, high = np.nanquantile(levels, [a, 1.0 - a], axis=0)
    return {
        "period": periods,
        "estimate": gev_quantile(p, mu, sigma, xi),
        "low": low,
        "high": high,
        "points_period": (n + 1) / (n + 1 - np.arange(1, n + 1)),  # Weibull plotting positions
        "points": x,
    }
