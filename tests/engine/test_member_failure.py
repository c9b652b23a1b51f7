"""A failing batch member is reported (code, step, time, particle) and the others run on."""

from __future__ import annotations

import numpy as np

from jaxdem.driver import status as st
from jaxdem.driver.run import Simulation
from jaxdem.setup.build import SimConfig, build
from jaxdem.setup.materials import Interaction, Material
from jaxdem.setup.particles import pellets

MATS = [Material("glass", 2500.0, 1e7, 0.25)]
INTER = {("glass", "glass"): Interaction(0.5, 0.3, 0.05)}
CFG = SimConfig(dt=2e-5, gravity=(0.0, 0.0, 0.0), max_overlap=0.1)


def _pair(speed):
    return pellets([[-0.0051, 0, 0], [0.0051, 0, 0]], 0.005, "glass",
                   velocities=[[speed, 0, 0], [-speed, 0, 0]])


def _run(members):
    model, body, info = build(MATS, INTER, [], members, CFG)
    sim = Simulation(model, body, info)
    res = sim.run(0.004, observers={"x": lambda m, s: s.pos[:, 0]}, record_every=1e-3,
                  progress=False)
    return sim, res


def test_overlap_failure_is_reported_and_the_other_member_is_untouched():
    # member 1 closes at 300 m/s: the soft spheres overlap far beyond 10 % of the radius
    _, res = _run([_pair(0.2), _pair(150.0)])
    assert [r.member for r in res.reports] == [1]
    rep = res.reports[0]
    assert rep.status == st.OVERLAP and rep.reason == "overlap beyond limit"
    assert rep.particle in (0, 1)
    # it fails on the step where the spheres, 0.2 mm apart, have moved into deep overlap
    assert 1 <= rep.step < 5 and abs(rep.time - rep.step * 2e-5) < 1e-12
    _, solo = _run([_pair(0.2)])
    assert solo.reports == []
    np.testing.assert_array_equal(res.series["x"][:, 0], solo.series["x"][:, 0])
