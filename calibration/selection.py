"""Term selection for quadratic models, always hierarchical.

* ``stepwise``: from the intercept, add the eligible term with the smallest p-value below
  ``alpha_enter`` (a term whose parents are absent enters together with them, tested jointly),
  then drop removable terms with p above ``alpha_remove``; repeat until nothing changes.
* ``backward``: from the full model, drop the removable term with the largest p-value above
  ``alpha_remove`` until none is left.
* ``aicc``: the minimum-AICc hierarchical model (:mod:`.aicc_search`: best subset, or
  forward-backward when the candidates admit too many models). No alphas.

A term is removable only when no higher-order term holding it is in the model. Before any
search, candidate columns that the design cannot estimate (zero, or aliased with earlier
ones) are left out, and each is named in ``Selection.aliased``.

Default alpha: ``0.05 / m`` for ``m`` candidate terms besides the intercept (Bonferroni). With
21 candidates a 5 % per-term level lets a spurious term in most fits (1 - 0.95^13 ~ 0.5 for
13 null terms); dividing by ``m`` keeps the chance of admitting any null term near 5 %.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from . import aicc_search
from .aliasing import estimable
from .terms import Term, parents

METHODS = ("stepwise", "backward", "aicc")


@dataclass
class Selection:
    """Chosen column indices (into the candidate list), the method, its alphas (None for
    AICc), a step log, the candidates left out as aliased, and the final AICc (AICc only)."""

    selected: list[int]
    method: str
    alpha_enter: float | None
    alpha_remove: float | None
    steps: list[str] = field(default_factory=list)
    aliased: list[str] = field(default_factory=list)
    aicc: float | None = None


def default_alpha(terms: Sequence[Term]) -> float:
    return 0.05 / max(sum(1 for t in terms if t), 1)


def _closure(j: int, current: set[int], index: dict[Term, int], terms: Sequence[Term]) -> list[int]:
    """Column ``j`` plus any of its ancestors not yet in ``current``."""
    need, stack = [], [terms[j]]
    while stack:
        t = stack.pop()
        c = index[t]
        if c not in current and c not in need:
            need.append(c)
            stack.extend(parents(t))
    return need


def _removable(current: set[int], terms: Sequence[Term], index: dict[Term, int]) -> list[int]:
    held = {c for c in current if terms[c]}
    blocked = {index[p] for c in current for p in parents(terms[c])}
    return sorted(held - blocked)


def _qr_sse(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
    Q, _ = np.linalg.qr(X)
    r = y - Q @ (Q.T @ y)
    return Q, float(r @ r)


def _entry_tests(X, y, cols, cands, terms, index):
    """For each candidate: (F-test p-value, new SSE, the group of columns that would enter)."""
    n = len(y)
    Q, sse = _qr_sse(X[:, cols], y)
    r = y - Q @ (Q.T @ y)
    current = set(cols)
    out = []
    single = [j for j in cands if len(_closure(j, current, index, terms)) == 1]
    if single:
        C = X[:, single]
        Cp = C - Q @ (Q.T @ C)
        norm2 = np.einsum("ij,ij->j", Cp, Cp)
        ok = norm2 > 1e-12 * np.einsum("ij,ij->j", C, C)
        gain = np.where(ok, (r @ Cp) ** 2 / np.where(ok, norm2, 1.0), 0.0)
        df = n - len(cols) - 1
        new = sse - gain
        with np.errstate(divide="ignore", invalid="ignore"):
            F = gain / (new / df)
        p = np.where(ok & (df > 0) & (new > 0), stats.f.sf(np.nan_to_num(F), 1, max(df, 1)),
                     np.where(ok & (new <= 0), 0.0, 1.0))
        out += [(float(p[a]), float(new[a]), [j]) for a, j in enumerate(single)]
    for j in cands:
        group = _closure(j, current, index, terms)
        if len(group) == 1:
            continue
        q = len(group)
        df = n - len(cols) - q
        if df <= 0:
            continue
        _, new = _qr_sse(X[:, cols + group], y)
        if new <= 0:
            out.append((0.0, new, group))
            continue
        out.append((float(stats.f.sf(((sse - new) / q) / (new / df), q, df)), new, group))
    return out


def _removal_pvalues(X, y, cols, removable):
    """p-values of the partial t-tests of the removable columns in the model ``cols``."""
    Xc = X[:, cols]
    Q, R = np.linalg.qr(Xc)
    beta = np.linalg.solve(R, Q.T @ y)
    r = y - Xc @ beta
    df = len(y) - len(cols)
    if df <= 0:
        return {j: 0.0 for j in removable}
    s2 = float(r @ r) / df
    Rinv = np.linalg.solve(R, np.eye(len(cols)))
    var = s2 * np.einsum("ij,ij->i", Rinv, Rinv)
    pos = {c: a for a, c in enumerate(cols)}
    out = {}
    for j in removable:
        v = var[pos[j]]
        t = abs(beta[pos[j]]) / np.sqrt(v) if v > 0 else np.inf
        out[j] = float(2.0 * stats.t.sf(t, df))
    return out


def select_terms(X: np.ndarray, y: np.ndarray, terms: Sequence[Term], names: Sequence[str], *,
                 method: str = "stepwise", alpha_enter: float | None = None,
                 alpha_remove: float | None = None, max_steps: int = 200) -> Selection:
    """Select columns of the candidate matrix ``X`` (n, m) whose terms are ``terms`` (m,)."""
    terms, names = list(terms), list(names)
    if method not in METHODS:
        raise ValueError(f"unknown selection method {method!r} ({', '.join(METHODS)})")
    if not terms or terms[0] != ():
        raise ValueError("candidate terms must start with the intercept")
    have = set(terms)
    for t, name in zip(terms, names, strict=True):
        if any(p not in have for p in parents(t)):
            raise ValueError(f"candidate term {name!r}: its parents must be candidates too "
                             f"(selection keeps models hierarchical)")
    keep, aliased = estimable(X, terms, names)
    Xk, tk, nk = X[:, keep], [terms[j] for j in keep], [names[j] for j in keep]
    if method == "aicc":
        if alpha_enter is not None or alpha_remove is not None:
            raise ValueError("AICc selection takes no alpha_enter / alpha_remove")
        cols, score, steps = aicc_search.search(Xk, y, tk, nk)
        return Selection(sorted(keep[c] for c in cols), method, None, None, steps, aliased,
                         score)
    ae = default_alpha(tk) if alpha_enter is None else float(alpha_enter)
    ar = ae if alpha_remove is None else float(alpha_remove)
    if method == "stepwise" and ae > ar:
        raise ValueError(f"alpha_enter {ae} must not exceed alpha_remove {ar} (it would cycle)")
    search = _stepwise if method == "stepwise" else _backward
    cols, steps = search(Xk, y, tk, nk, ae, ar, max_steps)
    return Selection(sorted(keep[c] for c in cols), method, ae, ar, steps, aliased)


def _stepwise(X, y, terms, names, ae, ar, max_steps):
    index = {t: j for j, t in enumerate(terms)}
    cols, steps = [index[()]], []
    for _ in range(max_steps):
        changed = False
        cands = [j for j in range(len(terms)) if j not in cols]
        tests = _entry_tests(X, y, cols, cands, terms, index) if cands else []
        if tests:
            p, _new, group = min(tests, key=lambda t: (t[0], t[1]))
            if p < ae:
                cols += group
                changed = True
                steps.append("add " + ", ".join(names[c] for c in group) + f" p={p:.3g}")
        rem = _removable(set(cols), terms, index)
        if rem:
            pv = _removal_pvalues(X, y, cols, rem)
            j = max(rem, key=lambda c: pv[c])
            if pv[j] > ar and not (changed and j in group):
                cols.remove(j)
                changed = True
                steps.append(f"drop {names[j]} p={pv[j]:.3g}")
        if not changed:
            break
    return cols, steps


def _backward(X, y, terms, names, _ae, ar, max_steps):
    index = {t: j for j, t in enumerate(terms)}
    cols, steps = list(range(len(terms))), []
    for _ in range(max_steps):
        rem = _removable(set(cols), terms, index)
        if not rem:
            break
        pv = _removal_pvalues(X, y, cols, rem)
        j = max(rem, key=lambda c: pv[c])
        if pv[j] <= ar:
            break
        cols.remove(j)
        steps.append(f"drop {names[j]} p={pv[j]:.3g}")
    return cols, steps
