"""The tests of the diagnosis as plain functions returning results objects (numpy/scipy).

Sign convention throughout: a difference is simulated - measured, i.e. what the simulation
gets wrong (positive: the simulation is too high).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

NAN = float("nan")


@dataclass(frozen=True)
class BiasTest:
    """Welch's test of mean_sim - mean_meas. ``p`` is NaN when both SDs are 0 (no test)."""

    bias: float
    se: float
    df: float
    t: float  # bias / se, the bias in units of its standard error ("bias_z")
    p: float
    ci_low: float
    ci_high: float
    rel_bias: float  # bias / |mean_meas|
    hedges_g: float  # bias / pooled SD, small-sample corrected

    def summary(self) -> str:
        return (f"bias {self.bias:+.4g} (se {self.se:.3g}, 95% CI [{self.ci_low:.4g}, "
                f"{self.ci_high:.4g}]), t {self.t:.3g} on {self.df:.3g} df, p {self.p:.3g}, "
                f"relative {100 * self.rel_bias:+.2f} %, Hedges g {self.hedges_g:.3g}")


def welch(mean_m: float, sd_m: float, n_m: int, mean_s: float, sd_s: float, n_s: int,
          level: float = 0.95) -> BiasTest:
    """Welch's unequal-variance t test from summary statistics.

    se = sqrt(s_m^2/n_m + s_s^2/n_s); df (Welch-Satterthwaite)
    = se^4 / (v_m^2/(n_m-1) + v_s^2/(n_s-1)) with v = s^2/n; t = bias/se, two-sided p.
    A side with sd = 0 adds nothing to se or df (df comes from the other side); with both
    sd = 0 there is no test (se = 0, p = NaN). Hedges g = bias/s_pooled * (1 - 3/(4N - 9)).
    """
    for sd, n in ((sd_m, n_m), (sd_s, n_s)):
        if n < 1 or sd < 0.0 or (n == 1 and sd > 0.0):
            raise ValueError(f"welch: sd={sd} with n={n} (need n >= 1, sd >= 0, sd = 0 if n = 1)")
    bias = float(mean_s - mean_m)
    v_m, v_s = sd_m**2 / n_m, sd_s**2 / n_s
    se = math.sqrt(v_m + v_s)
    rel = bias / abs(mean_m) if mean_m != 0.0 else NAN
    N = n_m + n_s
    pooled = math.sqrt(((n_m - 1) * sd_m**2 + (n_s - 1) * sd_s**2) / (N - 2)) if N > 2 else 0.0
    g = bias / pooled * (1.0 - 3.0 / (4.0 * N - 9.0)) if pooled > 0.0 else NAN
    if se == 0.0:
        return BiasTest(bias, 0.0, NAN, NAN, NAN, NAN, NAN, rel, g)
    den = sum(v**2 / (n - 1) for v, n in ((v_m, n_m), (v_s, n_s)) if v > 0.0)
    df = (v_m + v_s) ** 2 / den
    t = bias / se
    p = float(2.0 * stats.t.sf(abs(t), df))
    half = float(stats.t.ppf(0.5 + level / 2.0, df)) * se
    return BiasTest(bias, se, df, t, p, bias - half, bias + half, rel, g)


@dataclass(frozen=True)
class SpreadTest:
    """Variance-ratio test of sd_sim / sd_meas; ``p`` NaN when both SDs are 0."""

    sd_ratio: float
    F: float  # sd_sim^2 / sd_meas^2
    df_sim: int
    df_meas: int
    p: float

    def summary(self) -> str:
        return (f"sd ratio {self.sd_ratio:.3g} (F {self.F:.3g} on {self.df_sim}, "
                f"{self.df_meas} df), p {self.p:.3g}")


def variance_ratio(sd_m: float, n_m: int, sd_s: float, n_s: int) -> SpreadTest:
    """Two-sided F test of sigma_sim^2 = sigma_meas^2: F = s_s^2/s_m^2 on (n_s-1, n_m-1) df,
    p = 2 min(P(F' <= F), P(F' >= F)). Needs n >= 2 on both sides."""
    if n_m < 2 or n_s < 2:
        raise ValueError(f"spread test needs n >= 2 on both sides (n_meas={n_m}, n_sim={n_s})")
    d1, d2 = n_s - 1, n_m - 1
    if sd_m == 0.0 and sd_s == 0.0:
        return SpreadTest(NAN, NAN, d1, d2, NAN)
    if sd_m == 0.0:
        return SpreadTest(math.inf, math.inf, d1, d2, 0.0)
    F = (sd_s / sd_m) ** 2
    p = float(min(1.0, 2.0 * min(stats.f.cdf(F, d1, d2), stats.f.sf(F, d1, d2))))
    return SpreadTest(sd_s / sd_m, F, d1, d2, p)


def brown_forsythe(values_m: Sequence[float], values_s: Sequence[float]) -> tuple[float, float]:
    """Brown-Forsythe test of equal spread (Levene's test on absolute deviations from the
    median; ANOVA F on z = |x - median|): ``(W, p)``; NaN when both samples are constant."""
    a, b = np.asarray(values_m, float), np.asarray(values_s, float)
    if np.ptp(a) == 0.0 and np.ptp(b) == 0.0:
        return NAN, NAN
    res = stats.levene(a, b, center="median")
    return float(res.statistic), float(res.pvalue)


@dataclass(frozen=True)
class TrendTest:
    """A straight line of the residual against H and the test of its slope.

    ``method``: 'welch-contrast' (:func:`welch_slope`), 'wls-t' (:func:`wls_slope`, k >= 3:
    residual scale estimated, t on k-2 df) or 'z-2points' (:func:`wls_slope`, k = 2).
    """

    slope: float  # residual units per m of H
    intercept: float
    se: float
    df: float  # inf for the z form
    ci_low: float
    ci_high: float
    p: float
    k: int
    method: str
    p_known_se: float  # z test taking the se's as exact (= p for k = 2): reported, not used

    def summary(self) -> str:
        return (f"slope {self.slope:+.4g} per m (se {self.se:.3g}, 95% CI [{self.ci_low:.4g}, "
                f"{self.ci_high:.4g}]), p {self.p:.3g}, {self.k} conditions, {self.method}; "
                f"p with known se {self.p_known_se:.3g}")


def wls_slope(x: Sequence[float], y: Sequence[float], se: Sequence[float],
              level: float = 0.95) -> TrendTest:
    """Slope of ``y`` (k,) against ``x`` (k,) with weights w = 1/se^2.

    b = sum w (x - xw)(y - yw) / Sxx, Sxx = sum w (x - xw)^2 (xw, yw weighted means).
    k >= 3: s^2 = sum w e^2 / (k - 2), se_b = s / sqrt(Sxx), t on k-2 df (the usual WLS
    with an estimated scale). k = 2: se_b = 1/sqrt(Sxx) = sqrt(se_1^2 + se_2^2)/|x_2 - x_1|,
    a z test (no residual df is left to estimate a scale). ``p_known_se`` is that z test
    for any k (anti-conservative when the se's come from a few repeats).

    Raises:
        ValueError: k < 2, x all equal, or an se that is not > 0.
    """
    x, y, se = (np.asarray(v, float) for v in (x, y, se))
    k = x.size
    if k < 2:
        raise ValueError(f"a trend needs at least 2 conditions, got {k}")
    if np.ptp(x) == 0.0:
        raise ValueError("a trend needs at least 2 distinct heights")
    if not np.all(se > 0.0):
        raise ValueError(f"a weighted trend needs se > 0 at every condition, got {se.tolist()}")
    w = 1.0 / se**2
    xw, yw = np.sum(w * x) / w.sum(), np.sum(w * y) / w.sum()
    sxx = float(np.sum(w * (x - xw) ** 2))
    b = float(np.sum(w * (x - xw) * (y - yw)) / sxx)
    a = float(yw - b * xw)
    p_known = float(2.0 * stats.norm.sf(abs(b) * math.sqrt(sxx)))
    if k >= 3:
        df = float(k - 2)
        s2 = float(np.sum(w * (y - a - b * x) ** 2) / df)
        se_b = math.sqrt(s2 / sxx)
        q = float(stats.t.ppf(0.5 + level / 2.0, df))
        p = float(2.0 * stats.t.sf(abs(b) / se_b, df)) if se_b > 0 else 0.0
        method = "wls-t"
    else:
        df = math.inf
        se_b = 1.0 / math.sqrt(sxx)
        q = float(stats.norm.ppf(0.5 + level / 2.0))
        p = float(2.0 * stats.norm.sf(abs(b) / se_b))
        method = "z-2points"
    return TrendTest(b, a, se_b, df, b - q * se_b, b + q * se_b, p, k, method, p_known)


def welch_slope(x: Sequence[float], y: Sequence[float], var_meas: Sequence[float],
                n_meas: Sequence[int], var_sim: Sequence[float], n_sim: Sequence[int],
                level: float = 0.95) -> TrendTest:
    """Least-squares slope of the residual means ``y`` (k,) against ``x`` (k,), tested with
    the within-condition variances (Welch's linear contrast).

    b = sum c_i y_i with c_i = (x_i - x_bar) / sum (x - x_bar)^2 (unweighted, so the
    contrast does not depend on the noisy variances); Var b = sum c_i^2 (u_i + v_i) with
    u_i, v_i = var_meas, var_sim = s^2/n of each mean; df (Welch-Satterthwaite over the 2k
    components) = (Var b)^2 / sum [(c_i^2 u_i)^2/(n_meas,i - 1) + (c_i^2 v_i)^2/(n_sim,i - 1)];
    t = b / sqrt(Var b). Valid for any k >= 2 and, unlike a residual-scale estimate on k-2
    df, it keeps power with three heights.

    Raises:
        ValueError: k < 2, x all equal, or every variance 0.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    u, v = np.asarray(var_meas, float), np.asarray(var_sim, float)
    nu, nv = np.asarray(n_meas, float), np.asarray(n_sim, float)
    k = x.size
    if k < 2:
        raise ValueError(f"a trend needs at least 2 conditions, got {k}")
    if np.ptp(x) == 0.0:
        raise ValueError("a trend needs at least 2 distinct heights")
    c = (x - x.mean()) / np.sum((x - x.mean()) ** 2)
    b = float(c @ y)
    a = float(y.mean() - b * x.mean())
    var = float(np.sum(c**2 * (u + v)))
    if var <= 0.0:
        raise ValueError("a trend test needs a non-zero variance at some condition")
    den = sum(float(np.sum(np.where(w > 0, (c**2 * w) ** 2 / np.maximum(n - 1, 1), 0.0)))
              for w, n in ((u, nu), (v, nv)))
    df = var**2 / den
    se_b = math.sqrt(var)
    q = float(stats.t.ppf(0.5 + level / 2.0, df))
    p = float(2.0 * stats.t.sf(abs(b) / se_b, df))
    p_known = float(2.0 * stats.norm.sf(abs(b) / se_b))
    return TrendTest(b, a, se_b, df, b - q * se_b, b + q * se_b, p, k, "welch-contrast",
                     p_known)


def holm(p: Sequence[float]) -> np.ndarray:
    """Holm's step-down adjusted p-values, (m,) -> (m,), in the input order.

    Sorted ascending p_(1) <= ... <= p_(m): p~_(i) = max_{j <= i} min(1, (m - j + 1) p_(j)).
    NaN entries (tests that could not be run) stay NaN and do not count in m.
    """
    p = np.asarray(p, float)
    out = np.full(p.shape, np.nan)
    ok = np.flatnonzero(np.isfinite(p))
    m = ok.size
    if m == 0:
        return out
    order = ok[np.argsort(p[ok], kind="stable")]
    adj = np.minimum(1.0, (m - np.arange(m)) * p[order])
    out[order] = np.maximum.accumulate(adj)
    return out


@dataclass(frozen=True)
class PooledTest:
    """Stouffer's combination of signed per-condition tests: Z = sum z_i / sqrt(m)."""

    Z: float  # < 0: the simulated values (or spreads) lie below the measured ones overall
    p: float  # two-sided
    m: int

    def summary(self) -> str:
        return f"Stouffer Z {self.Z:+.3g} over {self.m} conditions, p {self.p:.3g}"


def stouffer(lower_tail: Sequence[float]) -> PooledTest:
    """Pool one-sided lower-tail probabilities u_i = P(T_i <= t_i | H0), (m,), of independent
    tests: z_i = Phi^-1(u_i), Z = sum z_i / sqrt(m) ~ N(0, 1) under H0, p = 2 Phi(-|Z|).

    Signed, so that consistent departures in one direction add up while departures in both
    directions cancel; NaN entries (untestable conditions) are left out."""
    u = np.asarray(lower_tail, float)
    u = u[np.isfinite(u)]
    if u.size == 0:
        return PooledTest(NAN, NAN, 0)
    z = stats.norm.ppf(np.clip(u, 1e-300, 1.0 - 1e-16))
    Z = float(z.sum() / math.sqrt(u.size))
    return PooledTest(Z, float(2.0 * stats.norm.sf(abs(Z))), int(u.size))


def bias_lower_tail(b: BiasTest) -> float:
    """P(T <= t) under no bias, for :func:`stouffer`; NaN without a test."""
    return float(stats.t.cdf(b.t, b.df)) if math.isfinite(b.p) else NAN


def spread_lower_tail(s: SpreadTest) -> float:
    """P(F' <= F) under equal spread, for :func:`stouffer`; NaN without a test."""
    if not math.isfinite(s.p):
        return NAN
    return 1.0 if math.isinf(s.F) else float(stats.f.cdf(s.F, s.df_sim, s.df_meas))
