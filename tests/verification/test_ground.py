"""Spheres on planes and mesh features, one batch (one compile), gravity per member.

Members:
  0 / 1  rolling (model C, mu_r = 0.2) along the shared diagonal edge of a two-triangle plate A
         / through the vertices of an 8 x 8 tessellated plate B (six triangles per vertex);
  2 / 3  the same, rolling at 20 deg to the grid (crossing edges at generic points);
  4      rolling to a stop on A: a = 5/7 mu_r g, stopping distance 7 v0^2 / (10 mu_r g);
  5      on a slope tan(theta) = 0.1 < mu_r (gravity tilted): decelerates at
         5/7 g (mu_r cos - sin) and comes to rest;
  6      on a slope tan(theta) = 0.3 > mu_r: accelerates at 5/7 g (sin - mu_r cos) (control);
  7      history: a sphere at rest on a slope tan(theta) = 0.2 < mu_s = 0.5 (and < mu_r = 0.3),
         while a frictionless slider (1 m/s) forces a neighbour-list rebuild every step and an
         elastic bouncer moves in and out of the near-wall rows (so the sphere's wall row moves);
  8 / 9  a sphere hitting the top edge / the top corner vertex of a closed box (mu = 0, e = 1,
         no gravity): the contact force is along centre - edge/vertex point, with Hertz size.
"""

from __future__ import annotations

import numpy as np
import pytest
import vhelpers as vh

from jaxdem.setup.particles import pellets
from jaxdem.walls import primitives as pr
from jaxdem.walls.geometry import Wall

R = 0.01
BALL = dict(density=2500.0, youngs=1.0e8, poisson=0.3)
G = 9.81
MU_R = 0.2
DT = 6.9e-5  # ~ 0.25 Rayleigh steps of the ball
N_STEPS = 2000
SKIN = 1e-4
K0 = 100  # steps: past the start-up transient of the rolling spring
BOX_LO, BOX_HI = (3.0, -0.05, 0.0), (3.1, 0.05, 0.1)
ES = vh.e_star(BALL, vh.RIGID)
MASS = vh.sphere_mass(BALL, R)


def _tilt(tan):
    th = np.arctan(tan)
    return np.array([G * np.sin(th), 0.0, -G * np.cos(th)])


def _roller(x, y, v, direction, gravity):
    u = np.array([np.cos(direction), np.sin(direction), 0.0])
    d0 = vh.hertz_static_overlap(MASS * -gravity[2], R, ES)
    return pellets([[x, y, R - d0]], R, "ball", velocities=[v * u],
                   angular_velocities=[np.cross([0, 0, 1.0], v * u) / R])


def _members():
    flat = np.array([0.0, 0.0, -G])
    m = []  # (ParticleSet, gravity, (e, mu, mu_r) ball-wall)
    rolling = (0.5, 0.5, MU_R)
    m.append((_roller(-0.2, -0.2, 0.3, np.pi / 4, flat), flat, rolling))
    m.append((_roller(1.01, -0.03, 0.3, np.pi / 4, flat), flat, rolling))
    m.append((_roller(-0.2, -0.2 + 0.003, 0.3, np.radians(20), flat), flat, rolling))
    m.append((_roller(1.01, -0.03 + 0.003, 0.3, np.radians(20), flat), flat, rolling))
    m.append((_roller(0.1, 0.1, 0.15, 0.0, flat), flat, rolling))
    m.append((_roller(0.1, 0.1, 0.07, 0.0, _tilt(0.1)), _tilt(0.1), rolling))
    m.append((_roller(0.1, 0.1, 0.0, 0.0, _tilt(0.3)), _tilt(0.3), rolling))
    g7 = _tilt(0.2)
    movers = pellets([[0.0, -0.3, R + 2e-3], [0.0, -0.2, R]], R, "free",
                     velocities=[[0, 0, 0], [0, 1.0, 0]])
    m.append((movers + _roller(0.0, 0.25, 0.0, 0.0, g7), g7, (0.5, 0.5, 0.3)))
    phi = np.radians(30)
    edge = np.array([3.05, BOX_HI[1], BOX_HI[2]])
    x8 = edge + (R + 1e-4) * np.array([0, np.sin(phi), np.cos(phi)])
    corner = np.array(BOX_HI)
    x9 = corner + (R + 1e-4) * np.array([0.5, 0.4, np.sqrt(1 - 0.41)])
    for x in (x8, x9):
        m.append((pellets([x], R, "ball", velocities=[[0, 0, -0.5]]), np.zeros(3),
                  (1.0, 0.0, 0.0)))
    return m


MEMBERS = _members()


@pytest.fixture(scope="module")
def ground():
    mats = {"ball": BALL, "free": BALL, "wall": vh.RIGID}
    free = vh.inter(1.0, 0.0)
    base = {("ball", "ball"): free, ("ball", "free"): free, ("free", "free"): free,
            ("free", "wall"): free, ("ball", "wall"): vh.inter(0.5, 0.5, MU_R)}
    mp = []
    for _, _, (e, mu, mu_r) in MEMBERS:
        mp.append(vh.params(mats, {**base, ("ball", "wall"): vh.inter(e, mu, mu_r)}))
    walls = [Wall("A", pr.plate_z((-0.5, 0.5), (-0.5, 0.5), 0.0), "wall"),
             Wall("B", pr.plate_z((1.0, 1.08), (-0.04, 0.04), 0.0, divisions=8), "wall"),
             Wall("box", pr.box(BOX_LO, BOX_HI, open_top=False), "wall")]
    batch = vh.make_batch(mats, base, walls, [p for p, _, _ in MEMBERS], mp, dt_build=DT,
                          gravities=[g for _, g, _ in MEMBERS], skin=SKIN, caps=(8, 4, 8))

    def observe(m, s):
        return {**vh.observe_bodies(m, s), "rebuilds": s.n_rebuilds}

    return vh.run_trace(batch, N_STEPS, observe)


def _ball(tr, b):
    """Trace of member b's ball (the last body of member 7; the only one elsewhere)."""
    k = 2 if b == 7 else 0
    return {key: tr[key][:, b, k] for key in ("pos", "vel", "omega", "force")}


def test_tessellated_plane_same_trajectory_as_two_triangles(ground):
    """Issue 2 section 7.8: rolling across the edges and through the six-triangle vertices of
    an 8 x 8 plate follows the two-triangle plate's trajectory (no bump, no double force), and
    riding exactly on a shared edge feels exactly the plane's Hertz force."""
    _, tr = ground
    for a, b in ((0, 1), (2, 3)):
        pa, pb = _ball(tr, a)["pos"], _ball(tr, b)["pos"]
        moved = np.linalg.norm(pa[-1] - pa[0])
        assert moved > 0.02  # crossed >= 2 cells of plate B
        dev = np.abs((pa - pa[0]) - (pb - pb[0])).max()
        assert dev < 1e-9, dev
    f0, x0 = _ball(tr, 0)["force"][0], _ball(tr, 0)["pos"][0]
    d = R - x0[2]
    assert f0[2] + MASS * G == pytest.approx(4 / 3 * ES * np.sqrt(R) * d**1.5, rel=1e-6)


def test_rolling_model_c_stopping_distance(ground):
    """Section 7.5: once the rolling spring is fully mobilised, model C gives a = 5/7 mu_r g on
    a plane: from speed v the sphere stops after 7 v^2 / (10 mu_r g) (within 2 %), and stays
    stopped. Measured from step K0, after the start-up transient (the spring starts unloaded
    under a sphere already rolling, and while unloaded the rolling dashpot acts)."""
    _, tr = ground
    tb = _ball(tr, 4)
    v = tb["vel"][K0, 0]
    expected = 7 * v**2 / (10 * MU_R * G)
    dist = tb["pos"][-1, 0] - tb["pos"][K0, 0]
    assert dist == pytest.approx(expected, rel=2e-2)
    rest = tb["pos"][-300:, 0]
    assert rest.max() - rest.min() < 1e-3 * dist  # only the rolling spring's spring-back
    # deceleration while fully mobilised (middle of the roll): 5/7 mu_r g within 2 %
    t = tr["t"][:, 4]
    k = slice(200, 1200)
    a = -np.polyfit(t[k], tb["vel"][k, 0], 1)[0]
    assert a == pytest.approx(5 / 7 * MU_R * G, rel=2e-2)


def test_slope_below_rolling_friction_angle_comes_to_rest(ground):
    """Section 7.5: on a slope with tan(theta) = 0.1 < mu_r the sphere decelerates at
    a = 5/7 g (mu_r cos - sin), stops after v^2 / (2 a) (2 %), and stays at rest; above the
    angle (tan = 0.3) it accelerates at 5/7 g (sin - mu_r cos) instead (2 %)."""
    _, tr = ground
    th = np.arctan(0.1)
    a = 5 / 7 * G * (MU_R * np.cos(th) - np.sin(th))
    tb = _ball(tr, 5)
    dist = tb["pos"][-1, 0] - tb["pos"][K0, 0]
    assert dist == pytest.approx(tb["vel"][K0, 0] ** 2 / (2 * a), rel=2e-2)
    rest = tb["pos"][-300:, 0]
    assert rest.max() - rest.min() < 1e-3 * dist
    th = np.arctan(0.3)
    a = 5 / 7 * G * (np.sin(th) - MU_R * np.cos(th))
    tb, t = _ball(tr, 6), tr["t"][:, 6]
    k = slice(200, None)
    assert np.polyfit(t[k], tb["vel"][k, 0], 1)[0] == pytest.approx(a, rel=2e-2)


def test_history_survives_1000_rebuilds(ground):
    """Section 7.6: a sphere on a slope with tan(theta) = 0.2 < mu_s stays put (drift below
    1e-6 m) over >= 1000 neighbour-list rebuilds, its wall row moving as the bouncer enters and
    leaves the near-wall list. Without history the tangential spring would restart from zero
    at each rebuild and the sphere would creep m g sin / k_t ~ 6e-7 m per rebuild."""
    _final, tr = ground
    start = 400  # after the initial loading of the springs has been damped out
    n_reb = tr["rebuilds"][-1, 7] - tr["rebuilds"][start, 7]
    assert n_reb >= 1000, n_reb
    p = _ball(tr, 7)["pos"][start:]
    drift = np.linalg.norm(p - p[0], axis=1).max()
    assert drift < 1e-6, drift
    # the bouncer really left and re-entered the near-wall rows
    z_b = tr["pos"][:, 7, 0, 2]
    near = z_b < R + SKIN
    assert np.count_nonzero(np.diff(near.astype(int)) != 0) >= 4


@pytest.mark.parametrize("b", [8, 9])
def test_edge_and_vertex_contact_normal(ground, b):
    """Section 7.8: on the box's top edge (member 8) and top corner vertex (member 9) the
    contact force points from the feature to the centre and has the Hertz size of that one
    contact (counted once, though 2 or more triangles share the feature)."""
    _, tr = ground
    tb = _ball(tr, b)
    if b == 8:
        def feature(x):
            return np.array([x[0], BOX_HI[1], BOX_HI[2]])
    else:
        def feature(x):
            return np.array(BOX_HI)
    n_on = 0
    for x, f in zip(tb["pos"], tb["force"]):
        arm = x - feature(x)
        d = R - np.linalg.norm(arm)
        if d <= 0:
            assert np.linalg.norm(f) == 0.0
            continue
        n_on += 1
        n = arm / np.linalg.norm(arm)
        assert np.linalg.norm(f - np.dot(f, n) * n) < 1e-9 * np.linalg.norm(f)
        assert np.dot(f, n) == pytest.approx(4 / 3 * ES * np.sqrt(R) * d**1.5, rel=1e-9)
    assert n_on >= 3
    assert tb["vel"][-1, 2] > 0  # rebounded
