"""The contact law of one contact, composed from registry entries (``registry``).

``ContactLaw`` is static configuration (hashable: changing it recompiles): which tangential
law, which rolling model, which effects on which contact kinds. ``Contacts`` is the pytree the
pipeline passes between its stages (geometry -> law -> scatter): one row per contact, pairs
and wall contacts alike. :func:`contact_loads` is written for one row and vmapped by the
driver.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxdem.contact import registry as reg
from jaxdem.contact.registry import EffectChoice
from jaxdem.pytree import pytree_dataclass


@pytree_dataclass
class PairProps:
    """Effective properties of one contact (scalars; vmapped by the caller)."""

    e_eff: jnp.ndarray  # E*
    g_eff: jnp.ndarray  # G*
    r_eff: jnp.ndarray  # R*
    m_eff: jnp.ndarray  # m*
    beta: jnp.ndarray  # from the restitution coefficient
    restitution: jnp.ndarray  # e0 of the pair (effects that change the damping start from it)
    friction: jnp.ndarray  # mu_s
    rolling_friction: jnp.ndarray  # mu_r
    rolling_damping: jnp.ndarray  # eta_r
    i_roll: jnp.ndarray  # inertia about the contact point, for the rolling dashpot
    effects: dict  # {effect: {param: value}} of the selected effects, this material pair


@pytree_dataclass
class Contacts:
    """Contacts, one row each: what the geometry stage gives the law, pairs and walls alike.

    The stages (``forces``) are written for one row and vmapped over the K compacted contacts,
    so inside a law every leaf is one contact's (shapes below without the leading [K]). For
    pairs ``i`` is the owner sphere and ``j`` the other; for walls ``j`` is the triangle.
    ``valid`` rows touch and are evaluated; the others' loads and histories are discarded."""

    i: jnp.ndarray  # [K] int
    j: jnp.ndarray  # [K] int
    valid: jnp.ndarray  # [K] bool
    normal: jnp.ndarray  # [K, 3] unit, from i towards j (or the wall)
    overlap: jnp.ndarray  # [K]
    v_rel: jnp.ndarray  # [K, 3] contact-point velocity of i relative to j
    omega_rel: jnp.ndarray  # [K, 3] w_i - w_j
    arm_i: jnp.ndarray  # [K, 3] sphere i's centre to the contact point
    arm_j: jnp.ndarray  # [K, 3] sphere j's centre to the contact point (zero for walls)
    # [K, 3] the contact point: world frame for pairs, the wall group's own frame (its t = 0
    # position) for walls, so a field on a moving wall moves with it
    point: jnp.ndarray
    tags: jnp.ndarray  # [K] int: walls: the triangle's bits of wall-restricted effects
    props: PairProps  # [K] leaves
    history: dict  # {role or effect: {leaf: [K, ...]}} as before this step


@dataclass(frozen=True)
class ContactLaw:
    rolling: str = "C"
    tangential: str = "liggghts"
    effects: tuple[EffectChoice, ...] = ()

    def __post_init__(self):
        reg.lookup("rolling", self.rolling, "simulation.rolling_model")
        reg.lookup("tangential", self.tangential, "contact.tangential")
        seen = set()
        for k, e in enumerate(self.effects):
            if not isinstance(e, EffectChoice):
                raise ValueError(f"contact.effects[{k}] must be an EffectChoice, got {e!r}")
            if e.name in seen:
                raise ValueError(f"contact.effects[{k}]: effect {e.name!r} selected twice")
            seen.add(e.name)

    def wall_bits(self) -> dict[str, int]:
        """{effect: bit of ``Contacts.tags``} for the effects restricted to named walls (bit k
        for the k-th selected effect; ``WallArrays.tri_tags`` sets it on their triangles)."""
        return {e.name: k for k, e in enumerate(self.effects) if e.walls}

    def effects_on(self, kind: str) -> tuple[str, ...]:
        return tuple(e.name for e in self.effects if kind in e.kinds)

    def entries(self, kind: str) -> list[reg.Entry]:
        """The registry entries evaluated for ``kind`` contacts, in order: effects, the
        tangential law, the rolling model."""
        return ([reg.lookup("effect", n, "contact.effects") for n in self.effects_on(kind)]
                + [reg.lookup("tangential", self.tangential, "contact.tangential"),
                   reg.lookup("rolling", self.rolling, "simulation.rolling_model")])

    def history_spec(self, kind: str) -> dict[str, tuple[reg.HistoryLeaf, ...]]:
        """{history key: leaves} for ``kind`` contacts (keys: the role for the laws, the
        name for effects; entries without history are left out)."""
        out = {}
        for e in self.entries(kind):
            if e.history:
                out[e.role if e.role != "effect" else e.name] = e.history
        return out


def history_key(entry: reg.Entry) -> str:
    return entry.role if entry.role != "effect" else entry.name


def initial_history(law: ContactLaw, kind: str, lead: tuple[int, ...], dtype) -> dict:
    """The history of ``lead`` contacts before any touch (each leaf at its ``init``)."""
    return {key: {h.name: jnp.full(lead + h.shape, h.init, dtype) for h in leaves}
            for key, leaves in law.history_spec(kind).items()}


def history_inits(law: ContactLaw, kind: str) -> dict:
    """{key: {leaf: init}}: the value each history leaf holds before a touch."""
    return {key: {h.name: h.init for h in leaves}
            for key, leaves in law.history_spec(kind).items()}


def reset_history(law: ContactLaw, kind: str, history: dict, keep) -> dict:
    """Each leaf where ``keep`` [lead] holds, else its ``init`` (an open contact forgets)."""
    out = {}
    for key, leaves in law.history_spec(kind).items():
        out[key] = {}
        for h in leaves:
            v = history[key][h.name]
            out[key][h.name] = jnp.where(keep.reshape(keep.shape + (1,) * len(h.shape)), v,
                                         h.init)
    return out


def contact_loads(law: ContactLaw, kind: str, c: Contacts, dt):
    """Force and rolling torque on sphere i from one contact row, and its new history.

    Returns (force_i [3], rolling torque_i [3], history)."""
    props, history = c.props, dict(c.history)
    tangential = rolling = None
    bits = law.wall_bits() if kind == "wall" else {}
    for entry in law.entries(kind):
        key = history_key(entry)
        h = history.get(key, {})
        if entry.role == "effect":
            new_props, new_h = entry.fn(props, c, h, dt)
            if entry.name in bits:  # a wall-restricted effect: the others' walls keep the base
                on = (c.tags >> bits[entry.name]) & 1 == 1
                new_props, new_h = jax.tree.map(functools.partial(jnp.where, on),
                                                (new_props, new_h), (props, h))
            props, h = new_props, new_h
        elif entry.role == "tangential":
            force, f_n, h, k_n = entry.fn(props, c, h, dt)
            tangential = force
        else:
            rolling, h = entry.fn(props, c, k_n, f_n, h, dt)
        if h:
            history[key] = h
    return tangential, rolling, history
