"""Standard time series, each a function of one member (model, state) -> scalar."""

from __future__ import annotations

import jax.numpy as jnp

from .model import Model, body_inertia, body_mass
from .rotation import angular_velocity


def max_z(model: Model, state):
    """Highest body centre (padded bodies excluded)."""
    return jnp.max(jnp.where(model.particles.body_valid, state.pos[:, 2], -jnp.inf))


def mean_z(model: Model, state):
    v = model.particles.body_valid
    return jnp.sum(jnp.where(v, state.pos[:, 2], 0.0)) / jnp.maximum(jnp.sum(v), 1)


def kinetic_energy(model: Model, state):
    """Translational + rotational kinetic energy of all bodies."""
    m = body_mass(model)
    inertia = body_inertia(model)
    w = angular_velocity(state.quat, state.angmom, inertia)
    e = 0.5 * m * jnp.sum(state.vel**2, axis=1) + 0.5 * jnp.sum(w * state.angmom, axis=1)
    return jnp.sum(jnp.where(model.particles.body_valid, e, 0.0))


def potential_energy(model: Model, state):
    m = body_mass(model)
    return -jnp.sum(jnp.where(model.particles.body_valid, m * (state.pos @ model.gravity), 0.0))


def n_contacts(model: Model, state):
    """Sphere-sphere pairs and sphere-wall slots in contact (non-zero history or overlap)."""
    n = model.particles.n_spheres
    i, j = jnp.minimum(state.pair_i, n - 1), jnp.minimum(state.pair_j, n - 1)
    d = jnp.linalg.norm(state.sphere_pos[i] - state.sphere_pos[j], axis=1)
    r = model.particles.radius
    pairs = jnp.sum((state.pair_j < n) & (d < r[i] + r[j]))
    return pairs + jnp.sum(state.wall_key >= 0)


def n_lost(model: Model, state):
    """Bodies that have left the domain (``step.live``): frozen, out of every contact."""
    from .step import live

    return jnp.sum(model.particles.body_valid & ~live(model, state).particles.body_valid)


SERIES = {"max_z": max_z, "mean_z": mean_z, "kinetic_energy": kinetic_energy,
          "potential_energy": potential_energy, "n_contacts": n_contacts,
          "n_lost": n_lost}

