"""Standard time series, each a function of one member (model, state) -> scalar.

A custom observer is any such function (``Simulation.run(observers={name: f})``, vmapped and
jitted there). It should read the bodies through ``bodies(model, state)``, the public set of
per-body quantities below; the fields of ``State`` and ``Model`` are internal and may change::

    def mean_spin(model, state):
        b = bodies(model, state)
        w = jnp.linalg.norm(b.angvel, axis=1)
        return jnp.sum(jnp.where(b.valid, w, 0.0)) / jnp.maximum(jnp.sum(b.valid), 1)
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxdem.model import Model, body_inertia, body_mass
from jaxdem.pytree import pytree_dataclass
from jaxdem.stepping.rotation import angular_velocity


@pytree_dataclass
class Bodies:
    """Per-body quantities of one member [Nb, ...]: SI units, world frame. Arrays are padded to
    the batch's largest member; padded entries have ``valid`` and ``lost`` both False."""

    pos: jnp.ndarray  # [Nb, 3] centre of mass
    quat: jnp.ndarray  # [Nb, 4] orientation (w, x, y, z), body -> world
    vel: jnp.ndarray  # [Nb, 3] velocity of the centre of mass
    angvel: jnp.ndarray  # [Nb, 3] angular velocity
    mass: jnp.ndarray  # [Nb]
    inertia: jnp.ndarray  # [Nb, 3] principal moments of inertia (body frame)
    volume: jnp.ndarray  # [Nb]
    radius: jnp.ndarray  # [Nb] volume-equivalent radius (a pellet's radius)
    material: jnp.ndarray  # [Nb] int: index in the scenario's [[materials]] order
    valid: jnp.ndarray  # [Nb] bool: a real body, still simulated
    lost: jnp.ndarray  # [Nb] bool: a real body lost past the domain or in a sink


def bodies(model: Model, state) -> Bodies:
    """The public per-body quantities of one member (see ``Bodies``)."""
    from jaxdem.stepping.step import live

    p = model.particles
    inertia = body_inertia(model)
    valid = live(model, state).particles.body_valid
    return Bodies(pos=state.pos, quat=state.quat, vel=state.vel,
                  angvel=angular_velocity(state.quat, state.angmom, inertia),
                  mass=body_mass(model), inertia=inertia, volume=p.volume,
                  radius=jnp.cbrt(0.75 / jnp.pi * p.volume), material=p.body_material,
                  valid=valid, lost=p.body_valid & ~valid)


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
    """Bodies that have left the domain or entered a sink (``step.live``): frozen, out of every
    contact."""
    from jaxdem.stepping.step import live

    return jnp.sum(model.particles.body_valid & ~live(model, state).particles.body_valid)


SERIES = {"max_z": max_z, "mean_z": mean_z, "kinetic_energy": kinetic_energy,
          "potential_energy": potential_energy, "n_contacts": n_contacts,
          "n_lost": n_lost}

