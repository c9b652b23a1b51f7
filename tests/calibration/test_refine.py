"""Refinement on the simulator (``calibration.refine``): the loop on the analytic stand-in
runner and on stubs, the choice between pathwise gradients and SPSA, and bad input refused
before any simulation. The run on the simulator itself is test_refine_tiny.py."""

from __future__ import annotations

import json

import numpy as np
import pytest

from calibration.campaign import CampaignError, load_campaign, run_campaign, with_refinement
from calibration.desirability import Desirability
from calibration.refine import Evaluation, RefineError, RefineSpec, refine

QUIET = dict(log=lambda m: None)

# one factor, mu_s_PP, designed over [0.75, 0.9] only (a two-level factorial and a centre
# point), the lab at 0.6: the surrogate's optimum sits at the box's edge, 0.15 off
FAKE = '''
name = "fake-refine"
scenario = "tiny"
replicates = 2
seed = 5
runner = "calibration.synthetic_lab:analytic_runner"
executor = "local"
batch_size = 8
progress = false
grid = 11
[runner_options]
noise = 0.01

[[steps]]
name = "pellet"
material = "pellet"
config = "pellet"
levels = [{{ factor = "x1", parameter = "mu_s_PP", low = 0.75, mid = 0.825, high = 0.9 }}]
design = "factorial"
measured = "synthetic"
H = 0.3
verify_H = [0.3]
verify_replicates = 2
kpis = [{{ name = "m_h", U = 0.05 }}, {{ name = "H_c", U = 0.05 }}]
[steps.synthetic]
hidden = {{ mu_s_PP = 0.6 }}
replicates = 3
[steps.refine]
{refine}
'''
SPSA = 'method = "spsa"\niterations = 5\nbounds = { mu_s_PP = [0.1, 0.9] }'


def _write(tmp_path, refine=SPSA, name="r.toml"):
    p = tmp_path / name
    p.write_text(FAKE.format(refine=refine))
    return p


def test_spsa_moves_a_misplaced_optimum_toward_the_hidden_value_and_resumes(tmp_path):
    """The analytic KPIs scatter by 1 %: the design's box excludes the hidden value, SPSA
    leaves it within the bounds and ends nearer the hidden value than half the start's
    distance; fresh replicates see D rise; a resumed campaign replays the path from the
    store without simulating."""
    cfg = load_campaign(_write(tmp_path), output=tmp_path / "out")
    res = run_campaign(cfg, **QUIET)
    r = res.steps[0].refinement
    assert r is not None and r.used == "spsa" and r.stopped is None
    assert r.start["mu_s_PP"] == pytest.approx(0.75)  # the edge of the designed box
    assert abs(r.end["mu_s_PP"] - 0.6) < 0.5 * abs(r.start["mu_s_PP"] - 0.6)
    assert r.fresh["gain_mean"] > 2 * r.fresh["gain_se"] > 0
    assert r.simulations == 5 * 2 * 3 + 2 * 3 and len(r.path) == 6
    # fresh replicates share their seeds between start and end and none is the path's
    refine = res.store.select("pellet", "refine")
    assert len(refine) == r.simulations
    fresh = set(r.fresh["start"]["keys"] + r.fresh["end"]["keys"])
    assert len(set(r.fresh["seeds"])) == 3
    assert not {x.seed for x in refine if x.key not in fresh} & set(r.fresh["seeds"])
    from calibration.report import write_report

    md, js = write_report(res)
    text = md.read_text()
    assert "refined on the simulator" in text and "### Refinement on the simulator" in text
    doc = json.loads(js.read_text())
    assert doc["steps"][0]["table9"]["refined"] == pytest.approx(r.end)
    again = run_campaign(cfg, **QUIET)
    assert not again.batches and again.steps[0].refinement.end == r.end


def test_failed_refinement_members_are_retried_and_reported_with_the_step(tmp_path):
    """Members above mu_s_PP = 0.8 fail once (the dt remedy cures them): the first SPSA pair
    straddles 0.75 +- 0.08, so one of its points fails; the retry is counted, the failure
    reported in the step's failures, the refinement carries on."""
    p = _write(tmp_path)
    p.write_text(p.read_text().replace(
        "noise = 0.01", 'noise = 0.01\nfail = { param = "mu_s_PP", above = 0.8 }'))
    res = run_campaign(load_campaign(p, output=tmp_path / "out"), **QUIET)
    o = res.steps[0]
    refine_failed = [f for f in o.failures if "/refine/" in f["key"]]
    assert len(refine_failed) == 3, o.failures  # the 3 replicates of the point above 0.8
    assert all(f["attempts"] == 2 and not f["excluded"] for f in refine_failed)
    assert o.refinement.stopped is None and set(o.refinement.keys) >= {
        f["key"] for f in refine_failed}


def _stub(noise=0.0):
    """An evaluator whose KPI y = 1 + (p - 0.4) scatters by ``noise`` between replicates,
    nine tenths of it set by the replicate's seed (common random numbers, as the campaign's
    fills) and a tenth drawn afresh."""
    rng = np.random.default_rng(0)

    def evaluate(points, label, repeat, replicates):
        out = []
        for p in points:
            common = np.random.default_rng(repeat).normal(size=replicates)
            y = 1.0 + (p[0] - 0.4) + noise * (0.9 * common + 0.1 * rng.normal(size=replicates))
            out.append(Evaluation(np.asarray(p), {"y": y}, list(range(replicates)),
                                  [f"{label}/{k}" for k in range(replicates)]))
        return out

    return evaluate


DES = [Desirability("y", target=1.0, U=0.5)]


def test_a_non_finite_gradient_stops_the_refinement_with_its_iteration_and_parameter():
    calls = []

    def pathwise(physical, seeds):
        calls.append(float(physical[0]))
        g = np.full((len(seeds), 1), 1.0 if len(calls) < 2 else np.nan)
        return {"t_d_mass": g, "m_h": g, "H_c": g, "phi_h": g}

    kpis = ["m_h"]
    des = [Desirability("m_h", target=1.0, U=0.5)]

    def evaluate(points, label, repeat, replicates):
        ev = _stub()(points, label, repeat, replicates)
        return [Evaluation(e.physical, {"m_h": e.kpis["y"]}, e.seeds, e.keys) for e in ev]

    spec = RefineSpec(method="gradient", iterations=4, bounds={"e_PP": (0.1, 0.9)})
    r = refine(["e_PP"], [0.8], {"e_PP": (0.1, 0.9)}, kpis, des, spec, evaluate, pathwise,
               **QUIET)
    assert r.stopped is not None and "iteration 2" in r.stopped and "e_PP" in r.stopped
    assert len(r.path) == 2 and r.end["e_PP"] == pytest.approx(r.path[-1].physical[0])
    assert r.end["e_PP"] < 0.8  # the one good step went toward the target (p = 0.4)
    assert r.fresh["n"] == 3  # the last good point is still judged on fresh replicates


def _scattered(seeds):
    """A chaotic rollout's pathwise dy/dp: 1e6 in size, its sign by replicate."""
    return 1e6 * np.where(np.arange(len(seeds)) % 2, 1.0, -1.0)[:, None] + 1.0


@pytest.mark.parametrize("good, verdict", [(True, "they agree"), (False, "they disagree"),
                                           (None, "the comparison resolves no slope")])
def test_auto_takes_the_pathwise_gradient_only_where_it_agrees_with_a_finite_difference(
        good, verdict):
    """y = 1 + (p - 0.4) with 2 % scatter: a pathwise dy/dp of 1 agrees with SPSA's
    difference; one of 1e6, or one scattering by 1e6 between replicates (a chaotic rollout's),
    does not, and auto falls back to SPSA."""
    def pathwise(physical, seeds):
        g = _scattered(seeds) if good is None else np.full((len(seeds), 1),
                                                            1.0 if good else 1e6)
        return {"m_h": g, "t_d_mass": g, "H_c": g, "phi_h": g}

    des = [Desirability("m_h", target=1.0, U=0.5)]
    base = _stub(noise=0.02)

    def evaluate(points, label, repeat, replicates):
        return [Evaluation(e.physical, {"m_h": e.kpis["y"]}, e.seeds, e.keys)
                for e in base(points, label, repeat, replicates)]

    spec = RefineSpec(method="auto", iterations=3, replicates=4)
    r = refine(["e_PP"], [0.8], {"e_PP": (0.1, 0.9)}, ["m_h"], des, spec, evaluate,
               pathwise, **QUIET)
    assert r.used == ("gradient" if good else "spsa"), r.reason
    assert r.reason.endswith(verdict)
    assert r.end["e_PP"] < 0.8
    if good is None:  # asked for gradients, the refinement stops on the first
        r = refine(["e_PP"], [0.8], {"e_PP": (0.1, 0.9)}, ["m_h"], des,
                   RefineSpec(method="gradient", replicates=4), evaluate, pathwise, **QUIET)
        assert "iteration 1: the replicates do not resolve the pathwise gradient" in r.stopped
        assert len(r.path) == 1 and r.end["e_PP"] == pytest.approx(0.8)


@pytest.mark.parametrize("refine_table, message", [
    ('method = "newton"', r"steps.pellet.refine.method = 'newton'"),
    ('iterations = 0', r"steps.pellet.refine.iterations = 0"),
    ('replicates = 1', r"steps.pellet.refine.replicates = 1"),
    ('lr = -1.0', r"steps.pellet.refine.lr = -1.0"),
    ('bounds = { mu_s_PP = [0.5, 0.2] }', r"steps.pellet.refine.bounds.mu_s_PP = \[0.5, 0.2\]"),
    ("bounds = { mu_s_PP = [-0.5, 0.9] }", r"steps.pellet.refine.bounds: mu_s_PP = -0.5"),
    ('bounds = { e_PP = [0.1, 0.9] }', r"steps.pellet.refine.bounds.e_PP: not a factor"),
    ('steps = 3', r"steps.pellet.refine: unknown key\(s\) \['steps'\]"),
])
def test_bad_refinement_settings_name_the_key_and_the_value(tmp_path, refine_table, message):
    with pytest.raises(CampaignError, match=message):
        load_campaign(_write(tmp_path, refine_table))


def test_pathwise_methods_need_the_simulator_and_gradient_paths(tmp_path):
    """Refused before any simulation: a pathwise method on the analytic runner, and on the
    simulator a factor without a gradient path (a wall-motion factor, a seed) or a KPI
    without a smooth twin."""
    cfg = with_refinement(load_campaign(_write(tmp_path), output=tmp_path / "a"), "gradient")
    with pytest.raises(CampaignError, match=r"method = 'gradient'.*need the simulator"):
        run_campaign(cfg, **QUIET)
    assert not (tmp_path / "a").exists()
    real = FAKE.replace('runner = "calibration.synthetic_lab:analytic_runner"\n', "")
    for factor, level, msg in (
            ("valve_t", "low = 0.0, mid = 0.05, high = 0.1",
             r"valve_t: no gradient path \(it sets no entry of the contact tables"),
            ("asperity_seed_PW", "low = 0.0, mid = 5.0, high = 10.0",
             r"asperity_seed_PW: a seed")):
        text = real.format(refine='method = "auto"').replace(
            'parameter = "mu_s_PP", low = 0.75, mid = 0.825, high = 0.9',
            f'parameter = "{factor}", {level}').replace("mu_s_PP = 0.6", f"{factor} = 0.05")
        p = tmp_path / f"{factor}.toml"
        p.write_text(text)
        with pytest.raises(CampaignError, match=msg):
            run_campaign(load_campaign(p, output=tmp_path / factor), **QUIET)
    text = real.format(refine=SPSA.replace('"spsa"', '"gradient"')).replace(
        '{ name = "H_c", U = 0.05 }', '{ name = "rho_b", U = 0.05 }')
    p = tmp_path / "rho_b.toml"
    p.write_text(text)
    with pytest.raises(CampaignError, match=r"'rho_b' has no smooth twin"):
        run_campaign(load_campaign(p, output=tmp_path / "rho_b"), **QUIET)


def test_refine_spec_is_checked_on_its_own():
    with pytest.raises(RefineError, match=r"refine.fresh_replicates = 1"):
        RefineSpec(fresh_replicates=1)
    with pytest.raises(RefineError, match=r"needs the simulator's pathwise gradients"):
        refine(["e_PP"], [0.5], {"e_PP": (0.1, 0.9)}, ["y"], DES, RefineSpec(method="gradient"),
               _stub(), None, **QUIET)
