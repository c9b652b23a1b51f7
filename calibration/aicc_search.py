"""Minimum-AICc search over hierarchical quadratic models.

* Best subset when the candidate terms admit at most ``EXHAUSTIVE_LIMIT`` hierarchical models
  (every model in which each term's parents are present): all of them are scored at once from
  the Gram matrix, so the result is the AICc minimum over the class.
* Otherwise forward-backward: from the intercept, take whichever move lowers AICc most among
  adding a term together with its missing parents, dropping a term that no other term needs,
  and dropping a term together with the parents only it needed; stop when no move lowers it.

Heredity only defines which models exist. An interaction whose parent has no main effect of
its own still enters, with that parent (whose coefficient is then near zero).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .ols import roundoff_ss
from .terms import Term, parents

EXHAUSTIVE_LIMIT = 50_000  # a full quadratic in 5 factors has 38,619 hierarchical models
_CHUNK = 4096


def aicc(sse: float | np.ndarray, n: int, p: int) -> float | np.ndarray:
    """Corrected AIC of a Gaussian linear model with ``p`` coefficients (inf when n <= p + 1)."""
    if n - p - 1 <= 0:
        return np.inf
    return n * np.log(np.asarray(sse) / n) + 2 * p + 2 * p * (p + 1) / (n - p - 1)


def hierarchical_models(terms: Sequence[Term], limit: int = EXHAUSTIVE_LIMIT,
                        ) -> np.ndarray | None:
    """Every hierarchical model of the candidates as a boolean mask (N, m), or None if there
    are more than ``limit``. ``terms`` must start with the intercept and hold all parents."""
    m = len(terms)
    mains = [j for j, t in enumerate(terms) if len(t) == 1]
    higher = [j for j, t in enumerate(terms) if len(t) == 2]
    subsets = []
    for bits in range(1 << len(mains)):
        on = {terms[mains[a]] for a in range(len(mains)) if bits >> a & 1}
        allowed = [j for j in higher if all(p in on for p in parents(terms[j]))]
        subsets.append((bits, allowed))
    if sum(1 << len(a) for _, a in subsets) > limit:
        return None
    blocks = []
    for bits, allowed in subsets:
        combos = np.arange(1 << len(allowed))[:, None] >> np.arange(len(allowed)) & 1
        mask = np.zeros((combos.shape[0], m), dtype=bool)
        mask[:, 0] = True
        mask[:, [mains[a] for a in range(len(mains)) if bits >> a & 1]] = True
        mask[:, allowed] = combos.astype(bool)
        blocks.append(mask)
    return np.concatenate(blocks)


def model_sse(X: np.ndarray, y: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """Residual sum of squares of every model in ``masks`` (N, m); column 0 is the intercept.

    Through the Gram matrix of the centred, unit-norm columns: a design's candidate columns
    are well conditioned once aliased ones are removed, so this loses no digit that matters
    for AICc, and it scores tens of thousands of models in one batched solve per size.
    """
    Z = X[:, 1:] - X[:, 1:].mean(axis=0)
    Z = Z / np.linalg.norm(Z, axis=0)
    yc = y - y.mean()
    G, c, syy = Z.T @ Z, Z.T @ yc, float(yc @ yc)
    sse = np.full(masks.shape[0], syy)
    sizes = masks[:, 1:].sum(axis=1)
    for s in np.unique(sizes[sizes > 0]):
        rows = np.flatnonzero(sizes == s)
        idx = np.nonzero(masks[rows, 1:])[1].reshape(rows.size, s)
        for a in range(0, rows.size, _CHUNK):
            ix = idx[a:a + _CHUNK]
            cs = c[ix]
            sol = np.linalg.solve(G[ix[:, :, None], ix[:, None, :]], cs[..., None])[..., 0]
            sse[rows[a:a + _CHUNK]] = syy - np.einsum("ij,ij->i", cs, sol)
    return np.maximum(sse, roundoff_ss(y))


def best_subset(X: np.ndarray, y: np.ndarray, masks: np.ndarray) -> tuple[list[int], float]:
    """The minimum-AICc model among ``masks``: its column indices and its AICc."""
    n = len(y)
    p = masks.sum(axis=1)
    sse = model_sse(X, y, masks)
    with np.errstate(divide="ignore"):
        pen = np.where(n - p - 1 > 0, 2 * p + 2 * p * (p + 1) / np.maximum(n - p - 1, 1), np.inf)
    score = n * np.log(sse / n) + pen
    # Ties (equal SSE at round-off) go to the smaller model.
    b = int(np.lexsort((p, score))[0])
    return np.flatnonzero(masks[b]).tolist(), float(score[b])


def _sse(X: np.ndarray, y: np.ndarray, cols: Sequence[int]) -> float:
    Q, _ = np.linalg.qr(X[:, list(cols)])
    r = y - Q @ (Q.T @ y)
    return max(float(r @ r), roundoff_ss(y))


def _moves(current: set[int], terms: Sequence[Term], index: dict[Term, int]):
    """(kind, group) of every move from ``current``: 'add' a term with its missing ancestors,
    'drop' a term nothing else needs, alone or with the parents only it held in."""
    needed = {index[p] for c in current for p in parents(terms[c])}
    for j in range(len(terms)):
        if j not in current:
            group, stack = [], [terms[j]]
            while stack:
                c = index[stack.pop()]
                if c not in current and c not in group:
                    group.append(c)
                    stack.extend(parents(terms[c]))
            yield "add", group
        elif terms[j] and j not in needed:
            yield "drop", [j]
            rest = current - {j}
            still = {index[p] for c in rest for p in parents(terms[c])}
            orphans = [index[p] for p in parents(terms[j]) if p and index[p] not in still]
            if orphans:
                yield "drop", [j, *orphans]


def forward_backward(X: np.ndarray, y: np.ndarray, terms: Sequence[Term], names: Sequence[str],
                     max_steps: int = 200) -> tuple[list[int], float, list[str]]:
    """Greedy AICc descent over hierarchical models: (column indices, AICc, step log)."""
    n = len(y)
    index = {t: j for j, t in enumerate(terms)}
    current = {index[()]}
    score = float(aicc(_sse(X, y, sorted(current)), n, 1))
    steps = []
    for _ in range(max_steps):
        best = None
        for kind, group in _moves(current, terms, index):
            cols = current | set(group) if kind == "add" else current - set(group)
            val = float(aicc(_sse(X, y, sorted(cols)), n, len(cols)))
            if best is None or val < best[0]:
                best = (val, kind, group, cols)
        if best is None or not best[0] < score - 1e-10:
            break
        score, kind, group, current = best
        steps.append(f"{kind} " + ", ".join(names[c] for c in group) + f" (AICc {score:.3f})")
    return sorted(current), score, steps


def search(X: np.ndarray, y: np.ndarray, terms: Sequence[Term], names: Sequence[str],
           limit: int = EXHAUSTIVE_LIMIT) -> tuple[list[int], float, list[str]]:
    """Best subset when the hierarchical models number at most ``limit``, else forward-backward."""
    masks = hierarchical_models(terms, limit)
    if masks is None:
        return forward_backward(X, y, terms, names)
    cols, score = best_subset(X, y, masks)
    return cols, score, [f"best of {masks.shape[0]} hierarchical models: "
                         + ", ".join(names[c] for c in cols if terms[c]) + f" (AICc {score:.3f})"]
