"""The first State of every member: bodies as given, empty contact lists, zero histories."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxdem.contact.law import initial_history
from jaxdem.driver import status as st
from jaxdem.model import USAGE, Model
from jaxdem.stepping.rotation import rotate, rotate_inv


def contact_lists(model_b: Model, dtype) -> dict:
    """Empty pair and wall lists and zero histories, batched [B, ...], sized to
    ``model_b.capacities``: the lists of a state that was never rebuilt."""
    n_mem, s_max = model_b.particles.radius.shape
    caps = model_b.capacities
    rows, slots, n_tri = caps.wall_rows, caps.wall_slots, model_b.walls.n_tri
    full = lambda shape, v: jnp.full((n_mem, *shape), v, jnp.int32)  # noqa: E731
    return dict(
        pair_i=full((caps.pairs,), s_max), pair_j=full((caps.pairs,), s_max),
        pair_hist=initial_history(model_b.law, "pair", (n_mem, caps.pairs), dtype),
        wall_sphere=full((rows,), s_max), wall_tri=full((rows, slots), n_tri),
        wall_share=full((rows, slots, slots), 0), wall_key=full((rows, slots), -1),
        wall_hist=initial_history(model_b.law, "wall", (n_mem, rows, slots), dtype),
        wall_flat=full((caps.wall_listed(),), rows * slots))


def initial_state(model_b: Model, bodies, seeds, dtype) -> dict:
    """The batched first State (as a dict of stacked leaves) for host body descriptions."""
    g = model_b.walls.velocity.shape[-2]
    states = []
    for b, bd in enumerate(bodies):
        quat = jnp.asarray(bd["quat"], dtype)
        inertia = model_b.params.density[b][model_b.particles.body_material[b]][:, None] * \
            model_b.particles.inertia_unit[b]
        w = jnp.asarray(bd["angvel"], dtype)
        angmom = rotate(quat, inertia * rotate_inv(quat, w))
        nb = len(bd["pos"])
        z3 = jnp.zeros((nb, 3), dtype)
        states.append(dict(
            t=jnp.zeros((), dtype), step=jnp.zeros((), jnp.int32),
            pos=jnp.asarray(bd["pos"], dtype), quat=quat, vel=jnp.asarray(bd["vel"], dtype),
            angmom=angmom, force=z3, torque=z3,
            ref_wall_disp=jnp.zeros((g, 3), dtype), n_rebuilds=jnp.zeros((), jnp.int32),
            overflow=jnp.zeros((), jnp.int32), usage=jnp.zeros((len(USAGE),), jnp.int32),
            status=jnp.full((), st.OK, jnp.int32),
            status_step=jnp.full((), -1, jnp.int32), status_particle=jnp.full((), -1, jnp.int32),
            key=jax.random.PRNGKey(int(seeds[b])),
        ))
    return {**jax.tree.map(lambda *a: jnp.stack(a), *states), **contact_lists(model_b, dtype)}
