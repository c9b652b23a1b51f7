"""Where bodies are lost, set from the scenario: ``simulation.domain`` is the loss boundary
exactly, ``simulation.sink`` boxes remove the bodies that enter them, and under tilted gravity
every side that gravity has a component towards loses bodies. Free spheres only (no contacts),
so every crossing time is the analytic one of a free flight."""

from __future__ import annotations

import numpy as np
import pytest

from jaxdem.driver.observers import bodies, n_lost
from jaxdem.driver.run import Simulation
from jaxdem.setup.build import build
from jaxdem.setup.scenario import ScenarioError, parse_scenario

G = 9.81
DT = 1e-3
DOMAIN = {"lo": [-0.1, -0.1, -0.2], "hi": [0.1, 0.1, 0.5]}


def _scene(positions, velocities=None, end_time=0.3, **sim):
    part = {"material": "glass", "positions": positions, "radii": 0.005}
    if velocities is not None:
        part["velocities"] = velocities
    return parse_scenario({
        "simulation": {"end_time": end_time, "dt": DT, "force_dt": True, **sim},
        "materials": [{"name": "glass", "density": 2500.0, "youngs_modulus": 1e7,
                       "poisson_ratio": 0.25}],
        "interactions": [{"materials": ["glass", "glass"], "restitution": 0.5,
                          "friction": 0.4}],
        "particles": [part]})


def _run(scn):
    model, body, info = build(scn.materials, scn.interactions, scn.walls, [scn.particles(0)],
                              scn.config)
    sim = Simulation(model, body, info)
    res = sim.run(scn.end_time, progress=False, record_every=0.01, observers={
        "n_lost": n_lost, "lost": lambda m, s: bodies(m, s).lost,
        "pos": lambda m, s: bodies(m, s).pos})
    return sim, res


def _fall_time(drop):
    return np.sqrt(2 * drop / G)


def test_domain_key_is_the_loss_boundary():
    scn = _scene([[0.0, 0.0, 0.1]], domain=DOMAIN)
    sim, res = _run(scn)
    assert sim.model.bounds == (tuple(DOMAIN["lo"]), tuple(DOMAIN["hi"]))
    t, lost = res.times, res.series["n_lost"][:, 0]
    # without the key the bottom would be two cutoffs under the sphere; with it, z = -0.2
    t1 = _fall_time(0.1 + 0.2)
    assert np.all(lost[t < t1 - DT] == 0) and np.all(lost[t > t1 + DT] == 1)
    z = res.series["pos"][:, 0, 0, 2]
    np.testing.assert_allclose(z[t < t1 - DT], 0.1 - 0.5 * G * t[t < t1 - DT] ** 2, atol=1e-5)
    z_end, v_end = np.asarray(sim.state.pos)[0, 0, 2], np.asarray(sim.state.vel)[0, 0]
    assert -0.2 - G * t1 * DT < z_end < -0.2  # stopped within a step of the boundary
    assert np.all(v_end == 0)


def test_tilted_gravity_loses_bodies_past_every_downhill_side():
    # gravity (-3, 0, -g): sphere 0 drifts out through x-lo while still 0.3 m above the floor
    # and is lost; sphere 1, thrown out through x-hi (uphill), comes back and is kept
    scn = _scene([[-0.05, 0.0, 0.45], [0.05, 0.0, 0.45]], [[0, 0, 0], [0.6, 0, 0]],
                 domain=DOMAIN, gravity=[-3.0, 0.0, -G])
    _, res = _run(scn)
    t, lost, x = res.times, res.series["lost"][:, 0], res.series["pos"][:, 0, :, 0]
    z = res.series["pos"][:, 0, :, 2]
    t0 = np.sqrt(2 * 0.05 / 3.0)  # -0.05 - 1.5 t^2 = -0.1
    assert np.all(~lost[t < t0 - DT, 0]) and np.all(lost[t > t0 + DT, 0])
    assert np.all(z[t < t0 + DT, 0] > 0.2)  # far above the domain's floor when lost
    out = (t > 0.13) & (t < 0.27)  # 0.05 + 0.6 t - 1.5 t^2 > 0.1 from 0.118 s to 0.282 s
    assert out.any() and np.all(x[out, 1] > DOMAIN["hi"][0])
    assert not lost[:, 1].any() and x[-1, 1] < DOMAIN["hi"][0]
    assert res.series["n_lost"][-1, 0] == 1


def test_sink_removes_the_body_that_enters_it_and_not_the_one_beside_it():
    sink = {"lo": [-0.02, -0.02, -0.06], "hi": [0.02, 0.02, 0.0]}
    positions = [[0.0, 0.0, 0.1], [0.06, 0.0, 0.1]]  # sphere 1 falls past the sink's side
    sim, res = _run(_scene(positions, end_time=0.2, domain=DOMAIN, sink=sink))
    assert sim.model.sinks == ((tuple(sink["lo"]), tuple(sink["hi"])),)
    t, lost = res.times, res.series["lost"][:, 0]
    t1 = _fall_time(0.1)  # its centre reaches the sink's top at z = 0
    assert np.all(~lost[t < t1 - DT, 0]) and np.all(lost[t > t1 + DT, 0])
    assert not lost[:, 1].any()
    np.testing.assert_array_equal(res.series["n_lost"][:, 0], lost.sum(axis=1))
    pos, vel = np.asarray(sim.state.pos)[0], np.asarray(sim.state.vel)[0]
    assert -2 * G * t1 * DT < pos[0, 2] <= 0.0 and np.all(vel[0] == 0)  # stopped at the top
    np.testing.assert_allclose(pos[0, :2], [0.0, 0.0], atol=1e-9)
    t_end = res.times[-1]
    np.testing.assert_allclose(pos[1, 2], 0.1 - 0.5 * G * t_end**2, atol=1e-5)
    # a sink that changes nothing else: the missed sphere's flight is the one without the sink
    sim0, _ = _run(_scene(positions, end_time=0.2, domain=DOMAIN))
    np.testing.assert_array_equal(np.asarray(sim0.state.pos)[0, 1], pos[1])
    np.testing.assert_array_equal(np.asarray(sim0.state.vel)[0, 1], vel[1])


@pytest.mark.parametrize("sim,match", [
    ({"domain": {"lo": [0, 0, 0], "hi": [1, 1, 0]}},
     r"simulation.domain needs lo < hi on every axis, got lo = \[0.0, 0.0, 0.0\], "
     r"hi = \[1.0, 1.0, 0.0\]"),
    ({"domain": {"lo": [0, 0, 0], "hi": [1, 1, "inf"]}}, r"simulation.domain.hi must be"),
    ({"domain": {"lo": [0, 0, 0], "hi": [1, 1, np.inf]}},
     r"simulation.domain.hi must be finite 3-vectors, got \[1, 1, inf\]"),
    ({"domain": {"lo": [0, 0, 0], "top": [1, 1, 1]}}, r"simulation.domain: unknown key 'top'"),
    ({"domain": [0, 1]}, r"simulation.domain must be a table, got \[0, 1\]"),
    ({"sink": "below"}, r"simulation.sink must be a \{lo, hi\} table or a list of them, "
                        r"got 'below'"),
    ({"sink": [{"lo": [0, 0, 0], "hi": [1, 1, 1]}, {"lo": [0, 0, 0], "hi": [-1, 1, 1]}]},
     r"simulation.sink\[1\] needs lo < hi on every axis, got lo = \[0.0, 0.0, 0.0\], "
     r"hi = \[-1.0, 1.0, 1.0\]"),
    ({"sink": {"lo": [0, 0, 0]}}, r"simulation.sink\[0\] needs lo = \[x, y, z\] and hi"),
])
def test_bad_domain_and_sink_are_named(sim, match):
    with pytest.raises(ScenarioError, match=match):
        _scene([[0.0, 0.0, 0.1]], **sim)


@pytest.mark.parametrize("sim,match", [
    ({"domain": {"lo": [-0.1, -0.1, 0.2], "hi": [0.1, 0.1, 0.5]}},
     r"body 0 at \[0.0, 0.0, 0.1\] starts outside simulation.domain"),
    ({"sink": [{"lo": [0.5, 0, 0], "hi": [1, 1, 1]}, {"lo": [-1, -1, 0], "hi": [1, 1, 1]}]},
     r"body 0 at \[0.0, 0.0, 0.1\] starts inside simulation.sink\[1\]"),
])
def test_bodies_starting_where_they_would_be_lost_are_refused(sim, match):
    scn = _scene([[0.0, 0.0, 0.1]], **sim)
    with pytest.raises(ValueError, match=match):
        build(scn.materials, scn.interactions, scn.walls, [scn.particles(0)], scn.config)
