"""Ordinary least squares on numpy: coefficients, covariance, leverage, ANOVA pieces.

Columns are centred (when an intercept is present) and scaled to unit norm before a
Householder QR, which keeps ill-conditioned problems such as NIST's Longley data accurate to
about 12 digits in float64; the centring is undone exactly afterwards.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass
class OLSFit:
    """Result of :func:`ols`. Shapes: n observations, p columns."""

    beta: np.ndarray  # (p,)
    xtx_inv: np.ndarray  # (p, p)  (X^T X)^-1, so cov = sigma2 * xtx_inv
    fitted: np.ndarray  # (n,)
    resid: np.ndarray  # (n,)
    leverage: np.ndarray  # (n,)  diagonal of the hat matrix
    sse: float
    df_resid: int
    n: int
    p: int
    has_intercept: bool

    @property
    def sigma2(self) -> float:
        return self.sse / self.df_resid if self.df_resid > 0 else float("nan")

    @property
    def cov(self) -> np.ndarray:
        return self.sigma2 * self.xtx_inv

    @property
    def se(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov))

    @property
    def tvalues(self) -> np.ndarray:
        return self.beta / self.se

    @property
    def pvalues(self) -> np.ndarray:
        return 2.0 * stats.t.sf(np.abs(self.tvalues), self.df_resid)


def ols(X: np.ndarray, y: np.ndarray, names: Sequence[str] | None = None,
        rcond: float = 1e-10) -> OLSFit:
    """Least squares of ``y`` (n,) on ``X`` (n, p).

    Raises ValueError naming the aliased columns when ``X`` is rank deficient (a singular
    design for the requested terms), or when there are fewer observations than columns.
    """
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float)
    n, p = X.shape
    names = list(names) if names is not None else [f"column {j}" for j in range(p)]
    if n < p:
        raise ValueError(f"singular design: {n} observations for {p} terms ({', '.join(names)})")
    icpt = [j for j in range(p) if np.all(X[:, j] == 1.0)]
    has_intercept = bool(icpt)
    shift = np.zeros(p)
    if has_intercept:
        others = [j for j in range(p) if j != icpt[0]]
        shift[others] = X[:, others].mean(axis=0)
    Xc = X - shift
    scale = np.linalg.norm(Xc, axis=0)
    zero = np.flatnonzero(scale == 0.0)
    if zero.size:
        raise ValueError(f"singular design: column {names[zero[0]]!r} is identically zero "
                         f"(after centring)")
    Xs = Xc / scale
    Q, R = np.linalg.qr(Xs)
    d = np.abs(np.diag(R))
    if d.min() < rcond * d.max():
        raise ValueError("singular design: " + _aliased(Xs, names, rcond))
    gamma = np.linalg.solve(R, Q.T @ y)
    Rinv = np.linalg.solve(R, np.eye(p))
    g_inv = Rinv @ Rinv.T
    # Undo scaling then centring: beta = T gamma with T = diag(1/scale) plus intercept row.
    T = np.diag(1.0 / scale)
    if has_intercept:
        T[icpt[0], :] -= shift @ T
    beta = T @ gamma
    xtx_inv = T @ g_inv @ T.T
    fitted = X @ beta
    resid = y - fitted
    lev = np.einsum("ij,ij->i", Q, Q)
    return OLSFit(beta, xtx_inv, fitted, resid, lev, float(resid @ resid), n - p, n, p,
                  has_intercept)


def _aliased(Xs: np.ndarray, names: Sequence[str], rcond: float) -> str:
    """Describe which columns are linear combinations of earlier ones."""
    bad = []
    for j in range(1, Xs.shape[1]):
        A = Xs[:, :j]
        coef, *_ = np.linalg.lstsq(A, Xs[:, j], rcond=None)
        if np.linalg.norm(Xs[:, j] - A @ coef) < np.sqrt(rcond):
            bad.append(names[j])
    if not bad:
        return "the model matrix is rank deficient"
    return (f"column(s) {', '.join(map(repr, bad))} cannot be estimated from this design "
            f"(aliased with earlier terms)")


# Residuals smaller than this fraction of the largest |y| are taken as round-off: float64's
# 2e-16 amplified by the conditioning of any usable design stays far below it.
ROUNDOFF = 1e-9


def roundoff_ss(y: np.ndarray) -> float:
    """Sum of squares at round-off level for a response ``y`` (n,)."""
    y = np.asarray(y, dtype=float)
    return float(y.size * (ROUNDOFF * np.max(np.abs(y), initial=0.0)) ** 2)


def pure_error(x: np.ndarray, resid_or_y: np.ndarray) -> tuple[float, int, np.ndarray]:
    """Pure-error SS and df from repeated design points.

    ``x`` (n, k) design rows per observation, ``resid_or_y`` (n,). Returns (SS, df, group ids).
    """
    _, groups = np.unique(np.round(np.asarray(x, dtype=float), 9), axis=0, return_inverse=True)
    groups = groups.ravel()
    g = int(groups.max()) + 1
    counts = np.bincount(groups, minlength=g)
    means = np.bincount(groups, weights=resid_or_y, minlength=g) / counts
    ss = float(np.sum((resid_or_y - means[groups]) ** 2))
    return ss, int(len(groups) - g), groups
