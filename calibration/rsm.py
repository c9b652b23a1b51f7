"""Response surface models: fit, statistics and export (statsmodels / R ``rsm`` style)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from .levels import Levels
from .ols import ROUNDOFF, OLSFit, ols, pure_error, roundoff_ss
from .selection import Selection, select_terms
from .surface import QuadraticSurface
from .terms import (
    Term,
    full_quadratic,
    hierarchical_closure,
    letter,
    model_matrix,
    parse_term,
    term_name,
)
from .transforms import BoxCox, Transform, boxcox


@dataclass
class Prediction:
    """Predictions in response units, (n,) each; intervals back-transformed from the model scale."""

    mean: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    pi_low: np.ndarray
    pi_high: np.ndarray
    se_fit: np.ndarray  # on the modelled (transformed) scale


@dataclass
class AnovaRow:
    source: str
    ss: float
    df: int
    ms: float
    F: float = float("nan")
    p: float = float("nan")


@dataclass
class RSMResult:
    """A fitted response surface in coded factors. Build with :func:`fit_rsm`."""

    response: str
    factors: list[str]
    terms: list[Term]
    fit: OLSFit
    x: np.ndarray  # (n, k) coded design rows of the observations
    y: np.ndarray  # (n,) response in its own units
    transform: Transform
    levels: Levels | None = None
    selection: Selection | None = None
    boxcox: BoxCox | None = None
    alpha: float = 0.05
    _pe: tuple[float, int] = field(default=(0.0, 0), repr=False)

    # ---- coefficients ---------------------------------------------------------------------
    @property
    def names(self) -> list[str]:
        return [term_name(t, self.factors) for t in self.terms]

    @property
    def params(self) -> dict[str, float]:
        return dict(zip(self.names, self.fit.beta.tolist(), strict=True))

    def coef_table(self, alpha: float | None = None) -> list[dict[str, float | str]]:
        """Coded-unit coefficients: term, letter, coef, se, t, p, ci_low, ci_high."""
        return self._coef_rows(self.names, self.fit.beta, self.fit.cov, alpha)

    def _coef_rows(self, names, beta, cov, alpha):
        alpha = self.alpha if alpha is None else alpha
        se = np.sqrt(np.diag(cov))
        df = self.fit.df_resid
        tq = stats.t.ppf(1 - alpha / 2, df) if df > 0 else np.nan
        rows = []
        full = {t: n for n, t in enumerate(full_quadratic(len(self.factors)))}
        by_name = {term_name(t, self.factors): t for t in full}
        for n, b, s in zip(names, beta, se, strict=True):
            t = b / s if s > 0 else np.inf
            rows.append(dict(term=n, letter=letter(full[by_name[n]]), coef=float(b),
                             se=float(s), t=float(t),
                             p=float(2 * stats.t.sf(abs(t), df)) if df > 0 else float("nan"),
                             ci_low=float(b - tq * s), ci_high=float(b + tq * s)))
        return rows

    def physical_coefficients(self, alpha: float | None = None) -> list[dict[str, float | str]]:
        """Coefficients for physical parameter values (needs ``levels``), with SE, t and p.

        Substituting ``x_i = (p_i - mid_i) / h_i`` gives a polynomial in the ``p_i``; its
        coefficients are a linear map T of the coded ones, so cov_phys = T cov T^T.
        """
        if self.levels is None:
            raise ValueError("physical coefficients need the factor levels")
        T, terms = self._physical_map()
        names = [term_name(t, self.levels.parameters) for t in terms]
        rows = self._coef_rows([term_name(t, self.factors) for t in terms],
                               T @ self.fit.beta, T @ self.fit.cov @ T.T, alpha)
        for r, n in zip(rows, names, strict=True):
            r["parameter_term"] = n
        return rows

    def _physical_map(self) -> tuple[np.ndarray, list[Term]]:
        assert self.levels is not None
        c, h = self.levels.mid, self.levels.half
        terms = hierarchical_closure(self.terms)
        pos = {t: a for a, t in enumerate(terms)}
        T = np.zeros((len(terms), len(self.terms)))
        for j, t in enumerate(self.terms):
            if not t:
                T[pos[()], j] += 1.0
            elif len(t) == 1:
                i = t[0]
                T[pos[(i,)], j] += 1 / h[i]
                T[pos[()], j] -= c[i] / h[i]
            else:
                i, k = t
                s = 1 / (h[i] * h[k])
                T[pos[t], j] += s
                T[pos[(i,)], j] -= s * c[k] * (2 if i == k else 1)
                if i != k:
                    T[pos[(k,)], j] -= s * c[i]
                T[pos[()], j] += s * c[i] * c[k]
        return T, terms

    # ---- goodness of fit ------------------------------------------------------------------
    @property
    def yt(self) -> np.ndarray:
        return self.transform.forward(self.y)

    @property
    def sst(self) -> float:
        yt = self.yt
        return float(np.sum((yt - yt.mean()) ** 2))

    @property
    def rsquared(self) -> float:
        return 1.0 - self.fit.sse / self.sst

    @property
    def rsquared_adj(self) -> float:
        n, p = self.fit.n, self.fit.p
        return 1.0 - (1.0 - self.rsquared) * (n - 1) / (n - p) if n > p else float("nan")

    @property
    def press(self) -> float:
        h = self.fit.leverage
        if np.any(h > 1 - 1e-10):
            return float("nan")  # a point fitted exactly: leave-one-out undefined
        return float(np.sum((self.fit.resid / (1 - h)) ** 2))

    @property
    def rsquared_pred(self) -> float:
        return 1.0 - self.press / self.sst

    def lack_of_fit(self) -> dict[str, float]:
        """Lack-of-fit F test against pure error from repeated design points.

        ``testable`` is False (F and p NaN) without the degrees of freedom for it, when the
        repeats agree to round-off (no pure-error variance to test against) or when the misfit
        itself is round-off (an exact model).
        """
        pe_ss, pe_df = self._pe
        lof_ss = self.fit.sse - pe_ss
        lof_df = self.fit.df_resid - pe_df
        tiny = roundoff_ss(self.yt)
        testable = lof_df > 0 and pe_df > 0 and pe_ss > tiny and lof_ss > tiny
        F = p = float("nan")
        if testable:
            F = (lof_ss / lof_df) / (pe_ss / pe_df)
            p = float(stats.f.sf(F, lof_df, pe_df))
        return dict(ss=lof_ss, df=lof_df, F=F, p=p, pe_ss=pe_ss, pe_df=pe_df,
                    testable=testable)

    def anova(self) -> list[AnovaRow]:
        """Model, each term (partial SS), residual, lack of fit, pure error, total."""
        f = self.fit
        mse = f.sigma2
        ssm = self.sst - f.sse
        dfm = f.p - 1
        rows = [AnovaRow("Model", ssm, dfm, ssm / dfm if dfm else float("nan"))]
        if dfm and f.df_resid > 0:
            rows[0].F = rows[0].ms / mse
            rows[0].p = float(stats.f.sf(rows[0].F, dfm, f.df_resid))
        for name, b, s in zip(self.names, f.beta, f.se, strict=True):
            if name == "1":
                continue
            ss = float((b / s) ** 2 * mse) if f.df_resid > 0 else float("nan")
            F = ss / mse if f.df_resid > 0 else float("nan")
            rows.append(AnovaRow(name, ss, 1, ss, F,
                                 float(stats.f.sf(F, 1, f.df_resid)) if f.df_resid else np.nan))
        rows.append(AnovaRow("Residual", f.sse, f.df_resid, mse))
        lof = self.lack_of_fit()
        if lof["pe_df"] > 0:
            rows.append(AnovaRow("Lack of fit", lof["ss"], int(lof["df"]),
                                 lof["ss"] / lof["df"] if lof["df"] else float("nan"),
                                 lof["F"], lof["p"]))
            rows.append(AnovaRow("Pure error", lof["pe_ss"], int(lof["pe_df"]),
                                 lof["pe_ss"] / lof["pe_df"]))
        rows.append(AnovaRow("Total", self.sst, f.n - 1, float("nan")))
        return rows

    def diagnostics(self) -> dict[str, object]:
        """Residual diagnostics on the modelled scale (n,) arrays plus summary tests."""
        f = self.fit
        h = np.minimum(f.leverage, 1 - 1e-12)
        s = np.sqrt(f.sigma2)
        stud = f.resid / (s * np.sqrt(1 - h))
        df = f.df_resid
        ext_s2 = np.maximum((f.sse - f.resid**2 / (1 - h)) / max(df - 1, 1), 1e-300)
        ext = f.resid / np.sqrt(ext_s2 * (1 - h))
        cooks = stud**2 * h / ((1 - h) * f.p)
        out: dict[str, object] = dict(
            residuals=f.resid, studentized=stud, externally_studentized=ext, leverage=f.leverage,
            cooks_distance=cooks, outliers=[int(i) for i in np.flatnonzero(np.abs(ext) > 3)],
            durbin_watson=float(np.sum(np.diff(f.resid) ** 2) / f.sse) if f.sse > 0 else np.nan,
        )
        if f.n >= 3 and np.ptp(f.resid) > 0:
            out["shapiro_p"] = float(stats.shapiro(f.resid).pvalue)
        return out

    # ---- prediction -----------------------------------------------------------------------
    def predict(self, x: np.ndarray, *, physical: bool = False, alpha: float | None = None,
                ) -> Prediction:
        """Predict at coded (or physical, with ``physical=True``) points (n, k) or (k,)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        if physical:
            if self.levels is None:
                raise ValueError("physical input needs the factor levels")
            x = self.levels.to_coded(x, bound=None)
        if x.shape[1] != len(self.factors):
            raise ValueError(f"predict: {x.shape[1]} columns, model has {len(self.factors)}")
        alpha = self.alpha if alpha is None else alpha
        M = model_matrix(x, self.terms)
        mu = M @ self.fit.beta
        se = np.sqrt(np.einsum("ij,jk,ik->i", M, self.fit.xtx_inv, M) * self.fit.sigma2)
        tq = stats.t.ppf(1 - alpha / 2, self.fit.df_resid)
        sp = np.sqrt(se**2 + self.fit.sigma2)
        inv = self.transform.inverse
        lo, hi = inv(mu - tq * se), inv(mu + tq * se)
        plo, phi = inv(mu - tq * sp), inv(mu + tq * sp)
        return Prediction(inv(mu), np.minimum(lo, hi), np.maximum(lo, hi),
                          np.minimum(plo, phi), np.maximum(plo, phi), se)

    def surface(self) -> QuadraticSurface:
        return QuadraticSurface.from_terms(self.response, self.terms, self.fit.beta,
                                           len(self.factors), self.transform)

    # ---- export ---------------------------------------------------------------------------
    def table7(self) -> list[dict[str, object]]:
        """Rows as in the paper's Table 7: letter, readable term, coded coefficient (0 if absent),
        then the Z row (power of the response)."""
        beta = self.params
        out = []
        for n, t in enumerate(full_quadratic(len(self.factors))):
            name = term_name(t, self.factors)
            out.append(dict(letter=letter(n), term=name, coef=beta.get(name, 0.0)))
        out.append(dict(letter="Z", term="power of the response", coef=self.transform.z))
        return out

    def to_dict(self) -> dict[str, object]:
        """JSON-ready: coefficients keyed by readable names, terms, statistics, transform."""
        lof = self.lack_of_fit()
        return dict(
            response=self.response, factors=self.factors, terms=self.names,
            coefficients={r["term"]: {k: r[k] for k in ("coef", "se", "t", "p", "letter")}
                          for r in self.coef_table()},
            transform=dict(kind=self.transform.kind, lam=self.transform.lam, z=self.transform.z),
            boxcox=None if self.boxcox is None else dict(
                lam=self.boxcox.lam, ci=list(self.boxcox.ci), chosen=self.boxcox.chosen),
            selection=None if self.selection is None else dict(
                method=self.selection.method, alpha_enter=self.selection.alpha_enter,
                alpha_remove=self.selection.alpha_remove, steps=self.selection.steps,
                aliased=self.selection.aliased, aicc=self.selection.aicc),
            n=self.fit.n, df_resid=self.fit.df_resid, sigma=float(np.sqrt(self.fit.sigma2)),
            r2=self.rsquared, r2_adj=self.rsquared_adj, r2_pred=_nan_none(self.rsquared_pred),
            lack_of_fit_p=_nan_none(lof["p"]), lack_of_fit_df=int(lof["df"]),
            pure_error_df=int(lof["pe_df"]),
            levels=None if self.levels is None else self.levels.to_records(),
        )

    def summary(self) -> str:
        f = self.fit
        lof = self.lack_of_fit()
        w = 78
        head = [
            f" Response surface model: {self.response} ".center(w, "="),
            f"Transform: {self.transform.label():<22} Observations: {f.n:<8} "
            f"Residual df: {f.df_resid}",
            f"R-squared: {self.rsquared:<10.4f} Adj. R-squared: {self.rsquared_adj:<10.4f} "
            f"Pred. R-squared: {self.rsquared_pred:.4f}",
            f"Residual SE: {np.sqrt(f.sigma2):<12.5g} Lack-of-fit p: "
            f"{_fmt(lof['p']) if lof['testable'] else 'not testable'} "
            f"(df {int(lof['df'])}, {int(lof['pe_df'])} pure error)",
        ]
        if self.boxcox is not None:
            b = self.boxcox
            head.append(f"Box-Cox lambda: {b.lam:.3f}, 95% CI [{b.ci[0]:.3f}, {b.ci[1]:.3f}], "
                        f"chosen {b.chosen:g}")
        if self.selection is not None:
            s = self.selection
            how = (f"minimum AICc {s.aicc:.4g}" if s.alpha_enter is None else
                   f"alpha enter {s.alpha_enter:.3g}, remove {s.alpha_remove:.3g}")
            head.append(f"Selection: {s.method} ({how}), {len(s.steps)} steps")
            head += [f"Warning: candidate {a}; left out of the selection" for a in s.aliased]
        lines = [*head, "-" * w,
                 f"{'':3}{'term':<16}{'coef':>12}{'std err':>12}{'t':>9}{'P>|t|':>9}"
                 f"{'[0.025':>9}{'0.975]':>9}"]
        for r in self.coef_table():
            lines.append(f"{r['letter']:<3}{r['term']:<16}{r['coef']:>12.5g}{r['se']:>12.4g}"
                         f"{r['t']:>9.3f}{_fmt(r['p']):>9}{r['ci_low']:>9.4g}{r['ci_high']:>9.4g}")
        lines += ["-" * w, f"{'ANOVA':<16}{'SS':>13}{'df':>5}{'MS':>13}{'F':>10}{'p':>10}"]
        for a in self.anova():
            lines.append(f"{a.source:<16}{a.ss:>13.5g}{a.df:>5}{_fmt(a.ms, 13)}{_fmt(a.F, 10)}"
                         f"{_fmt(a.p, 10)}")
        lines.append("=" * w)
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


def _fmt(v: float, width: int = 0) -> str:
    s = "" if v is None or not np.isfinite(v) else (f"{v:.4g}" if abs(v) >= 1e-4 else "<1e-4")
    return f"{s:>{width}}" if width else (s or "n/a")


def _nan_none(v: float) -> float | None:
    return None if v is None or not np.isfinite(v) else float(v)


def fit_rsm(x: np.ndarray, y: np.ndarray, *, factors: Sequence[str] | None = None,
            response: str = "y", terms: str | Sequence[str | Term] = "full",
            select: str | None = None, alpha_enter: float | None = None,
            alpha_remove: float | None = None, transform: str | float | Transform = "none",
            levels: Levels | None = None, alpha: float = 0.05) -> RSMResult:
    """Fit a quadratic response surface.

    x: (n, k) coded factors of each observation (replicates as separate rows, or run means).
    y: (n,) response. ``terms``: 'full' (quadratic), 'linear', 'interaction', or a list of term
    names (``x1``, ``x1:x2``, ``x1^2``) or tuples. ``select``: None, 'stepwise', 'backward' or
    'aicc', choosing among ``terms``. ``transform``: 'none', 'log', a power, 'boxcox' (nearest
    standard lambda inside the 95 % CI) or 'boxcox-raw' (the MLE itself, like the paper's Z).
    """
    x = np.atleast_2d(np.asarray(x, dtype=float))
    y = np.asarray(y, dtype=float).ravel()
    n, k = x.shape
    factors = list(factors or [f"x{i + 1}" for i in range(k)])
    if len(factors) != k:
        raise ValueError(f"{len(factors)} factor names for {k} columns")
    if y.shape != (n,):
        raise ValueError(f"response {response!r}: {y.size} values for {n} design rows")
    bad = np.argwhere(~np.isfinite(x))
    if bad.size:
        raise ValueError(f"row {bad[0][0] + 1}, column {factors[bad[0][1]]!r}: NaN factor value")
    bad = np.flatnonzero(~np.isfinite(y))
    if bad.size:
        raise ValueError(f"row {bad[0] + 1}, column {response!r}: response is NaN")
    if np.ptp(y) <= ROUNDOFF * np.max(np.abs(y)):
        raise ValueError(f"response {response!r}: all {n} values equal {y[0]:g}; a constant "
                         f"has no surface to fit")
    cand = _candidates(terms, factors)
    names = [term_name(t, factors) for t in cand]
    Xc = model_matrix(x, cand)
    bc = None
    if transform in ("boxcox", "boxcox-raw"):
        bc = boxcox(ols_ready(Xc, names), y, name=response)
        tr = bc.transform("raw" if transform == "boxcox-raw" else "standard")
    else:
        tr = Transform.of(transform)
    tr.check(y, response)
    yt = tr.forward(y)
    sel = None
    chosen = cand
    if select:
        sel = select_terms(Xc, yt, cand, names, method=select, alpha_enter=alpha_enter,
                           alpha_remove=alpha_remove)
        chosen = [cand[j] for j in sel.selected]
    X = model_matrix(x, chosen)
    fit = ols(X, yt, [term_name(t, factors) for t in chosen])
    pe_ss, pe_df, _ = pure_error(x, yt)
    return RSMResult(response, factors, chosen, fit, x, y, tr, levels, sel, bc, alpha,
                     (pe_ss, pe_df))


def ols_ready(X: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """``X`` after checking it has full column rank (a singular design raises, naming terms)."""
    ols(X, np.zeros(X.shape[0]), names)
    return X


def _candidates(terms, factors) -> list[Term]:
    k = len(factors)
    if isinstance(terms, str):
        full = full_quadratic(k)
        if terms == "full":
            return full
        if terms == "linear":
            return [t for t in full if len(t) <= 1]
        if terms == "interaction":
            return [t for t in full if len(t) <= 1 or t[0] != t[1]]
        terms = [s for s in terms.split(",") if s.strip()]
    out = [t if isinstance(t, tuple) else parse_term(t, factors) for t in terms]
    if () not in out:
        out.insert(0, ())
    order = {t: n for n, t in enumerate(full_quadratic(k))}
    return sorted(set(out), key=order.__getitem__)
