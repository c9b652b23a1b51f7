"""End to end on the simulator: `jaxdem calibrate calibration/data/campaign_tiny.toml`.

Tiny scale, 3 pellet factors, 15 runs x 2 replicates plus a synthetic lab of 6 replicates at
each of 2 heights (42 members in 6 batches of 7) and 4 verification runs (1 batch).

What is asserted about the calibration is what held in at least 99 % of 1000 campaigns drawn
from a pool of replicates (`python -m benchmarks.campaign_robustness`; the rates are in
calibration/README.md): one machine's outcome depends on fill and rounding scatter and proves
nothing. A parameter counts as identified when its propagated uncertainty is informative,
3 sigma + one grid step < 1 coded unit (half its level range); sigma is the coded 1-sigma of
the calibrated value from the lab means' standard errors and the RSMs' prediction variance,
linearised through the fitted surfaces. e_PP is identified, and recovered within 4 sigma +
one grid step: 3 sigma misses in a few per cent of the draws (the linearised sigma is
overconfident). Nothing is asserted about the friction parameters: at ~110 pellets the heap
does not pin them down, and when the rule calls one identified it is as often wrong as right.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py

from calibration.synthetic_lab import recovery
from jaxdem.cli import main

CONFIG = Path(__file__).resolve().parents[2] / "calibration" / "data" / "campaign_tiny.toml"


def test_tiny_campaign_end_to_end(tmp_path, capsys):
    assert main(["calibrate", str(CONFIG), "-o", str(tmp_path), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "verification at the calibrated parameters" in printed and "diff %" in printed
    doc = json.loads((tmp_path / "report.json").read_text())
    md = (tmp_path / "report.md").read_text()
    for title in ("Table 8 analogue", "Table 9 analogue", "Table 10/11 analogue",
                  "hidden against calibrated"):
        assert title in md
    assert (tmp_path / "pellet_contours.png").stat().st_size > 0
    step = doc["steps"][0]
    # 42 + 4 simulations in 7 batches, none lost, all padded to one width and sized from the
    # scenario: one compiled program for the campaign (none when another test or an earlier
    # run left it in the persistent cache), no buffer growth
    b = doc["batches"]
    assert b["sizes"] == [7] * 6 + [4] and b["widths"] == [7] * 7
    assert b["growths"] == 0 and b["compiles"] <= 1, b
    assert [x["compiles"] for x in b["per_batch"][1:]] == [0] * 6, b["per_batch"]
    # 15 runs x 2; a run is left out of a KPI's fit only for a physical reason: t_d only
    # where the ~110-pellet hopper arched at a high-friction design point and never emptied
    # (pellets still in it at the end). Which runs arch follows the rounding sequence: 0-4 of
    # the 30 over the code versions and machines this test has run on; more than 6 would leave
    # the quadratic fit of t_d too few runs at those design points
    n = {r["kpi"]: r["n"] for r in step["table8"]}
    assert n == {k: 30 - len(step["excluded"].get(k, [])) for k in n}, (n, step["excluded"])
    assert len(step["excluded"]["t_d"]) <= 6, step["excluded"]
    assert all(not step["excluded"][k] for k in ("m_h", "H_c", "phi_h")), step["excluded"]
    with h5py.File(tmp_path / "campaign.h5", "r") as f:
        for entry in step["excluded"]["t_d"]:
            key = entry.split(" ")[0]
            kpis = json.loads(f["members"][key.replace("/", "|")].attrs["kpis"])
            assert kpis["stuck_mass"] > 0, (entry, kpis)
    rows = {r["parameter"]: r for r in step["identifiability"]}
    assert set(rows) == {"e_PP", "mu_r_PP", "mu_s_PP"}
    assert recovery(rows["e_PP"], k_sigma=4) == (True, True), rows["e_PP"]
    # verification: every KPI at every height, from the verify replicates (how far it is from
    # the lab is reported, not asserted: see calibration/README.md)
    assert {(r["H"], r["kpi"]) for r in step["table10"]} == {
        (H, k) for H in (0.3, 0.45) for k in ("t_d", "m_h", "H_c", "phi_h")}
    assert all(r["n"] == 2 and r["simulated"] > 0 for r in step["table10"])
    # resuming the finished campaign simulates nothing and gives the same calibration
    assert main(["calibrate", str(CONFIG), "-o", str(tmp_path), "--no-progress"]) == 0
    again = json.loads((tmp_path / "report.json").read_text())
    assert again["batches"]["count"] == 0
    assert again["steps"][0]["table9"] == step["table9"]
