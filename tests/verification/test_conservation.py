"""Conservation (issue 2 section 7.7) and batch equivalence (7.9), one batch of two members.

  member 0: 27 spheres in a closed box (a mesh wall), gravity on, e = 1, mu = mu_r = 0:
            total energy (kinetic + potential + Hertz elastic 8/15 E* sqrt(R*) d^2.5 of every
            pair and wall contact) drifts less than 0.5 %;
  member 1: 8 spheres colliding in free flight (no gravity, away from the walls), with
            damping, friction and rolling resistance: linear and angular momentum conserved.
Member 1 (8 spheres, padded to 27 in the batch) is then run alone as a batch of one with the
same settings: its trajectory must equal the batched one.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
import vhelpers as vh

from jaxdem.setup.particles import pellets
from jaxdem.walls import primitives as pr
from jaxdem.walls.geometry import Wall

R = 0.01
BALL = dict(density=2500.0, youngs=1.0e8, poisson=0.3)
G = 9.81
DT = 5.5e-5  # 0.2 Rayleigh steps
N_STEPS = 2000
BOX = ((0.0, 0.0, 0.0), (0.1, 0.1, 0.1))
DOMAIN = ((-0.05, -0.05, -0.05), (0.6, 0.15, 0.15))
SKIN = 2e-3
CAPS = (96, 32, 8)


def _box_member():
    rng = np.random.default_rng(7)
    g = np.array([0.02, 0.05, 0.08])
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    pos = pos + rng.uniform(-2e-3, 2e-3, pos.shape)
    return pellets(pos, R, "ball", velocities=rng.normal(0, 0.4, pos.shape))


def _cluster_member():
    rng = np.random.default_rng(3)
    c = np.array([0.45, 0.05, 0.05])
    corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    pos = c + 0.0125 * corners + rng.uniform(-1e-3, 1e-3, (8, 3))
    vel = -0.4 * corners + rng.normal(0, 0.1, (8, 3))
    return pellets(pos, R, "ball", velocities=vel, angular_velocities=rng.normal(0, 20, (8, 3)))


def _params(e, mu, mu_r):
    it = vh.inter(e, mu, mu_r)
    return vh.params({"ball": BALL, "wall": vh.RIGID}, {("ball", "ball"): it, ("ball", "wall"): it})


MATS = {"ball": BALL, "wall": vh.RIGID}
BASE = {("ball", "ball"): vh.inter(1.0, 0.0), ("ball", "wall"): vh.inter(1.0, 0.0)}
CLUSTER_PARAMS = (0.5, 0.4, 0.1)


def _walls():
    return [Wall("box", pr.box(*BOX, open_top=False), "wall")]


def _observe(m, s):
    return dict(pos=s.pos, vel=s.vel, angmom=s.angmom)


@pytest.fixture(scope="module")
def batch_run():
    batch = vh.make_batch(MATS, BASE, _walls(), [_box_member(), _cluster_member()],
                          [_params(1.0, 0.0, 0.0), _params(*CLUSTER_PARAMS)], dt_build=DT,
                          gravities=[[0, 0, -G], [0, 0, 0]], skin=SKIN, caps=CAPS,
                          domain=DOMAIN, min_neighbors=16)
    return vh.run_trace(batch, N_STEPS, _observe)


def _energy(pos, vel, angmom):
    m = vh.sphere_mass(BALL, R)
    ke = 0.5 * m * np.sum(vel**2) + 0.5 * np.sum(angmom**2) / (0.4 * m * R * R)
    pe = m * G * np.sum(pos[:, 2])
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    ov = np.triu(np.clip(2 * R - d, 0, None), 1)
    el = 8 / 15 * vh.e_star(BALL, BALL) * np.sqrt(R / 2) * np.sum(ov**2.5)
    lo, hi = np.array(BOX[0]), np.array(BOX[1])
    ow = np.clip(R - (pos - lo), 0, None) + np.clip(R - (hi - pos), 0, None)
    el += 8 / 15 * vh.e_star(BALL, vh.RIGID) * np.sqrt(R) * np.sum(ow**2.5)
    return ke + pe + el


def test_energy_conserved_elastic_frictionless_box(batch_run):
    _, tr = batch_run
    e = np.array([_energy(tr["pos"][k, 0], tr["vel"][k, 0], tr["angmom"][k, 0])
                  for k in range(0, N_STEPS, 5)])
    ke0 = 0.5 * vh.sphere_mass(BALL, R) * np.sum(tr["vel"][0, 0] ** 2)
    # there were collisions (sphere-sphere and sphere-wall): the kinetic energy changed hands
    v = tr["vel"][:, 0]
    assert np.abs(v[-1] - v[0]).max() > 0.2
    drift = np.abs(e - e[0]).max() / e[0]
    assert drift < 5e-3, drift  # measured 5.9e-4
    # the potential energy dominates the total: the drift is also small against the
    # kinetic energy, the part the contacts exchange (measured 2.1e-3 of it)
    assert np.abs(e - e[0]).max() < 2e-2 * ke0


def test_momentum_conserved_free_flight(batch_run):
    _, tr = batch_run
    m = vh.sphere_mass(BALL, R)
    p = m * tr["vel"][:, 1, :8].sum(axis=1)
    scale = m * np.abs(tr["vel"][0, 1, :8]).sum()
    assert np.abs(p - p[0]).max() < 1e-12 * scale
    lin = np.cross(tr["pos"][:, 1, :8], m * tr["vel"][:, 1, :8]).sum(axis=1)
    ang = lin + tr["angmom"][:, 1, :8].sum(axis=1)
    assert np.abs(ang - ang[0]).max() < 1e-12 * np.abs(ang[0]).max() + 1e-15
    # the spheres did collide and lose energy (e = 0.5, friction)
    ke = 0.5 * m * np.sum(tr["vel"][:, 1, :8] ** 2, axis=(1, 2))
    assert ke[-1] < 0.9 * ke[0]


def test_batch_member_equals_run_alone(batch_run):
    final_b, _ = batch_run
    alone = vh.make_batch(MATS, BASE, _walls(), [_cluster_member()],
                          [_params(*CLUSTER_PARAMS)], dt_build=DT, gravities=[[0, 0, 0]],
                          skin=SKIN, caps=CAPS, domain=DOMAIN, min_neighbors=16)
    final_a, _ = vh.run_trace(alone, N_STEPS, _observe)
    for name in ("pos", "vel", "angmom"):
        a = np.asarray(getattr(final_a, name))[0]
        b = np.asarray(getattr(final_b, name))[1, :8]
        scale = np.abs(a).max()
        assert np.abs(a - b).max() <= 1e-10 * scale, (name, np.abs(a - b).max())
    assert int(jnp.asarray(final_a.n_rebuilds)[0]) > 0
