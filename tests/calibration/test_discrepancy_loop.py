"""``jaxdem discrepancy CONFIG.toml``: the config is checked before any compute; the
simulator wrapper's seeds and batching; one end-to-end loop on the tiny rig."""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from calibration.discrepancy import loop, simulator
from calibration.discrepancy.attribution import Condition
from calibration.discrepancy.loop import ConfigError, load_config
from jaxdem.cli import main

SHIPPED = Path(__file__).parents[2] / "calibration" / "data" / "discrepancy_tiny.toml"

GOOD = """\
scenario = "tiny"
material = "pellet"
heights = [0.15, 0.3]
calibration = [0.15]
kpis = ["t_d", "m_h"]
end_time = 0.7
candidates = ["valve_opening"]
base = {mu_s_PP = 0.57}
[refit]
mu_s_PP = [0.4, 0.7]
[synthetic]
hidden = {valve_t = 0.15}
replicates = 2
seed = 3
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "loop.toml"
    p.write_text(textwrap.dedent(text))
    return p


def test_the_shipped_config_and_a_good_one_parse(tmp_path):
    cfg = load_config(SHIPPED)
    assert [c.name for c in cfg.candidates] == ["valve_opening"]
    assert cfg.synthetic is not None and cfg.synthetic.hidden == {"valve_t": 0.1}
    assert cfg.plan()["total"] > 0
    cfg = load_config(write(tmp_path, GOOD))
    assert cfg.refit[0].name == "mu_s_PP" and cfg.refit[0].default == 0.57
    assert cfg.calibration == [0.15] and cfg.kpis == ["t_d", "m_h"]


def test_default_candidates_are_the_non_decoys(tmp_path):
    cfg = load_config(write(tmp_path, GOOD.replace('candidates = ["valve_opening"]\n', "")))
    names = [c.name for c in cfg.candidates]
    assert "psd_shift" not in names and {"air_drag", "valve_opening", "misalignment",
                                         "velocity_restitution", "wall_asperities"} == set(names)
    vr = next(c for c in cfg.candidates if c.name == "velocity_restitution")
    assert [p.name for p in vr.params] == ["k_e"]  # v_ref held at its neutral value


@pytest.mark.parametrize("old, new, match", [
    ('material = "pellet"', 'material = "gravel"', "material = 'gravel': must be one of"),
    ("heights = [0.15, 0.3]", "heights = [0.15, 0.05]", "heights[1]"),
    ("calibration = [0.15]", "calibration = [0.2]", "calibration[0] = 0.2: not one of heights"),
    ('kpis = ["t_d", "m_h"]', 'kpis = ["t_d", "mass"]', "kpis[1] = 'mass': not a scalar KPI"),
    ('kpis = ["t_d", "m_h"]', 'kpis = ["MSE"]', "kpis[0] = 'MSE'"),
    ("end_time = 0.7", "end_time = 0.1", "end_time = 0.1: must exceed the valve opening"),
    ('candidates = ["valve_opening"]', 'candidates = ["cohesion"]',
     "candidates[0] = 'cohesion': unknown extension"),
    ('candidates = ["valve_opening"]', 'candidates = ["psd_shift"]',
     "candidates[0] = 'psd_shift': is a decoy"),
    ('candidates = ["valve_opening"]', 'candidates = ["valve_opening"]\n'
     "ranges = {valve_t = [0.0, 2.0]}", "ranges.valve_t = 2.0"),
    ('candidates = ["valve_opening"]', 'candidates = ["valve_opening"]\n'
     "ranges = {valve_t = [0.05, 0.2]}", "must contain the neutral value 0"),
    ('candidates = ["valve_opening"]', 'candidates = ["valve_opening"]\n'
     "ranges = {drag_cd = [0.0, 1.0]}", "ranges.drag_cd = [0.0, 1.0]: not a factor"),
    ("base = {mu_s_PP = 0.57}", "base = {mu_s_XY = 0.57}", "base.mu_s_XY: unknown parameter"),
    ("base = {mu_s_PP = 0.57}", 'base = "nowhere.json"', "base = 'nowhere.json'"),
    ("mu_s_PP = [0.4, 0.7]", "mu_s_PP = [0.6, 0.7]", "refit.mu_s_PP = [0.6, 0.7]: must "
     "contain the calibrated value 0.57"),
    ("mu_s_PP = [0.4, 0.7]", "mu_s_PP = [0.7, 0.4]", "low must be below high"),
    ("mu_s_PP = [0.4, 0.7]", "drag_cd = [0.0, 1.0]", "refit.drag_cd"),
    ("hidden = {valve_t = 0.15}", "hidden = {valve_t = 5.0}", "synthetic.hidden.valve_t"),
    ("hidden = {valve_t = 0.15}", "hidden = {colour = 1.0}", "synthetic.hidden.colour"),
    ("replicates = 2", "replicates = 1", "synthetic.replicates = 1: must be an integer >= 2"),
    ("seed = 3", "seed = 3\n[budget]\nemulator_levels = 2",
     "budget.emulator_levels = 2: must be an integer >= 3"),
    ("seed = 3", "seed = 3\n[budget]\nlevels = 3", "budget.levels = 3: unknown key"),
    ('scenario = "tiny"', 'scenario = "tiny"\nbudgett = 1', "budgett = 1: unknown key"),
    ('scenario = "tiny"', 'measured = "m.csv"\nscenario = "tiny"',
     "give exactly one of measured"),
])
def test_bad_config_is_refused_naming_key_and_value(tmp_path, old, new, match, forbid):
    import experiments.api

    forbid(experiments.api, "run_batch")
    assert old in GOOD
    with pytest.raises(ConfigError) as err:
        load_config(write(tmp_path, GOOD.replace(old, new)))
    assert match in str(err.value)


def test_measured_csv_is_read_and_checked_before_the_run(tmp_path, forbid):
    import experiments.api

    forbid(experiments.api, "run_batch")
    m = tmp_path / "m.csv"
    m.write_text("material,H,kpi,mean,sd,n\npellet,0.15,t_d,0.25,0.02,3\n"
                 "pellet,0.3,t_d,0.25,0.02,1\n")
    text = 'measured = "m.csv"\n' + GOOD.split("[synthetic]")[0]
    with pytest.raises(ConfigError, match=r"m.csv:3: sd='0.02' with n=1"):
        load_config(write(tmp_path, text))
    m.write_text("material,H,kpi,mean,sd,n\npellet,0.15,t_d,0.25,0.02,3\n"
                 "pellet,0.3,t_d,0.25,0,1\n")
    with pytest.raises(ConfigError, match=r"m.csv:3: n = 1; the loop needs >= 2"):
        load_config(write(tmp_path, text))
    m.write_text("material,H,kpi,mean,sd,n\npellet,0.3,t_d,0.25,0.02,3\n")
    with pytest.raises(ConfigError, match="no pellet row at the calibration heights"):
        load_config(write(tmp_path, text))
    m.write_text("material,H,kpi,mean,sd,n\npellet,0.15,t_d,0.25,0.02,3\n"
                 "sinter,0.15,t_d,0.25,0.02,3\n")
    cfg = load_config(write(tmp_path, text))
    assert [(c.material, c.kpi) for c in cfg.measured.conditions] == [("pellet", "t_d")]


def test_base_from_a_calibrate_report(tmp_path):
    rep = tmp_path / "report.json"
    rep.write_text(json.dumps({"steps": [
        {"material": "pellet", "table9": {"parameters": {"mu_s_PP": 0.5, "e_PP": 0.2},
                                          "fixed": {"mu_r_PP": 0.1}}},
        {"material": "sinter", "table9": {"parameters": {"mu_s_SS": 0.4}}}]}))
    cfg = load_config(write(tmp_path, GOOD.replace("base = {mu_s_PP = 0.57}",
                                                   'base = "report.json"')))
    assert cfg.base == {"mu_r_PP": 0.1, "mu_s_PP": 0.5, "e_PP": 0.2}
    assert cfg.refit[0].default == 0.5


def test_the_cli_refuses_a_bad_config_and_a_missing_output(tmp_path, capsys, forbid):
    import experiments.api

    forbid(experiments.api, "run_batch")
    bad = write(tmp_path, GOOD.replace('candidates = ["valve_opening"]',
                                       'candidates = ["moisture"]'))
    assert main(["discrepancy", str(bad), "-o", str(tmp_path / "out")]) == 2
    assert "candidates[0] = 'moisture': unknown extension" in capsys.readouterr().err
    assert main(["discrepancy", str(bad)]) == 2
    assert "give -o DIR" in capsys.readouterr().err
    assert main(["discrepancy", str(bad), "--measured", "m.csv", "-o", "x"]) == 2
    assert "--measured, --simulated" in capsys.readouterr().err


def test_member_seeds_are_distinct_and_reproducible():
    a = simulator.member_seeds(11, 500)
    assert a == simulator.member_seeds(11, 500) and len(set(a)) == 500
    assert not set(simulator.member_seeds(11, 50, set(a))) & set(a)
    assert all(1 <= s < simulator.SEED_SPACE for s in a)


def test_members_are_grouped_by_the_per_batch_factors(monkeypatch):
    """One call: members that share hopper_dx run in one batch (valve_t is per member);
    failed members are rerun with a fresh seed and recorded, a second failure stops the
    call."""
    import experiments.api
    from experiments.replicate import ReplicateResult
    from jaxdem.driver.status import Status

    calls = []

    class K:
        t_d = 1.0
        m_h = 2.0

    def fake(scn, runs, progress, end_time, width, heights):
        calls.append(([r.params["hopper_dx"] for r in runs], [r.seed for r in runs], width,
                      heights))
        out = []
        for r in runs:
            bad = r.seed == fail.get("seed")
            out.append(ReplicateResult(None if bad else K(), Status.NONFINITE if bad else
                                       Status.OK, "non-finite state" if bad else "ok",
                                       r.seed, r.params, 1.0, 10, 5, r.material, r.H,
                                       batch={"compile_seconds": 0.0}))
        return out

    monkeypatch.setattr(experiments.api, "run_batch", fake)
    fail: dict = {}
    sim = simulator.RigSimulator("tiny", "pellet", base={"mu_s_PP": 0.5}, kpis=("t_d", "m_h"),
                                 heights=[0.15, 0.3], progress=False)
    conds = [Condition("pellet", 0.15), Condition("pellet", 0.3)]
    points = [{"hopper_dx": 0.0, "valve_t": 0.1}, {"hopper_dx": 0.01},
              {"hopper_dx": 0.0, "mu_s_PP": 0.6}]
    out = sim.run_batch(points, conds, 2, seed=4)
    assert sorted(len(c[0]) for c in calls) == [4, 8]  # hopper_dx 0.01 alone; the two 0.0
    assert all(len(set(c[0])) == 1 and c[3] == [0.15, 0.3] for c in calls)
    seeds = [s for c in calls for s in c[1]]
    assert len(set(seeds)) == 12
    assert set(out[0]) == {("pellet", 0.15, "t_d"), ("pellet", 0.15, "m_h"),
                           ("pellet", 0.3, "t_d"), ("pellet", 0.3, "m_h")}
    assert all(v.shape == (2,) for o in out for v in o.values())
    n_calls = len(calls)
    again = sim.run_batch(points, conds, 2, seed=4)  # the same call: the same members, no run
    assert len(calls) == n_calls and sim.members == 12
    assert all(np.array_equal(o[k], a[k]) for o, a in zip(out, again) for k in o)
    calls.clear()
    fail["seed"] = simulator.member_seeds(9, 1, set(seeds))[0]  # the next call's first member
    out = sim.run_batch([{"hopper_dx": 0.0}], conds[:1], 2, seed=9)
    assert len(calls) == 2 and out[0][("pellet", 0.15, "t_d")].shape == (2,)
    (f,) = sim.failures
    assert f["seed"] == fail["seed"] and f["status"] == Status.NONFINITE.label
    assert "non-finite state" in f["message"]
    calls.clear()
    monkeypatch.setattr(simulator, "member_seeds", lambda seed, n, taken=None: [fail["seed"]] * n)
    with pytest.raises(simulator.SimulationFailed, match="failed twice"):
        sim.run_batch([{"hopper_dx": 0.0}], conds[:1], 1, seed=10)


def test_extended_params_file_is_read_by_jaxdem_experiment(tmp_path, capsys):
    p = loop.write_params_toml(tmp_path / "extended_params.toml",
                               {"mu_s_PP": 0.55, "valve_t": 0.12}, "test")
    assert main(["experiment", "tiny", "--material", "pellet", "--params", str(p),
                 "--dry-run", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["dry_run"]
    from experiments.cli import load_params
    from experiments.scenario import check_parameters

    full = check_parameters(load_params(str(p)), "params")
    assert full["valve_t"] == 0.12 and math.isclose(full["mu_s_PP"], 0.55)
