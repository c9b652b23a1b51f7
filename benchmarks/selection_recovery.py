"""Recovery of a known quadratic model by term selection, over many noise seeds.

Cases (coded Box-Behnken designs, run means, Gaussian noise):

* ``bbd3``: 3 factors, 3 centre points (15 runs), y = 2 + 1.5 x1 - 0.7 x2 + 0.4 x1 x3
  + 0.9 x2^2, sd 0.05. x3 has no main effect of its own, so the true hierarchical model holds
  it only as the parent of x1:x3.
* ``bbd5``: 5 factors (45 runs), ten true terms, sd 0.1.
* ``bbd5_orphan``: as ``bbd5`` without the x4 main effect: x2:x4's parent x4 has none.

The target is the hierarchical closure of the true terms. Methods: stepwise, backward, aicc
(best subset over hierarchical models) and aicc-fb (the forward-backward AICc search that
``aicc`` falls back to for larger candidate sets). Per method: exact recoveries, spurious and
missed terms per fit, how often the chosen model's AICc is at most the true model's, and
(aicc-fb) how often it reaches the best-subset minimum.

``python -m benchmarks.selection_recovery --json [--seeds N]``: one JSON line per case and
method.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass

import numpy as np

from calibration import box_behnken, select_terms
from calibration.aicc_search import aicc, best_subset, forward_backward, hierarchical_models
from calibration.ols import ols
from calibration.terms import (
    full_quadratic,
    hierarchical_closure,
    model_matrix,
    parse_term,
    term_name,
)

METHODS = ("stepwise", "backward", "aicc", "aicc-fb")
_TRUE5 = {"1": 10.0, "x1": 0.8, "x2": -0.6, "x3": 0.5, "x4": 0.4, "x1:x2": 0.5, "x1:x3": -0.4,
          "x2:x4": 0.45, "x1^2": -0.6, "x3^2": 0.5}


@dataclass(frozen=True)
class Case:
    name: str
    k: int
    centre: int
    coefficients: dict[str, float]
    sigma: float
    seeds: int  # default number of seeds

    def setup(self):
        """Candidate matrix (n, m), terms, names, true coefficients (m,), true column set."""
        factors = [f"x{i + 1}" for i in range(self.k)]
        x = box_behnken(self.k, self.centre).x
        terms = full_quadratic(self.k)
        names = [term_name(t, factors) for t in terms]
        X = model_matrix(x, terms)
        beta = np.array([self.coefficients.get(n, 0.0) for n in names])
        true = hierarchical_closure([parse_term(n, factors) for n in self.coefficients])
        return X, terms, names, beta, {terms.index(t) for t in true}


CASES = {c.name: c for c in (
    Case("bbd3", 3, 3, {"1": 2.0, "x1": 1.5, "x2": -0.7, "x1:x3": 0.4, "x2^2": 0.9}, 0.05, 500),
    Case("bbd5", 5, 5, _TRUE5, 0.1, 200),
    Case("bbd5_orphan", 5, 5, {k: v for k, v in _TRUE5.items() if k != "x4"}, 0.1, 200),
)}


def _aicc_of(X, y, cols) -> float:
    f = ols(X[:, sorted(cols)], y)
    return float(aicc(f.sse, len(y), len(cols)))


def recovery(case: Case, method: str, seeds: int, seed: int = 0) -> dict[str, object]:
    """Recovery figures of ``method`` on ``case`` over ``seeds`` noise draws."""
    X, terms, names, beta, true = case.setup()
    Y = (X @ beta)[:, None] + np.random.default_rng(seed).normal(0, case.sigma, (len(X), seeds))
    exact = spurious = missed = at_most_true = at_min = 0
    masks = hierarchical_models(terms) if method == "aicc-fb" else None
    t0 = time.perf_counter()
    for s in range(seeds):
        y = Y[:, s]
        if method == "aicc-fb":
            cols_fb, score, _ = forward_backward(X, y, terms, names)
            cols = set(cols_fb)
            at_min += score <= best_subset(X, y, masks)[1] + 1e-9
        else:
            cols = set(select_terms(X, y, terms, names, method=method).selected)
        exact += cols == true
        spurious += len(cols - true)
        missed += len(true - cols)
        at_most_true += _aicc_of(X, y, cols) <= _aicc_of(X, y, true) + 1e-9
    return dict(benchmark="selection_recovery", case=case.name, method=method, seeds=seeds,
                n=len(X), sigma=case.sigma, exact=exact, exact_rate=exact / seeds,
                spurious_per_fit=spurious / seeds, missed_per_fit=missed / seeds,
                aicc_at_most_true=at_most_true / seeds,
                **({"at_best_subset_min": at_min / seeds} if method == "aicc-fb" else {}),
                seconds=round(time.perf_counter() - t0, 2))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="JSON lines (the only output format)")
    ap.add_argument("--seeds", type=int, help="seeds per case (default: the case's own)")
    ap.add_argument("--case", action="append", choices=sorted(CASES))
    args = ap.parse_args(argv)
    for name in args.case or list(CASES):
        case = CASES[name]
        for method in METHODS:
            print(json.dumps(recovery(case, method, args.seeds or case.seeds)), flush=True)


if __name__ == "__main__":
    main()
