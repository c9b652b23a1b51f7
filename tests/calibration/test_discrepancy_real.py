"""The whole discrepancy loop on the real simulator (``tiny``): a hidden candidate cause is
found, a hidden decoy is not blamed on a candidate.

One simulator serves both cases (``run_loop(sim=...)``): the emulator designs and the diagnosis
at the calibrated base do not depend on the measured data, so the second case runs only its
own synthetic data, checks and gain. The rate of what is asserted here over other seeds is
measured by ``python -m benchmarks.discrepancy_cases --config
calibration/data/discrepancy_tiny.toml --kinds valve_opening decoy --fixed valve_opening=0.1
decoy=0.1`` (``benchmarks/RESULTS.md``)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from calibration.discrepancy.loop import Synthetic, load_config, loop_simulator, run_loop
from experiments.cli import load_params
from experiments.scenario import check_parameters

CONFIG = Path(__file__).parents[2] / "calibration" / "data" / "discrepancy_tiny.toml"


@pytest.fixture(scope="module")
def loops(tmp_path_factory):
    cfg = load_config(CONFIG)
    sim = loop_simulator(cfg, progress=False)
    out = {}
    for name, hidden, seed in (("candidate", {"valve_t": 0.1}, 7),
                               ("decoy", {"psd_shift": 0.1}, 8)):
        c = dataclasses.replace(cfg, synthetic=Synthetic(hidden, 3, seed))
        d = tmp_path_factory.mktemp(name)
        out[name] = (run_loop(c, d, progress=False, plots=False, sim=sim), d)
    return cfg, out


def test_a_hidden_valve_opening_is_named_with_its_duration(loops):
    cfg, out = loops
    res, d = out["candidate"]
    v = res.attribution.verdict
    assert v["status"] == "explained" and v["cause"] == "valve_opening"
    p = v["params"]["valve_t"]
    # 4 se: with 2 replicates per emulator point the se is optimistic (over loop seeds 4 of 5
    # fits fell within 3 se, the fifth at 3.1; calibration/README.md)
    assert abs(p["value"] - 0.1) <= 4 * p["se"], p
    doc = json.loads((d / "report.json").read_text())
    assert doc["verdict"]["cause"] == "valve_opening" and doc["loop"]["failures"] == []
    assert {r["kpi"] for r in doc["gain"]["after"]["rows"]} == set(cfg.kpis)
    full = check_parameters(load_params(str(d / "extended_params.toml")), "params")
    assert full["valve_t"] == pytest.approx(p["value"])
    assert res.cost["members"] == cfg.plan()["total"]


def test_a_hidden_decoy_is_not_blamed_on_a_candidate(loops):
    cfg, out = loops
    res, d = out["decoy"]
    assert res.attribution.verdict["status"] != "explained"
    assert not (d / "extended_params.toml").exists()
    # the shared simulator ran only this case's own members: its synthetic data, the checks
    # at its fitted values and the diagnosis at its re-fitted base (fewer where a fit lands on
    # a point already run)
    plan = cfg.plan()
    assert plan["measured"] <= res.cost["members"] <= (plan["measured"] + plan["checks"]
                                                       + plan["diagnosis"] // 2)
