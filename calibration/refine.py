"""Refinement on the simulator: from the desirability optimum, follow the simulator itself.

The response surfaces' optimum is only as good as the surfaces. ``refine`` starts there and
minimises L = -log D~ (the smoothed composite desirability of ``desirability.smooth_log_d``)
of the replicate-mean hard KPIs simulated at the current point, over the step's parameters
within their bounds, with optax's Adam in coded units (-1..1 over the bounds). The gradient
estimate is one of:

* ``gradient``: pathwise. The hard KPIs of the replicates give dL/dy at their mean; the
  forward-mode Jacobian of their smooth twins through the simulator
  (``experiments.pathwise``), averaged over the same replicates, gives dy/dtheta. Needs the
  real simulator and parameters with a gradient path (checked before any simulation).
* ``spsa``: simultaneous perturbation (Spall 1992), gradient-free: the replicates run at
  theta +- c Delta with common seeds, Delta a random sign vector.
* ``auto``: at the start point both are estimated; the pathwise one is used when the KPIs'
  pathwise slopes along Delta agree with their finite differences (``_agree``), otherwise
  SPSA, and the reason is kept. Granular flow is chaotic: past a horizon of
  a few hundred steps the pathwise gradient of one trajectory stops meaning anything
  (``benchmarks.gradient_horizon``), and this is where that shows.

Both cost the same simulations per iteration (2 x replicates). Fresh replicates (seeds never
used on the path) at the start and at the end report D there (mean and SD over replicates of
each replicate's D, and their paired difference), the surrogate's error at the start per KPI,
and whether the optimum moved by more than its solution set's width.

A non-finite gradient stops the refinement with the iteration and the parameter named, and so
does (method 'gradient') a pathwise gradient that its replicates do not resolve (SE at least
its size for every parameter); the last good point is kept and is what the fresh replicates
judge.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .desirability import Desirability, overall, smooth_log_d, smooth_params

METHODS = ("gradient", "spsa", "auto")


class RefineError(ValueError):
    """Bad refinement input (the message names the key and the value)."""


@dataclass(frozen=True)
class RefineSpec:
    """Settings of one step's refinement (``[steps.refine]`` of a campaign config).

    iterations: Adam steps; replicates: simulations per point (SPSA: per side); lr: Adam's
    step in coded units; perturbation: SPSA's c in coded units; tau: the smoothing of D;
    bounds: parameter -> (low, high) physical (default: the step's levels); seed: the
    perturbation signs."""

    method: str = "spsa"
    iterations: int = 4
    replicates: int = 3
    fresh_replicates: int = 3
    lr: float = 0.2
    perturbation: float = 0.2
    tau: float = 0.05
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise RefineError(f"refine.method = {self.method!r}: one of {METHODS}")
        for k in ("iterations", "replicates", "fresh_replicates"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < (2 if "repl" in k else 1):
                raise RefineError(f"refine.{k} = {v!r}: must be an integer >= "
                                  f"{2 if 'repl' in k else 1}")
        for k in ("lr", "perturbation", "tau"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < math.inf:
                raise RefineError(f"refine.{k} = {v!r}: must be a finite number > 0")
        for p, b in self.bounds.items():
            if len(b) != 2 or not all(math.isfinite(float(x)) for x in b) or not b[0] < b[1]:
                raise RefineError(f"refine.bounds.{p} = {list(b)!r}: give [low, high], low < "
                                  "high")

    @classmethod
    def from_mapping(cls, m: Mapping[str, Any], where: str = "refine") -> RefineSpec:
        allowed = set(cls.__dataclass_fields__)
        bad = sorted(set(m) - allowed)
        if bad:
            raise RefineError(f"{where}: unknown key(s) {bad} (allowed: {sorted(allowed)})")
        kw = dict(m)
        if "bounds" in kw:
            if not isinstance(kw["bounds"], Mapping):
                raise RefineError(f"{where}.bounds = {kw['bounds']!r}: a table of "
                                  "parameter = [low, high]")
            kw["bounds"] = {str(k): tuple(float(x) for x in v) for k, v in kw["bounds"].items()}
        try:
            return cls(**kw)
        except RefineError as err:
            raise RefineError(str(err).replace("refine.", f"{where}.", 1)) from None
        except (TypeError, ValueError) as err:
            raise RefineError(f"{where}: {err}") from None


@dataclass
class Evaluation:
    """The replicates at one point: per KPI the values [R] (NaN where unusable)."""

    physical: np.ndarray  # (k,)
    kpis: dict[str, np.ndarray]
    seeds: list[int]
    keys: list[str]

    def means(self, names: Sequence[str], mask: np.ndarray | None = None) -> np.ndarray:
        """(K,) the replicate means of the finite values (of the replicates in ``mask``)."""
        out = []
        for k in names:
            v = self.kpis[k] if mask is None else self.kpis[k][mask]
            v = v[np.isfinite(v)]
            out.append(float(v.mean()) if v.size else np.nan)
        return np.asarray(out)


# evaluate(points (n, k) physical, label, repeat, replicates) -> one Evaluation per point, the
# replicates of every point with the same seeds (the stream ``repeat``)
Evaluator = Callable[[np.ndarray, str, int, int], list[Evaluation]]
FRESH = 10_000  # the seed stream of the fresh replicates (never one of the path's)
# pathwise(physical (k,), seeds) -> {twin: [R, k]} d twin / d parameter
PathwiseFn = Callable[[np.ndarray, Sequence[int]], dict[str, np.ndarray]]


@dataclass
class PathPoint:
    iteration: int
    physical: list[float]
    coded: list[float]
    method: str
    loss: float  # L at the point (gradient) or the mean of L(+) and L(-) (SPSA)
    gradient: list[float]  # dL / d coded
    gradient_se: list[float]
    simulations: int


@dataclass
class RefinementResult:
    """What a refinement found (``summary()``, ``to_dict()``)."""

    step: str
    method: str  # as asked
    used: str  # as run: 'gradient' or 'spsa'
    reason: str  # why (auto's check, or 'as asked')
    parameters: list[str]
    bounds: dict[str, tuple[float, float]]
    start: dict[str, float]
    end: dict[str, float]
    path: list[PathPoint]
    stopped: str | None  # why the iterations ended early (None: all ran)
    fresh: dict[str, Any]  # D and the KPIs over fresh replicates at start and end
    surrogate_error: list[dict[str, Any]]  # per KPI at the start: predicted vs simulated
    moved: dict[str, dict[str, Any]]  # per parameter: shift, the solution set's width
    simulations: int
    hidden: dict[str, float] = field(default_factory=dict)
    keys: list[str] = field(default_factory=list)  # every replicate's member key

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def summary(self) -> str:
        f = self.fresh
        lines = [f"refinement of step {self.step}: {self.used} ({self.reason}); "
                 f"{len(self.path) - 1} iteration(s), {self.simulations} simulations"
                 + (f"; stopped: {self.stopped}" if self.stopped else "")]
        for p in self.parameters:
            m = self.moved[p]
            where = ("no solution set" if m["beyond_set"] is None else
                     f"solution-set width {m['set_width']:.3g}: "
                     + ("moved beyond it" if m["beyond_set"] else "within it"))
            lines.append(f"  {p}: {self.start[p]:.4g} -> {self.end[p]:.4g} (shift "
                         f"{m['shift']:+.3g}, {where})"
                         + (f", hidden {self.hidden[p]:.4g}" if p in self.hidden else ""))
        lines.append(f"  D over {f['n']} fresh replicates: start {f['start']['D_mean']:.3f} "
                     f"+- {f['start']['D_sd']:.3f}, end {f['end']['D_mean']:.3f} +- "
                     f"{f['end']['D_sd']:.3f} (paired gain {f['gain_mean']:+.3f} +- "
                     f"{f['gain_se']:.3f} SE)")
        return "\n".join(lines)


def composite_d(des: Sequence[Desirability], y: np.ndarray) -> float:
    """Eq. 6 at KPI values y (m,) (NaN if any is)."""
    if not np.all(np.isfinite(y)):
        return float("nan")
    return float(overall([d(np.asarray(v)) for d, v in zip(des, y, strict=True)],
                         [d.w for d in des]))


class _Loss:
    """L(y) = -log D~(y) and its gradient in y (JAX, compiled once per step)."""

    def __init__(self, des: Sequence[Desirability], tau: float):
        import jax
        import jax.numpy as jnp

        p = {k: jnp.asarray(v) for k, v in smooth_params(des).items()}
        f = lambda y: -smooth_log_d(y, p, tau)  # noqa: E731
        self._f = jax.jit(f)
        self._g = jax.jit(jax.grad(f))
        self._jnp = jnp

    def __call__(self, y: np.ndarray) -> float:
        return float(self._f(self._jnp.asarray(y, self._jnp.float32)))

    def grad(self, y: np.ndarray) -> np.ndarray:
        return np.asarray(self._g(self._jnp.asarray(y, self._jnp.float32)), float)


def _jackknife_se(values: Callable[[np.ndarray], float], n: int) -> float:
    """Jackknife standard error of a statistic of n replicates (values(mask) -> statistic)."""
    if n < 2:
        return float("nan")
    loo = np.array([values(np.arange(n) != j) for j in range(n)])
    return float(np.sqrt((n - 1) / n * np.sum((loo - loo.mean()) ** 2)))


class _Problem:
    """Coding, the loss and the two gradient estimators of one step."""

    def __init__(self, names: list[str], lo: np.ndarray, hi: np.ndarray, kpis: list[str],
                 des: Sequence[Desirability], spec: RefineSpec, evaluate: Evaluator,
                 pathwise: PathwiseFn | None):
        self.names, self.kpis, self.spec = names, kpis, spec
        self.mid, self.half = (lo + hi) / 2, (hi - lo) / 2
        self.loss = _Loss(des, spec.tau)
        self.evaluate, self.pathwise = evaluate, pathwise
        self.rng = np.random.default_rng(spec.seed)
        self.sims = 0
        self.keys: list[str] = []  # every replicate run, path and fresh

    def physical(self, x: np.ndarray) -> np.ndarray:
        return self.mid + self.half * x

    def _run(self, points: np.ndarray, label: str, repeat: int,
             replicates: int | None = None) -> list[Evaluation]:
        evs = self.evaluate(np.atleast_2d(points), label, repeat,
                            replicates or self.spec.replicates)
        self.sims += sum(len(e.seeds) for e in evs)
        self.keys += [k for e in evs for k in e.keys]
        return evs

    def _stop_if_unusable(self, ev: Evaluation, it: int) -> np.ndarray:
        y = ev.means(self.kpis)
        bad = [k for k, v in zip(self.kpis, y, strict=True) if not np.isfinite(v)]
        if bad:
            raise _Stop(f"iteration {it}: no usable replicate for {', '.join(bad)} at "
                        + ", ".join(f"{p} = {v:.4g}" for p, v in zip(self.names, ev.physical,
                                                                    strict=True)))
        return y

    def spsa(self, x: np.ndarray, it: int) -> dict[str, Any]:
        """SPSA from theta +- c Delta: gradient, its SE, the mean loss, Delta, and per KPI the
        finite-difference slope along Delta with its jackknife SE."""
        c = self.spec.perturbation
        delta = self.rng.choice([-1.0, 1.0], size=x.size)
        xp, xm = np.clip(x + c * delta, -1, 1), np.clip(x - c * delta, -1, 1)
        ep, em = self._run(np.stack([self.physical(xp), self.physical(xm)]),
                           f"refine {it} spsa", it)
        yp, ym = self._stop_if_unusable(ep, it), self._stop_if_unusable(em, it)
        step = (xp - xm) @ delta / x.size  # the realised 2c (clipping may shorten it)
        if step <= 0:
            raise _Stop(f"iteration {it}: both perturbed points clipped to the same bound")
        slope = (self.loss(yp) - self.loss(ym)) / step
        n = len(ep.seeds)
        se = _jackknife_se(lambda m: (self.loss(ep.means(self.kpis, m))
                                      - self.loss(em.means(self.kpis, m))) / step, n)
        kpi_se = np.array([_jackknife_se(lambda m, k=k: float(
            ep.means([k], m)[0] - em.means([k], m)[0]) / step, n)
            for k in self.kpis])
        return dict(g=slope * delta, se=np.full(x.size, se),
                    loss=0.5 * (self.loss(yp) + self.loss(ym)), delta=delta,
                    kpi_slope=(yp - ym) / step, kpi_se=kpi_se, n=n)

    def gradient(self, x: np.ndarray, it: int) -> dict[str, Any]:
        """The pathwise gradient at x: its mean and SE over replicates, the loss, and the
        KPIs' Jacobian (K, P) per coded unit with its SE."""
        from experiments.pathwise import TWINS

        ev = self._run(self.physical(x)[None], f"refine {it} gradient", it)[0]
        y = self._stop_if_unusable(ev, it)
        jac = self.pathwise(ev.physical, ev.seeds)  # {twin: [R, k]} per physical unit
        self.sims += len(ev.seeds)
        J = np.stack([jac[TWINS[k]] for k in self.kpis], axis=1) * self.half  # [R, K, P]
        per = np.einsum("k,rkp->rp", self.loss.grad(y), J)  # per replicate, per coded unit
        for r, row in enumerate(per):
            for p, v in zip(self.names, row, strict=True):
                if not np.isfinite(v):
                    raise _Stop(f"iteration {it}: the gradient with respect to {p} is not "
                                f"finite (replicate seed {ev.seeds[r]})")
        root_n = np.sqrt(len(per))
        out = dict(g=per.mean(0), se=per.std(0, ddof=1) / root_n, loss=self.loss(y),
                   jac=J.mean(0), jac_se=J.std(0, ddof=1) / root_n)
        if self.spec.method == "gradient" and np.all(out["se"] >= np.abs(out["g"])):
            raise _Stop(f"iteration {it}: the replicates do not resolve the pathwise gradient ("
                        + ", ".join(f"{p}: {a:.3g} +- {b:.2g}" for p, a, b in
                                    zip(self.names, out["g"], out["se"], strict=True))
                        + "): at the optimum, or past the gradient's horizon")
        return out


def _agree(pw: dict[str, Any], fd: dict[str, Any], kpis: Sequence[str]) -> tuple[bool, str]:
    """Per KPI, the pathwise slope along Delta against the finite difference of the
    replicate means (KPIs respond about linearly over +- c; the loss -log D does not): they
    agree when every KPI's difference is within the two-sided 99 % Student-t quantile of
    combined standard errors (n - 1 degrees of freedom: a few replicates estimate the SEs
    roughly) and the comparison resolves at least one KPI's slope (combined SE below it)."""
    from scipy.stats import t as student

    d = fd["delta"]
    slope = pw["jac"] @ d / d.size
    slope_se = np.sqrt((pw["jac_se"] ** 2) @ (d**2)) / d.size
    combined = np.hypot(slope_se, fd["kpi_se"])
    z = np.abs(slope - fd["kpi_slope"]) / combined
    # a comparison resolves a KPI's slope when their combined SE is below it: a pathwise
    # gradient whose scatter has exploded "agrees" with anything otherwise
    resolved = combined < np.abs(fd["kpi_slope"])
    ok = bool(np.all(z <= student.ppf(0.995, fd["n"] - 1)) and np.any(resolved))
    rows = "; ".join(f"{k}: pathwise {a:.3g} +- {b:.2g}, difference {c:.3g} +- {e:.2g}"
                     for k, a, b, c, e in zip(kpis, slope, slope_se, fd["kpi_slope"],
                                              fd["kpi_se"], strict=True))
    verdict = ("they agree" if ok else "the comparison resolves no slope"
               if not np.any(resolved) else "they disagree")
    return ok, f"slopes along Delta ({rows}): {verdict}"


class _Stop(Exception):
    pass


def refine(names: Sequence[str], start: Sequence[float], bounds: Mapping[str, tuple[float, float]],
           kpis: Sequence[str], des: Sequence[Desirability], spec: RefineSpec,
           evaluate: Evaluator, pathwise: PathwiseFn | None = None, *, step: str = "",
           predicted: Mapping[str, float] | None = None,
           solution_width: Mapping[str, float] | None = None,
           hidden: Mapping[str, float] | None = None,
           log: Callable[[str], None] = print) -> RefinementResult:
    """Refine ``start`` (physical, one per name) on the simulator (module doc).

    evaluate: runs replicates at points (``Evaluator``); pathwise: the replicates' smooth-twin
    Jacobians (needed for 'gradient' and 'auto'); des: the step's desirabilities as used,
    one per KPI name; predicted: the surrogate's KPIs at ``start``; solution_width: per
    parameter, the width of the desirability solution set (physical)."""
    names = list(names)
    if spec.method != "spsa" and pathwise is None:
        raise RefineError(f"refine.method = {spec.method!r} needs the simulator's pathwise "
                          "gradients (the real runner); use 'spsa'")
    lo = np.array([bounds[p][0] for p in names], float)
    hi = np.array([bounds[p][1] for p in names], float)
    prob = _Problem(names, lo, hi, list(kpis), des, spec, evaluate, pathwise)
    x0 = np.clip((np.asarray(start, float) - prob.mid) / prob.half, -1, 1)
    x = x0.copy()
    import jax
    import jax.numpy as jnp
    import optax

    # Spall's decaying gain (exponent 0.602): noisy estimates, so steps shrink as the path
    # nears the optimum instead of carrying Adam's momentum past it. float64: the square of
    # a chaotic rollout's pathwise gradient overflows float32.
    opt = optax.adam(lambda k: spec.lr / (1.0 + k) ** 0.602)
    with jax.enable_x64(True):
        state = opt.init(jnp.asarray(x, jnp.float64))
    path = [PathPoint(0, prob.physical(x).tolist(), x.tolist(), "start", float("nan"),
                      [], [], 0)]
    used = "gradient" if spec.method == "gradient" else "spsa"
    reason = "as asked"
    stopped = None
    try:
        for it in range(1, spec.iterations + 1):
            if spec.method == "auto" and it == 1:
                pw, fd = prob.gradient(x, it), prob.spsa(x, it)
                ok, reason = _agree(pw, fd, prob.kpis)
                used = "gradient" if ok else "spsa"
                est = pw if ok else fd
            else:
                est = prob.gradient(x, it) if used == "gradient" else prob.spsa(x, it)
            g, se, loss = est["g"], est["se"], est["loss"]
            with jax.enable_x64(True):
                xj = jnp.asarray(x, jnp.float64)
                upd, state = opt.update(jnp.asarray(g, jnp.float64), state, xj)
                x = np.clip(np.asarray(optax.apply_updates(xj, upd), float), -1, 1)
            path.append(PathPoint(it, prob.physical(x).tolist(), x.tolist(), used, loss,
                                  np.asarray(g).tolist(), np.asarray(se).tolist(), prob.sims))
            log(f"  refine {step} {it}/{spec.iterations} [{used}]: L = {loss:.4g}, "
                + ", ".join(f"{p} -> {v:.4g}" for p, v in zip(names, prob.physical(x),
                                                              strict=True)))
    except _Stop as stop:
        stopped = str(stop)
        log(f"  refine {step}: stopped, {stopped}; keeping the last good point")
    end = prob.physical(np.asarray(path[-1].coded))
    begin = prob.physical(x0)
    fs, fe = prob._run(np.stack([begin, end]), "refine fresh", FRESH, spec.fresh_replicates)
    fresh = _fresh(des, list(kpis), fs, fe)
    err = []
    for k, d in zip(kpis, des, strict=True):
        v = fs.kpis[k][np.isfinite(fs.kpis[k])]
        pred = None if predicted is None else predicted.get(k)
        mean = float(v.mean()) if v.size else float("nan")
        se = float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else float("nan")
        err.append(dict(kpi=k, target=d.target, predicted=pred, simulated=mean,
                        simulated_se=se, n=int(v.size),
                        error=None if pred is None else pred - mean,
                        error_in_se=None if pred is None or not se > 0 else (pred - mean) / se))
    moved = {}
    for i, p in enumerate(names):
        w = (solution_width or {}).get(p)
        w = float("nan") if w is None else float(w)
        shift = float(end[i] - begin[i])
        # no solution set (D = 0 over the whole grid): nothing to compare the shift with
        moved[p] = dict(shift=shift, set_width=w,
                        beyond_set=bool(abs(shift) > w) if math.isfinite(w) else None)
    return RefinementResult(step, spec.method, used, reason, names,
                            {p: (float(a), float(b)) for p, a, b in zip(names, lo, hi,
                                                                        strict=True)},
                            dict(zip(names, map(float, begin), strict=True)),
                            dict(zip(names, map(float, end), strict=True)), path, stopped,
                            fresh, err, moved, prob.sims, dict(hidden or {}), prob.keys)


def _fresh(des, kpis, start: Evaluation, end: Evaluation) -> dict[str, Any]:
    """Per replicate D at start and end (paired by seed), their means, SDs and gain."""
    def per_rep(ev):
        n = len(ev.seeds)
        return np.array([composite_d(des, np.array([ev.kpis[k][r] for k in kpis]))
                         for r in range(n)])

    ds, de = per_rep(start), per_rep(end)
    both = np.isfinite(ds) & np.isfinite(de)
    gain = de[both] - ds[both]

    def side(ev, d):
        ok = d[np.isfinite(d)]
        return dict(D_mean=float(ok.mean()) if ok.size else float("nan"),
                    D_sd=float(ok.std(ddof=1)) if ok.size > 1 else float("nan"),
                    D_of_means=composite_d(des, ev.means(kpis)), D=d.tolist(),
                    kpis={k: ev.kpis[k].tolist() for k in kpis}, keys=ev.keys)

    return dict(n=len(start.seeds), seeds=start.seeds, start=side(start, ds), end=side(end, de),
                gain_mean=float(gain.mean()) if gain.size else float("nan"),
                gain_se=(float(gain.std(ddof=1) / np.sqrt(gain.size)) if gain.size > 1
                         else float("nan")))
