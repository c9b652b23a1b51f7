"""The State: what changes every step, as a pytree (one per batch member)."""

from __future__ import annotations

import jax.numpy as jnp

from jaxdem.pytree import pytree_dataclass


@pytree_dataclass
class State:
    t: jnp.ndarray  # scalar simulated time
    step: jnp.ndarray  # scalar int
    # bodies [Nb]
    pos: jnp.ndarray  # [Nb, 3] centre of mass
    quat: jnp.ndarray  # [Nb, 4] orientation (w, x, y, z), body -> world
    vel: jnp.ndarray  # [Nb, 3]
    angmom: jnp.ndarray  # [Nb, 3] angular momentum about the COM, world frame
    force: jnp.ndarray  # [Nb, 3] contact + gravity force of the last evaluation
    torque: jnp.ndarray  # [Nb, 3]
    # spheres [S]
    sphere_pos: jnp.ndarray  # [S, 3]
    nbrs: object  # jax_md NeighborList (Dense) over sphere_pos - cell_origin, or classes.ClassLists
    pair_i: jnp.ndarray  # [P] owner sphere of each candidate pair (sorted), S = empty slot
    pair_j: jnp.ndarray  # [P] the other sphere (j > i, except fine-coarse pairs of ClassLists)
    # per-contact history of the selected laws and effects ({key: {leaf: [P, ...]}}, see
    # contact.registry), e.g. "tangential"/"xi" [P, 3] displacement of i relative to j,
    # "rolling"/"m" [P, 3] rolling spring torque on i
    pair_hist: dict
    # near-wall spheres [M]
    wall_sphere: jnp.ndarray  # [M] sphere index, S = empty row
    wall_tri: jnp.ndarray  # [M, Kw] candidate triangle, T = empty slot
    wall_share: jnp.ndarray  # [M, Kw, Kw] vertex bits slot k shares with slot j (rebuild time)
    wall_key: jnp.ndarray  # [M, Kw] patch id of the contact whose history the slot holds, -1 none
    wall_hist: dict  # {key: {leaf: [M, Kw, ...]}}, as pair_hist
    wall_flat: jnp.ndarray  # [F] the filled slots (row * Kw + slot) in row order, M * Kw = none
    # rebuild bookkeeping
    ref_pos: jnp.ndarray  # [S, 3] sphere positions at the last rebuild
    ref_wall_disp: jnp.ndarray  # [G, 3] wall group displacements at the last rebuild
    n_rebuilds: jnp.ndarray  # scalar int
    overflow: jnp.ndarray  # scalar int bit flags (status.OVERFLOW_*), sticky
    usage: jnp.ndarray  # [6] int: the most each buffer has had to hold (model.USAGE order)
    # status (see status.py)
    status: jnp.ndarray  # scalar int
    status_step: jnp.ndarray  # scalar int, first failing step (-1 none)
    status_particle: jnp.ndarray  # scalar int, the body that failed (-1 none)
    key: jnp.ndarray  # PRNG key of this member
