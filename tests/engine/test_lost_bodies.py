"""A body that falls out of the bottom of the domain is lost: stopped where it left and out of
every contact, while the rest of the member runs on (LIGGGHTS' fixed boundary, ``lost
ignore``). One that leaves through the top comes back and is kept until it falls out too."""

from __future__ import annotations

import os

import numpy as np

from jaxdem.driver.observers import max_z, n_lost
from jaxdem.driver.run import Simulation
from jaxdem.setup.build import build
from jaxdem.setup.scenario import load_scenario

SCENE = os.path.join(os.path.dirname(__file__), "data", "roll_off.toml")
G = 9.81


def test_spheres_that_fall_out_of_the_domain_are_lost_and_frozen():
    scn = load_scenario(SCENE)
    model, body, info = build(scn.materials, scn.interactions, scn.walls, [scn.particles(1)],
                              scn.config)
    sim = Simulation(model, body, info)
    (_, _, lo_z), (_, _, hi_z) = sim.model.bounds
    res = sim.run(scn.end_time, observers={"max_z": max_z, "n_lost": n_lost},
                  record_every=0.01, progress=False)
    lost, t = res.series["n_lost"][:, 0], res.times
    # sphere 1 falls from z = 0.03 past lo_z; sphere 2 rises above hi_z (1.5 m/s up) and
    # falls past lo_z later
    v2 = 1.5
    t1 = np.sqrt(2 * (0.03 - lo_z) / G)
    t2 = (v2 + np.sqrt(v2 * v2 + 2 * G * (0.03 - lo_z))) / G
    above = np.abs(t - v2 / G) < 0.02  # near its apex, v2^2 / (2 g) above the start
    assert np.all(res.series["max_z"][above, 0] > hi_z)
    assert np.all(lost[t < t1 - 0.01] == 0) and np.all(lost[above] == 1)
    assert np.all(lost[(t > t1 + 0.01) & (t < t2 - 0.01)] == 1) and lost[-1] == 2
    pos, vel = np.asarray(sim.state.pos)[0], np.asarray(sim.state.vel)[0]
    # each stopped within a step (g t dt) of the bound, where it crossed it
    for k, tk in ((1, t1), (2, t2)):
        assert lo_z - 2 * G * tk * info.dt < pos[k, 2] < lo_z
        assert np.all(vel[k] == 0)
    np.testing.assert_allclose(pos[1, 0], 0.06 + 0.05 * t1, atol=1e-4)
    np.testing.assert_allclose(pos[2, :2], [-0.06, 0.0], atol=1e-9)
    # the resting sphere is untouched: on the plate, at rest
    assert abs(pos[0, 2] - 0.005) < 1e-4 and np.linalg.norm(vel[0]) < 1e-3
    # lost spheres no longer drive the rebuild rule: rebuilds stop
    rebuilds = int(np.asarray(sim.state.n_rebuilds)[0])
    sim.run(scn.end_time + 0.1, progress=False)
    assert int(np.asarray(sim.state.n_rebuilds)[0]) == rebuilds
