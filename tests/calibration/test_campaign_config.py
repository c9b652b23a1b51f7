"""Campaign configs: bad input fails before any simulation, naming key and value.

Also holds ``write``, a campaign on the analytic stand-in runner (fast) that the other
campaign tests import.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from calibration.campaign import CampaignError, load_campaign, run_campaign
from calibration.store import StoreError

FAKE = '''
name = "fake"
scenario = "tiny"
replicates = 2
seed = 5
runner = "calibration.synthetic_lab:analytic_runner"
executor = "{executor}"
batch_size = {batch_size}
progress = false
grid = 11
[runner_options]
noise = 0.01
{options}

[[steps]]
name = "pellet"
material = "pellet"
config = "pellet"
factors = ["mu_r_PP", "mu_s_PP", "e_PP"]
measured = "synthetic"
H = 0.3
verify_H = [0.3, 0.4]
verify_replicates = 2
kpis = [
  {{ name = "t_d", U = 0.05 }},
  {{ name = "m_h", U = 0.05 }},
  {{ name = "H_c", U = 0.05 }},
]
{extra}
[steps.synthetic]
hidden = {{ mu_r_PP = 0.3, mu_s_PP = 0.6, e_PP = 0.4 }}
replicates = 3
'''


def write(tmp: Path, name: str = "fake.toml", *, executor: str = "local", batch_size: int = 8,
          options: str = "", extra: str = "") -> Path:
    p = tmp / name
    p.write_text(FAKE.format(executor=executor, batch_size=batch_size, options=options,
                             extra=extra))
    return p


def _swap(p: Path, old: str, new: str) -> Path:
    text = p.read_text()
    assert old in text
    p.write_text(text.replace(old, new))
    return p


@pytest.mark.parametrize("old,new,match", [
    ('"e_PP"]', '"e_XX"]', r"factors: \['e_XX'\] not among"),
    ('name = "H_c"', 'name = "angle"', r"kpis\[3\]\.name = 'angle': unknown KPI"),
    ('material = "pellet"', 'material = "iron ore"', "material = 'iron ore'"),
    ('e_PP = 0.4 }', 'e_PP = 0.4, mu_q = 1 }', r"synthetic\.hidden\.mu_q: unknown parameter"),
    ('mu_s_PP = 0.6', 'mu_s_PP = 0.95', r"hidden\.mu_s_PP = 0\.95 lies outside its levels"),
    ('replicates = 2', 'replicates = 0', r"replicates = 0: must be an integer >= 1"),
    ('seed = 5', 'seed = 5\nbatchsize = 3', r"unknown key\(s\) \['batchsize'\]"),
    ('seed = 5', 'seed = 5\nstore_final_state = "yes"',
     r"store_final_state = 'yes': must be true or false"),
])
def test_bad_config_names_key_and_value(tmp_path, old, new, match):
    with pytest.raises(CampaignError, match=match):
        load_campaign(_swap(write(tmp_path), old, new))


LEVELS = '''levels = [
  {{ factor = "x1", parameter = "e_PP", low = {lo}, high = {hi} }},
  {{ factor = "x2", parameter = "mu_r_PP", low = 0.0, high = 0.9 }},
  {{ factor = "x3", parameter = "mu_s_PP", low = {slo}, high = 0.9 }},
]'''


@pytest.mark.parametrize("lo,hi,slo,match", [
    (0.1, 1.2, 0.1, r"levels\.x1\.high: e_PP = 1\.2 is a restitution coefficient and must be "
                    r"in \(0, 1\]"),
    (0.0, 0.9, 0.1, r"levels\.x1\.low: e_PP = 0\.0 is a restitution"),
    (0.1, 0.9, -0.2, r"levels\.x3\.low: mu_s_PP = -0\.2 is a friction coefficient and must "
                     r"be >= 0"),
])
def test_levels_outside_physical_bounds(tmp_path, lo, hi, slo, match):
    p = _swap(write(tmp_path), 'factors = ["mu_r_PP", "mu_s_PP", "e_PP"]',
              LEVELS.format(lo=lo, hi=hi, slo=slo))
    with pytest.raises(CampaignError, match=match):
        load_campaign(p)


def test_silent_cluster_address_fails_before_any_simulation(tmp_path):
    log = tmp_path / "calls.log"
    cfg = load_campaign(write(tmp_path, options=f'log = "{log}"'), output=tmp_path / "out")
    with pytest.raises(CampaignError, match=r"cluster = 'tcp://127\.0\.0\.1:9': no Dask "
                                            r"scheduler answered"):
        run_campaign(cfg, cluster="tcp://127.0.0.1:9", log=lambda m: None)
    assert not log.exists() and not (tmp_path / "out" / "campaign.h5").exists()


def test_store_of_another_design_refuses_before_any_simulation(tmp_path):
    log = tmp_path / "calls.log"
    cfg = load_campaign(write(tmp_path, options=f'log = "{log}"'), output=tmp_path / "out")
    run_campaign(cfg, log=lambda m: None)
    calls = log.read_text()
    p2 = write(tmp_path, "other.toml", options=f'log = "{log}"', extra="center_points = 5")
    other = load_campaign(p2, output=tmp_path / "out")
    with pytest.raises(StoreError, match=r"step 'pellet': design differs.*--restart"):
        run_campaign(other, log=lambda m: None)
    assert log.read_text() == calls  # not one more simulation


EFFECT_LEVELS = '''levels = [
  {{ factor = "x1", parameter = "k_e_PP", low = {lo}, high = {hi} }},
  {{ factor = "x2", parameter = "mu_r_PP", low = 0.0, high = 0.9 }},
  {{ factor = "x3", parameter = "mu_s_PP", low = 0.1, high = 0.9 }},
]'''


def test_effect_parameter_is_a_factor_like_e_pp(tmp_path):
    """A contact effect's parameter (velocity-dependent restitution's k_e, pellet-pellet) is a
    design factor by its name, checked against the registry's bounds."""
    p = _swap(write(tmp_path), 'factors = ["mu_r_PP", "mu_s_PP", "e_PP"]',
              EFFECT_LEVELS.format(lo=0.0, hi=0.5))
    p = _swap(p, "hidden = { mu_r_PP = 0.3, mu_s_PP = 0.6, e_PP = 0.4 }",
              "hidden = { mu_r_PP = 0.3, mu_s_PP = 0.6, k_e_PP = 0.2 }")
    cfg = load_campaign(p)
    assert cfg.steps[0].levels.parameters == ["k_e_PP", "mu_r_PP", "mu_s_PP"]
    bad = _swap(write(tmp_path, "bad.toml"), 'factors = ["mu_r_PP", "mu_s_PP", "e_PP"]',
                EFFECT_LEVELS.format(lo=0.0, hi=2.5))
    with pytest.raises(CampaignError,
                       match=r"levels.x1.high: k_e_PP = 2.5 is outside \[0.0, 2.0\]"):
        load_campaign(bad)
