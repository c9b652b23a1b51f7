"""Rigid clump dynamics against references: Euler's equations, impulse theory, conservation.

All cases run in float64 and share one scene set-up where they can, to keep compile time low.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from jaxdem.driver.observers import kinetic_energy
from jaxdem.driver.run import Simulation
from jaxdem.setup.build import SimConfig, build
from jaxdem.setup.materials import Interaction, Material
from jaxdem.setup.particles import clumps, pellets
from jaxdem.stepping.rotation import rotate_inv
from jaxdem.walls import primitives as pr
from jaxdem.walls.geometry import Wall

MATS = [Material("rock", 3000.0, 1e8, 0.25), Material("steel", 7800.0, 2e11, 0.3)]


@dataclasses.dataclass
class Tmpl:
    centres: np.ndarray
    radii: np.ndarray
    volume: float
    inertia_per_density: np.ndarray


def _template(centres, radii):
    """Template of (possibly overlapping) spheres from the union's mass properties."""
    from jaxdem.clumps import union_mass_properties

    centres, radii = np.asarray(centres, float), np.asarray(radii, float)
    vol, com, inertia = union_mass_properties(centres, radii, density=1.0, resolution=120)
    moments, axes = np.linalg.eigh(inertia)
    body = (centres - com) @ axes
    return Tmpl(body, radii, float(vol), moments)


def _inter(e=0.5, mu=0.5, mur=0.0):
    return {("rock", "rock"): Interaction(e, mu, mur), ("rock", "steel"): Interaction(e, mu, mur)}


@pytest.fixture(scope="module", autouse=True)
def _x64():
    with jax.enable_x64(True):
        yield


def test_intermediate_axis_flip_period_matches_euler_equations():
    # an asymmetric 3-sphere clump spun about its intermediate axis, slightly perturbed
    tmpl = _template([[0, 0, 0], [0.02, 0, 0], [0, 0.012, 0]], [0.01, 0.008, 0.006])
    inertia = tmpl.inertia_per_density * MATS[0].density
    assert inertia[0] < inertia[1] < inertia[2]
    w0 = np.array([0.1, 30.0, 0.1])
    ps = clumps([[0, 0, 0]], [[1, 0, 0, 0]], [tmpl], [0], "rock", angular_velocities=[w0])
    # dt: 0.01 rad of rotation per step
    cfg = SimConfig(dt=3e-4, force_dt=True, gravity=(0, 0, 0), dtype="float64")
    model, body, info = build(MATS, _inter(), [], [ps], cfg)
    sim = Simulation(model, body, info)
    end = 2.1
    res = sim.run(end, observers={"L": lambda m, s: s.angmom[0], "q": lambda m, s: s.quat[0],
                                  "ke": kinetic_energy}, record_every=3e-3, progress=False)
    L, q, ke = res.series["L"][:, 0], res.series["q"][:, 0], res.series["ke"][:, 0]
    assert np.max(np.abs(L - L[0])) <= 1e-12 * np.linalg.norm(L[0])  # world L exactly kept
    assert np.max(np.abs(ke - ke[0])) / ke[0] < 1e-6
    w_body = np.asarray(rotate_inv(jnp.asarray(q), jnp.asarray(L))) / inertia

    # reference: Euler's equations in the body frame, integrated to 1e-12
    def euler(t, w):
        i1, i2, i3 = inertia
        return [(i2 - i3) / i1 * w[1] * w[2], (i3 - i1) / i2 * w[2] * w[0],
                (i1 - i2) / i3 * w[0] * w[1]]

    ref = solve_ivp(euler, (0, end), w0, t_eval=res.times, rtol=1e-12, atol=1e-12).y.T

    def flips(w):
        return res.times[np.flatnonzero(np.diff(np.sign(w[:, 1])) != 0)]

    sim_f, ref_f = flips(w_body), flips(ref)
    assert len(ref_f) >= 2, "the reference should flip at least twice"
    period_sim = np.diff(sim_f[:2])[0]
    period_ref = np.diff(ref_f[:2])[0]
    assert abs(period_sim / period_ref - 1) < 0.02


def _collision_scene(members, e=0.8, mu=0.3, mur=0.05, end=0.02):
    cfg = SimConfig(dt=2e-5, force_dt=True, gravity=(0, 0, 0), dtype="float64",
                    rolling_model="C")
    model, body, info = build(MATS, _inter(e, mu, mur), [], members, cfg)
    sim = Simulation(model, body, info)
    res = sim.run(end, observers={"pos": lambda m, s: s.pos, "vel": lambda m, s: s.vel,
                                  "L": lambda m, s: s.angmom}, record_every=1e-3,
                  progress=False)
    return sim, res


def test_one_sphere_clump_equals_sphere_and_clump_collision_conserves_momentum():
    r = 0.01
    one = Tmpl(np.zeros((1, 3)), np.array([r]), 4 / 3 * np.pi * r**3,
               np.full(3, 0.4 * r * r * 4 / 3 * np.pi * r**3))
    x = [[0, 0, 0], [0.0205, 0.004, 0.0]]
    v = [[1.0, 0, 0], [-1.0, 0.2, 0]]
    w = [[0, 0, 5.0], [3.0, 0, 0]]
    a = pellets(x, r, "rock", velocities=v, angular_velocities=w)
    b = clumps(x, [[1, 0, 0, 0]] * 2, [one], [0, 0], "rock", velocities=v,
               angular_velocities=w)
    # a real clump pair in the same batch: two 3-sphere clumps colliding obliquely
    tmpl = _template([[0, 0, 0], [0.012, 0, 0], [0, 0.01, 0]], [0.008, 0.006, 0.005])
    c = clumps([[0, 0, 0], [0.035, 0.006, 0.002]], [[1, 0, 0, 0], [0.9, 0.1, 0.3, 0.2]],
               [tmpl], [0, 0], "rock", velocities=v, angular_velocities=w)
    _, res = _collision_scene([a, b, c])
    pos, vel = res.series["pos"], res.series["vel"]
    assert np.abs(pos[:, 0, :2] - pos[:, 1, :2]).max() < 1e-12
    assert np.abs(vel[:, 0, :2] - vel[:, 1, :2]).max() < 1e-9
    # they did collide (velocities changed) and momentum of the clump pair is conserved
    mass = tmpl.volume * MATS[0].density
    p = mass * vel[:, 2, :2].sum(axis=1)
    assert np.abs(vel[-1, 2, 0] - vel[0, 2, 0]).max() > 0.1
    assert np.abs(p - p[0]).max() < 1e-9 * np.abs(mass * vel[0, 2]).sum()
    # and angular momentum about the origin: sum of spin + orbital
    L = res.series["L"][:, 2, :2].sum(axis=1) + mass * np.cross(pos[:, 2, :2], vel[:, 2, :2]
                                                                ).sum(axis=1)
    assert np.abs(L - L[0]).max() < 1e-7 * np.abs(L[0]).max()


def test_dumbbell_drop_spin_matches_impulse_analysis():
    # two spheres a apart on the body x axis, tilted by 30 deg, falling at v onto a
    # frictionless plane with restitution e: one sphere hits; impulse theory gives the spin
    # e < 1: the damping uses the effective mass at the contact point (forces.contact_mass);
    # with the body mass instead, this case spins 7 % less than impulse theory predicts
    r, a, e, v = 0.005, 0.02, 0.5, 1.0
    tmpl = _template([[-a / 2, 0, 0], [a / 2, 0, 0]], [r, r])
    theta = np.radians(30)
    q = [np.cos(theta / 2), 0, np.sin(theta / 2), 0]  # tilt about y: sphere at +x goes down
    lowest = 0.5 * a * np.sin(theta) + r
    ps = clumps([[0, 0, lowest + 1e-4]], [q], [tmpl], [0], "rock", velocities=[[0, 0, -v]])
    plane = Wall("floor", pr.plate_z((-0.1, 0.1), (-0.1, 0.1), 0.0), "steel")
    inter = {("rock", "rock"): Interaction(e, 0.0, 0.0), ("rock", "steel"): Interaction(e, 0.0)}
    cfg = SimConfig(dt=2e-6, force_dt=True, gravity=(0, 0, 0), dtype="float64",
                    rolling_model="none")
    model, body, info = build(MATS, inter, [plane], [ps], cfg)
    sim = Simulation(model, body, info)
    res = sim.run(1e-3, observers={"vel": lambda m, s: s.vel[0], "L": lambda m, s: s.angmom[0]},
                  record_every=1e-4, progress=False)
    mass = tmpl.volume * MATS[0].density
    iyy = np.sort(tmpl.inertia_per_density)[1] * MATS[0].density  # about an axis normal to x
    d = 0.5 * a * np.cos(theta)  # horizontal lever of the contact point
    impulse = (1 + e) * v / (1 / mass + d * d / iyy)
    w_ref = impulse * d / iyy
    # after the contact, before the other sphere lands
    w_sim = np.abs(res.series["L"][-1, 0, 1]) / iyy
    vz_ref = -v + impulse / mass
    assert abs(w_sim / w_ref - 1) < 0.02
    assert abs(res.series["vel"][-1, 0, 2] / vz_ref - 1) < 0.02


def test_angular_clump_on_slope_does_not_roll():
    # a flat triangle of three spheres resting on a 20 deg slope (steeper than a sphere's
    # rolling angle for mu_r = 0.05), with mu_s = 0.6 > tan(20 deg): it must not roll or slide;
    # a sphere of the same radius beside it on the same slope rolls away
    slope = np.radians(20.0)
    tmpl = _template([[0, 0, 0], [0.02, 0, 0], [0.01, 0.017, 0]], [0.008, 0.008, 0.008])
    n = np.array([-np.sin(slope), 0, np.cos(slope)])
    rot_q = [np.cos(-slope / 2), 0, np.sin(-slope / 2), 0]
    # place the triangle flat on the slope: its plane parallel to the slope plane
    from scipy.spatial.transform import Rotation

    ext = np.ptp(tmpl.centres, axis=0)
    flat_axis = int(np.argmin(ext))  # body axis normal to the triangle
    to_z = Rotation.align_vectors([[0, 0, 1]], [np.eye(3)[flat_axis]])[0]
    q_slope = Rotation.from_quat([rot_q[1], rot_q[2], rot_q[3], rot_q[0]])
    total = q_slope * to_z
    qx = total.as_quat()
    q = [qx[3], qx[0], qx[1], qx[2]]
    centre = n * (0.008 + 1e-6)
    ps = clumps([centre], [q], [tmpl], [0], "rock") + pellets(
        [centre + np.array([0.0, 0.1, 0.0])], [0.008], "rock")
    p0 = np.array([-0.2, -0.2, 0.0])
    a = pr.quad(p0, [0.2, -0.2, 0], [0.2, 0.2, 0], [-0.2, 0.2, 0])
    a.apply_transform(_rot4(Rotation.from_rotvec([0, -slope, 0]).as_matrix()))
    wall = Wall("slope", a, "steel")
    inter = {("rock", "rock"): Interaction(0.3, 0.6, 0.05), ("rock", "steel"): Interaction(
        0.3, 0.6, 0.05)}
    cfg = SimConfig(dt=2e-5, force_dt=True, dtype="float64")
    model, body, info = build(MATS, inter, [wall], [ps], cfg)
    sim = Simulation(model, body, info)
    res = sim.run(0.15, observers={"pos": lambda m, s: s.pos[0], "vel": lambda m, s: s.vel[0],
                                   "ball": lambda m, s: s.pos[1]},
                  record_every=5e-3, progress=False)
    drift = np.linalg.norm(res.series["pos"][-1, 0] - res.series["pos"][4, 0])
    assert drift < 1e-5  # settled contact, then it holds
    assert np.linalg.norm(res.series["vel"][-1, 0]) < 1e-3
    # the slope is steeper than a sphere's rolling-resistance angle (tan = mu_r = 0.05), so the
    # sphere rolls (rolling without slip, limit torque mobilised: a = 5/7 g (sin - mu_r cos)):
    # what holds the clump is its shape
    t = res.times[-1] - res.times[0]
    rolled = np.linalg.norm(res.series["ball"][-1, 0] - res.series["ball"][0, 0])
    expected = 0.5 * 5 / 7 * 9.81 * (np.sin(slope) - 0.05 * np.cos(slope)) * t**2
    assert 0.8 < rolled / expected < 1.05, (rolled, expected)


def _rot4(r3):
    m = np.eye(4)
    m[:3, :3] = r3
    return m
