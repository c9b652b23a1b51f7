"""Differentiability (issue 2 section 7.10): jax.grad of short rollouts against central finite
differences (2 %), float64, with respect to restitution e, sliding friction mu_s and rolling
friction mu_r.

One batch holds every evaluation: for each of two problems (an oblique impact on a plane:
rebound apex height and spin; a three-sphere collision: final kinetic energy) the base
parameters and the six +-h perturbations are members, so the forward pass gives the finite
differences and its reverse pass (one vjp, vmapped over the three outcomes) the gradients.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import vhelpers as vh

from jaxdem.model import body_inertia, body_mass
from jaxdem.setup.particles import pellets
from jaxdem.stepping.rollout import rollout
from jaxdem.stepping.rotation import angular_velocity
from jaxdem.walls import primitives as pr
from jaxdem.walls.geometry import Wall

R = 0.01
BALL = dict(density=2500.0, youngs=1.0e8, poisson=0.3)
G = 9.81
BASE = dict(e=0.5, mu=0.3, mr=0.1)
# Finite-difference step, relative to the parameter. It must be small: where a contact passes
# from sliding to sticking, the discrete map has jumps (the tangential dashpot is off while
# sliding, on while sticking, as in LIGGGHTS), so the outcome is only piecewise smooth. For
# the spin after the partial-slip impact below, central differences in mu give -11.6, 20.4,
# 11.4 and 8.0098 for steps 1e-2, 1e-3, 1e-4 and 1e-5, against the gradient 8.0098.
REL_H = 1e-5
N_STEPS = 500
VARIANTS = [("base", 0.0)] + [(k, s) for k in ("e", "mu", "mr") for s in (+1.0, -1.0)]
V_N = 0.5
_M = vh.sphere_mass(BALL, R)
TC = vh.hertz_duration(_M, R, vh.e_star(BALL, vh.RIGID), V_N)
DT = TC / 200


def _values(key, sign):
    v = dict(BASE)
    if key != "base":
        v[key] = v[key] * (1 + sign * REL_H)
    return v


def _oblique():
    gap = 5 * DT * V_N
    return pellets([[0, 0, R + gap]], R, "ball", velocities=[[V_N, 0, -V_N]],
                   angular_velocities=[[0, -10.0, 0]])


def _cluster():
    gap = 5 * DT * V_N
    d = 2 * R + gap
    pos = [[0, 0, 0.5], [-d, 0.2 * R, 0.5], [d * np.cos(0.3), d * np.sin(0.3), 0.5]]
    vel = [[0, 0, 0], [V_N / 2, 0, 0], [-V_N / 2 * np.cos(0.3), -V_N / 2 * np.sin(0.3), 0.05]]
    return pellets(pos, R, "ball", velocities=vel,
                   angular_velocities=[[0, 0, 20.0], [5.0, -8.0, 0], [0, 12.0, -3.0]])


MATS = {"ball": BALL, "wall": vh.RIGID}


def _params(v):
    it = vh.inter(v["e"], v["mu"], v["mr"])
    return vh.params(MATS, {("ball", "ball"): it, ("ball", "wall"): it})


@pytest.fixture(scope="module")
def outcomes_fn():
    """(outcomes, p0): outcomes(p, checkpoint_every) -> ([B, 3] outcomes, overflow flags)."""
    members = [_oblique()] * len(VARIANTS) + [_cluster()] * len(VARIANTS)
    mp = [_params(_values(k, s)) for k, s in VARIANTS] * 2
    gravity = [[0, 0, -G]] * len(VARIANTS) + [[0, 0, 0]] * len(VARIANTS)
    base_inter = {("ball", "ball"): vh.inter(0.5, 0.3, 0.1),
                  ("ball", "wall"): vh.inter(0.5, 0.3, 0.1)}
    plate = Wall("plane", pr.plate_z((-0.2, 0.2), (-0.2, 0.2), 0.0), "wall")
    batch = vh.make_batch(MATS, base_inter, [plate], members, mp, dt_build=DT,
                          gravities=gravity, skin=2e-3, caps=(8, 4, 4), min_neighbors=4)
    model0, state0, fns = batch.model, batch.state, batch.nl_fns

    def outcomes(p, checkpoint_every=None):
        prm = dataclasses.replace(model0.params, restitution=p["e"], friction=p["mu"],
                                  rolling_friction=p["mr"])
        model = dataclasses.replace(model0, params=prm)
        final, _ = rollout(model, state0, fns, N_STEPS, checkpoint_every=checkpoint_every)
        z, vz = final.pos[:, 0, 2], final.vel[:, 0, 2]
        h = z + vz * vz / (2 * G)
        w = jax.vmap(lambda m, s: angular_velocity(s.quat, s.angmom, body_inertia(m)),
                     in_axes=(model_axes_of(model), 0))(model, final)[:, 0, 1]
        mass = jax.vmap(body_mass, in_axes=(model_axes_of(model),))(model)
        ke = 0.5 * jnp.sum(mass[:, :3] * jnp.sum(final.vel[:, :3] ** 2, -1), -1)
        inertia = jax.vmap(body_inertia, in_axes=(model_axes_of(model),))(model)
        ke = ke + 0.5 * jnp.sum(final.angmom[:, :3] ** 2 / inertia[:, :3], axis=(-1, -2))
        return jnp.stack([h, w, ke], axis=1), final.overflow

    p0 = {"e": model0.params.restitution, "mu": model0.params.friction,
          "mr": model0.params.rolling_friction}
    return outcomes, p0


def _jacobian(outcomes, p0, checkpoint_every=None):
    """The outcomes, overflow flags and the Jacobian of each outcome column (one vjp, vmapped
    over the three columns)."""
    @jax.jit
    def run(p):
        (out, overflow), vjp_fn = jax.vjp(lambda q: outcomes(q, checkpoint_every), p)
        cts = jnp.eye(3, dtype=out.dtype)[:, None, :] * jnp.ones_like(out)[None]
        zero_ov = jnp.zeros_like(overflow)
        jac = jax.vmap(lambda c: vjp_fn((c, zero_ov))[0])(cts)
        return out, overflow, jac

    out, overflow, jac = run(p0)
    assert not np.any(np.asarray(overflow))
    return np.asarray(out), jax.tree.map(np.asarray, jac)


@pytest.fixture(scope="module")
def grads(outcomes_fn):
    return _jacobian(*outcomes_fn)


def model_axes_of(model):
    from jaxdem.stepping.step import model_axes

    return model_axes(model)


CASES = [("oblique", 0, "h", "e"), ("oblique", 1, "w", "e"), ("oblique", 1, "w", "mu"),
         ("oblique", 1, "w", "mr"),
         ("cluster", 2, "ke", "e"), ("cluster", 2, "ke", "mu"), ("cluster", 2, "ke", "mr")]


@pytest.mark.parametrize("problem,col,name,key", CASES)
def test_gradient_matches_central_differences(grads, problem, col, name, key):
    out, jac = grads
    off = 0 if problem == "oblique" else len(VARIANTS)
    plus = off + VARIANTS.index((key, 1.0))
    minus = off + VARIANTS.index((key, -1.0))
    h = BASE[key] * REL_H
    fd = (out[plus, col] - out[minus, col]) / (2 * h)
    i, j = (0, 1) if problem == "oblique" else (0, 0)  # ball-wall or ball-ball entry
    g = jac[key][col, off]  # d outcome_col / d table, base member
    ad = g[i, j] + (g[j, i] if i != j else 0.0)  # the table is symmetric: both entries
    assert abs(fd) > 1e-6 * abs(out[off, col]) + 1e-12, "outcome does not depend on it"
    assert ad == pytest.approx(fd, rel=2e-2), (name, key, ad, fd)


@pytest.mark.parametrize("key", ["mu", "mr"])
def test_rebound_height_independent_of_friction(grads, key):
    """The normal contact law does not involve mu_s or mu_r, so the rebound height has zero
    derivative in both: finite differences and the gradient agree on (numerical) zero."""
    out, jac = grads
    plus, minus = VARIANTS.index((key, 1.0)), VARIANTS.index((key, -1.0))
    fd = (out[plus, 0] - out[minus, 0]) / (2 * BASE[key] * REL_H)
    g = jac[key][0, 0]
    scale = abs(out[0, 0]) / BASE[key]
    assert abs(fd) < 1e-6 * scale and abs(g[0, 1] + g[1, 0]) < 1e-9 * scale


def test_checkpointed_reverse_mode_gives_the_plain_gradient(outcomes_fn, grads):
    """Reverse mode with one kept state per 50 steps (the 500 steps recomputed in 10
    stretches in the backward pass) against keeping every step: the same outcomes and the same
    Jacobian to rounding (two programs that may sum in other orders)."""
    out, jac = grads
    out_c, jac_c = _jacobian(*outcomes_fn, checkpoint_every=50)
    np.testing.assert_allclose(out_c, out, rtol=1e-13, atol=0)
    for key in jac:  # entries of table cells no contact uses may be nan in both
        scale = np.nanmax(np.abs(jac[key]))
        np.testing.assert_allclose(jac_c[key], jac[key], rtol=0, atol=1e-12 * scale, err_msg=key)


def test_bad_checkpoint_interval_is_refused():
    from jaxdem.stepping import rollout as ro

    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match=rf"checkpoint_every = {bad!r}: must be an int"):
            ro.rollout(None, None, None, 10, checkpoint_every=bad)
