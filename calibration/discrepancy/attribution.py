"""``attribute``: name the cause of a discrepancy among candidate model extensions.

For the baseline and for each candidate, the parameters are fitted on the calibration heights
by maximum replicate-level Gaussian likelihood (:mod:`.likelihood`) through a quadratic
emulator of mean and log-SD (:mod:`.emulator`) fitted to one batch of simulator runs per
model; the fit is checked against fresh direct runs at the fitted point. Models:

* ``calibrated``: base parameters at their calibrated values (nothing fitted);
* ``baseline``: base parameters re-fitted (a shifted base parameter is absorbed here);
* per candidate: its parameters with the base fixed, and jointly with the base re-fitted.

A candidate is judged against the baseline with the base re-fitted, in its own emulator (the
candidate at its neutral value), so that the models are nested: likelihood-ratio test on the
calibration heights (df = its parameter count; chi-bar-squared mixture when the neutral value
is a bound), Holm over the candidates, AICc, and on the held-out heights the RMS standardised
error of the means and the log predictive density of the replicates. The goodness of fit of a
model (mean and spread, all heights) is a parametric bootstrap of a deviance-like statistic.

Verdict: ``explained`` by the candidate with the lowest AICc among those whose Holm-adjusted
LRT p < alpha, whose held-out log predictive density beats the baseline's, and whose own fit is
adequate (goodness-of-fit p >= alpha_fit); else ``unexplained`` when the recalibrated model
is still flagged by the diagnosis, fails the goodness of fit, or a candidate's LRT is
significant; else ``none``. No attribution is forced.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from scipy import optimize, stats

from .data import KPIRecord, KPITable, hkey, read_kpi_table
from .diagnosis import Diagnosis, diagnose
from .emulator import Key, QuadraticEmulator, fit_emulator, resample
from .likelihood import aicc, chibar_sf, gauss_loglik
from .statistics import holm

NAN = float("nan")


@dataclass(frozen=True)
class Condition:
    """One experimental condition: a material at a drop height H [m]."""

    material: str
    H: float


class Simulator(Protocol):
    """The world the pipeline can run. A parameter missing from ``params`` takes the
    simulator's own value (for a candidate extension: switched off). Returns per
    (material, hkey(H), kpi) the replicate values, shape (replicates,). A simulator may also
    offer ``run_batch(points, conditions, replicates, seed) -> list[...]`` (one batch)."""

    def run(self, params: dict[str, float], conditions: list[Condition], replicates: int,
            seed: int) -> Mapping[Key, np.ndarray]: ...


@dataclass(frozen=True)
class Param:
    """A parameter range; ``default`` is the neutral value of a candidate's parameter (the
    extension switched off) or the calibrated value of a base parameter."""

    name: str
    low: float
    high: float
    default: float


@dataclass(frozen=True)
class Candidate:
    """A candidate cause; any object with ``.name`` and ``.params`` (each with ``name``,
    ``low``, ``high``, ``default``) is accepted in its place."""

    name: str
    params: tuple[Param, ...]


def run_batch(sim: Simulator, points: list[dict[str, float]], conditions: list[Condition],
              replicates: int, seed: int) -> list[Mapping[Key, np.ndarray]]:
    """All ``points`` as one batch (``sim.run_batch`` when offered, else one ``run`` each with
    seeds spawned from ``seed``)."""
    batch = getattr(sim, "run_batch", None)
    if batch is not None:
        return list(batch(points, conditions, replicates, seed))
    seeds = np.random.SeedSequence(seed).generate_state(len(points))
    return [sim.run(p, conditions, replicates, int(s)) for p, s in zip(points, seeds)]


def _value(p: Any) -> float:
    for attr in ("default", "value", "calibrated"):
        if hasattr(p, attr):
            return float(getattr(p, attr))
    raise TypeError(f"parameter {getattr(p, 'name', p)!r} has no default/value")


# ---------------------------------------------------------------- observations and scores


@dataclass
class _Obs:
    """Measured statistics of some outputs, arrays (m,): index into the emulator's keys."""

    records: list[KPIRecord]
    idx: np.ndarray
    mean: np.ndarray
    sd: np.ndarray
    n: np.ndarray
    mvar: np.ndarray  # measurement-noise variance, added to the model's sigma^2

    @classmethod
    def of(cls, records: Sequence[KPIRecord], keys: Sequence[Key],
           msd: Mapping[str, float]) -> _Obs:
        pos = {k: i for i, k in enumerate(keys)}
        r = list(records)
        return cls(r, np.array([pos[c.key] for c in r], int), np.array([c.mean for c in r]),
                   np.array([c.sd for c in r]), np.array([c.n for c in r], float),
                   np.array([msd.get(c.kpi, 0.0) ** 2 for c in r]))

    @property
    def n_obs(self) -> int:
        return int(self.n.sum())


def _pred(emu: QuadraticEmulator, theta: np.ndarray, obs: _Obs, fit: Fit | None = None):
    """mu, sigma^2 + measurement variance, v at the measured outputs; with ``fit``, v also
    carries the fitted parameters' uncertainty propagated to mu (delta method), for
    predictions at heights that were not fitted."""
    mu, sig, v = emu.predict(theta)
    v = v[obs.idx]
    if fit is not None and fit.free:
        free = np.array([emu.names.index(n) for n in fit.free])
        dmu = emu.predict_grad(theta, obs.idx, free)[3]  # (k, m)
        v = v + np.einsum("km,kl,lm->m", dmu, fit.cov, dmu)
    return mu[obs.idx], sig[obs.idx] ** 2 + obs.mvar, v


def _loglik(emu: QuadraticEmulator, theta: np.ndarray, obs: _Obs) -> float:
    mu, s2, v = _pred(emu, theta, obs)
    return float(gauss_loglik(obs.mean, obs.sd, obs.n, mu, np.sqrt(s2), v).sum())


def _heldout(emu: QuadraticEmulator, theta: np.ndarray, obs: _Obs,
             fit: Fit | None = None) -> tuple[float, float]:
    """(RMS of (measured mean - predicted mean) / se, log predictive density); se and the
    density include the emulator's and the fitted parameters' uncertainty."""
    if not obs.records:
        return NAN, NAN
    mu, s2, v = _pred(emu, theta, obs, fit)
    z = (obs.mean - mu) / np.sqrt(s2 / obs.n + v)
    lpd = float(gauss_loglik(obs.mean, obs.sd, obs.n, mu, np.sqrt(s2), v).sum())
    return float(np.sqrt(np.mean(z**2))), lpd


def _gof_stat(mean, sd, n, mu, s2, v) -> np.ndarray:
    """Deviance-like misfit, summed over the last axis: n (mean - mu)^2 / (s2 + n v)
    + (n - 1) (r - 1 - log r) with r = sd^2 / s2 (a mean and a spread part)."""
    r = np.maximum(sd**2 / s2, 1e-300)
    spread = np.where(n > 1, (n - 1.0) * (r - 1.0 - np.log(r)), 0.0)
    return np.sum(n * (mean - mu) ** 2 / (s2 + n * v) + spread, axis=-1)


def _draw_statistics(rng: np.random.Generator, mu, s2, n, v, shape):
    """Sample mean and SD of n normal replicates per output, arrays of ``shape``: replicate
    variance s2, the mean's offset variance v on top of s2 / n."""
    mean = mu + np.sqrt(s2 / n + v) * rng.standard_normal(shape)
    dfw = np.maximum(n - 1.0, 1.0)
    return mean, np.where(n > 1, np.sqrt(s2 * rng.chisquare(dfw, shape) / dfw), 0.0)


def goodness_of_fit(emu: QuadraticEmulator, theta: np.ndarray, obs: _Obs,
                    heldout: _Obs | None = None, fit: Fit | None = None, seed: int = 0,
                    draws: int = 999) -> float:
    """Parametric-bootstrap p of :func:`_gof_stat` over ``obs`` (fitted heights) and
    ``heldout`` (the parameters' uncertainty from ``fit`` added to their v) under the model at
    ``theta``. The parameters are not re-fitted per draw, so p is conservative."""
    parts = [_pred(emu, theta, obs)]
    if heldout is not None and heldout.records:
        parts.append(_pred(emu, theta, heldout, fit))
        obs = _Obs(obs.records + heldout.records, *(np.concatenate([a, b]) for a, b in (
            (obs.idx, heldout.idx), (obs.mean, heldout.mean), (obs.sd, heldout.sd),
            (obs.n, heldout.n), (obs.mvar, heldout.mvar))))
    mu, s2, v = (np.concatenate(x) for x in zip(*parts))
    t = float(_gof_stat(obs.mean, obs.sd, obs.n, mu, s2, v))
    rng = np.random.default_rng(seed)
    shape = (draws, len(obs.records))
    mean, sd = _draw_statistics(rng, mu, s2, obs.n, v, shape)
    ts = _gof_stat(mean, sd, obs.n, mu, s2, v)
    return float((1 + np.sum(ts >= t)) / (draws + 1))


# ---------------------------------------------------------------- fits


@dataclass
class EmulatorCheck:
    """The emulator against fresh direct runs at a fitted point, arrays (M,) over its keys:
    z = (direct mean - emulated mean) / sqrt(sigma^2 / r + v); log of direct SD / sigma."""

    replicates: int
    keys: list[Key]
    z: np.ndarray
    log_sd_ratio: np.ndarray
    p: float  # chi2 of sum z^2 on M df

    @property
    def max_abs_z(self) -> float:
        return float(np.max(np.abs(self.z)))

    def to_dict(self) -> dict:
        return dict(replicates=self.replicates, max_abs_z=self.max_abs_z, p=self.p,
                    max_abs_log_sd_ratio=float(np.max(np.abs(self.log_sd_ratio))))

    def summary(self) -> str:
        return (f"direct runs ({self.replicates} replicates): max |z| {self.max_abs_z:.2f}, "
                f"chi2 p {self.p:.3f}, max |log sd ratio| "
                f"{float(np.max(np.abs(self.log_sd_ratio))):.2f}")


def check_emulator(emu: QuadraticEmulator, direct: Mapping[Key, np.ndarray],
                   theta: np.ndarray) -> EmulatorCheck:
    mu, sig, v = emu.predict(theta)
    vals = [np.asarray(direct[k], float) for k in emu.keys]
    r = len(vals[0])
    dm = np.array([x.mean() for x in vals])
    ds = np.array([x.std(ddof=1) for x in vals])
    z = (dm - mu) / np.sqrt(sig**2 / r + v)
    lr = np.log(np.maximum(ds, 1e-300) / sig)
    return EmulatorCheck(r, list(emu.keys), z, lr, float(stats.chi2.sf(np.sum(z**2), z.size)))


@dataclass
class Fit:
    """One model fitted on the calibration heights. ``values``: every emulator parameter
    (physical units); ``se``: the free ones, from the observed information (the Hessian of
    the negative log-likelihood at the optimum)."""

    label: str
    free: list[str]
    values: dict[str, float]
    se: dict[str, float]
    at_bound: list[str]
    loglik: float
    n_obs: int
    heldout_rms: float = NAN
    heldout_lpd: float = NAN
    gof_p: float = NAN
    check: EmulatorCheck | None = None
    cov: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)
    # ``cov`` (k, k): covariance of the free parameters in the emulator's coded units

    @property
    def k(self) -> int:
        return len(self.free)

    @property
    def aicc(self) -> float:
        return aicc(self.loglik, self.k, self.n_obs)

    def params(self, names: Sequence[str]) -> dict[str, dict[str, float | bool]]:
        out = {}
        for n in names:
            v, s = self.values[n], self.se.get(n, NAN)
            out[n] = dict(value=v, se=s, ci_low=v - 1.96 * s, ci_high=v + 1.96 * s,
                          at_bound=n in self.at_bound)
        return out

    def to_dict(self) -> dict:
        return dict(label=self.label, free=self.free, values=self.values, se=self.se,
                    at_bound=self.at_bound, loglik=self.loglik, k=self.k, aicc=self.aicc,
                    heldout_rms=self.heldout_rms, heldout_lpd=self.heldout_lpd,
                    gof_p=self.gof_p, check=None if self.check is None else self.check.to_dict())

    def summary(self) -> str:
        ps = ", ".join(f"{n} {self.values[n]:.4g} +- {self.se[n]:.2g}" for n in self.free)
        return (f"{self.label}: loglik {self.loglik:.2f} (k {self.k}, AICc {self.aicc:.2f}), "
                f"held-out rms z {self.heldout_rms:.2f}, lpd {self.heldout_lpd:.2f}, "
                f"fit p {self.gof_p:.3f}" + (f"; {ps}" if ps else ""))


def fit_model(emu: QuadraticEmulator, obs: _Obs, free: Sequence[str],
              start: Mapping[str, float], *, label: str = "", seed: int = 0,
              quick: bool = False) -> Fit:
    """Maximise the calibration log-likelihood over ``free`` (the others at ``start``), within
    the emulator's bounds, from two starts (the start point and a random one), with the
    analytic gradient. ``quick``: from the start point alone, and no standard errors (for
    bootstraps that need the optimum only)."""
    names = emu.names
    full0 = np.array([float(start[n]) for n in names])
    idx = np.array([names.index(f) for f in free], int)
    lo, hi = emu.low[idx], emu.high[idx]

    def theta(xc: np.ndarray) -> np.ndarray:
        th = full0.copy()
        th[idx] = lo + (np.asarray(xc) + 1.0) * (hi - lo) / 2.0
        return th

    if idx.size == 0:
        return Fit(label, [], dict(zip(names, full0.tolist())), {}, [],
                   _loglik(emu, full0, obs), obs.n_obs)

    scale = (hi - lo) / 2.0
    y, sd, n, mvar = obs.mean, obs.sd, obs.n, obs.mvar
    ss = (n - 1.0) * sd**2

    def f(xc: np.ndarray) -> tuple[float, np.ndarray]:
        """-loglik and its gradient in the coded free parameters (the emulator's
        derivatives; see :func:`~.likelihood.gauss_loglik`)."""
        mu, ls, v, dmu, dls, dv = emu.predict_grad(theta(xc), obs.idx, idx)
        sig2 = np.exp(2.0 * ls)
        s2 = sig2 + mvar
        big = s2 + n * v
        r = y - mu
        ll = gauss_loglik(y, sd, n, mu, np.sqrt(s2), v).sum()
        g_mu = n * r / big
        g_big = -0.5 / big + 0.5 * n * r**2 / big**2
        g_s2 = -0.5 * (n - 1.0) / s2 + 0.5 * ss / s2**2 + g_big
        # coded units of the emulator -> coded units of the optimiser are the same scale
        grad = dmu @ g_mu + dls @ (g_s2 * 2.0 * sig2) + dv @ (g_big * n)
        return -float(ll), -grad

    rng = np.random.default_rng(seed)
    x0 = np.clip(2.0 * (full0[idx] - lo) / (hi - lo) - 1.0, -1.0, 1.0)
    starts = [x0, *rng.uniform(-1.0, 1.0, (0 if quick else 1, idx.size))]
    best = min((optimize.minimize(f, s, jac=True, method="TNC",
                                  bounds=[(-1.0, 1.0)] * idx.size) for s in starts),
               key=lambda r: r.fun)
    xb = np.clip(best.x, -1.0, 1.0)
    if quick:
        return Fit(label, list(free), dict(zip(names, theta(xb).tolist())), {}, [],
                   -float(f(xb)[0]), obs.n_obs)
    h = 1e-4  # the quadratic emulator extends smoothly past the bounds, so steps may cross
    q = idx.size
    H = np.array([(f(xb + h * e)[1] - f(xb - h * e)[1]) / (2.0 * h) for e in np.eye(q)])
    H = 0.5 * (H + H.T)
    f0 = f(xb)[0]
    # observed information; a parameter at its bound gets the curvature along its own axis,
    # the interior ones the inverse of their block (the bound ones held)
    inner = np.array([abs(x) <= 1.0 - 1e-6 for x in xb])
    var = np.full(q, np.inf)
    if inner.any():
        Hi = H[np.ix_(inner, inner)]
        w, V = np.linalg.eigh(Hi)
        w = np.maximum(w, 1e-12 * max(float(np.max(np.abs(w))), 1e-300))
        var[inner] = np.diag((V / w) @ V.T)
    for i in np.flatnonzero(~inner):
        var[i] = 1.0 / H[i, i] if H[i, i] > 0.0 else np.inf
    cov = np.diag(var)
    if inner.any():
        cov[np.ix_(inner, inner)] = (V / w) @ V.T
    cov[~np.isfinite(cov)] = 0.0  # a flat direction: no propagated uncertainty
    se = np.sqrt(var) * scale
    th = theta(xb)
    return Fit(label, list(free), dict(zip(names, th.tolist())),
               dict(zip(free, se.tolist())),
               [n for n, x in zip(free, xb) if abs(x) > 1.0 - 1e-6], -f0, obs.n_obs, cov=cov)


def bootstrap_lrt(emu: QuadraticEmulator, obs: _Obs, null: Fit, base: Sequence[str],
                  cand: Sequence[str], lr: float, *, draws: int = 199, alpha: float = 0.05,
                  seed: int = 0) -> float:
    """Parametric-bootstrap p of the likelihood ratio ``lr`` of ``cand`` (with ``base``
    re-fitted) against ``null`` (the candidate neutral): per draw, measured statistics from
    the emulator at the null fit (as observed: n replicates, their mean and SD) and an
    emulator refitted to design runs redrawn from itself (:func:`~.emulator.resample`), then
    both models re-fitted. The null distribution so carries the emulator's noise in mean and
    spread, which the chi-bar-squared reference treats as known. Draws stop once p is sure to
    reach ``alpha`` (p then from the draws made)."""
    th0 = np.array([null.values[n] for n in emu.names])
    mu, s2, _ = _pred(emu, th0, obs)
    rng = np.random.default_rng(seed)
    hits = done = 0
    for _ in range(draws):
        if (1 + hits) / (draws + 1) >= alpha:
            break
        done += 1
        e = resample(emu, rng)
        mean, sd = _draw_statistics(rng, mu, s2, obs.n, 0.0, mu.shape)
        o = _Obs(obs.records, obs.idx, mean, sd, obs.n, obs.mvar)
        n0 = fit_model(e, o, base, null.values, quick=True)
        n1 = fit_model(e, o, [*base, *cand], n0.values, quick=True)
        hits += 2.0 * (n1.loglik - n0.loglik) >= lr
    return float((1 + hits) / (done + 1))


# ---------------------------------------------------------------- the attribution


@dataclass
class CandidateRow:
    """One candidate: its fits and its comparison with the baseline (base re-fitted)."""

    name: str
    params: list[str]
    null: Fit  # base re-fitted, candidate neutral, in this candidate's emulator
    fixed_base: Fit  # candidate fitted, base at the calibrated values
    joint: Fit  # candidate and base fitted jointly
    lr: float
    df: int
    q_bound: int
    p_lrt: float
    lr_fixed: float  # fixed base against the calibrated baseline
    p_lrt_fixed: float
    emulator: QuadraticEmulator = field(repr=False)
    p_lrt_asymptotic: float = NAN  # the chi-bar-squared p (p_lrt: the larger with the bootstrap)
    p_lrt_boot: float = NAN  # the bootstrap p (only where the chi-bar-squared one < alpha)
    p_lrt_adj: float = NAN
    eligible: bool = False
    reason: str = ""

    @property
    def delta_aicc(self) -> float:
        return self.joint.aicc - self.null.aicc

    def to_dict(self) -> dict:
        j = self.joint
        return dict(
            name=self.name, params={n: j.values[n] for n in self.params},
            params_se={n: j.se[n] for n in self.params}, delta_aicc=self.delta_aicc,
            lr=self.lr, df=self.df, boundary=self.q_bound, p_lrt=self.p_lrt,
            p_lrt_asymptotic=self.p_lrt_asymptotic, p_lrt_boot=self.p_lrt_boot,
            p_lrt_adj=self.p_lrt_adj, heldout_before=self.null.heldout_rms,
            heldout_after=j.heldout_rms, lpd_before=self.null.heldout_lpd,
            lpd_after=j.heldout_lpd, gof_p=j.gof_p,
            base={n: j.values[n] for n in j.free if n not in self.params},
            fixed_base=dict(params={n: self.fixed_base.values[n] for n in self.params},
                            lr=self.lr_fixed, p_lrt=self.p_lrt_fixed),
            emulator_check=None if j.check is None else j.check.to_dict(),
            eligible=self.eligible, reason=self.reason)


@dataclass
class Attribution:
    """Result of :func:`attribute`. ``diagnosis``: measured against direct runs at the
    calibrated base; ``recalibrated``: against direct runs at the re-fitted base."""

    diagnosis: Diagnosis
    recalibrated: Diagnosis
    calibrated: Fit
    baseline: Fit
    p_recalibration: float  # LRT of the re-fitted base against the calibrated values
    candidates: list[CandidateRow]
    verdict: dict[str, Any]
    gain: dict[str, Any] | None
    calibration_heights: list[float]
    heldout_heights: list[float]
    alpha: float
    alpha_fit: float
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return dict(candidates=[c.to_dict() for c in self.candidates], verdict=self.verdict,
                    gain=self.gain, calibrated=self.calibrated.to_dict(),
                    baseline=self.baseline.to_dict(), p_recalibration=self.p_recalibration,
                    calibration_heights=self.calibration_heights,
                    heldout_heights=self.heldout_heights, alpha=self.alpha,
                    alpha_fit=self.alpha_fit, notes=self.notes)

    def summary(self) -> str:
        w = 100
        v = self.verdict
        lines = [" Model discrepancy: naming the cause ".center(w, "="),
                 f"calibration H {self.calibration_heights}, held out H {self.heldout_heights}",
                 self.calibrated.summary(), self.baseline.summary(),
                 f"recalibration LRT p {self.p_recalibration:.3g}", "-" * w,
                 f"{'candidate':<18}{'LR':>8}{'p':>10}{'p Holm':>10}{'dAICc':>9}"
                 f"{'rms z ho':>14}{'lpd ho':>16}{'fit p':>8}  params"]
        for c in self.candidates:
            ps = ", ".join(f"{n} {c.joint.values[n]:.3g}+-{c.joint.se[n]:.2g}"
                           for n in c.params)
            lines.append(
                f"{'*' if c.eligible else ' '}{c.name:<17}{c.lr:>8.2f}{c.p_lrt:>10.2e}"
                f"{c.p_lrt_adj:>10.2e}{c.delta_aicc:>9.2f}"
                f"{c.null.heldout_rms:>7.2f}>{c.joint.heldout_rms:<6.2f}"
                f"{c.null.heldout_lpd:>8.1f}>{c.joint.heldout_lpd:<7.1f}{c.joint.gof_p:>8.3f}"
                f"  {ps}  ({c.reason})")
        lines += ["-" * w, f"verdict: {v['status']}" + (f" ({v['cause']})" if v["cause"]
                                                          else "") + f": {v['note']}"]
        return "\n".join(lines + self.notes)


def _as_records(measured: KPITable | Sequence[KPIRecord] | str | Path) -> KPITable:
    if isinstance(measured, KPITable):
        return measured
    if isinstance(measured, str | Path):
        return read_kpi_table(measured)
    return KPITable("measured", "replicate", list(measured))


def simulated_table(out: Mapping[Key, np.ndarray], records: Sequence[KPIRecord],
                    name: str) -> KPITable:
    """Direct runs as a replicate-level table over the measured ``records``' conditions."""
    conds = []
    for i, c in enumerate(records):
        v = np.asarray(out[c.key], float)
        conds.append(KPIRecord(c.material, c.H, c.kpi, float(v.mean()),
                               float(v.std(ddof=1)) if v.size > 1 else 0.0, int(v.size),
                               f"{name}:{i + 1}", values=v))
    return KPITable(name, "replicate", conds)


def attribute(measured: KPITable | Sequence[KPIRecord] | str | Path, simulator: Simulator,
              candidates: Sequence[Any], base: Sequence[Any], *,
              calibration: Sequence[float], alpha: float = 0.05, alpha_fit: float = 0.01,
              measurement_sd: Mapping[str, float] | None = None, levels: int = 3,
              replicates: int = 6, check_replicates: int = 8, diagnosis_replicates: int = 6,
              draws: int = 999, lrt_draws: int = 199, seed: int = 0) -> Attribution:
    """Name the cause of the discrepancy between ``measured`` and ``simulator``.

    ``calibration``: the heights [m] fitted; the other measured heights are held out.
    ``base``: parameters (``name, low, high`` and the calibrated value as ``default``);
    ``candidates``: objects with ``.name`` and ``.params``. ``measurement_sd``: per kpi the
    lab's measurement-noise SD, added in quadrature to the simulated replicate scatter.
    ``replicates``: per design point of each emulator batch. ``draws``: of the goodness-of-fit
    bootstrap; ``lrt_draws``: of the likelihood-ratio bootstrap (0: the chi-bar-squared p
    alone). ``seed`` fixes every batch and draw.

    Raises:
        ValueError: no calibration condition, a parameter name used twice, or a simulator
            output missing for a measured condition.
    """
    table = _as_records(measured)
    records = table.conditions
    cal_h = {hkey(h) for h in calibration}
    cal = [r for r in records if hkey(r.H) in cal_h]
    held = [r for r in records if hkey(r.H) not in cal_h]
    if not cal:
        raise ValueError(f"no measured condition at the calibration heights {list(calibration)}")
    conditions = list(dict.fromkeys(Condition(r.material, r.H) for r in records))
    keys = [r.key for r in records]
    msd = dict(measurement_sd or {})
    base = list(base)
    bnames = [p.name for p in base]
    calibrated = {p.name: _value(p) for p in base}
    seeds = iter(np.random.SeedSequence(seed).generate_state(8 + 4 * len(candidates)).tolist())

    def batch(points, reps, s):
        return run_batch(simulator, points, conditions, reps, s)

    def direct(params: Mapping[str, float], reps: int) -> Mapping[Key, np.ndarray]:
        out = batch([dict(params)], reps, next(seeds))[0]
        missing = [k for k in keys if k not in out]
        if missing:
            raise ValueError(f"the simulator returned no values for {missing[:3]}")
        return out

    def emulate(params: list[Any]) -> QuadraticEmulator:
        names = [p.name for p in params]
        if len(set(names)) != len(names):
            raise ValueError(f"parameter names repeat: {names}")
        return fit_emulator(batch, names, [p.low for p in params], [p.high for p in params],
                            keys, levels=levels, replicates=replicates, seed=next(seeds))

    o_cal, o_held = _Obs.of(cal, keys, msd), _Obs.of(held, keys, msd)

    def finish(fit: Fit, emu: QuadraticEmulator, check: bool) -> Fit:
        th = np.array([fit.values[n] for n in emu.names])
        fit.heldout_rms, fit.heldout_lpd = _heldout(emu, th, o_held, fit)
        fit.gof_p = goodness_of_fit(emu, th, o_cal, o_held, fit, seed=seed, draws=draws)
        if check:
            out = direct(fit.values, check_replicates)
            fit.check = check_emulator(emu, out, th)
        return fit

    diag0 = diagnose(table, simulated_table(direct(calibrated, diagnosis_replicates), records,
                                            "simulated at the calibrated base"))
    emu_b = emulate(base)
    b0 = finish(fit_model(emu_b, o_cal, [], calibrated, label="calibrated"), emu_b, False)
    b1 = finish(fit_model(emu_b, o_cal, bnames, calibrated, label="recalibrated", seed=seed),
                emu_b, True)
    p_recal = float(stats.chi2.sf(max(2.0 * (b1.loglik - b0.loglik), 0.0), len(bnames)))
    diag1 = diagnose(table, simulated_table(direct({**calibrated, **{
        n: b1.values[n] for n in bnames}}, diagnosis_replicates), records,
        "simulated at the re-fitted base"))

    rows = []
    for cand in candidates:
        cps = list(cand.params)
        cnames = [p.name for p in cps]
        neutral = {p.name: _value(p) for p in cps}
        emu = emulate([*base, *cps])
        start = {**calibrated, **neutral}
        null = finish(fit_model(emu, o_cal, bnames, start, label=f"{cand.name}: neutral",
                                seed=seed), emu, False)
        fixed = fit_model(emu, o_cal, cnames, start, label=f"{cand.name}: base fixed",
                          seed=seed)
        jstart = {**{n: null.values[n] for n in bnames}, **neutral}
        joint = fit_model(emu, o_cal, [*bnames, *cnames], jstart, label=f"{cand.name}: joint",
                          seed=seed)
        if joint.loglik < null.loglik:  # the optimiser must not lose the nested optimum
            joint = fit_model(emu, o_cal, [*bnames, *cnames], null.values,
                              label=f"{cand.name}: joint", seed=seed + 1)
        joint = finish(joint, emu, True)
        qb = sum(math.isclose(_value(p), p.low) or math.isclose(_value(p), p.high)
                 for p in cps)
        lr = max(2.0 * (joint.loglik - null.loglik), 0.0)
        calib_ll = fit_model(emu, o_cal, [], start).loglik
        lr0 = max(2.0 * (fixed.loglik - calib_ll), 0.0)
        p_asym = chibar_sf(lr, qb, len(cps) - qb)
        p_boot = (bootstrap_lrt(emu, o_cal, null, bnames, cnames, lr, draws=lrt_draws,
                                alpha=alpha, seed=seed) if lrt_draws and p_asym < alpha
                  else NAN)
        rows.append(CandidateRow(cand.name, cnames, null, fixed, joint, lr, len(cps), qb,
                                 max(p_asym, np.nan_to_num(p_boot, nan=0.0)), lr0,
                                 chibar_sf(lr0, qb, len(cps) - qb), emu, p_asym, p_boot))
    for row, pa in zip(rows, holm([r.p_lrt for r in rows])):
        row.p_lrt_adj = float(pa)
        why = []
        if not pa < alpha:
            why.append(f"LRT not significant after Holm (p {pa:.3g})")
        gain_ho = row.joint.heldout_lpd - row.null.heldout_lpd
        if held and not gain_ho > 0.0:
            why.append("no gain on the held-out heights")
        if not row.joint.gof_p >= alpha_fit:
            why.append(f"still misfits (fit p {row.joint.gof_p:.3g})")
        row.eligible = not why
        row.reason = "; ".join(why) or ("significant, holds on the held-out heights, fits"
                                        if held else "significant, fits (no held-out height)")

    notes = [f"emulator {c.name}: {c.joint.check.summary()}" for c in rows if c.joint.check]
    if b1.check is not None:
        notes.insert(0, f"emulator baseline: {b1.check.summary()}")
    verdict, gain = _verdict(rows, b1, diag1, diag0, p_recal, alpha, alpha_fit, bnames)
    return Attribution(diag0, diag1, b0, b1, p_recal, rows, verdict, gain,
                       sorted({r.H for r in cal}), sorted({r.H for r in held}), alpha,
                       alpha_fit, notes)


def _verdict(rows: list[CandidateRow], b1: Fit, diag1: Diagnosis, diag0: Diagnosis,
             p_recal: float, alpha: float, alpha_fit: float,
             bnames: list[str]) -> tuple[dict[str, Any], dict[str, Any] | None]:
    base_note = ""
    if diag0.flagged or p_recal < alpha:
        base_note = (" The calibrated base parameters differ from the data; recalibration "
                     "absorbs it (" + ", ".join(f"{n} {b1.values[n]:.4g} +- {b1.se[n]:.2g}"
                                                for n in bnames) + ").")
    ok = [r for r in rows if r.eligible]
    if ok:
        best = min(ok, key=lambda r: r.delta_aicc)
        j = best.joint
        verdict = dict(status="explained", cause=best.name, params=j.params(best.params),
                       base=j.params(bnames),
                       note=f"{best.name}: LRT p (Holm) {best.p_lrt_adj:.2g}, dAICc "
                            f"{best.delta_aicc:.1f}, held-out rms z {best.null.heldout_rms:.2f}"
                            f" -> {j.heldout_rms:.2f}")
        gain = dict(cause=best.name, loglik=j.loglik - best.null.loglik, lr=best.lr,
                    p_lrt_adj=best.p_lrt_adj, delta_aicc=best.delta_aicc,
                    heldout_rms_before=best.null.heldout_rms, heldout_rms_after=j.heldout_rms,
                    heldout_lpd=j.heldout_lpd - best.null.heldout_lpd)
        return verdict, gain
    why = []
    if diag1.flagged:
        why.append(f"{len(diag1.flagged)} test(s) still flagged after recalibration")
    if b1.gof_p < alpha_fit:
        why.append(f"the recalibrated model misfits (fit p {b1.gof_p:.2g})")
    sig = [r.name for r in rows if r.p_lrt_adj < alpha]
    if sig:
        why.append(f"significant but rejected: {', '.join(sig)}")
    if why:
        return dict(status="unexplained", cause=None, params={}, base=b1.params(bnames),
                    note="; ".join(why) + "; no candidate explains it." + base_note), None
    return dict(status="none", cause=None, params={}, base=b1.params(bnames),
                note="nothing significant after recalibration." + base_note), None
