"""Synthetic recovery on the paper's replicated design (45 runs x 3): 100 seeds."""

import numpy as np
from scipy import stats

from calibration import box_behnken, select_terms
from calibration.selection import default_alpha
from calibration.terms import full_quadratic, model_matrix, parse_term, term_name

FACTORS = ["x1", "x2", "x3", "x4", "x5"]
TRUE = {"1": 10.0, "x1": 0.8, "x2": -0.6, "x3": 0.5, "x4": 0.4, "x1:x2": 0.5, "x1:x3": -0.4,
        "x2:x4": 0.45, "x1^2": -0.6, "x3^2": 0.5}
SIGMA = 0.3


def test_stepwise_recovers_true_terms_and_intervals_cover():
    d = box_behnken(5)
    x = np.repeat(d.x, 3, axis=0)
    terms = full_quadratic(5)
    names = [term_name(t, FACTORS) for t in terms]
    X = model_matrix(x, terms)
    beta = np.array([TRUE.get(n, 0.0) for n in names])
    rng = np.random.default_rng(2024)
    Y = (X @ beta)[:, None] + rng.normal(0, SIGMA, (x.shape[0], 100))  # all seeds at once
    truth = {terms.index(parse_term(n, FACTORS)) for n in TRUE}

    hits, cover_sel, n_sel = 0, 0, 0
    for s in range(100):
        sel = select_terms(X, Y[:, s], terms, names, method="stepwise")
        if set(sel.selected) == truth:
            hits += 1
            cols = sorted(truth)
            Xs = X[:, cols]
            b, *_ = np.linalg.lstsq(Xs, Y[:, s], rcond=None)
            r = Y[:, s] - Xs @ b
            df = len(r) - len(cols)
            se = np.sqrt(r @ r / df * np.diag(np.linalg.inv(Xs.T @ Xs)))
            q = stats.t.ppf(0.975, df)
            cover_sel += int(np.sum(np.abs(b - beta[cols]) <= q * se))
            n_sel += len(cols)
    assert default_alpha(terms) == 0.05 / 20
    assert hits >= 90, hits

    # Full-model 95 % intervals over all seeds (vectorised): coverage near nominal.
    XtXi = np.linalg.inv(X.T @ X)
    B = XtXi @ X.T @ Y
    R = Y - X @ B
    df = X.shape[0] - X.shape[1]
    se = np.sqrt(np.outer(np.diag(XtXi), np.einsum("ij,ij->j", R, R) / df))
    cover = np.mean(np.abs(B - beta[:, None]) <= stats.t.ppf(0.975, df) * se)
    assert 0.93 <= cover <= 0.97, cover
    assert 0.92 <= cover_sel / n_sel <= 0.98, cover_sel / n_sel
