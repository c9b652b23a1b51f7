"""Discrepancy diagnosis: statistics against scipy / hand references, bad input, a
stand-in world of normal draws (size and power after Holm), and the command on the paper's
tables."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from calibration.discrepancy import (
    KPIRecord,
    KPITable,
    Profile,
    brown_forsythe,
    contour_shape,
    diagnose,
    holm,
    read_kpi_table,
    stouffer,
    toe_radius,
    variance_ratio,
    welch,
    welch_slope,
    wls_slope,
)
from experiments.measured import MEASURED_CSV, PAPER_SIMULATED_CSV

# ---------------------------------------------------------------- statistics vs references


def test_welch_matches_scipy_on_replicates_and_summaries():
    rng = np.random.default_rng(1)
    m, s = rng.normal(10.0, 1.0, 5), rng.normal(10.8, 0.3, 3)
    b = welch(m.mean(), m.std(ddof=1), m.size, s.mean(), s.std(ddof=1), s.size)
    ref = stats.ttest_ind(s, m, equal_var=False)
    assert b.t == pytest.approx(ref.statistic, rel=1e-12)
    assert b.p == pytest.approx(ref.pvalue, rel=1e-10)
    assert b.df == pytest.approx(ref.df, rel=1e-12)
    assert b.bias == pytest.approx(s.mean() - m.mean())  # simulated - measured
    ref2 = stats.ttest_ind_from_stats(4.65, 0.05, 3, 4.62, 1.00, 10, equal_var=False)
    b2 = welch(4.62, 1.00, 10, 4.65, 0.05, 3)
    assert (b2.t, b2.p) == pytest.approx((ref2.statistic, ref2.pvalue), rel=1e-12)
    lo, hi = ref.confidence_interval(0.95)
    assert (b.ci_low, b.ci_high) == pytest.approx((lo, hi), rel=1e-10)
    sp = math.sqrt((4 * m.var(ddof=1) + 2 * s.var(ddof=1)) / 6)
    assert b.hedges_g == pytest.approx((s.mean() - m.mean()) / sp * (1 - 3 / (4 * 8 - 9)))


def test_welch_zero_sd_sides():
    b = welch(1.0, 0.2, 5, 1.3, 0.0, 3)  # sd 0 on one side: df from the other
    assert b.df == pytest.approx(4.0)
    assert b.se == pytest.approx(0.2 / math.sqrt(5))
    assert b.p == pytest.approx(2 * stats.t.sf(0.3 / b.se, 4))
    b0 = welch(1.0, 0.0, 3, 1.3, 0.0, 3)  # both 0: no test
    assert b0.se == 0.0 and math.isnan(b0.p) and math.isnan(b0.t)
    with pytest.raises(ValueError, match="n=1"):
        welch(1.0, 0.1, 1, 1.0, 0.1, 3)


def test_variance_ratio_is_the_two_sided_f_test():
    s = variance_ratio(1.0, 10, 0.05, 3)
    F = 0.05**2
    assert s.F == pytest.approx(F) and s.sd_ratio == pytest.approx(0.05)
    assert (s.df_sim, s.df_meas) == (2, 9)
    assert s.p == pytest.approx(2 * stats.f.cdf(F, 2, 9), rel=1e-12)
    big = variance_ratio(0.1, 4, 0.5, 6)
    assert big.p == pytest.approx(2 * stats.f.sf(25.0, 5, 3), rel=1e-12)
    assert math.isnan(variance_ratio(0.0, 3, 0.0, 3).p)
    with pytest.raises(ValueError, match="n >= 2"):
        variance_ratio(0.1, 1, 0.1, 3)


def test_brown_forsythe_is_levene_median():
    rng = np.random.default_rng(2)
    a, b = rng.normal(0, 1, 6), rng.normal(0, 0.1, 4)
    ref = stats.levene(a, b, center="median")
    assert brown_forsythe(a, b) == pytest.approx((ref.statistic, ref.pvalue), rel=1e-12)


def test_wls_slope_by_hand_and_polyfit():
    x = np.array([1.0, 3.0, 4.665, 6.0])
    y = np.array([0.03, 0.012, -0.02, -0.03])
    se = np.array([0.01, 0.013, 0.006, 0.02])
    t = wls_slope(x, y, se)
    w = 1 / se**2
    xw, yw = (w * x).sum() / w.sum(), (w * y).sum() / w.sum()
    b = (w * (x - xw) * (y - yw)).sum() / (w * (x - xw) ** 2).sum()
    a = yw - b * xw
    s2 = (w * (y - a - b * x) ** 2).sum() / 2
    se_b = math.sqrt(s2 / (w * (x - xw) ** 2).sum())
    assert t.slope == pytest.approx(b, rel=1e-12) and t.se == pytest.approx(se_b, rel=1e-12)
    coef, cov = np.polyfit(x, y, 1, w=1 / se, cov=True)  # scaled by chi2 / (k - 2)
    assert t.slope == pytest.approx(coef[0], rel=1e-10)
    assert t.se == pytest.approx(math.sqrt(cov[0, 0]), rel=1e-8)
    q = stats.t.ppf(0.975, 2)
    assert (t.ci_low, t.ci_high) == pytest.approx((b - q * se_b, b + q * se_b))
    assert t.p == pytest.approx(2 * stats.t.sf(abs(b) / se_b, 2))
    two = wls_slope([1.0, 3.0], [0.0, 0.4], [0.1, 0.2])  # k = 2: z from both se
    assert two.method == "z-2points" and two.slope == pytest.approx(0.2)
    assert two.se == pytest.approx(math.sqrt(0.1**2 + 0.2**2) / 2)
    assert two.p == pytest.approx(2 * stats.norm.sf(0.2 / two.se))
    with pytest.raises(ValueError):
        wls_slope([1.0], [0.0], [0.1])


def test_welch_slope_is_the_welch_linear_contrast():
    x = np.array([1.0, 3.0, 4.665])
    y = np.array([0.035, 0.013, -0.019])
    u, nu = np.array([0.02, 0.023, 0.01]) ** 2 / 3, np.array([3, 3, 3])
    v, nv = np.array([0.001, 0.001, 0.002]) ** 2 / 3, np.array([3, 3, 3])
    t = welch_slope(x, y, u, nu, v, nv)
    c = (x - x.mean()) / ((x - x.mean()) ** 2).sum()
    var = (c**2 * (u + v)).sum()
    df = var**2 / ((c**2 * u) ** 2 / 2 + (c**2 * v) ** 2 / 2).sum()
    assert t.slope == pytest.approx(np.polyfit(x, y, 1)[0], rel=1e-12)
    assert t.se == pytest.approx(math.sqrt(var)) and t.df == pytest.approx(df)
    assert t.p == pytest.approx(2 * stats.t.sf(abs(c @ y) / math.sqrt(var), df))
    # with two conditions it is Welch's t test of the difference of the two residuals
    two = welch_slope([1.0, 3.0], [0.0, 0.4], [0.01, 0.02], [4, 5], [0.0, 0.0], [3, 3])
    ref = (0.4 / math.sqrt(0.03), 0.03**2 / (0.01**2 / 3 + 0.02**2 / 4))
    assert (two.slope / two.se, two.df) == pytest.approx(ref)


def test_holm_hand_example():
    adj = holm([0.01, 0.04, 0.03, 0.005, float("nan")])
    # sorted 0.005*4 = 0.02, 0.01*3 = 0.03, 0.03*2 = 0.06, 0.04*1 -> 0.06 (monotone)
    assert adj[:4] == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert math.isnan(adj[4])
    assert holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])


def test_stouffer_by_hand():
    r = stouffer([0.01, 0.02, float("nan")])
    Z = (stats.norm.ppf(0.01) + stats.norm.ppf(0.02)) / math.sqrt(2)
    assert (r.Z, r.p, r.m) == pytest.approx((Z, 2 * stats.norm.sf(abs(Z)), 2))


# ---------------------------------------------------------------- contours


def _heap(r, peak, slope):
    return np.maximum(0.0, peak - slope * np.abs(r))


def test_contour_shape_hand_built():
    r = np.linspace(-0.5, 0.5, 101)
    zm = _heap(r, 0.2, 0.8)
    tilt = Profile("pellet", 1.0, r, zm, zm + 0.002 * r + 0.001, "c.csv:2")
    sh = contour_shape(tilt)
    assert sh.offset == pytest.approx(0.001)
    assert sh.tilt == pytest.approx(0.002)
    assert sh.asymmetry == pytest.approx(0.002 * 0.5)  # right mean - left mean of 0.002 r
    wide = contour_shape(Profile("pellet", 1.0, r, zm, _heap(r, 0.2, 0.5), "c.csv:2"))
    thr = 0.05 * 0.2
    assert wide.threshold == pytest.approx(thr)
    assert wide.toe_meas == pytest.approx((0.2 - thr) / 0.8, abs=1e-9)
    assert wide.toe_sim == pytest.approx((0.2 - thr) / 0.5, abs=1e-9)
    assert wide.toe_shift > 0 and wide.asymmetry == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(toe_radius(r, np.full_like(r, 0.3), 0.01))  # never drops
    half = contour_shape(Profile("pellet", 1.0, r[50:], zm[50:], zm[50:] - 0.01, "c.csv:2"))
    assert math.isnan(half.asymmetry) and half.offset == pytest.approx(-0.01)


def test_contour_csv_and_command(tmp_path):
    r = np.linspace(-0.4, 0.4, 9)
    zm = _heap(r, 0.2, 0.6)
    rows = ["material,H,r,z_meas,z_sim"] + [f"pellet,4.665,{a},{b},{b + 0.003}"
                                           for a, b in zip(r, zm)]
    c = tmp_path / "c.csv"
    c.write_text("\n".join(rows) + "\n")
    d = diagnose(MEASURED_CSV, PAPER_SIMULATED_CSV, contours=c)
    assert d.contours[0].offset == pytest.approx(0.003)
    c.write_text("\n".join([*rows, "pellet,4.665,0.4,0.0,0.0"]) + "\n")
    with pytest.raises(ValueError, match=r"c\.csv:11: duplicate r"):
        diagnose(MEASURED_CSV, PAPER_SIMULATED_CSV, contours=c)


# ---------------------------------------------------------------- reading and bad input


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_reader_layouts(tmp_path):
    s = _write(tmp_path, "s.csv", "# c\nmaterial,H,kpi,mean,sd,n\npellet,1,MSE,0.2,0.01,3\n")
    t = read_kpi_table(s)
    assert t.layout == "summary" and t.conditions[0].where.endswith("s.csv:3")
    assert t.conditions[0].kpi == "MSE"  # a contour KPI in the summary layout is a scalar
    rep = _write(tmp_path, "r.csv", "kpi,material,H,replicate,value\n"
                 "t_d,pellet,4.665,1,5.0\nt_d,pellet,4.665,2,5.5\nt_d,pellet,4.665,3,5.2\n")
    c = read_kpi_table(rep).conditions[0]
    assert (c.n, c.mean) == (3, pytest.approx(15.7 / 3))
    assert c.sd == pytest.approx(np.std([5.0, 5.5, 5.2], ddof=1))
    assert read_kpi_table(MEASURED_CSV).layout == "summary"  # with its source column


@pytest.mark.parametrize("row, match", [
    ("granite,1,m_h,40,0.5,3", "material='granite'"),
    ("pellet,1,volume,40,0.5,3", "kpi='volume'"),
    ("pellet,0,m_h,40,0.5,3", "H='0' must be > 0"),
    ("pellet,-1,m_h,40,0.5,3", "H='-1' must be > 0"),
    ("pellet,1,m_h,40,-0.5,3", "sd='-0.5' must be >= 0"),
    ("pellet,1,m_h,nan,0.5,3", "mean='nan' must be finite"),
    ("pellet,1,m_h,inf,0.5,3", "mean='inf' must be finite"),
    ("pellet,1,m_h,40,0.5,0", "n='0' must be >= 1"),
    ("pellet,1,m_h,40,0.5,2.5", "n='2.5' is not an integer"),
    ("pellet,1,m_h,40,0.5", "expected 6 fields"),
    ("pellet,1,m_h,40,0.4,3", "duplicate condition"),
])
def test_bad_rows_name_file_and_line(tmp_path, row, match):
    p = _write(tmp_path, "m.csv", f"material,H,kpi,mean,sd,n\npellet,1,m_h,40,0.5,3\n{row}\n")
    with pytest.raises(ValueError, match=rf"m\.csv:3: .*{match}"):
        read_kpi_table(p)


def test_bad_tables(tmp_path):
    with pytest.raises(ValueError, match=r"m\.csv:1: header"):
        read_kpi_table(_write(tmp_path, "m.csv", "material,H,kpi,mean\n"))
    with pytest.raises(ValueError, match=r"m\.csv:3: duplicate replicate='1'"):
        read_kpi_table(_write(tmp_path, "m.csv", "material,H,kpi,replicate,value\n"
                              "pellet,1,m_h,1,40\npellet,1,m_h,1,41\n"))
    m = _write(tmp_path, "m.csv", "material,H,kpi,mean,sd,n\npellet,1,m_h,40,0.5,3\n")
    s = _write(tmp_path, "s.csv", "material,H,kpi,mean,sd,n\npellet,2,m_h,40,0.5,3\n")
    with pytest.raises(ValueError, match=r"no \(material, H, kpi\) condition in common.*m\.csv:2"):
        diagnose(m, s)
    s1 = _write(tmp_path, "s1.csv", "material,H,kpi,mean,sd,n\npellet,1,m_h,40,0,1\n")
    with pytest.raises(ValueError, match=r"s1\.csv:2: n=1 .*spread.*--no-spread"):
        diagnose(m, s1)
    d = diagnose(m, s1, spread=False)  # the bias test still runs, df from the other side
    assert d.rows[0].bias.df == pytest.approx(2.0) and d.rows[0].spread is None


def test_unmatched_conditions_are_listed(tmp_path):
    m = _write(tmp_path, "m.csv", "material,H,kpi,mean,sd,n\npellet,1,m_h,40,0.5,3\n"
               "pellet,3,m_h,39,0.5,3\n")
    s = _write(tmp_path, "s.csv", "material,H,kpi,mean,sd,n\npellet,1,m_h,40,0.5,3\n"
               "sinter,1,m_h,40,0.5,3\n")
    d = diagnose(m, s)
    assert [c.where for c in d.only_measured] == [f"{m}:3"]
    assert [c.where for c in d.only_simulated] == [f"{s}:3"]


# ---------------------------------------------------------------- the stand-in world


HEIGHTS = (1.0, 3.0, 4.665)


def _table(name, groups):
    conds = [KPIRecord("pellet", H, "m_h", float(v.mean()), float(v.std(ddof=1)), v.size,
                          f"{name}:{i + 2}", values=v) for i, (H, v) in enumerate(groups)]
    return KPITable(name, "replicate", conds)


def _case(seed, *, sd_fac=1.0, bias=0.0, slope=0.0):
    """Measured and simulated replicates from normals, n = 3..6 per side and height; the
    effect is in simulation units of the measured SD (slope: SD per m of H)."""
    rng = np.random.default_rng(seed)
    mu, sd, Hm = 40.0, 0.5, np.mean(HEIGHTS)
    meas, sim = [], []
    for h in HEIGHTS:
        nm, ns = rng.integers(3, 7, size=2)
        meas.append((h, rng.normal(mu, sd, nm)))
        sim.append((h, rng.normal(mu + (bias + slope * (h - Hm)) * sd, sd * sd_fac, ns)))
    return diagnose(_table("m", meas), _table("s", sim))


def _kinds(d):
    return {f.kind for f in d.flagged}


def test_world_no_effect_family_wise_rate():
    cases = [_case(s) for s in range(200)]
    assert cases[0].n_tests == 3 + 3 + 1 + 2  # bias, spread, trend, pooled bias and spread
    rate = np.mean([bool(d.flagged) for d in cases])
    assert rate <= 0.1  # Holm keeps the family-wise rate near alpha (about 0.03 measured)


def test_world_spread_ten_times_too_small():
    cases = [_case(1000 + s, sd_fac=0.1) for s in range(100)]
    assert np.mean([bool(_kinds(d) & {"spread", "pooled spread"}) for d in cases]) >= 0.95
    assert np.mean(["spread" in _kinds(d) for d in cases]) >= 0.85  # one condition alone
    assert all(f.text.startswith("spread too small") for d in cases for f in d.flagged
               if f.kind == "spread")


def test_world_bias_of_three_sd():
    cases = [_case(2000 + s, bias=3.0) for s in range(100)]
    assert np.mean([bool(_kinds(d) & {"bias", "pooled bias"}) for d in cases]) >= 0.95
    assert all("too high" in f.text for d in cases for f in d.flagged if "bias" in f.kind)


def test_world_trend():
    cases = [_case(3000 + s, slope=1.5) for s in range(100)]
    assert np.mean(["trend" in _kinds(d) for d in cases]) >= 0.8
    assert all(d.trends[0].test.slope > 0 for d in cases if d.trends[0].flagged)


# ---------------------------------------------------------------- the paper's tables


def test_command_on_the_paper_tables(tmp_path, capsys):
    from jaxdem.cli import main

    out = tmp_path / "rep"
    assert main(["discrepancy", "--measured", str(MEASURED_CSV), "--simulated",
                 str(PAPER_SIMULATED_CSV), "-o", str(out), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    doc = json.loads((out / "report.json").read_text())
    assert printed["verdict"] == doc["verdict"]
    assert {"diagnosis", "trends", "candidates", "verdict", "gain"} <= doc.keys()
    assert (out / "report.md").read_text().startswith("# Model discrepancy")
    assert {p.name for p in out.glob("*.png")} == {f"discrepancy_{k}.png"
                                                  for k in ("t_d", "m_h", "H_c", "phi_h")}
    rows = {(r["material"], r["H"], r["kpi"]): r for r in doc["diagnosis"]}
    assert len(rows) == 23
    for r in rows.values():
        assert {"material", "H", "kpi", "bias", "bias_z", "p_bias", "sd_ratio", "p_sd",
                "flagged"} <= r.keys()
    for t in doc["trends"]:
        assert {"material", "kpi", "slope", "ci_low", "ci_high", "p", "flagged"} <= t.keys()
    assert doc["verdict"]["status"] == "unexplained" and doc["candidates"] == []
    # t_d: the simulated spread is far too small for each material (raw F test p < 0.05),
    # but with 3 simulation repeats no single condition survives Holm over all tests; the
    # three pooled together do
    for mat in ("pellet", "sinter", "mixture"):
        r = rows[mat, 4.665, "t_d"]
        assert r["sd_ratio"] < 0.1 and r["p_sd"] < 0.05 and not r["flagged"]
    pooled = {(p["kind"], p["kpi"]): p for p in doc["pooled"]}
    assert pooled["spread", "t_d"]["flagged"] and pooled["spread", "phi_h"]["flagged"]
    assert pooled["bias", "m_h"]["flagged"] and pooled["bias", "m_h"]["Z"] < 0
    flagged = {(r["material"], r["H"], r["kpi"]) for r in rows.values() if r["flagged"]}
    assert flagged == {("pellet", 4.665, "m_h"), ("sinter", 3.0, "m_h")}
    trend = {(t["material"], t["kpi"]): t for t in doc["trends"]}
    pp = trend["pellet", "phi_h"]  # falls with H, but not significant after Holm
    assert pp["slope"] < 0 and pp["p"] < 0.05 and not pp["flagged"]
    assert doc["findings"][0]["flagged"]


def test_command_errors(tmp_path, capsys):
    from calibration.discrepancy.commands import main

    assert main([]) == 2
    assert "--measured" in capsys.readouterr().err
    bad = _write(tmp_path, "m.csv", "material,H,kpi,mean,sd,n\npellet,1,m_h,40,-1,3\n")
    assert main(["--measured", str(bad), "--simulated", str(PAPER_SIMULATED_CSV)]) == 2
    assert f"{bad}:2: sd='-1'" in capsys.readouterr().err
