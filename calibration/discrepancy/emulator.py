"""Quadratic response-surface emulator of a simulator's KPIs: mean and log-SD per output.

Per output (material, H, kpi) both the replicate mean mu(theta) and log sigma(theta) are
full quadratics in the coded parameters x = 2 (theta - low) / (high - low) - 1, fitted to one
batch of simulator runs on a design (a 3-level full factorial up to 81 points, a Box-Behnken
design above). The SD is modelled because a cause may change the spread and not the mean.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import special

Key = tuple[str, float, str]  # (material, hkey(H), kpi)
RunBatch = Callable[[list[dict[str, float]], int, int], list[Mapping[Key, np.ndarray]]]


def design_points(d: int, levels: int = 3, max_full: int = 81) -> np.ndarray:
    """Coded design (N, d): the full ``levels``^d factorial on [-1, 1] when it has at most
    ``max_full`` points, else a Box-Behnken design with d centre points (3 <= d <= 7)."""
    if d < 1:
        raise ValueError("a design needs at least one parameter")
    if levels**d <= max_full:
        grid = np.linspace(-1.0, 1.0, levels)
        return np.array(list(itertools.product(grid, repeat=d)), float)
    from calibration.design import box_behnken

    return box_behnken(d).x


def quad_features(x: np.ndarray) -> np.ndarray:
    """[1, x_i, x_i x_j (i <= j)] of coded points x (N, d): (N, 1 + d + d(d+1)/2)."""
    x = np.atleast_2d(x)
    d = x.shape[1]
    cols = [np.ones(x.shape[0])] + [x[:, i] for i in range(d)]
    cols += [x[:, i] * x[:, j] for i in range(d) for j in range(i, d)]
    return np.stack(cols, axis=1)


def log_sd_bias(r: int) -> float:
    """E[log s] - log sigma for the SD s of r normal draws: (psi((r-1)/2) - log((r-1)/2))/2."""
    k = (r - 1) / 2.0
    return 0.5 * (float(special.digamma(k)) - math.log(k))


@dataclass
class QuadraticEmulator:
    """mu, sigma of each output (M,) as quadratics over parameters ``names`` (d,).

    ``beta_mu``, ``beta_ls`` (P, M): coefficients of the mean and of log sigma;
    ``cov_mu`` (M, P, P): covariance of each output's mean coefficients (weighted least
    squares with weights r / sigma^2); ``fixed``: the simulator parameters held constant.
    """

    names: list[str]
    low: np.ndarray
    high: np.ndarray
    keys: list[Key]
    beta_mu: np.ndarray
    beta_ls: np.ndarray
    cov_mu: np.ndarray
    fixed: dict[str, float]
    n_points: int
    replicates: int
    rms_mean: np.ndarray  # (M,) RMS residual of the design-point means in units of se
    design: np.ndarray | None = None  # (N, d) the coded design points it was fitted on

    def coded(self, theta: np.ndarray) -> np.ndarray:
        return 2.0 * (np.asarray(theta, float) - self.low) / (self.high - self.low) - 1.0

    def predict(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At physical points theta (d,) or (N, d): mu, sigma, v, each (M,) or (N, M); v is
        the variance of the emulated mean (the coefficient covariance only)."""
        th = np.asarray(theta, float)
        X = quad_features(self.coded(th.reshape(-1, len(self.names))))
        mu = X @ self.beta_mu
        sigma = np.exp(X @ self.beta_ls)
        v = np.einsum("np,mpq,nq->nm", X, self.cov_mu, X)
        if th.ndim == 1:
            return mu[0], sigma[0], v[0]
        return mu, sigma, v

    def predict_grad(self, theta: np.ndarray, idx: np.ndarray, free: np.ndarray):
        """mu, log sigma, v at theta (d,) for outputs ``idx`` (m,) and their derivatives
        with respect to the coded parameters ``free`` (q,): shapes (m,) and (q, m)."""
        x = self.coded(np.asarray(theta, float))
        d = len(self.names)
        phi = quad_features(x[None])[0]
        dphi = np.zeros((d, phi.size))  # d phi / d x_i
        dphi[:, 1:1 + d] = np.eye(d)
        col = 1 + d
        for i in range(d):
            for j in range(i, d):
                dphi[i, col] += x[j]
                dphi[j, col] += x[i]
                col += 1
        dphi = dphi[free]
        bm, bl, C = self.beta_mu[:, idx], self.beta_ls[:, idx], self.cov_mu[idx]
        Cphi = np.einsum("mpq,q->mp", C, phi)
        return (phi @ bm, phi @ bl, Cphi @ phi, dphi @ bm, dphi @ bl, 2.0 * dphi @ Cphi.T)

    def summary(self) -> str:
        return (f"quadratic emulator over {', '.join(self.names)}: {self.n_points} points x "
                f"{self.replicates} replicates, {len(self.keys)} outputs, design-mean RMS "
                f"residual {float(np.max(self.rms_mean)):.2f} se (worst output)")


def fit_emulator(run_batch: RunBatch, names: Sequence[str], low: Sequence[float],
                 high: Sequence[float], keys: Sequence[Key], *,
                 fixed: Mapping[str, float] | None = None, levels: int = 3,
                 replicates: int = 6, seed: int = 0) -> QuadraticEmulator:
    """Run the design in one batch (``run_batch(points, replicates, seed)`` returns per point
    a map key -> replicate values (replicates,)) and fit both quadratics per output.

    log sigma: least squares on the bias-corrected log SDs of the design points; mean:
    weighted least squares with weights r / sigma_hat^2. SDs of exactly 0 are floored (a
    deterministic output) so that the log stays finite.
    """
    if replicates < 2:
        raise ValueError("the emulator needs replicates >= 2 per design point (for the SD)")
    names = list(names)
    lo, hi = np.asarray(low, float), np.asarray(high, float)
    if np.any(hi <= lo):
        raise ValueError(f"emulator: every high must exceed its low ({names})")
    fixed = dict(fixed or {})
    xc = design_points(len(names), levels)
    theta = lo + (xc + 1.0) * (hi - lo) / 2.0
    points = [{**fixed, **dict(zip(names, map(float, t)))} for t in theta]
    out = run_batch(points, replicates, seed)
    keys = list(keys)
    Z = np.array([[np.asarray(o[k], float) for k in keys] for o in out])  # (N, M, r)
    return fit_quadratics(names, lo, hi, keys, xc, Z, fixed)


def fit_quadratics(names: Sequence[str], low: np.ndarray, high: np.ndarray,
                   keys: Sequence[Key], xc: np.ndarray, Z: np.ndarray,
                   fixed: Mapping[str, float]) -> QuadraticEmulator:
    """Both quadratics per output from replicate values ``Z`` (N, M, r) at coded points ``xc``
    (N, d) (see :func:`fit_emulator`)."""
    replicates = Z.shape[2]
    zbar = Z.mean(axis=2)
    s = Z.std(axis=2, ddof=1)
    floor = 1e-9 * np.maximum(np.abs(zbar).max(axis=0), 1.0)
    s = np.maximum(s, floor)
    X = quad_features(xc)
    beta_ls = np.linalg.lstsq(X, np.log(s) - log_sd_bias(replicates), rcond=None)[0]
    sig = np.exp(X @ beta_ls)  # (N, M)
    P, M = X.shape[1], len(keys)
    beta_mu, cov = np.empty((P, M)), np.empty((M, P, P))
    rms = np.empty(M)
    for m in range(M):
        w = replicates / sig[:, m] ** 2
        A = X.T @ (w[:, None] * X)
        cov[m] = np.linalg.pinv(A)
        beta_mu[:, m] = cov[m] @ (X.T @ (w * zbar[:, m]))
        rms[m] = math.sqrt(float(np.mean(w * (zbar[:, m] - X @ beta_mu[:, m]) ** 2)))
    return QuadraticEmulator(list(names), low, high, list(keys), beta_mu, beta_ls, cov,
                             dict(fixed), X.shape[0], replicates, rms, np.asarray(xc))


def resample(emu: QuadraticEmulator, rng: np.random.Generator) -> QuadraticEmulator:
    """The emulator refitted to fresh replicates drawn from itself at its own design (normal,
    its mu and sigma): one draw of what its own fit could have been, for bootstraps that
    carry the emulator's noise."""
    if emu.design is None:
        raise ValueError("resample: the emulator has no design (fit it with fit_emulator)")
    th = emu.low + (emu.design + 1.0) * (emu.high - emu.low) / 2.0
    mu, sig, _ = emu.predict(th)  # (N, M)
    Z = mu[..., None] + sig[..., None] * rng.standard_normal((*mu.shape, emu.replicates))
    return fit_quadratics(emu.names, emu.low, emu.high, emu.keys, emu.design, Z, emu.fixed)
