"""Maximising the overall desirability: dense grid (the paper's way), then multi-start
refinement, gradient-based with optax on a smoothed D and a derivative-free scipy polish on
the exact D. Reports the solution set: all grid points with D >= 0.9 of the maximum."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache

import numpy as np
from scipy import optimize as sopt

from .desirability import Desirability, overall, smooth_log_d, smooth_params
from .levels import Levels
from .surface import QuadraticSurface


@dataclass
class SolutionSet:
    """Grid points with D >= ``fraction`` * max D: coded (n, k), physical (n, k), D (n,)."""

    fraction: float
    coded: np.ndarray
    physical: np.ndarray
    D: np.ndarray
    spread: dict[str, dict[str, float]]

    @property
    def size(self) -> int:
        return int(self.D.size)


@dataclass
class OptimisationResult:
    factors: list[str]
    parameters: list[str]
    best_coded: np.ndarray  # (k,)
    best_physical: np.ndarray  # (k,)
    D: float
    d: dict[str, float]
    predicted: dict[str, float]
    solution_set: SolutionSet
    grid_best_D: float
    stages: dict[str, float]  # best D after each stage
    timings: dict[str, float] = field(default_factory=dict)

    def to_dict(self, max_points: int = 0) -> dict[str, object]:
        ss = self.solution_set
        out = dict(
            best={p: float(v) for p, v in zip(self.parameters, self.best_physical, strict=True)},
            best_coded={f: float(v) for f, v in zip(self.factors, self.best_coded, strict=True)},
            D=self.D, d=self.d, predicted=self.predicted, grid_best_D=self.grid_best_D,
            stages=self.stages,
            solution_set=dict(fraction=ss.fraction, size=ss.size, spread=ss.spread),
            timings=self.timings,
        )
        if max_points:
            out["solution_set"]["points"] = ss.physical[:max_points].tolist()  # type: ignore
        return out

    def summary(self) -> str:
        lines = [f"Overall desirability D = {self.D:.4f} (grid best {self.grid_best_D:.4f})",
                 f"{'parameter':<14}{'best':>10}{'coded':>9}{'set min':>10}{'set max':>10}"
                 f"{'set std':>10}"]
        for p, v, c in zip(self.parameters, self.best_physical, self.best_coded, strict=True):
            s = self.solution_set.spread[p]
            lines.append(f"{p:<14}{v:>10.4g}{c:>9.3f}{s['min']:>10.4g}{s['max']:>10.4g}"
                         f"{s['std']:>10.3g}")
        lines.append(f"{'KPI':<14}{'predicted':>12}{'d_i':>9}")
        for k, v in self.predicted.items():
            lines.append(f"{k:<14}{v:>12.5g}{self.d[k]:>9.4f}")
        lines.append(f"solution set (D >= {self.solution_set.fraction:g} max): "
                     f"{self.solution_set.size} grid points")
        return "\n".join(lines)


def desirability_at(surfaces: Sequence[QuadraticSurface], des: Sequence[Desirability],
                    x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At coded points x (n, k): D (n,), d (m, n) and predictions (m, n)."""
    x = np.atleast_2d(x)
    y = np.array([s(x) for s in surfaces])
    d = np.array([di(yi) for di, yi in zip(des, y, strict=True)])
    return overall(d, [di.w for di in des]), d, y


def _match(surfaces, des):
    by = {s.name: s for s in surfaces}
    missing = [d.name for d in des if d.name not in by]
    if missing:
        raise ValueError(f"no response surface for KPI(s) {missing}; have {sorted(by)}")
    return [by[d.name] for d in des]


def optimise(surfaces: Sequence[QuadraticSurface], desirabilities: Sequence[Desirability], *,
             levels: Levels | None = None, factors: Sequence[str] | None = None,
             grid: int = 21, n_starts: int = 32, steps: int = 300, lr: float = 0.02,
             tau: float = 0.02, set_fraction: float = 0.9, polish: bool = True,
             seed: int = 0) -> OptimisationResult:
    """Maximise D over the coded box [-1, 1]^k. Returns the best point in physical units
    (coded if no ``levels``), D, every d_i, the predicted KPIs and the solution set."""
    t0 = time.perf_counter()
    des = list(desirabilities)
    if not des:
        raise ValueError("no desirabilities given")
    surfs = _match(surfaces, des)
    k = surfs[0].k
    if any(s.k != k for s in surfs):
        raise ValueError("all response surfaces must share the same factors")
    factors = list(factors or (levels.names if levels else [f"x{i + 1}" for i in range(k)]))
    params = levels.parameters if levels else factors
    to_phys = levels.to_physical if levels else (lambda x: np.asarray(x, float))
    w = [d.w for d in des]

    # 1. Dense grid, evaluated by broadcasting on the tensor grid. The product P = prod d_i^w_i
    # has the same argmax as D = P^(1/sum w), so the costly power is taken once, on scalars.
    axes = [np.linspace(-1.0, 1.0, grid)] * k
    P = None
    for s, d in zip(surfs, des, strict=True):
        term = _grid_d(s, d, axes)
        if d.w != 1.0:
            term **= d.w
        P = term if P is None else np.multiply(P, term, out=P)
    assert P is not None
    flat = P.ravel()
    ibest = int(np.argmax(flat))
    W = float(sum(w))
    grid_best = float(flat[ibest]) ** (1.0 / W)
    coords = lambda idx: np.stack(np.unravel_index(idx, P.shape), axis=-1) * (  # noqa: E731
        2.0 / (grid - 1)) - 1.0
    x_grid = coords(np.array([ibest]))[0]
    t1 = time.perf_counter()

    # 2. Multi-start gradient refinement on the smoothed D.
    starts = _starts(flat, coords, n_starts, k, seed)
    x_grad = _refine(surfs, des, starts, steps, lr, tau)
    Dr, _, _ = desirability_at(surfs, des, x_grad)
    t2 = time.perf_counter()
    cands = [(grid_best, x_grid)] + [(float(v), xx) for v, xx in zip(Dr, x_grad, strict=True)]
    best_grad = max(float(Dr.max()), grid_best)

    # 3. Derivative-free polish of the exact D from the best few distinct points.
    if polish:
        f = lambda x: -float(desirability_at(surfs, des, x)[0][0])  # noqa: E731
        for _, x0 in _distinct(cands, POLISH_STARTS):
            r = sopt.minimize(f, x0, method="Nelder-Mead", bounds=[(-1.0, 1.0)] * k,
                              options=dict(xatol=1e-6, fatol=1e-9, maxiter=150 * k))
            cands.append((-float(r.fun), np.clip(r.x, -1, 1)))
    t3 = time.perf_counter()
    Dbest, xbest = max(cands, key=lambda c: c[0])
    # Solution set: grid points with D >= fraction * the best D found (grid or refined).
    if Dbest > 0:
        members = np.flatnonzero(flat >= (set_fraction * Dbest) ** W)
    else:
        members = np.array([], dtype=int)
    sc = coords(members) if members.size else np.zeros((0, k))
    sp = to_phys(sc) if members.size else np.zeros((0, k))
    spread = {}
    for j, (p, f) in enumerate(zip(params, factors, strict=True)):
        col = sp[:, j] if members.size else np.array([np.nan])
        rng = (levels.factors[j].high - levels.factors[j].low) if levels else 2.0
        spread[p] = dict(min=float(np.min(col)), max=float(np.max(col)), mean=float(np.mean(col)),
                         std=float(np.std(col)),
                         range_fraction=float((np.max(col) - np.min(col)) / rng), factor=f)
    sset = SolutionSet(set_fraction, sc, sp, flat[members] ** (1.0 / W), spread)

    D, d, y = desirability_at(surfs, des, xbest)
    return OptimisationResult(
        factors, list(params), xbest, np.asarray(to_phys(xbest)), float(D[0]),
        {di.name: float(v) for di, v in zip(des, d[:, 0], strict=True)},
        {di.name: float(v) for di, v in zip(des, y[:, 0], strict=True)},
        sset, grid_best, dict(grid=grid_best, gradient=best_grad, polish=float(D[0])),
        dict(grid_s=t1 - t0, gradient_s=t2 - t1, polish_s=t3 - t2, total_s=t3 - t0),
    )


POLISH_STARTS = 3


def _distinct(cands, n):
    """The ``n`` best (D, x) candidates at least 0.05 (coded) apart."""
    out: list[tuple[float, np.ndarray]] = []
    for c in sorted(cands, key=lambda c: -c[0]):
        if len(out) < n and all(np.max(np.abs(c[1] - o[1])) > 0.05 for o in out):
            out.append(c)
    return out


def _grid_d(s: QuadraticSurface, d: Desirability, axes) -> np.ndarray:
    """d_i on the grid, computed in place (one array of the grid's size per response)."""
    y = s.on_grid(axes)
    if d.kind == "target":
        y -= d.target
        np.abs(y, out=y)
        y /= d.target
    if d.kind == "maximise":
        y -= d.L
    else:
        np.subtract(d.U, y, out=y)
    y /= d.U - d.L
    np.clip(y, 0.0, 1.0, out=y)
    if d.s != 1.0:
        y **= d.s
    return y


def _starts(flat, coords, n, k, seed):
    """The best grid points that are at least 0.3 (coded) apart; random ones if D is all 0."""
    m = min(4000, flat.size)
    top = np.argpartition(-flat, m - 1)[:m]
    top = top[np.argsort(-flat[top], kind="stable")]
    chosen: list[np.ndarray] = []
    for idx in top:
        if flat[idx] <= 0 or len(chosen) == n:
            break
        x = coords(np.array([idx]))[0]
        if all(np.max(np.abs(x - c)) > 0.3 for c in chosen):
            chosen.append(x)
    rng = np.random.default_rng(seed)
    while len(chosen) < n:
        chosen.append(rng.uniform(-1, 1, k))
    return np.array(chosen)


def _stack(surfs):
    kind = np.array([("none", "log", "power").index(s.transform.kind) for s in surfs])
    lam = np.array([s.transform.lam if s.transform.kind == "power" else 1.0 for s in surfs])
    return dict(c=np.array([s.c for s in surfs]), b=np.stack([s.b for s in surfs]),
                B=np.stack([s.B for s in surfs]), tkind=kind, lam=lam)


def _refine(surfs, des, starts, steps, lr, tau):
    """Projected Adam on -log(smoothed D), all starts at once; returns (S, k) coded points."""
    import jax.numpy as jnp

    model = {k: jnp.asarray(v) for k, v in _stack(surfs).items()}
    dp = {k: jnp.asarray(v) for k, v in smooth_params(des).items()}
    x = _adam(jnp.asarray(starts, dtype=jnp.float32), model, dp, jnp.float32(tau),
              jnp.float32(lr), steps)
    return np.asarray(x, dtype=float)


@cache
def _adam_fn(steps: int):
    import jax
    import jax.numpy as jnp
    import optax

    def predict(x, m):
        t = m["c"] + m["b"] @ x + jnp.einsum("mij,i,j->m", m["B"], x, x)
        pw = jnp.power(jnp.maximum(t, 1e-12), 1.0 / m["lam"])
        return jnp.where(m["tkind"] == 0, t, jnp.where(m["tkind"] == 1, jnp.exp(t), pw))

    def loss(x, m, dp, tau):
        return -smooth_log_d(predict(x, m), dp, tau)

    grad = jax.vmap(jax.grad(loss), in_axes=(0, None, None, None))

    @jax.jit
    def run(x0, m, dp, tau, lr):
        opt = optax.adam(lr)

        def step(carry, _):
            x, st = carry
            g = grad(x, m, dp, tau)
            upd, st = opt.update(g, st, x)
            return (jnp.clip(optax.apply_updates(x, upd), -1.0, 1.0), st), None

        (x, _), _ = jax.lax.scan(step, (x0, opt.init(x0)), None, length=steps)
        return x

    return run


def _adam(x0, model, dp, tau, lr, steps):
    return _adam_fn(int(steps))(x0, model, dp, tau, lr)
