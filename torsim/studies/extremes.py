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
  maximum-likelihood fit (Coles ch. 3.3; :func:`mle_fit`, scipy's Nelder–Mead) is reported
  beside the PWM one and carries the profile-likelihood interval. No library offers
  vectorised PWM fitting (``lmoments3`` fits one sample per call), hence the few lines below.
  Hosking's rational approximation of the shape from the L-skewness τ3 has an error below
  9e-4 for −0.5 ≤ k ≤ 0.5; k is clipped to ±0.95 (Γ(1 + k) needs k > −1).
* **Sign convention**: scipy's ``genextreme`` shape ``c`` is Hosking's ``k`` = −ξ (Coles' ξ):
  ξ > 0 a heavy upper tail (Fréchet type), ξ < 0 a bounded one (Weibull type). Results carry ξ.
* **Interval: the smallest holding two.** (a) The parametric percentile bootstrap (Coles
  ch. 3.3.3): B samples of the sample's size drawn from the fitted PWM GEV, each refitted; the
  (1 ± level)/2 quantiles of the refitted return levels. (b) The profile likelihood of the
  return level (Coles ch. 4.3.3): the maximum-likelihood fit reparametrised by the level z,
  maximised over σ and ξ for each z; the interval holds the z whose deviance
  2(ℓ̂ − ℓ_p(z)) stays within χ²₁(level) (:func:`profile_return_levels`, vectorised over
  samples). The reported interval runs from the lower of the two low ends to the higher of
  the two high ends. Why: benchmarks/coverage.py measures each over n ∈ {20, 40, 75, 150} ×
  ξ ∈ {−0.3, −0.1, 0.1, 0.2}, 200 experiments per cell (benchmarks/results/coverage.json):
  the bootstrap alone under-covers at small n with a heavy tail (n = 20, ξ = 0.2), the
  profile alone at small n with a bounded one (n = 20, ξ = −0.3); the union holds ≥ 0.85
  wherever that file says so (its ``failing`` list names the cells where it does not).
  The profile's upper end is inf where the deviance never reaches the bound — a heavy tail
  the rides do not bound — and the report says so.
* **The shape's bounds.** PWM's k is clipped to ±0.95 (:data:`K_CLIP`); the likelihood fits
  keep ξ within :data:`XI_BOUNDS`. A fit at a bound is no estimate of ξ, so the fraction of
  bootstrap refits at the clip and whether the MLE sits at its bound are reported
  (``bootstrap_at_clip``, ``gev_profile_at_clip``). Where ξ < 0 the fitted GEV has an upper
  end μ − σ/ξ (``gev_upper_end``): no ride of it exceeds that; where that end lies below the
  largest ride, the PWM fit misses its own data's tail, and a return level near the end is
  no extrapolation but the fitted bound (the report says so).
* **Return period.** The N-ride return level z_N is the level one ride *at that speed level*
  exceeds with probability 1/N: F(z_N) = 1 − 1/N, z_N = μ − (σ/ξ)(1 − (−ln(1 − 1/N))^−ξ)
  (Coles eq. 3.4). "1000 rides" counts rides at one speed level of the programme; for the
  pooled group ("all") it counts programme rides with the programme's mix of levels.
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
from typing import TypedDict, Unpack

import numpy as np
from scipy import special, stats

EULER = 0.5772156649015329  # Euler–Mascheroni constant γ
K_CLIP = 0.95
MIN_SAMPLE = 10  # fewer maxima carry no information on a shape parameter
RETURN_RIDES = 1000.0  # the return period N of a fit unless told [rides]
LEVEL = 0.9  # the coverage of an interval unless told [-] (5 % … 95 %)


class TooFewMaxima(ValueError):
    """A fit needs at least ``MIN_SAMPLE`` maxima with some spread."""


def _check_sample(x: np.ndarray) -> None:
    """TooFewMaxima unless each sample (along the last axis) has ``MIN_SAMPLE`` values or more
    with some spread."""
    if x.shape[-1] < MIN_SAMPLE or np.any(np.ptp(x, axis=-1) <= 0):
        raise TooFewMaxima(f"{x.shape[-1]} maxima (need ≥ {MIN_SAMPLE} with some spread)")


def _ride_maxima(maxima) -> np.ndarray:
    """``maxima`` (one value per ride) sorted, NaN and inf left out, checked by
    :func:`_check_sample`."""
    x = np.sort(np.asarray(maxima, float))
    x = x[np.isfinite(x)]
    _check_sample(x)
    return x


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
    mle: dict = field(default_factory=dict)  # the maximum-likelihood GEV beside the PWM fit
    # the return level's two intervals (``gev_return_level`` holds both: see fit_extremes)
    gev_level_bootstrap: Interval | None = None  # PWM, parametric percentile bootstrap
    gev_level_profile: Interval | None = None  # MLE, profile likelihood (None: not computed)
    gev_profile_at_clip: bool = False  # the MLE's ξ at a bound of XI_BOUNDS
    gev_upper_end: float = math.inf  # μ − σ/ξ of the PWM GEV where ξ < 0 (a bounded tail)
    bootstrap_at_clip: float = 0.0  # fraction of bootstrap refits with ξ at ±K_CLIP

    def to_dict(self) -> dict:
        return asdict(self)


def _interval(estimate, samples, level) -> Interval:
    a = 0.5 * (1.0 - level)
    lo, hi = np.nanquantile(samples, [a, 1.0 - a])
    return Interval(float(estimate), float(lo), float(hi))


def fit_extremes(
    maxima,
    rides: float = RETURN_RIDES,
    level: float = LEVEL,
    bootstrap: int = 1000,
    seed: int = 0,
    with_mle: bool = True,
) -> ExtremeFit:
    """Fit GEV and Gumbel to ``maxima`` (one value per ride), the ``rides``-ride return level
    of each with a ``level`` interval — the GEV's: the smallest holding the parametric-bootstrap
    one (``bootstrap`` refits, generator seeded with ``seed``: the same data and seed give the
    same numbers) and the profile-likelihood one (module docstring); ``with_mle=False`` skips
    the likelihood fits, leaving the bootstrap interval alone (the convergence diagnostic) —
    and Anderson–Darling tests with bootstrap p-values."""
    x = _ride_maxima(maxima)
    n = len(x)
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
    boot = _interval(gev_quantile(p, mu, sigma, xi), b_rl, level)
    level_interval, prof, mle, at_clip = boot, None, {}, False
    if with_mle:
        pr = {k: v[0] for k, v in profile_return_levels(x, p, level).items()}
        prof = Interval(float(pr["estimate"]), float(pr["low"]), float(pr["high"]))
        at_clip = bool(pr["at_clip"])
        mle = {k: float(pr[k]) for k in ("mu", "sigma", "xi")}
        mle["return_level"] = prof.estimate
        # the interval reported: the smallest holding both (benchmarks/coverage.py: it holds
        # ≥ 0.85 where each alone falls short, e.g. bootstrap at n = 20, ξ = 0.2)
        level_interval = Interval(boot.estimate, min(boot.low, prof.low), max(boot.high, prof.high))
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
        gev_return_level=level_interval,
        gumbel_mu=_interval(g_mu, bg_mu, level),
        gumbel_sigma=_interval(g_sigma, bg_sigma, level),
        gumbel_return_level=_interval(stats.gumbel_r.ppf(p, g_mu, g_sigma), bg_rl, level),
        gev_ad=ad,
        gev_ad_p=float(np.mean(b_ad >= ad)),
        gumbel_ad=ad_g,
        gumbel_ad_p=float(np.mean(bg_ad >= ad_g)),
        gev_pp_r=pp_correlation(x, cdf_gev),
        gumbel_pp_r=pp_correlation(x, cdf_gum),
        mle=mle,
        gev_level_bootstrap=boot,
        gev_level_profile=prof,
        gev_profile_at_clip=at_clip,
        gev_upper_end=mu - sigma / xi if xi < 0 else math.inf,
        bootstrap_at_clip=float(np.mean(np.abs(b_xi) >= K_CLIP - 1e-12)),
    )


class FitSettings(TypedDict, total=False):
    """Keywords of :func:`fit_extremes` that a caller passes on to it (its defaults hold)."""

    rides: float  # the return period N [rides]
    level: float  # the intervals' coverage [-]
    seed: int  # of the bootstrap's generator


def convergence(
    maxima, *, sizes=None, bootstrap: int = 400, **fit: Unpack[FitSettings]
) -> list[dict]:
    """The GEV and Gumbel return levels with intervals from the first n maxima (in ride order)
    for growing n: how the estimate settles as rides are added. ``sizes`` default to
    20, 40, 80, … and the whole sample; each size is one :func:`fit_extremes` with ``fit``
    (``rides``, ``level``, ``seed``), ``bootstrap`` refits and no likelihood fit."""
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
            f = fit_extremes(x[:m], bootstrap=bootstrap, with_mle=False, **fit)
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
    maxima, periods, level: float = LEVEL, bootstrap: int = 1000, seed: int = 0
) -> dict[str, np.ndarray]:
    """GEV return levels over ``periods`` [rides] with the pointwise parametric-bootstrap band
    (the same estimator and generator as :func:`fit_extremes`), and the sample's plotting
    positions: ``period``, ``estimate``, ``low``, ``high``, ``points_period``, ``points``."""
    x = _ride_maxima(maxima)
    n = len(x)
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


# The reported interval's coverage (nominal 0.90), (n, ξ, fraction), as measured by
# benchmarks/coverage.py into benchmarks/results/coverage.json ("union"); the report names the
# cells below 0.85. tests/test_extremes.py checks these against that file.
_COVERAGE_XI = (-0.3, -0.1, 0.1, 0.2)  # the shapes ξ of the study, one column each
_COVERAGE_BY_N = {  # sample size n: the coverage at each ξ
    20: (0.92, 0.9, 0.96, 0.94),
    40: (0.935, 0.905, 0.96, 0.945),
    75: (0.96, 0.95, 0.935, 0.93),
    150: (0.965, 0.95, 0.935, 0.95),
}
COVERAGE: tuple[tuple[int, float, float], ...] = tuple(
    (n, xi, c) for n, row in _COVERAGE_BY_N.items() for xi, c in zip(_COVERAGE_XI, row, strict=True)
)

XI_BOUNDS = (-0.95, 1.0)  # the shape's range of the likelihood fits (below −1 it is irregular)
_GOLDEN = 0.5 * (math.sqrt(5.0) - 1.0)


def gev_nll(x, mu, sigma, xi) -> np.ndarray:
    """GEV negative log-likelihood (Coles eqs. 3.7, 3.9 for ξ → 0) of each sample (rows of
    ``x``, shape (B, n)) at its parameters (shape (B,)); inf outside the support."""
    x = np.atleast_2d(np.asarray(x, float))
    mu, sigma, xi = (np.asarray(v, float)[..., None] for v in (mu, sigma, xi))
    n = x.shape[-1]
    with np.errstate(all="ignore"):
        s = (x - mu) / sigma
        small = np.abs(xi) < 1e-6
        k = np.where(small, 1.0, xi)
        t = 1.0 + k * s  # outside the support t ≤ 0: log and power give NaN or inf there
        terms = (1.0 + 1.0 / k) * np.log(t) + t ** (-1.0 / k)
        if small.any():
            terms = np.where(small, s + np.exp(-s), terms)
        total = n * np.log(sigma[..., 0]) + terms.sum(axis=-1)
    return np.where(np.isnan(total) | (sigma[..., 0] <= 0), np.inf, total)


def _golden_min(f, a, b, iterations: int):
    """Vectorised golden-section search: the minimum of f over [a, b] per element (arrays of
    one shape; f maps such an array to values), assuming one minimum in each interval.
    Returns (argmin, min)."""
    c, d = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iterations):
        left = fc < fd  # the minimum lies in [a, d]
        a, b = np.where(left, a, c), np.where(left, d, b)
        c_new = np.where(left, b - _GOLDEN * (b - a), d)
        d_new = np.where(left, c, a + _GOLDEN * (b - a))
        fp = f(np.where(left, c_new, d_new))
        fc, fd = np.where(left, fp, fd), np.where(left, fc, fp)
        c, d = c_new, d_new
    best = fc < fd
    return np.where(best, c, d), np.minimum(fc, fd)


def profile_nll(x, level, y_p: float, iterations: int = 16):
    """The profile negative log-likelihood of the return level z (``level``, shape (B,)) of
    each sample (rows of ``x``): the GEV's nll minimised over σ and ξ ∈ ``XI_BOUNDS`` with
    μ = z − σ (y_p^−ξ − 1)/ξ (Coles eq. 3.4 solved for μ; y_p = −ln p). Nested vectorised
    golden-section searches, σ on a log scale from the support's lower bound. Returns
    (nll, ξ at the minimum)."""
    x = np.atleast_2d(np.asarray(x, float))
    z = np.asarray(level, float)
    lo, hi = x.min(axis=-1), x.max(axis=-1)
    spread = x.std(axis=-1) + 1e-12

    def over_sigma(xi):
        with np.errstate(all="ignore"):
            c = np.where(np.abs(xi) < 1e-6, -math.log(y_p), (y_p**-xi - 1.0) / xi)
            # support: every x inside it needs σ above this (module docstring's t > 0)
            floor = np.where(xi > 0, xi * (z - lo), -xi * (hi - z)) / y_p**-xi
        floor = np.maximum(floor, 0.0)
        a = np.log(np.maximum(floor * (1 + 1e-9), 1e-3 * spread))
        b = np.log(np.maximum(floor, 0.0) + 20.0 * spread)

        def f(log_sigma):
            sigma = np.exp(log_sigma)
            return gev_nll(x, z - sigma * c, sigma, xi)

        return _golden_min(f, a, b, iterations)[1]

    shape = z.shape
    xi, nll = _golden_min(
        over_sigma, np.full(shape, XI_BOUNDS[0]), np.full(shape, XI_BOUNDS[1]), iterations
    )
    return nll, xi


def mle_fit(x) -> tuple[float, float, float, float]:
    """Maximum-likelihood GEV (μ, σ, ξ, nll) of one sample, ξ within ``XI_BOUNDS``, started
    from the PWM fit (scipy's Nelder–Mead on μ, ln σ, ξ)."""
    from scipy import optimize

    x = np.asarray(x, float)
    mu0, s0, xi0 = (float(v) for v in pwm_gev(x))
    xi0 = min(max(xi0, XI_BOUNDS[0] + 0.05), XI_BOUNDS[1] - 0.05)
    scale = float(np.std(x)) or 1.0

    def nll(v):
        return float(gev_nll(x, v[0] * scale, math.exp(v[1]) * scale, v[2])[0])

    r = optimize.minimize(
        nll,
        [mu0 / scale, math.log(s0 / scale), xi0],
        method="Nelder-Mead",
        bounds=[(None, None), (None, None), XI_BOUNDS],
        options={"xatol": 1e-6, "fatol": 1e-8, "maxiter": 3000},
    )
    return float(r.x[0] * scale), float(math.exp(r.x[1]) * scale), float(r.x[2]), float(r.fun)


def profile_return_levels(samples, p: float, level: float = LEVEL) -> dict[str, np.ndarray]:
    """Maximum-likelihood return levels at non-exceedance ``p`` of each sample (rows) with
    their profile-likelihood intervals (Coles ch. 4.3.3; ch. 3.3.3 for the GEV): the levels z
    whose deviance 2 (ℓ_p(z) − ℓ̂) stays within χ²₁(``level``). Arrays: ``estimate``, ``low``,
    ``high`` (inf where the deviance never reaches the bound within 256 σ̂: a heavy tail the
    data do not bound), ``mu``, ``sigma``, ``xi``, ``at_clip`` (the fit's ξ at a bound of
    ``XI_BOUNDS``: the interval is then partly the clip's, not the likelihood's) and
    ``upper_end`` (μ − σ/ξ where ξ < 0: no ride of the fitted GEV exceeds it; else inf)."""
    x = np.sort(np.atleast_2d(np.asarray(samples, float)), axis=-1)
    _check_sample(x)
    fits = np.array([mle_fit(row) for row in x])
    mu, sigma, xi, nll_hat = fits.T
    y_p = -math.log(p)
    z_hat = np.asarray(gev_quantile(p, mu, sigma, xi), float)
    nll_hat = np.minimum(nll_hat, profile_nll(x, z_hat, y_p)[0])
    crit = 0.5 * float(stats.chi2.ppf(level, 1))

    def excess(z):
        """ℓ_p − ℓ̂ − χ²/2 at the levels z (B, k): every row's k levels in one batch."""
        k = z.shape[1]
        nll = profile_nll(np.repeat(x, k, axis=0), z.ravel(), y_p)[0].reshape(z.shape)
        return nll - nll_hat[:, None] - crit  # > 0 outside the interval

    # the first of the steps σ̂ · 2^j (j = 0 … 8) on each side past the bound, in one batch
    steps = 2.0 ** np.arange(9)
    sides = np.array([-1.0, 1.0])
    trial = z_hat[:, None, None] + sides[None, :, None] * sigma[:, None, None] * steps
    out = excess(trial.reshape(len(z_hat), -1)).reshape(trial.shape) > 0
    found = out.any(axis=-1)
    j = np.argmax(out, axis=-1)  # the first step outside (0 where none: then not found)
    outer = np.take_along_axis(trial, j[..., None], axis=-1)[..., 0]
    inner = np.where(
        j > 0, np.take_along_axis(trial, np.maximum(j - 1, 0)[..., None], axis=-1)[..., 0],
        z_hat[:, None],
    )  # fmt: skip
    for _ in range(10):  # bisection inside [inner, outer], both sides in one batch
        mid = 0.5 * (inner + outer)
        past = excess(mid) > 0
        outer, inner = np.where(past, mid, outer), np.where(past, inner, mid)
    ends = np.where(found, 0.5 * (inner + outer), sides * np.inf)

    with np.errstate(divide="ignore"):
        end = np.where(xi < 0, mu - sigma / np.where(xi < 0, xi, -1.0), np.inf)
    return {
        "estimate": z_hat,
        "low": ends[:, 0],
        "high": ends[:, 1],
        "mu": mu,
        "sigma": sigma,
        "xi": xi,
        "at_clip": np.minimum(xi - XI_BOUNDS[0], XI_BOUNDS[1] - xi) < 1e-3,
        "upper_end": end,
    }
