"""Aliasing among candidate model columns: which terms a design cannot tell apart.

A column is aliased when it lies in the span of the columns kept before it (in the candidate
order: intercept, main effects, interactions, squares). Selection then works on the kept,
estimable set, and the notes name each dropped term with the terms it is aliased with.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .terms import Term, parents

# Relative residual norm below which a unit-norm column counts as a combination of others:
# far above float64 round-off, far below any genuinely varying column of a design.
ALIAS_TOL = 1e-8


def alias_partners(X: np.ndarray, j: int, kept: Sequence[int]) -> list[int] | None:
    """Columns of ``kept`` that column ``j`` of ``X`` (n, m) is a combination of, or None if it
    is not in their span. An identically zero column returns []."""
    c = X[:, j]
    norm = np.linalg.norm(c)
    if norm == 0.0:
        return []
    if not kept:
        return None
    A = X[:, list(kept)]
    A = A / np.linalg.norm(A, axis=0)
    coef, *_ = np.linalg.lstsq(A, c / norm, rcond=None)
    if np.linalg.norm(c / norm - A @ coef) > ALIAS_TOL:
        return None
    return [kept[a] for a in np.flatnonzero(np.abs(coef) > ALIAS_TOL)]


def describe(name: str, partners: Sequence[str]) -> str:
    if not partners:
        return f"{name} is identically zero"
    if len(partners) == 1:
        return f"{name} is aliased with {partners[0]}"
    return f"{name} is a combination of {', '.join(partners)}"


def estimable(X: np.ndarray, terms: Sequence[Term], names: Sequence[str],
              ) -> tuple[list[int], list[str]]:
    """Indices of a hierarchical, full-rank subset of the candidate columns, and one note per
    dropped column. A term is kept only if its parents are kept and its column is not a
    combination of the kept columns before it. ``terms`` must hold every term's parents."""
    index = {t: j for j, t in enumerate(terms)}
    kept: list[int] = []
    held: set[Term] = set()
    notes = []
    for j, t in enumerate(terms):
        lost = [index[p] for p in parents(t) if p not in held]
        if lost:
            notes.append(f"{names[j]} left out: its parent {names[lost[0]]} is not estimable")
            continue
        partners = alias_partners(X, j, kept)
        if partners is not None:
            notes.append(describe(names[j], [names[p] for p in partners]))
            continue
        kept.append(j)
        held.add(t)
    return kept, notes
