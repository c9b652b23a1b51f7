"""Engine parts of the model extensions (``experiments.extensions``), each on a hand-built
case in float64: the hopper wall asperities (``contact.asperity``, restricted to a named wall),
the air drag (``model.body_drag``), and their neutral values against the base model bit for
bit."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdem.contact.asperity import N_MODES, WAVES, asperity_field
from jaxdem.contact.registry import EffectChoice
from jaxdem.driver.run import Simulation
from jaxdem.setup.build import SimConfig, build
from jaxdem.setup.materials import Interaction, Material, build_contact_params
from jaxdem.setup.particles import pellets
from jaxdem.stepping.rollout import rollout
from jaxdem.walls import primitives as pr
from jaxdem.walls.geometry import Wall

G = 9.81
MATS = [Material("glass", 2500.0, 1e7, 0.25), Material("steel", 7800.0, 2e11, 0.3)]
MU = 0.4
INTER = {("glass", "glass"): Interaction(0.5, 0.3), ("glass", "steel"): Interaction(0.5, MU),
         ("steel", "steel"): Interaction(0.5, 0.5)}
ASP = "wall_asperities"


def _params(effects, amp=0.0, length=0.02, seed=0.0):
    inter = dict(INTER)
    if effects:
        inter[("glass", "steel")] = dataclasses.replace(
            INTER[("glass", "steel")],
            effects={ASP: {"asperity_amp": amp, "asperity_len": length, "asperity_seed": seed}})
    return build_contact_params(MATS, inter, effects=[ASP] if effects else [])


# ---- asperity field statistics -----------------------------------------------------------
def test_asperity_field_has_zero_mean_unit_variance_and_its_covariance():
    """Over 4000 seeds, at points a distance l apart: mean 0 and variance 1 (to the sampling
    error of 4000 draws), and the covariance of the random-phase field, (1/N) sum_m cos(g_m .
    r / l) for the fixed wave vectors (which approaches exp(-r^2 / 2 l^2) as N grows)."""
    length = 0.03
    x0 = jnp.asarray([0.11, -0.02, 0.35])
    e = jnp.asarray([0.6, 0.8, 0.0])
    seeds = jnp.arange(4000, dtype=jnp.float64)
    f = jax.vmap(lambda s: asperity_field(jnp.stack([x0, x0 + length * e]), length, s))(seeds)
    f = np.asarray(f)
    se = 1.0 / np.sqrt(len(seeds))
    assert abs(f[:, 0].mean()) < 4 * se and abs(f[:, 1].mean()) < 4 * se
    assert abs(f[:, 0].var() - 1.0) < 6 * se  # var of a cos-sum estimate: ~ 1 / sqrt(n) scale
    exact = np.mean(np.cos(WAVES @ np.asarray(e)))
    assert abs(np.mean(f[:, 0] * f[:, 1]) - exact) < 6 * se
    # the same seed gives the same field (a member's welds do not change during a run)
    np.testing.assert_array_equal(np.asarray(asperity_field(x0, length, 7.0)),
                                  np.asarray(asperity_field(x0, length, 7.0)))
    assert N_MODES == WAVES.shape[0]


# ---- sliding on a rough wall ---------------------------------------------------------------
R = 0.01
N_SLIDE = 200  # steps: the sphere slides for ~3000


def _slide(extended: bool):
    """Four members, one sphere each, sliding at 0.5 m/s over one of two steel plates, 'rough'
    (the effect acts there: ``walls``) and 'smooth' (same material, not restricted to it):
    members 0, 1 on 'rough' (seeds 3, 11, a = 0.5), member 2 on 'smooth' (a = 0.5), member 3 on
    'rough' at a = 0; ``extended``: with the asperity effect and the drag stage (C_d = 0)
    compiled in, else the base program."""
    walls = [Wall("rough", pr.plate_z((-0.2, 0.0), (-0.1, 0.1), 0.0), "steel"),
             Wall("smooth", pr.plate_z((0.05, 0.25), (-0.1, 0.1), 0.0), "steel")]
    es = 1.0 / ((1 - 0.25**2) / 1e7 + (1 - 0.3**2) / 2e11)
    weight = 2500.0 * 4 / 3 * np.pi * R**3 * G
    d0 = (weight / (4 / 3 * es * np.sqrt(R))) ** (2 / 3)  # static Hertz overlap
    xs = (-0.13, -0.07, 0.15, -0.1)
    members = [pellets(np.array([[x, 0.013, R - d0]]), np.array([R]), "glass") for x in xs]
    for m in members:
        m.vel[:] = (0.5, 0.2, 0.0)
    effects = (EffectChoice(ASP, ("wall",), ("rough",)),) if extended else ()
    cfg = SimConfig(dt=1e-5, force_dt=True, dtype="float64", skin=2e-3, max_overlap=0.3,
                    effects=effects)
    plist = [_params(extended, a, 0.02, seed)
             for a, seed in ((0.5, 3.0), (0.5, 11.0), (0.5, 3.0), (0.0, 3.0))]
    model, body, info = build(MATS, INTER, walls, members, cfg, member_params=plist,
                              member_drag=[0.0] * 4 if extended else None)
    sim = Simulation(model, body, info)
    return sim, sim.advance(N_SLIDE), weight


@pytest.fixture(scope="module")
def sliding():
    return _slide(True)


def test_asperities_scale_the_sliding_friction_by_the_field_at_the_contact(sliding):
    """The sphere slides (its spring saturates in the first steps): the wall force's tangential
    part over its normal part is mu (1 + a f(x_c)) on the rough wall, at the contact point x_c
    under the sphere, for the member's own seed; mu exactly on the smooth wall of the same
    material, and at a = 0."""
    _, state, weight = sliding
    mass = 2500.0 * 4 / 3 * np.pi * R**3
    f = np.asarray(state.force)[:, 0] - mass * np.asarray([0.0, 0.0, -G])  # contact only
    ratio = np.hypot(f[:, 0], f[:, 1]) / f[:, 2]
    x = np.asarray(state.sphere_pos)[:, 0]
    point = x * np.array([1.0, 1.0, 0.0])  # the plate's closest point, z = 0
    for b, seed in ((0, 3.0), (1, 11.0)):
        field = float(asperity_field(jnp.asarray(point[b]), 0.02, seed))
        np.testing.assert_allclose(ratio[b], MU * (1 + 0.5 * field), rtol=1e-9)
        assert abs(field) > 0.05  # the check is not vacuous
    assert ratio[0] != pytest.approx(ratio[1], rel=1e-3)  # two seeds, two friction maps
    np.testing.assert_allclose(ratio[2:], MU, rtol=1e-12)
    assert np.all(f[:, 2] > 0.5 * weight)  # in contact all along


# ---- air drag --------------------------------------------------------------------------------
def test_sphere_falling_with_air_drag_follows_the_analytic_velocity():
    """A sphere falling from rest with quadratic drag: v(t) = v_t tanh(g t / v_t), v_t =
    sqrt(2 m g / (rho C_d A)). The step evaluates the drag at the half-kicked velocity, a
    first-order error in dt: halving dt halves the largest deviation, and at dt = 1 ms that
    deviation stays below g dt (the velocity the drag lags by, at most, over half a step times
    two). C_d = 0 is free fall, v = -g t to rounding."""
    r, rho_s, cd = 0.01, 100.0, 0.8
    mats = [Material("light", rho_s, 1e7, 0.25)]
    inter = {("light", "light"): Interaction(0.5, 0.3)}
    members = [pellets(np.array([[0.5 * k, 0.0, 0.0]]), np.array([r]), "light")
               for k in range(3)]
    # a domain deep enough that the sphere is not lost below it (``step.live``)
    cfg = SimConfig(dt=1e-3, force_dt=True, dtype="float64", gravity=(0.0, 0.0, -G),
                    domain=((-0.5, -0.5, -8.0), (1.5, 0.5, 0.5)))
    model, body, info = build(mats, inter, [], members, cfg, member_drag=[cd, cd, 0.0])
    sim = Simulation(model, body, info)
    dts = jnp.asarray([1e-3, 5e-4, 1e-3])
    m = dataclasses.replace(sim.model, dt=dts)
    n = 1200
    _, trace = jax.jit(lambda mm, s: rollout(mm, s, sim.nl_fns, n,
                                             lambda _, st: (st.t, st.vel[0, 2])))(m, sim.state)
    t, vz = (np.asarray(a) for a in trace)
    mass = rho_s * 4 / 3 * np.pi * r**3
    vt = np.sqrt(2 * mass * G / (1.2 * cd * np.pi * r * r))
    err = np.abs(-vz - vt * np.tanh(G * t / vt))
    assert t[-1, 0] > 1.5 * vt / G  # well into the approach to v_t
    assert err[:, 0].max() < G * 1e-3
    assert 0.4 < err[:, 1].max() / err[:, 0].max() < 0.6  # first order in dt
    np.testing.assert_allclose(-vz[:, 2], G * t[:, 2], rtol=1e-12)


# ---- neutral values: the base model bit for bit --------------------------------------------
@pytest.fixture(scope="module")
def sliding_base():
    """The sliding members of ``sliding`` in the base program (no effect, no drag stage)."""
    return _slide(False)


# the dynamics of a member; the rebuild bookkeeping (neighbour-list references, when a rebuild
# happened) follows batch-wide decisions, which the members where the effects act change
DYNAMICS = ("t", "step", "pos", "quat", "vel", "angmom", "force", "torque", "sphere_pos",
            "status")


def _leaves(state, b):
    return {k: np.asarray(getattr(state, k))[b] for k in DYNAMICS}


def test_neutral_asperities_and_drag_give_the_base_model_bit_for_bit(sliding, sliding_base):
    """With the asperity effect and the drag stage (C_d = 0) compiled in, the member at a = 0
    and the one on the wall the effect is not restricted to equal the base program's bit for
    bit after 200 sliding steps, the dynamics and the tangential spring history; the
    members at a = 0.5 on the rough wall differ (the effect acts)."""
    _, state, _ = sliding
    _, base, _ = sliding_base
    for b in (2, 3):
        got, want = _leaves(state, b), _leaves(base, b)
        assert got.keys() == want.keys()
        for k in want:
            np.testing.assert_array_equal(got[k], want[k], err_msg=f"member {b}: {k}")
        np.testing.assert_array_equal(np.asarray(state.wall_hist["tangential"]["xi"])[b],
                                      np.asarray(base.wall_hist["tangential"]["xi"])[b])
    for b in (0, 1):
        assert not np.array_equal(np.asarray(state.vel)[b], np.asarray(base.vel)[b])


def test_members_of_one_batch_open_their_valves_each_at_its_own_pace():
    """Two members, one frictionless sphere each at rest on the same valve plate (x from -0.05
    to 0.05 m), centre at x_s = -0.02 m: member 0's valve is removed at t_open, and its sphere
    falls freely, z0 - g (t - t_open)^2 / 2; member 1's valve slides out in +x at v = 0.3 m/s
    (``build``'s ``wall_motion``), and its sphere stays where it is, at rest, until the
    valve's trailing edge reaches it, at t_open + (x_s + 0.05) / v, then drops."""
    t_open, v, xs = 0.01, 0.3, -0.02
    inter = {k: dataclasses.replace(i, friction=0.0) for k, i in INTER.items()}
    walls = [Wall("valve", pr.plate_z((-0.05, 0.05), (-0.05, 0.05), 0.0), "steel")]
    es = 1.0 / ((1 - 0.25**2) / 1e7 + (1 - 0.3**2) / 2e11)
    d0 = (2500.0 * 4 / 3 * np.pi * R**3 * G / (4 / 3 * es * np.sqrt(R))) ** (2 / 3)
    z0 = R - d0  # the static Hertz overlap: at rest from the start
    members = [pellets(np.array([[xs, 0.0, z0]]), np.array([R]), "glass") for _ in range(2)]
    motion = [{"valve": {"remove_at": t_open}},
              {"valve": {"velocity": (v, 0.0, 0.0), "move_from": t_open,
                         "move_until": t_open + 0.1 / v, "remove_at": t_open + 0.1 / v}}]
    cfg = SimConfig(dt=1e-4, force_dt=True, dtype="float64", gravity=(0.0, 0.0, -G),
                    domain=((-0.2, -0.2, -1.0), (0.3, 0.2, 0.1)))
    sim = Simulation(*build(MATS, inter, walls, members, cfg, wall_motion=motion))
    _, trace = jax.jit(lambda m, s: rollout(m, s, sim.nl_fns, 1800, lambda _, st: (
        st.t, st.pos[0])))(sim.model, sim.state)
    t, pos = (np.asarray(a) for a in trace)
    t, x, z = t[:, 0], pos[..., 0], pos[..., 2]
    fall = (t > t_open + 1e-9) & (t < t_open + 0.06)
    np.testing.assert_allclose(z[fall, 0], z0 - G * (t[fall] - t_open) ** 2 / 2, rtol=0,
                               atol=G * 1e-4 * 0.06)
    reach = t_open + (xs + 0.05) / v
    held = t < reach - 0.01  # the trailing edge 3 mm short of the centre
    assert np.abs(z[held, 1] - z0).max() < 1e-7 and np.abs(x[held, 1] - xs).max() < 1e-9
    assert z[t > reach + 0.05, 1].max() < z0 - 1e-3
    assert z[(t > t_open + 0.01) & held, 0].max() < z0 - 1e-4  # member 0 was long gone
