"""Desirability (eqs. 4-6 and the one-sided forms) and its optimisation."""

import numpy as np
import pytest

from calibration import (
    Desirability,
    QuadraticSurface,
    box_behnken,
    optimise,
    overall,
    paper,
    workflow,
)
from calibration.terms import full_quadratic, letter, model_matrix


def test_eqs_4_5_target_form():
    d = Desirability("t", target=4.0, L=0.0, U=0.05, s=1.0)
    # Z = |Yp - Ye| / Ye: 4.1 -> 0.025 -> d = (0.05 - 0.025)/0.05 = 0.5; 3.9 likewise.
    np.testing.assert_allclose(d(np.array([4.0, 4.1, 3.9, 4.2, 4.3])), [1, 0.5, 0.5, 0, 0])
    d2 = Desirability("t", target=4.0, L=0.01, U=0.05, s=2.0)
    np.testing.assert_allclose(d2(np.array([4.02, 4.12])), [1.0, ((0.05 - 0.03) / 0.04) ** 2])


def test_one_sided_forms_and_eq6():
    small = Desirability("MSE", kind="minimise", L=0.0, U=0.002)
    np.testing.assert_allclose(small(np.array([0.0, 0.0005, 0.003])), [1, 0.75, 0])
    large = Desirability("y", kind="maximise", L=1.0, U=3.0, s=0.5)
    np.testing.assert_allclose(large(np.array([0.5, 2.0, 4.0])), [0, np.sqrt(0.5), 1])
    # Eq. 6: D = prod (d_i^w_i)^(1/sum w)
    D = overall([np.array(0.5), np.array(0.8)], [1.0, 3.0])
    assert D == pytest.approx((0.5 * 0.8**3) ** 0.25)
    assert overall([np.array(0.0), np.array(1.0)], [1, 1]) == 0.0


def _table7_predict(column, x):
    """Independent Table 7 evaluation: letters -> full quadratic model matrix."""
    col = paper.table7()[column]
    beta = np.array([col.get(letter(n), 0.0) for n in range(21)])
    return model_matrix(x, full_quadratic(5)) @ beta


def test_sinter_D_at_table9_by_hand():
    cfg = workflow.load_step("sinter")
    x = cfg.levels.to_coded(paper.table9_point("sinter"))
    meas = paper.kpis("sinter")
    d = []
    for kpi in ("t_d", "m_h", "H_c", "phi_h"):
        Z = abs(_table7_predict(f"sinter_{kpi}", x)[0] - meas[kpi]) / meas[kpi]
        d.append(min(max((0.05 - Z) / 0.05, 0.0), 1.0))
    by_hand = float(np.prod(d) ** 0.25)
    got = workflow.desirability_at_physical(cfg, workflow.paper_surfaces(cfg),
                                            paper.table9_point("sinter"))
    assert got["D"] == pytest.approx(by_hand, rel=1e-12)
    assert 0.80 < by_hand < 0.88  # four KPIs, no MSE: higher than the paper's 0.56


def test_optimise_finds_a_known_optimum():
    k = 3
    terms = full_quadratic(k)
    # y1 = 10 + x1, y2 = 10 + 2 x2 - x2^2 : targets 10.2 and 10.75 -> x1 = 0.2, x2 = 0.5.
    b1 = np.zeros(len(terms))
    b1[0], b1[1] = 10, 1
    b2 = np.zeros(len(terms))
    b2[0], b2[2], b2[terms.index((1, 1))] = 10, 2, -1
    s = [QuadraticSurface.from_terms("y1", terms, b1, k),
         QuadraticSurface.from_terms("y2", terms, b2, k)]
    des = [Desirability("y1", target=10.2, U=0.001), Desirability("y2", target=10.75, U=0.001)]
    r = optimise(s, des, grid=21, n_starts=4, steps=200)
    assert r.D > 0.99
    assert r.best_coded[0] == pytest.approx(0.2, abs=2e-3)
    assert r.best_coded[1] == pytest.approx(0.5, abs=2e-3)
    assert r.stages["polish"] >= r.stages["grid"]
    # x3 does not matter: the solution set spans its whole range (the calibration is not unique).
    assert r.solution_set.spread["x3"]["range_fraction"] == pytest.approx(1.0)
    assert r.solution_set.spread["x1"]["range_fraction"] < 0.11


def test_sinter_optimum_beats_table9_and_reports_the_solution_set():
    cfg = workflow.load_step("sinter")
    surfs = workflow.paper_surfaces(cfg)
    r = workflow.run_step(cfg, surfs)
    at9 = workflow.desirability_at_physical(cfg, surfs, paper.table9_point("sinter"))
    assert r.D >= at9["D"]
    assert set(r.d) == {"t_d", "m_h", "H_c", "phi_h"}
    ss = r.solution_set
    assert ss.size > 0 and np.all(ss.D >= 0.9 * r.D - 1e-12)
    assert set(ss.spread) == set(cfg.levels.parameters)
    np.testing.assert_allclose(cfg.levels.to_physical(r.best_coded), r.best_physical)
    # The reported D is the exact eq. 6 at the returned point.
    Dchk = overall([d(s(r.best_coded[None])) for d, s in zip(cfg.kpis, surfs)], [1] * 4)
    assert Dchk[0] == pytest.approx(r.D, rel=1e-12)


def test_box_behnken_grid_points_are_on_the_grid():
    # 21 points per axis include the design's -1, 0, +1 levels.
    g = np.linspace(-1, 1, 21)
    assert {-1.0, 0.0, 1.0} <= set(np.round(g, 12)) and box_behnken(3).x.max() == 1
