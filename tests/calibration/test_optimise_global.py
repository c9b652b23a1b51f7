"""The default optimiser reaches the global maximum of D on the paper's surfaces, checked
against scipy's differential evolution on the exact D."""

import numpy as np
import pytest
from scipy.optimize import differential_evolution

from calibration import optimise, workflow
from calibration.optimise import desirability_at


def _surfaces(step):
    cfg = workflow.load_step(step)
    if step == "mixture":
        return cfg, [m.surface() for m in workflow.fit_step(cfg, terms="paper").values()]
    return cfg, workflow.paper_surfaces(cfg)


@pytest.mark.parametrize("step", ["pellet", "sinter", "mixture"])
def test_default_optimiser_matches_differential_evolution(step):
    cfg, surfs = _surfaces(step)
    res = optimise(surfs, cfg.kpis, levels=cfg.levels)
    k = len(cfg.levels)
    de = differential_evolution(
        lambda X: -desirability_at(surfs, cfg.kpis, np.atleast_2d(X.T))[0], [(-1, 1)] * k,
        seed=0, popsize=40, tol=1e-12, maxiter=3000, vectorized=True, updating="deferred",
        polish=False)
    # D is flat along the factors the KPIs do not pin down, so compare D, not the point.
    assert res.D >= -de.fun - 1e-5, (res.D, -de.fun)
    if step == "sinter":
        assert res.D > 0.958  # eight starts stopped at 0.95755
