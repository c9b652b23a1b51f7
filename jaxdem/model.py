"""The Model: everything fixed for a run (MJX/Brax style), as pytrees.

* ``Particles`` (per batch member): spheres and the rigid bodies they belong to. A pellet is a
  one-sphere body; a sinter clump is a body of many spheres. Body mass and inertia are
  computed from the material density inside the kernel, so density is differentiable.
* ``WallArrays`` (shared by the batch): triangles, their features and the candidate grids; only
  the motion of each group (velocity, moving window, removal time) is per member, so that
  members of one batch may open their valves differently.
* ``Model``: contact parameters (per member), particles, walls, gravity, dt, air drag, and static
  configuration (contact law, integrator, skin, capacities).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp

from jaxdem.contact.law import ContactLaw
from jaxdem.pytree import pytree_dataclass, replace, static
from jaxdem.setup.materials import ContactParams

INTEGRATORS = ("verlet", "euler")


@pytree_dataclass
class Particles:
    """S spheres in Nb bodies (padded entries have valid = False)."""

    radius: jnp.ndarray  # [S]
    sphere_material: jnp.ndarray  # [S] int
    sphere_body: jnp.ndarray  # [S] int, index of the owning body
    offset: jnp.ndarray  # [S, 3] sphere centre in the body frame
    sphere_valid: jnp.ndarray  # [S] bool
    volume: jnp.ndarray  # [Nb] body volume (of the sphere union for clumps)
    inertia_unit: jnp.ndarray  # [Nb, 3] principal moments per unit density
    body_material: jnp.ndarray  # [Nb] int
    body_valid: jnp.ndarray  # [Nb] bool
    body_kind: jnp.ndarray  # [Nb] int: 0 pellet (sphere), k >= 1 clump template k - 1

    @property
    def n_spheres(self) -> int:
        return self.radius.shape[-1]

    @property
    def n_bodies(self) -> int:
        return self.volume.shape[-1]


@pytree_dataclass
class WallArrays:
    """T triangles (index T is a dummy), G motion groups, and the candidate grid table.

    The motion fields (``MOTION``) carry a leading member axis in the batched model (the
    vmap over members strips it); everything else is shared."""

    tri: jnp.ndarray  # [T + 1, 3, 3] vertices at t = 0
    tri_verts: jnp.ndarray  # [T + 1, 3] global vertex ids
    tri_group: jnp.ndarray  # [T + 1]
    tri_material: jnp.ndarray  # [T + 1]
    tri_patch: jnp.ndarray  # [T + 1]
    tri_tags: jnp.ndarray  # [T + 1] int: bit k set where law effect k (wall-restricted) acts
    velocity: jnp.ndarray  # [G, 3] (batched: [M, G, 3])
    move_from: jnp.ndarray  # [G] (batched: [M, G])
    move_until: jnp.ndarray  # [G]
    remove_at: jnp.ndarray  # [G]
    grid_origin: jnp.ndarray  # [G, 3]
    grid_inv_cell: jnp.ndarray  # [G]
    grid_table: jnp.ndarray  # [cells + 1, cap]
    grid_dims: tuple = static()
    grid_offsets: tuple = static()

    @property
    def n_tri(self) -> int:
        return self.tri.shape[0] - 1

    @property
    def n_groups(self) -> int:
        return len(self.grid_dims)

    def displacement(self, t):
        """[G, 3] translation of each group at time t ([M, G, 3] batched)."""
        moving = jnp.clip(t, self.move_from, self.move_until) - self.move_from
        return self.velocity * moving[..., None]

    def of_member(self, b: int) -> WallArrays:
        """Member ``b``'s walls (the motion fields without the member axis) of a batched model."""
        return replace(self, **{k: getattr(self, k)[b] for k in MOTION})

    def active(self, t):
        """[G] bool: the group still exists at time t ([M, G] batched)."""
        return t < self.remove_at


MOTION = ("velocity", "move_from", "move_until", "remove_at")  # WallArrays' per-member fields

USAGE = ("pairs", "wall_rows", "wall_slots", "contacts", "wall_contacts",
         "wall_candidates")  # State.usage order


@dataclass(frozen=True)
class Capacities:
    """Static buffer sizes of the contact lists; grown by the driver on overflow."""

    pairs: int  # P: sphere-sphere candidate pairs (half list)
    wall_rows: int  # M: spheres near a wall
    wall_slots: int  # Kw: candidate triangles per near-wall sphere
    contacts: int | None = None  # K: touching pairs evaluated per step (None: all P)
    wall_contacts: int | None = None  # touching wall slots evaluated per step (None: all)
    wall_candidates: int | None = None  # F: filled wall slots over all rows (None: M * Kw)

    def grown(self, flags: int, usage=None, n_spheres: int | None = None,
              factor: float = 1.5, near_full: float = 0.95) -> Capacities:
        """The capacities after an overflow of the buffers named in ``flags``.

        usage: the most each buffer has had to hold (``State.usage``, order ``USAGE``), or
        None. An overflowed buffer grows to ``factor`` x the larger of its size and its need;
        any other buffer past ``near_full`` of its size grows with it (wall slots excepted),
        since the growth recompiles anyway (a filling hopper overflows wall rows, wall contacts
        and pair contacts one after the other: one recompile each before). n_spheres bounds
        the wall rows (one per sphere at most)."""
        from jaxdem.driver.status import (
            OVERFLOW_CONTACTS,
            OVERFLOW_PAIRS,
            OVERFLOW_WALL_CANDIDATES,
            OVERFLOW_WALL_CONTACTS,
            OVERFLOW_WALL_ROWS,
            OVERFLOW_WALL_SLOTS,
        )

        bits = (OVERFLOW_PAIRS, OVERFLOW_WALL_ROWS, OVERFLOW_WALL_SLOTS, OVERFLOW_CONTACTS,
                OVERFLOW_WALL_CONTACTS, OVERFLOW_WALL_CANDIDATES)
        new = {}
        for k, (name, bit) in enumerate(zip(USAGE, bits)):
            size = new[name] = getattr(self, name)
            need = 0 if usage is None else int(usage[k])
            # a full row of wall slots is a sphere in a corner, the usual state: no growth
            along = name != "wall_slots" and flags and need > near_full * (size or 0)
            if size is not None and (flags & bit or along):
                new[name] = int(max(size, need) * factor) + 2
                if name == "wall_rows" and n_spheres is not None:
                    new[name] = min(new[name], max(n_spheres, size))
        return Capacities(**new)

    def evaluated(self) -> int:
        """How many pair slots the contact law runs on each step."""
        return self.pairs if self.contacts is None else min(self.contacts, self.pairs)

    def wall_listed(self) -> int:
        """How many wall slots get their closest point each step (the filled ones, packed)."""
        slots = self.wall_rows * self.wall_slots
        return slots if self.wall_candidates is None else min(self.wall_candidates, slots)

    def wall_evaluated(self) -> int:
        """How many wall slots the contact law runs on each step."""
        slots = self.wall_listed()
        return slots if self.wall_contacts is None else min(self.wall_contacts, slots)


@pytree_dataclass
class Model:
    params: ContactParams  # per member
    particles: Particles  # per member
    walls: WallArrays  # shared
    gravity: jnp.ndarray  # [3]
    dt: jnp.ndarray  # scalar
    # 1/2 rho_air C_d [kg/m^3] per member: the air drag -drag A |v| v on every body (A = pi
    # r_eq^2); read only when ``has_drag`` (a run without drag compiles no drag stage)
    drag: jnp.ndarray
    law: ContactLaw = static()
    integrator: str = static()
    skin: float = static()
    capacities: Capacities = static()
    has_clumps: bool = static()
    max_overlap: float = static()  # status OVERLAP above this fraction of the smaller radius
    cell_origin: tuple = static()  # lower corner of the jax-md cell-list box
    cell_box: tuple = static()  # its size
    bounds: tuple = static()  # (lo, hi) of the domain; a body that leaves it is lost
    sinks: tuple = static(())  # ((lo, hi), ...) removal boxes; a body that enters one is lost
    has_drag: bool = static(False)


def body_mass(model: Model):
    """[Nb] masses from the material density (differentiable in density)."""
    p = model.particles
    return model.params.density[p.body_material] * p.volume


def body_drag(model: Model, vel):
    """[Nb, 3] quadratic air drag -1/2 rho_air C_d A |v| v (A of the volume-equivalent sphere;
    a clump's tumbling cross-section is not resolved). Exactly the input force where C_d = 0."""
    r_eq = (0.75 / jnp.pi * model.particles.volume) ** (1.0 / 3.0)
    speed = jnp.sqrt(jnp.sum(vel * vel, axis=-1))
    return -(model.drag * jnp.pi * r_eq * r_eq * speed)[:, None] * vel


def body_inertia(model: Model):
    """[Nb, 3] principal moments."""
    p = model.particles
    return model.params.density[p.body_material][:, None] * p.inertia_unit
