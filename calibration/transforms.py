"""Response transforms (none, log, raw power Y^lambda) and Box-Cox estimation of lambda.

The paper's Z row of Table 7 is a raw power: the model predicts ``Y**Z``. Box-Cox is estimated
by profile likelihood of the linear model (as R's ``MASS::boxcox``); for an intercept-only
model this is exactly ``scipy.stats.boxcox``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

STANDARD_LAMBDAS = (-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0)


@dataclass(frozen=True)
class Transform:
    """``kind`` 'none', 'log' or 'power' (``lam``). ``forward`` maps Y to the modelled scale."""

    kind: str = "none"
    lam: float = 1.0

    @classmethod
    def of(cls, spec: str | float | Transform | None) -> Transform:
        if isinstance(spec, Transform):
            return spec
        if spec is None or spec in ("none", "identity"):
            return cls()
        if spec == "log":
            return cls("log", 0.0)
        try:
            lam = float(spec)
        except ValueError:
            raise ValueError(f"unknown transform {spec!r} (none, log or a power such as "
                             f"0.5)") from None
        if lam == 1.0:
            return cls()
        return cls("log", 0.0) if lam == 0.0 else cls("power", lam)

    @property
    def z(self) -> float:
        """The paper's Z (0 stands for log)."""
        return {"none": 1.0, "log": 0.0}.get(self.kind, self.lam)

    def forward(self, y: np.ndarray) -> np.ndarray:
        y = np.asarray(y, dtype=float)
        if self.kind == "none":
            return y
        if self.kind == "log":
            return np.log(y)
        return np.power(y, self.lam)

    def inverse(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self.kind == "none":
            return t
        if self.kind == "log":
            return np.exp(t)
        # A power model can predict below zero where the data are near zero; Y^lam >= 0.
        return np.power(np.maximum(t, 0.0), 1.0 / self.lam)

    def check(self, y: np.ndarray, name: str = "response") -> None:
        if self.kind != "none":
            bad = np.flatnonzero(~(np.asarray(y) > 0))
            if bad.size:
                raise ValueError(f"row {bad[0] + 1}, column {name!r}: {self.kind} transform "
                                 f"needs positive responses, got {y[bad[0]]:g}")

    def label(self) -> str:
        return {"none": "none", "log": "log"}.get(self.kind, f"power {self.lam:g}")


def parse_spec(text: str) -> str | float:
    """A transform as given on the command line: none, log, boxcox, boxcox-raw or a power."""
    if text in ("none", "identity", "log", "boxcox", "boxcox-raw"):
        return text
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"--transform {text!r}: expected none, log, boxcox, boxcox-raw or a "
                         f"power such as 0.384") from None


@dataclass(frozen=True)
class BoxCox:
    """Box-Cox estimate: ``lam`` (MLE), 95 % (or 1-alpha) interval, chosen standard value."""

    lam: float
    ci: tuple[float, float]
    chosen: float
    alpha: float

    def transform(self, rule: str = "standard") -> Transform:
        """``rule='standard'``: nearest standard lambda inside the CI, else the MLE (``'raw'``)."""
        return Transform.of(self.chosen if rule == "standard" else self.lam)


def boxcox_llf(lam: float, X: np.ndarray, y: np.ndarray) -> float:
    """Profile log-likelihood of lambda for the linear model y^(lam) ~ X (up to a constant)."""
    logy = np.log(y)
    # Geometric-mean scaling keeps the SSE comparable across lambda (Box & Cox 1964).
    z = np.log(y) if lam == 0 else np.expm1(lam * logy) / lam
    Q, _ = np.linalg.qr(X)
    r = z - Q @ (Q.T @ z)
    n = y.size
    return float(-0.5 * n * np.log(r @ r / n) + (lam - 1.0) * logy.sum())


def boxcox(X: np.ndarray, y: np.ndarray, alpha: float = 0.05,
           bounds: tuple[float, float] = (-3.0, 3.0), name: str = "response") -> BoxCox:
    """Maximum-likelihood lambda for ``y`` (n,) > 0 with regressors ``X`` (n, p)."""
    y = np.asarray(y, dtype=float)
    Transform("log").check(y, name)
    X = np.asarray(X, dtype=float)
    f = lambda lam: -boxcox_llf(lam, X, y)  # noqa: E731
    grid = np.linspace(*bounds, 61)
    vals = np.array([f(g) for g in grid])
    i = int(np.argmin(vals))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    res = optimize.minimize_scalar(f, bounds=(lo, hi), method="bounded",
                                   options={"xatol": 1e-10})
    lam, llmax = float(res.x), -float(res.fun)
    cut = llmax - 0.5 * stats.chi2.ppf(1.0 - alpha, 1)
    g = lambda lm: boxcox_llf(lm, X, y) - cut  # noqa: E731
    lo_ci = optimize.brentq(g, bounds[0], lam, xtol=1e-12) if g(bounds[0]) < 0 else bounds[0]
    hi_ci = optimize.brentq(g, lam, bounds[1], xtol=1e-12) if g(bounds[1]) < 0 else bounds[1]
    inside = [s for s in STANDARD_LAMBDAS if lo_ci <= s <= hi_ci]
    chosen = min(inside, key=lambda s: abs(s - lam)) if inside else lam
    return BoxCox(lam, (float(lo_ci), float(hi_ci)), float(chosen), alpha)
