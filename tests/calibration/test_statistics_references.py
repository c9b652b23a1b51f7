"""OLS, ANOVA and Box-Cox against independent published references.

* NIST StRD Longley (linear regression, higher difficulty): certified coefficients, standard
  deviations, residual SD and R^2 (https://www.itl.nist.gov/div898/strd/lls/data/Longley.shtml).
* Montgomery, Design and Analysis of Experiments, Example 11-1/11.2 (yield, central composite
  design): the book's ANOVA with lack of fit and pure error, and the equation in actual units.
* scipy.stats.boxcox for the intercept-only Box-Cox, and data with a known lambda.
"""

import numpy as np
import pytest
from scipy import stats

from calibration import Levels, boxcox, fit_rsm, ols

LONGLEY = np.array([
    [60323, 83.0, 234289, 2356, 1590, 107608, 1947],
    [61122, 88.5, 259426, 2325, 1456, 108632, 1948],
    [60171, 88.2, 258054, 3682, 1616, 109773, 1949],
    [61187, 89.5, 284599, 3351, 1650, 110929, 1950],
    [63221, 96.2, 328975, 2099, 3099, 112075, 1951],
    [63639, 98.1, 346999, 1932, 3594, 113270, 1952],
    [64989, 99.0, 365385, 1870, 3547, 115094, 1953],
    [63761, 100.0, 363112, 3578, 3350, 116219, 1954],
    [66019, 101.2, 397469, 2904, 3048, 117388, 1955],
    [67857, 104.6, 419180, 2822, 2857, 118734, 1956],
    [68169, 108.4, 442769, 2936, 2798, 120445, 1957],
    [66513, 110.8, 444546, 4681, 2637, 121950, 1958],
    [68655, 112.6, 482704, 3813, 2552, 123366, 1959],
    [69564, 114.2, 502601, 3931, 2514, 125368, 1960],
    [69331, 115.7, 518173, 4806, 2572, 127852, 1961],
    [70551, 116.9, 554894, 4007, 2827, 130081, 1962],
], dtype=float)
LONGLEY_B = [-3482258.63459582, 15.0618722713733, -0.358191792925910e-01, -2.02022980381683,
             -1.03322686717359, -0.511041056535807e-01, 1829.15146461355]
LONGLEY_SE = [890420.383607373, 84.9149257747669, 0.334910077722432e-01, 0.488399681651699,
              0.214274163161675, 0.226073200069370, 455.478499142212]


def test_longley_certified_values():
    X = np.column_stack([np.ones(16), LONGLEY[:, 1:]])
    f = ols(X, LONGLEY[:, 0])
    # Certified to 15 digits; the condition number (~1e7 after scaling) leaves float64 about 12.
    np.testing.assert_allclose(f.beta, LONGLEY_B, rtol=1e-10)
    np.testing.assert_allclose(f.se, LONGLEY_SE, rtol=1e-10)
    assert np.sqrt(f.sigma2) == pytest.approx(304.854073561965, rel=1e-11)
    r2 = 1 - f.sse / np.sum((LONGLEY[:, 0] - LONGLEY[:, 0].mean()) ** 2)
    assert r2 == pytest.approx(0.995479004577296, rel=1e-12)
    assert f.df_resid == 9


# Montgomery Example 11-1/11.2: time (80-90 min), temperature (170-180 F), coded +-1. The axial
# points print as +-1.414; the book's ANOVA is reproduced to every printed digit with the exact
# rotatable alpha sqrt(2) (with 1.414 the model F is 79.67, not 79.85).
_A = np.sqrt(2.0)
CCD_X = np.array([[-1, -1], [-1, 1], [1, -1], [1, 1], [0, 0], [0, 0], [0, 0], [0, 0], [0, 0],
                  [_A, 0], [-_A, 0], [0, _A], [0, -_A]])
CCD_Y = np.array([76.5, 77.0, 78.0, 79.5, 79.9, 80.3, 80.0, 79.7, 79.8, 78.4, 75.6, 78.5, 77.0])


def _printed(value, ref, digits):
    return abs(value - ref) <= 0.5 * 10.0 ** -digits + 1e-12


def test_montgomery_ccd_anova_with_lack_of_fit():
    m = fit_rsm(CCD_X, CCD_Y, factors=["A", "B"], response="yield")
    rows = {r.source: r for r in m.anova()}
    book = {  # source: (SS, df, F) as printed (2 decimals)
        "Model": (28.25, 5, 79.85), "A": (7.92, 1, 111.93), "B": (2.12, 1, 30.01),
        "A^2": (13.18, 1, 186.22), "B^2": (6.97, 1, 98.56), "A:B": (0.25, 1, 3.53),
        "Lack of fit": (0.28, 3, 1.78),
    }
    for src, (ss, df, F) in book.items():
        r = rows[src]
        assert r.df == df, src
        assert _printed(r.ss, ss, 2), (src, r.ss)
        assert _printed(r.F, F, 2), (src, r.F)
    assert _printed(rows["Residual"].ss, 0.50, 2) and rows["Residual"].df == 7
    assert _printed(rows["Residual"].ms, 0.071, 3)
    assert _printed(rows["Pure error"].ss, 0.21, 2) and rows["Pure error"].df == 4
    assert _printed(rows["Pure error"].ms, 0.053, 3)
    assert _printed(rows["Total"].ss, 28.74, 2) and rows["Total"].df == 12
    assert _printed(rows["Lack of fit"].p, 0.2897, 4)
    assert _printed(rows["A:B"].p, 0.1022, 4)
    assert _printed(rows["B"].p, 0.0009, 4)
    assert rows["Model"].p < 1e-4
    # R^2 = SS_model / SS_total from the book's table.
    assert _printed(m.rsquared, 28.25 / 28.74, 3)


def test_montgomery_equation_in_actual_units():
    lv = Levels.from_records([dict(factor="A", parameter="time", low=80, high=90),
                              dict(factor="B", parameter="temp", low=170, high=180)])
    m = fit_rsm(CCD_X, CCD_Y, factors=["A", "B"], response="yield", levels=lv)
    phys = {r["parameter_term"]: r["coef"] for r in m.physical_coefficients()}
    book = {"1": (-1430.52285, 5), "time": (7.80749, 5), "temp": (13.27053, 5),
            "time^2": (-0.05505, 5), "temp^2": (-0.04005, 5), "time:temp": (0.01, 2)}
    for term, (v, digits) in book.items():
        assert _printed(phys[term], v, digits), (term, phys[term])
    # Same surface either way.
    p = np.array([[87.0, 176.5]])
    direct = sum(phys[t] * f for t, f in [("1", 1), ("time", 87), ("temp", 176.5),
                                          ("time^2", 87**2), ("temp^2", 176.5**2),
                                          ("time:temp", 87 * 176.5)])
    assert m.predict(p, physical=True).mean[0] == pytest.approx(direct, rel=1e-10)
    # The book's optimum: yield 80.21 near time 87 min, temperature 176.5 F.
    assert _printed(direct, 80.21, 2)


@pytest.mark.parametrize("lam0", [0.5, 0.0, -0.5])
def test_boxcox_intercept_only_matches_scipy_and_known_lambda(lam0):
    rng = np.random.default_rng(7)
    z = rng.normal(0, 1, 400)
    # Y whose Box-Cox transform with lam0 is exactly normal: the known answer is lam0.
    t = 5 + 0.5 * z
    y = np.exp(t) if lam0 == 0 else (1 + lam0 * t) ** (1 / lam0)
    ours = boxcox(np.ones((y.size, 1)), y)
    _, lam_s, ci_s = stats.boxcox(y, alpha=0.05)
    assert ours.lam == pytest.approx(lam_s, abs=1e-6)
    np.testing.assert_allclose(ours.ci, ci_s, atol=1e-6)
    assert ours.ci[0] < lam0 < ours.ci[1]
    assert ours.chosen == lam0  # nearest standard transform inside the interval


def test_boxcox_with_regressors_recovers_lambda():
    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, (200, 2))
    mu = 4 + 1.0 * x[:, 0] - 0.7 * x[:, 1]
    y = (mu + rng.normal(0, 0.1, 200)) ** 2  # sqrt(Y) is linear: lambda = 0.5
    X = np.column_stack([np.ones(200), x])
    b = boxcox(X, y)
    assert b.ci[0] < 0.5 < b.ci[1] and b.chosen == 0.5
    # Ignoring the regressors (scipy's marginal Box-Cox) answers a different question.
    assert abs(stats.boxcox(y)[1] - b.lam) > 0.05
