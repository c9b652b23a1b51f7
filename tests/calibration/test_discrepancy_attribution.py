"""Discrepancy attribution: likelihood, LRT and fits against scipy / hand references, the
emulator against the stand-in's exact functions, verdicts over drawn hidden-effect cases, and
the report."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from calibration.discrepancy import (
    Condition,
    KPIRecord,
    QuadraticEmulator,
    aicc,
    chibar_sf,
    fit_emulator,
    fit_model,
    gauss_loglik,
    quad_features,
)
from calibration.discrepancy.attribution import _Obs, bootstrap_lrt
from calibration.discrepancy.report import to_json, write_report
from calibration.discrepancy.standin import (
    BASE,
    CANDIDATES,
    DETECTABLE,
    HEIGHTS,
    StandIn,
    detection_power,
    draw_case,
    evaluate,
    kpis,
    run_pipeline,
)

# ---------------------------------------------------------------- likelihood and LRT


def test_gauss_loglik_is_the_replicate_density():
    rng = np.random.default_rng(0)
    y = rng.normal(2.0, 0.5, 5)
    m, s, n = y.mean(), y.std(ddof=1), y.size
    ref = stats.norm.logpdf(y, 2.1, 0.4).sum()
    assert gauss_loglik(m, s, n, 2.1, 0.4) == pytest.approx(ref, rel=1e-12)
    # a shared offset of variance v: multivariate normal with covariance sigma^2 I + v 11^T
    cov = 0.4**2 * np.eye(n) + 0.03 * np.ones((n, n))
    ref_v = stats.multivariate_normal(np.full(n, 2.1), cov).logpdf(y)
    assert gauss_loglik(m, s, n, 2.1, 0.4, 0.03) == pytest.approx(ref_v, rel=1e-12)
    assert gauss_loglik(3.0, 0.0, 1, 2.0, 1.0) == pytest.approx(stats.norm.logpdf(3.0, 2.0))


def test_chibar_mixture_and_aicc():
    assert chibar_sf(2.7, 1) == pytest.approx(0.5 * stats.chi2.sf(2.7, 1))
    assert chibar_sf(2.7, 0, 1) == pytest.approx(stats.chi2.sf(2.7, 1))
    assert chibar_sf(5.0, 2) == pytest.approx(0.5 * stats.chi2.sf(5, 1)
                                              + 0.25 * stats.chi2.sf(5, 2))
    assert chibar_sf(5.0, 1, 1) == pytest.approx(0.5 * stats.chi2.sf(5, 1)
                                                 + 0.5 * stats.chi2.sf(5, 2))
    assert chibar_sf(0.0, 1) == 1.0
    assert aicc(-10.0, 2, 20) == pytest.approx(20 + 4 + 12 / 17)
    assert aicc(-10.0, 3, 4) == math.inf


def _linear_emulator(slope_sd: float = 0.0) -> QuadraticEmulator:
    """One output: mu = 10 + 2 x, log sigma = slope_sd x over theta in [0, 1] (x coded)."""
    P = quad_features(np.zeros((1, 1))).shape[1]
    bm, bl = np.zeros((P, 1)), np.zeros((P, 1))
    bm[0, 0], bm[1, 0], bl[1, 0] = 10.0, 2.0, slope_sd
    return QuadraticEmulator(["t"], np.array([0.0]), np.array([1.0]), [("pellet", 1.0, "t_d")],
                             bm, bl, np.zeros((1, P, P)), {}, 3, 2, np.zeros(1))


def test_fit_model_closed_form():
    emu = _linear_emulator()
    rec = KPIRecord("pellet", 1.0, "t_d", 11.0, 0.8, 4)
    obs = _Obs.of([rec], emu.keys, {})
    f = fit_model(emu, obs, ["t"], {"t": 0.0})
    # ybar = 10 + 2x -> x = 0.5, theta = 0.75; information n * 2^2 / sigma^2 in x
    assert f.values["t"] == pytest.approx(0.75, abs=1e-6)
    assert f.se["t"] == pytest.approx(0.5 / math.sqrt(4 * 4.0), rel=1e-4)
    assert f.loglik == pytest.approx(gauss_loglik(11.0, 0.8, 4, 11.0, 1.0), rel=1e-9)
    # at the bound: clipped, the curvature along the axis gives the se
    g = fit_model(emu, _Obs.of([KPIRecord("pellet", 1.0, "t_d", 13.0, 0.8, 4)], emu.keys, {}),
                  ["t"], {"t": 0.0})
    assert g.values["t"] == pytest.approx(1.0) and g.at_bound == ["t"]
    # the spread alone identifies a parameter when only log sigma depends on it
    emu_s = _linear_emulator(slope_sd=1.0)
    emu_s.beta_mu[1, 0] = 0.0
    h = fit_model(emu_s, _Obs.of([KPIRecord("pellet", 1.0, "t_d", 10.0, 1.0, 5)], emu_s.keys,
                                 {}), ["t"], {"t": 0.0})
    # MLE of sigma^2 with the mean known: (n-1) s^2 / n -> log sigma = x
    assert math.exp(2 * (2 * h.values["t"] - 1)) == pytest.approx(4 / 5, rel=1e-4)


def _null_case(seed: int, replicates: int = 2, n: int = 3) -> tuple[float, float]:
    """A parameter without effect (mu 10, sigma 1 everywhere), its emulator fitted to
    ``replicates`` runs per design point, n measured replicates from the same truth: the
    chi-bar-squared p of the parameter's LRT and the bootstrap p (1 where the first >= 0.05)."""
    key = ("pellet", 1.0, "t_d")
    rng = np.random.default_rng(seed)
    emu = fit_emulator(lambda pts, r, s: [{key: 10.0 + rng.standard_normal(r)} for _ in pts],
                       ["t"], [0.0], [1.0], [key], replicates=replicates)
    y = 10.0 + rng.standard_normal(n)
    obs = _Obs.of([KPIRecord(*key, float(y.mean()), float(y.std(ddof=1)), n)], emu.keys, {})
    null = fit_model(emu, obs, [], {"t": 0.0})
    lr = max(2.0 * (fit_model(emu, obs, ["t"], {"t": 0.0}, seed=seed).loglik - null.loglik), 0.0)
    p = chibar_sf(lr, 1)
    return p, (bootstrap_lrt(emu, obs, null, [], ["t"], lr, draws=99, seed=seed)
               if p < 0.05 else 1.0)


def test_bootstrap_lrt_holds_its_level_where_the_emulator_is_noisy():
    # 2 runs per design point: the emulated log-SD curve follows the noise, so the parameter
    # "explains" chance spreads; measured over these 200 seeds: chi-bar 41 % rejections,
    # bootstrap 6 % (8 runs per point: 11 % and 4 %)
    p = np.array([_null_case(s) for s in range(200)])
    assert np.mean(p[:, 0] < 0.05) > 0.25
    assert np.mean(p[:, 1] < 0.05) <= 0.1
    # a ratio no draw reaches, and one every draw reaches
    emu = fit_emulator(lambda pts, r, s: [{("pellet", 1.0, "t_d"): 10.0 + np.arange(r)}
                                          for _ in pts], ["t"], [0.0], [1.0],
                       [("pellet", 1.0, "t_d")], replicates=3)
    obs = _Obs.of([KPIRecord("pellet", 1.0, "t_d", 11.0, 1.0, 3)], emu.keys, {})
    null = fit_model(emu, obs, [], {"t": 0.0})
    assert bootstrap_lrt(emu, obs, null, [], ["t"], 1e9, draws=49) == pytest.approx(1 / 50)
    assert bootstrap_lrt(emu, obs, null, [], ["t"], 0.0, draws=49) == 1.0


# ---------------------------------------------------------------- emulator vs exact


def test_emulator_against_the_exact_standin():
    sim = StandIn()
    conds = [Condition("pellet", h) for h in HEIGHTS]
    keys = [("pellet", h, k) for h in HEIGHTS for k in ("t_d", "m_h", "H_c", "phi_h")]
    params = [*BASE, *CANDIDATES[0].params]
    emu = fit_emulator(lambda pts, r, s: sim.run_batch(pts, conds, r, s),
                       [p.name for p in params], [p.low for p in params],
                       [p.high for p in params], keys, replicates=24, seed=3)
    rng = np.random.default_rng(4)
    theta = np.array([[rng.uniform(p.low, p.high) for p in params] for _ in range(20)])
    mu, sig, v = emu.predict(theta)
    exact = {h: kpis({p.name: theta[:, i] for i, p in enumerate(params)}, h) for h in HEIGHTS}
    mu_x = np.stack([exact[h][k][0] for _, h, k in keys], axis=1)
    sd_x = np.stack([exact[h][k][1] for _, h, k in keys], axis=1)
    err = (mu - mu_x) / sd_x  # in replicate SDs
    assert np.max(np.abs(err)) < 0.25
    assert np.all(np.abs(err) < 4.0 * np.sqrt(v) / sd_x + 0.02)  # within the reported v
    assert np.max(np.abs(np.log(sig / sd_x))) < 0.15  # asperity widens t_d by up to 5x


# ---------------------------------------------------------------- hidden effects


def _outcomes(seeds):
    return [evaluate(draw_case(s)) for s in seeds]


def test_verdicts_over_drawn_cases():
    outs = _outcomes(range(60))
    kinds = {k: [o for o in outs if o.case.kind == k] for k in ("candidate", "decoy", "base",
                                                                "none")}
    assert all(len(v) >= 8 for v in kinds.values())
    right = np.mean([o.right for o in kinds["candidate"]])
    assert right >= 0.8  # measured over 300 seeds: see calibration/README.md
    wrong = kinds["decoy"] + kinds["none"]
    assert np.mean([o.false_attribution for o in wrong]) <= 0.05
    assert not any(o.status == "explained" for o in kinds["base"])  # absorbed
    assert np.mean([o.right for o in kinds["base"]]) >= 0.8
    assert {o.status for o in outs} == {"explained", "unexplained", "none"}


@pytest.mark.parametrize("cause", [c.name for c in CANDIDATES])
def test_each_candidate_at_its_strongest_is_named(cause):
    param = next(c for c in CANDIDATES if c.name == cause).params[0].name
    o = evaluate(draw_case(7, "candidate", cause, DETECTABLE[param][1]))
    assert o.status == "explained" and o.cause == cause
    assert abs(o.value - o.case.magnitude) <= 3 * o.se


def test_decoy_is_not_attributed_and_base_shift_is_absorbed():
    att = run_pipeline(draw_case(3, "decoy", magnitude=1.5).measured, seed=3)
    assert att.verdict["status"] == "unexplained" and att.verdict["cause"] is None
    case = draw_case(5, "base")
    att = run_pipeline(case.measured, seed=5)
    assert att.verdict["status"] == "none"
    assert "recalibration absorbs" in att.verdict["note"]
    for n, p in att.verdict["base"].items():
        assert abs(p["value"] - case.base[n]) <= 3 * p["se"] + 1e-9 or p["at_bound"]


def test_detection_power_rises_with_magnitude():
    pw = detection_power("breakage", [0.0, 1.0], range(2))
    assert pw.shape == (2,) and pw[0] == 0.0 and pw[1] == 1.0


# ---------------------------------------------------------------- report


def test_report_carries_the_attribution(tmp_path):
    case = draw_case(7, "candidate", "moisture", 1.0)
    att = run_pipeline(case.measured, seed=7)
    doc = to_json(att)
    assert doc["verdict"]["status"] == "explained" and doc["verdict"]["cause"] == "moisture"
    assert {"value", "se", "ci_low", "ci_high"} <= doc["verdict"]["params"]["water"].keys()
    row = {r["name"]: r for r in doc["candidates"]}["moisture"]
    assert {"name", "params", "delta_aicc", "p_lrt", "heldout_before",
            "heldout_after"} <= row.keys()
    assert row["heldout_after"] < row["heldout_before"] and row["delta_aicc"] < 0
    assert doc["gain"]["cause"] == "moisture" and doc["gain"]["lr"] > 0
    assert len(doc["diagnosis"]) == 12  # the diagnosis at the calibrated base stays
    md, js = write_report(att, tmp_path, plots=False)
    assert json.loads(js.read_text())["verdict"] == doc["verdict"]
    assert "## Naming the cause" in md.read_text() and "**chosen**" in md.read_text()
    assert "Model discrepancy: naming the cause" in att.summary()
