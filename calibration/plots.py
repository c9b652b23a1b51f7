"""Matplotlib figures (Agg): response-surface contour slices, the desirability landscape,
predicted against observed."""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .desirability import Desirability, overall
from .surface import QuadraticSurface


def _slice_points(k, i, j, at, n):
    g = np.linspace(-1, 1, n)
    A, B = np.meshgrid(g, g, indexing="xy")
    x = np.tile(np.asarray(at, float), (A.size, 1))
    x[:, i], x[:, j] = A.ravel(), B.ravel()
    return g, x


def _panels(k: int, factors, at, pairs):
    """Defaults for a grid of factor-pair slices, and the figure with one panel per pair."""
    factors = list(factors or [f"x{i + 1}" for i in range(k)])
    at = np.zeros(k) if at is None else np.asarray(at, float)
    pairs = list(pairs or itertools.combinations(range(k), 2))
    cols = min(len(pairs), 5)
    rows = int(np.ceil(len(pairs) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.9 * rows), squeeze=False)
    return factors, at, pairs, fig, axes


def contour_slices(surface: QuadraticSurface, *, factors: Sequence[str] | None = None,
                   at: Sequence[float] | None = None, n: int = 41, pairs=None):
    """One contour panel per factor pair, other factors held at ``at`` (coded; default 0)."""
    k = surface.k
    factors, at, pairs, fig, axes = _panels(k, factors, at, pairs)
    for ax, (i, j) in zip(axes.ravel(), pairs):
        g, x = _slice_points(k, i, j, at, n)
        cs = ax.contourf(g, g, surface(x).reshape(n, n), levels=14, cmap="viridis")
        fig.colorbar(cs, ax=ax, shrink=0.8)
        ax.set_xlabel(factors[i])
        ax.set_ylabel(factors[j])
    for ax in axes.ravel()[len(pairs):]:
        ax.axis("off")
    fig.suptitle(f"{surface.name}: slices through {np.round(at, 2).tolist()} (coded)")
    fig.tight_layout()
    return fig


def desirability_landscape(surfaces: Sequence[QuadraticSurface], des: Sequence[Desirability],
                           *, factors: Sequence[str] | None = None, at=None, n: int = 61,
                           pairs=None, best=None, path=None, hidden=None):
    """Overall D on slices through ``at`` (coded, e.g. the optimum), one panel per pair.

    best: a coded point marked with a star; path: (m, k) coded points drawn as a line (a
    refinement's path on the simulator, ``RefinementResult.path``); hidden: a coded point
    marked with a cross (a synthetic lab's hidden parameters)."""
    by = {s.name: s for s in surfaces}
    surfs = [by[d.name] for d in des]
    k = surfs[0].k
    factors, at, pairs, fig, axes = _panels(k, factors, at, pairs)
    for ax, (i, j) in zip(axes.ravel(), pairs):
        g, x = _slice_points(k, i, j, at, n)
        D = overall([d(s(x)) for s, d in zip(surfs, des)], [d.w for d in des]).reshape(n, n)
        cs = ax.contourf(g, g, D, levels=np.linspace(0, 1, 11), cmap="magma")
        fig.colorbar(cs, ax=ax, shrink=0.8)
        if best is not None:
            ax.plot(best[i], best[j], "c*", ms=10)
        if path is not None:
            pts = np.asarray(path, float)
            ax.plot(pts[:, i], pts[:, j], "o-", color="lime", ms=4, lw=1.5)
        if hidden is not None:
            ax.plot(hidden[i], hidden[j], "wx", ms=9, mew=2)
        ax.set_xlabel(factors[i])
        ax.set_ylabel(factors[j])
    for ax in axes.ravel()[len(pairs):]:
        ax.axis("off")
    fig.suptitle("overall desirability D")
    fig.tight_layout()
    return fig


def predicted_vs_observed(models: Sequence) -> plt.Figure:
    """Observed against fitted (response units) for each fitted RSM (``RSMResult``)."""
    fig, axes = plt.subplots(1, len(models), figsize=(3.2 * len(models), 3.1), squeeze=False)
    for ax, m in zip(axes.ravel(), models):
        pred = m.transform.inverse(m.fit.fitted)
        ax.plot(m.y, pred, "o", ms=4)
        lo, hi = float(min(m.y.min(), pred.min())), float(max(m.y.max(), pred.max()))
        ax.plot([lo, hi], [lo, hi], "k--", lw=1)
        ax.set_title(f"{m.response}  adj R² {m.rsquared_adj:.3f}")
        ax.set_xlabel("observed")
        ax.set_ylabel("predicted")
    fig.tight_layout()
    return fig
