"""Replicate-level Gaussian likelihood, the nested likelihood-ratio test at a boundary, AICc.

The measured replicates y_1..y_n of one (material, H, kpi) are modelled as
y_i = mu + e + eps_i with eps_i ~ N(0, sigma^2) (the model's replicate scatter plus the
measurement noise) and e ~ N(0, v) one shared offset (the emulator's error in mu; v = 0 for an
exact model). The density depends on the data only through the sufficient statistics
(mean, sd, n), so summary rows and replicate rows give the same value.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

LOG_2PI = math.log(2.0 * math.pi)


def gauss_loglik(mean, sd, n, mu, sigma, v=0.0) -> np.ndarray:
    """log p(y_1..y_n) of n replicates with sample mean ``mean`` and sample SD ``sd``
    (ddof=1) under y ~ N(mu 1, sigma^2 I + v 1 1^T); all arguments broadcast, shape of the
    broadcast result.

    det = sigma^(2(n-1)) (sigma^2 + n v); quadratic form = (n-1) sd^2 / sigma^2
    + n (mean - mu)^2 / (sigma^2 + n v).
    """
    mean, sd, n, mu, sigma, v = np.broadcast_arrays(*(np.asarray(a, float) for a in
                                                      (mean, sd, n, mu, sigma, v)))
    s2 = sigma**2
    big = s2 + n * v
    ss = (n - 1.0) * sd**2
    return (-0.5 * n * LOG_2PI - 0.5 * (n - 1.0) * np.log(s2) - 0.5 * np.log(big)
            - 0.5 * ss / s2 - 0.5 * n * (mean - mu) ** 2 / big)


def chibar_sf(lr: float, q_bound: int, q_free: int = 0) -> float:
    """P(LR >= lr) for a nested test of q_bound parameters whose null value is at a bound of
    their range and q_free interior ones: the chi-bar-squared mixture
    sum_j C(q_bound, j) 2^-q_bound chi2_{j + q_free} (chi2_0 is a point mass at 0).

    The binomial weights are exact for one bound parameter (Self & Liang 1987: 50:50 chi2_0 and
    chi2_1) and for several when their information is orthogonal; otherwise an approximation.
    """
    if not lr > 0.0:
        return 1.0
    p = 0.0
    for j in range(q_bound + 1):
        df = j + q_free
        w = math.comb(q_bound, j) / 2.0**q_bound
        p += w * (float(stats.chi2.sf(lr, df)) if df > 0 else 0.0)
    return p


def aicc(loglik: float, k: int, n_obs: int) -> float:
    """AICc = -2 loglik + 2k + 2k(k+1)/(n-k-1); inf when n <= k + 1."""
    if n_obs - k - 1 <= 0:
        return math.inf
    return -2.0 * loglik + 2.0 * k + 2.0 * k * (k + 1.0) / (n_obs - k - 1.0)
