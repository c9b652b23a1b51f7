"""A KPI added from outside the packages, through the registry alone, reaches the campaign:
config, store and report (the analytic stand-in runner computes it like the experiment)."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from test_campaign_config import FAKE

from calibration.campaign import CampaignError, load_campaign, run_campaign
from calibration.report import write_report
from experiments.kpis import KPI, registered

# the heap's mass over its alpha-shape volume: rho_b by another path
TOY = KPI("toy_density", "kg/m^3", "heap mass over heap volume",
          extract=lambda ctx: ctx.heap.m_h / ctx.heap.V_h)


def _config(tmp_path):
    p = tmp_path / "toy.toml"
    p.write_text(FAKE.format(executor="local", batch_size=8, options="", extra="").replace(
        '{ name = "H_c", U = 0.05 },', '{ name = "H_c", U = 0.05 },\n  '
        '{ name = "toy_density", U = 0.05 },'))
    return p


def test_an_added_kpi_is_fitted_stored_and_reported(tmp_path):
    with pytest.raises(CampaignError, match="'toy_density': unknown KPI"):
        load_campaign(_config(tmp_path))  # not registered: refused before any run
    with registered(TOY):
        cfg = load_campaign(_config(tmp_path), output=tmp_path / "out")
        res = run_campaign(cfg, log=lambda m: None)
        md, js = write_report(res)
    with h5py.File(tmp_path / "out" / "campaign.h5") as f:  # as written to disk
        stored = [json.loads(g.attrs["kpis"]) for g in f["members"].values()]
    assert stored and all(k["toy_density"] == pytest.approx(k["rho_b"], rel=1e-12)
                          for k in stored)
    step = json.loads(js.read_text())["steps"][0]
    assert "toy_density" in {r["kpi"] for r in step["table8"]}  # its response surface
    assert "toy_density" in json.dumps(step["table10"]) and "toy_density" in md.read_text()
    assert np.isfinite(res.steps[0].models["toy_density"].y).all()


def test_the_registry_refuses_a_taken_name_and_keeps_its_builtins():
    from experiments.kpis import registry

    with pytest.raises(ValueError, match="name 'mse' is taken by KPI 'MSE'"):
        registry.register(KPI("contour_error", "m^2", "x", extract=lambda c: 0.0,
                              aliases=("mse",)))
    with pytest.raises(ValueError, match="built in"):
        registry.unregister("m_h")
    assert registry.canonical("mse") == "MSE" and registry.canonical("toy_density") is None
