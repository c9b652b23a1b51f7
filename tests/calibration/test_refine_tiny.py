"""Refinement on the simulator, end to end: `jaxdem calibrate calibration/data/refine_tiny.toml`.

The synthetic lab sits at e_PP = 0.3; the design (a two-level factorial and a centre point,
2 replicates) covers only e_PP in [0.6, 0.9], so the response surfaces' optimum lies in that
box (at its edge, 0.6, in the runs measured) and is at least 0.3 off. SPSA on the simulator
(3 iterations of 3 + 3 replicates, refinement bounds [0.1, 0.9]) must move e_PP toward 0.3.

Why this holds on any machine: at 0.6 the lab's heap is out of every KPI's desirability
range, so the smoothed -log D has a slope the replicates resolve many times over
(``benchmarks.refinement``, figures in benchmarks/RESULTS.md), and Adam's first step, 0.2
coded (0.08 in e_PP), carries the momentum of the later ones. What the fresh replicates say
about D is reported, not asserted: a few replicates of a ~110-pellet heap scatter D widely.
"""

from __future__ import annotations

import json
from pathlib import Path

from jaxdem.cli import main

CONFIG = Path(__file__).resolve().parents[2] / "calibration" / "data" / "refine_tiny.toml"


def test_spsa_on_the_simulator_moves_a_misplaced_optimum_toward_the_hidden_value(
        tmp_path, capsys):
    assert main(["calibrate", str(CONFIG), "-o", str(tmp_path), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "refinement of step pellet: spsa" in printed
    doc = json.loads((tmp_path / "report.json").read_text())
    step = doc["steps"][0]
    r = step["refinement"]
    start, end = r["start"]["e_PP"], r["end"]["e_PP"]
    assert 0.6 - 1e-9 <= start <= 0.9 + 1e-9, start
    assert r["stopped"] is None and len(r["path"]) == 4
    assert end < start - 0.05, (start, end)  # toward the hidden 0.3
    assert r["simulations"] == 3 * 2 * 3 + 2 * 3
    f = r["fresh"]
    assert f["n"] == 3 and len(f["start"]["D"]) == len(f["end"]["D"]) == 3
    assert step["table9"]["refined"] == r["end"]
    md = (tmp_path / "report.md").read_text()
    assert "refined on the simulator" in md and "Paired gain in D" in md
    # every batch, refinement included, is one program: the design's
    b = doc["batches"]
    assert b["widths"] == [7] * b["count"] and b["growths"] == 0 and b["compiles"] <= 1, b
