"""Design seeds: common random numbers across runs, distinct fills for repeated points."""

from __future__ import annotations

from pathlib import Path

from calibration.campaign.config import load_campaign
from calibration.campaign.plan import design_members

CONFIG = Path(__file__).resolve().parents[2] / "calibration" / "data" / "campaign_tiny.toml"


def test_centre_points_get_their_own_fills_and_runs_share_one():
    cfg = load_campaign(CONFIG)
    design = [m for m in design_members(cfg, 0, {}, {}) if m.kind == "design"]
    by_point: dict[tuple, set] = {}
    for m in design:
        by_point.setdefault((m.coded, m.replicate), set()).add(m.seed)
    centre = tuple(0.0 for _ in design[0].coded)
    # the 3 centre points of a replicate: 3 fills, so 3 simulations, not 1 repeated
    assert all(len(by_point[(centre, r)]) == 3 for r in (1, 2))
    # every other point of replicate r uses the replicate's shared seed (CRN), which is also
    # the first centre point's
    for r in (1, 2):
        shared = {m.seed for m in design if m.replicate == r and m.coded != centre}
        assert len(shared) == 1 and shared <= by_point[(centre, r)]
    assert len({(m.coded, m.seed) for m in design}) == len(design)  # no two members alike
