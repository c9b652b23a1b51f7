"""Term selection: the AICc search reaches its minimum and recovers known models (a few seeds
here; ``benchmarks.selection_recovery`` measures the rates over hundreds), interactions whose
parent has no main effect enter, and aliased candidates are named and left out."""

import numpy as np
import pytest

from benchmarks.selection_recovery import CASES, recovery
from calibration import box_behnken, fit_rsm, paper, select_terms
from calibration.aicc_search import best_subset, forward_backward, hierarchical_models
from calibration.terms import full_quadratic, model_matrix, term_name


@pytest.mark.parametrize(("case", "method", "seeds", "least"), [
    # Measured over 500 / 200 seeds: bbd3 stepwise and backward 0.974, aicc 0.80; bbd5 and
    # bbd5_orphan stepwise and backward 0.975, aicc 0.36. Thresholds leave a wide margin.
    ("bbd3", "aicc", 40, 0.55),
    ("bbd3", "stepwise", 40, 0.85),
    ("bbd3", "backward", 40, 0.85),
    ("bbd5_orphan", "stepwise", 20, 0.8),
    ("bbd5_orphan", "backward", 20, 0.8),
    ("bbd5_orphan", "aicc-fb", 20, 0.1),
])
def test_recovery_of_a_known_model(case, method, seeds, least):
    r = recovery(CASES[case], method, seeds, seed=7)
    assert r["exact_rate"] >= least, r
    assert r["missed_per_fit"] == 0, r  # the true terms, parentless main effects included
    assert r["aicc_at_most_true"] == 1.0 or method in ("stepwise", "backward"), r


def test_aicc_reaches_the_minimum_over_all_hierarchical_models():
    X, terms, names, beta, _ = CASES["bbd3"].setup()
    masks = hierarchical_models(terms)
    assert masks.shape == (95, 10)
    rng = np.random.default_rng(3)
    n = len(X)
    for _ in range(10):
        y = X @ beta + rng.normal(0, 0.05, n)
        sel = select_terms(X, y, terms, names, method="aicc")
        # brute force, one model at a time with lstsq
        scores = []
        for m in masks:
            cols = np.flatnonzero(m)
            r = y - X[:, cols] @ np.linalg.lstsq(X[:, cols], y, rcond=None)[0]
            p = cols.size
            scores.append(n * np.log(r @ r / n) + 2 * p + 2 * p * (p + 1) / max(n - p - 1, 1e-300)
                          if n - p - 1 > 0 else np.inf)
        assert sel.aicc == pytest.approx(min(scores), abs=1e-8)
        assert sel.selected == np.flatnonzero(masks[int(np.argmin(scores))]).tolist()
        assert sel.alpha_enter is None and sel.alpha_remove is None


def test_forward_backward_matches_best_subset_on_five_factors():
    X, terms, names, beta, _ = CASES["bbd5"].setup()
    masks = hierarchical_models(terms)
    rng = np.random.default_rng(11)
    hits = 0
    for _ in range(5):
        y = X @ beta + rng.normal(0, 0.1, len(X))
        score = forward_backward(X, y, terms, names)[1]
        best = best_subset(X, y, masks)[1]
        assert score >= best - 1e-9
        hits += score <= best + 1e-9
    assert hits >= 4


def test_aliased_candidates_are_named_and_left_out():
    d = box_behnken(3)
    x = d.x.copy()
    x[:, 2] = x[:, 0]  # x3 = x1
    rng = np.random.default_rng(0)
    y = 1 + x[:, 0] - 0.5 * x[:, 1] ** 2 + rng.normal(0, 0.05, len(x))
    for method in ("stepwise", "backward", "aicc"):
        m = fit_rsm(x, y, select=method)
        assert "x3 is aliased with x1" in m.selection.aliased, method
        assert not {"x3", "x1:x3", "x2:x3", "x3^2"} & set(m.names), (method, m.names)
        assert "Warning: candidate x3 is aliased with x1" in m.summary()
        assert m.to_dict()["selection"]["aliased"] == m.selection.aliased


def test_selection_on_table_c2_runs_1_to_23_keeps_an_estimable_set():
    c2 = paper.table("dem_results_table_c2_partial.csv")
    d = box_behnken(5)
    for method in ("stepwise", "backward", "aicc"):
        m = fit_rsm(d.x[:23], c2.col("t_d"), select=method)
        notes = " ".join(m.selection.aliased)
        for pair in ("x2:x5", "x3:x4", "x3:x5", "x4:x5"):
            assert f"{pair} is identically zero" in notes, (method, notes)
        assert np.isfinite(m.fit.se).all()
    with pytest.raises(ValueError, match="singular design: column 'x2:x5' is identically zero"):
        fit_rsm(d.x[:23], c2.col("t_d"))  # no selection: the full model cannot be fitted


def test_selection_refuses_a_non_hierarchical_candidate_list():
    x = box_behnken(3).x
    terms = [(), (0,), (0, 1)]
    names = [term_name(t, ["x1", "x2", "x3"]) for t in terms]
    with pytest.raises(ValueError, match="candidate term 'x1:x2': its parents"):
        select_terms(model_matrix(x, terms), x[:, 0], terms, names)
    with pytest.raises(ValueError, match="unknown selection method 'lasso'"):
        select_terms(model_matrix(x, full_quadratic(3)), x[:, 0], full_quadratic(3),
                     [term_name(t, ["a", "b", "c"]) for t in full_quadratic(3)], method="lasso")
