"""Response surfaces against the paper: Table C.3 -> Table 7 mixture coefficients, Table 8,
Table 7 sinter RSMs against Tables C.2 and 10."""

import numpy as np
import pytest

from calibration import box_behnken, fit_rsm, paper, workflow
from calibration.terms import full_quadratic, letter, term_name


@pytest.fixture(scope="module")
def mixture():
    cfg = workflow.load_step("mixture")
    return cfg, workflow.fit_step(cfg, terms="paper", kpis=["t_d", "m_h"])


def _printed(value, text):
    digits = len(text.split(".")[1]) if "." in text else 0
    return abs(value - float(text)) <= 0.5 * 10.0**-digits + 1e-12


def test_table_c3_reproduces_table7_mixture_coefficients(mixture):
    _, models = mixture
    # Table 7 as printed (m_h A prints as 2.732 in the source; 42.732 is meant, see the CSV).
    expected = {
        "t_d": {"A": "4.765", "C": "0.18", "D": "0.515", "G": "0.015", "J": "-0.236"},
        "m_h": {"C": "1.983", "D": "4.64", "G": "0.484", "I": "-0.661",
                "J": "-3.934"},
    }
    for kpi, coefs in expected.items():
        got = {r["letter"]: r["coef"] for r in models[kpi].coef_table()}
        assert set(got) == set(coefs) | ({"A"} if kpi == "m_h" else set()), kpi
        for L, text in coefs.items():
            assert _printed(got[L], text), (kpi, L, got[L], text)
    # m_h A refits to 42.73272: the paper's 42.732 is this value truncated, not rounded
    # (rounding gives 42.733); every other coefficient matches the rounded value.
    a = {r["letter"]: r["coef"] for r in models["m_h"].coef_table()}["A"]
    assert np.floor(a * 1000) / 1000 == pytest.approx(42.732, abs=1e-12)


def test_table8_adjusted_r2_of_mixture_models(mixture):
    _, models = mixture
    assert _printed(models["t_d"].rsquared_adj, "0.98")
    assert _printed(models["m_h"].rsquared_adj, "0.99")


def test_table7_export_uses_the_papers_letters(mixture):
    _, models = mixture
    rows = {r["letter"]: r for r in models["t_d"].table7()}
    assert [rows[L]["term"] for L in "ABCDEFGHIJ"] == [
        "1", "x11", "x12", "x13", "x11:x12", "x11:x13", "x12:x13", "x11^2", "x12^2", "x13^2"]
    assert rows["B"]["coef"] == 0.0 and rows["Z"]["coef"] == 1.0
    names5 = [term_name(t, [f"x{i}" for i in range(1, 6)]) for t in full_quadratic(5)]
    lettered = dict(zip([letter(n) for n in range(21)], names5))
    assert lettered["J"] == "x1:x5" and lettered["P"] == "x4:x5" and lettered["U"] == "x5^2"


def test_physical_coefficients_describe_the_same_surface(mixture):
    cfg, models = mixture
    m = models["m_h"]
    rows = m.physical_coefficients()
    rng = np.random.default_rng(0)
    p = cfg.levels.to_physical(rng.uniform(-1, 1, (5, 3)))
    names = cfg.levels.parameters
    direct = np.zeros(5)
    for r in rows:
        t = r["parameter_term"]
        if t == "1":
            direct += r["coef"]
        elif t.endswith("^2"):
            direct += r["coef"] * p[:, names.index(t[:-2])] ** 2
        elif ":" in t:
            a, b = t.split(":")
            direct += r["coef"] * p[:, names.index(a)] * p[:, names.index(b)]
        else:
            direct += r["coef"] * p[:, names.index(t)]
    np.testing.assert_allclose(m.predict(p, physical=True).mean, direct, rtol=1e-12)


def test_sinter_table7_predicts_table_c2_runs_1_to_23():
    c2 = paper.table("dem_results_table_c2_partial.csv")
    x = box_behnken(5).x[:23]
    errs = []
    for kpi in ("t_d", "m_h", "H_c", "phi_h"):
        s = paper.table7_surface("sinter", kpi)
        e = np.abs(s(x) / c2.col(kpi) - 1)
        assert np.median(e) < 0.015, kpi
        errs.append(e)
    assert 0.005 < np.median(np.concatenate(errs)) < 0.015  # "near 1 %"


def test_sinter_table7_at_table9_predicts_table10_simulations():
    lv = paper.levels("sinter")
    x = lv.to_coded(paper.table9_point("sinter"))
    sim = paper.kpis("sinter", source="simulated")  # t_d 4.65, m_h 41.70, H_c 0.1988, phi 0.474
    for kpi in ("t_d", "m_h", "H_c", "phi_h"):
        pred = paper.table7_surface("sinter", kpi)(x)[0]
        assert abs(pred / sim[kpi] - 1) < 0.02, (kpi, pred, sim[kpi])


def test_automatic_selection_on_table_c3_is_hierarchical_and_keeps_the_strong_terms():
    d = box_behnken(3, factors=["x11", "x12", "x13"])
    y = paper.table("dem_results_table_c3.csv").col("t_d")
    for method in ("stepwise", "backward", "aicc"):
        m = fit_rsm(d.x, y, factors=d.factors, select=method)
        assert {"x12", "x13", "x13^2"} <= set(m.names), method
        for t in m.names:  # hierarchy
            for f in t.replace("^2", "").split(":"):
                assert f == "1" or f in m.names


def test_fit_from_replicates_uses_pure_error_from_replicates():
    rng = np.random.default_rng(1)
    d = box_behnken(3)
    xr = np.repeat(d.x, 3, axis=0)
    y = 5 + xr[:, 0] - 0.5 * xr[:, 1] ** 2 + rng.normal(0, 0.1, xr.shape[0])
    m = fit_rsm(xr, y)
    lof = m.lack_of_fit()
    # 13 distinct points (12 edges + centre) -> pure error df = 45 - 13; lack of fit df = 13 - 10.
    assert lof["pe_df"] == 32 and lof["df"] == 3
    means = fit_rsm(d.x, np.array([y[3 * i:3 * i + 3].mean() for i in range(15)]))
    np.testing.assert_allclose(m.fit.beta, means.fit.beta, rtol=1e-10)  # balanced design
    pred = m.predict(np.zeros((1, 3)))
    assert pred.pi_low[0] < pred.ci_low[0] < pred.mean[0] < pred.ci_high[0] < pred.pi_high[0]
    diag = m.diagnostics()
    assert diag["leverage"].shape == (45,) and 0 < diag["shapiro_p"] <= 1
    assert "Lack of fit" in m.summary() and "Pred. R-squared" in m.summary()
