"""Velocity-dependent restitution, an effect (``registry``).

e(v) = clip(e0 (v_imp / v_ref)^(-k), e_min, 1), with e0 the pair's restitution and v_imp the
normal approach speed at first touch, kept in the contact's history so that the damping of one
contact does not change while it lasts. k = 0 gives the base law; k > 0 makes slow impacts more
elastic than fast ones, as measured for most granular materials (a power law in the impact speed
is the usual fit). The damping follows from e(v) as from e0 (the pair's ``restitution`` and
``beta`` are both replaced, so either tangential law sees it).
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxdem.contact.registry import Entry, HistoryLeaf, Param, register
from jaxdem.pytree import replace
from jaxdem.setup.materials import damping_beta

NAME = "velocity_restitution"
_V_FLOOR = 1e-9  # [m/s] a contact that forms at rest stores this: "touched", e clipped to 1


def velocity_restitution(props, c, history, dt):
    p = props.effects[NAME]
    v_n = jnp.dot(c.v_rel, c.normal)  # > 0 approaching
    stored = history["v_imp"]
    v_imp = jnp.where(stored > 0, stored, jnp.maximum(v_n, _V_FLOOR))
    e = jnp.clip(props.restitution * (v_imp / p["v_ref"]) ** (-p["k_e"]), p["e_min"], 1.0)
    return replace(props, restitution=e, beta=damping_beta(e)), {"v_imp": v_imp}


register(Entry(
    NAME, "effect", velocity_restitution,
    params=(Param("k_e", "1", 0.0, 0.0, 2.0, doc="exponent of the impact speed"),
            Param("v_ref", "m/s", 1.0, 0.0, 1e3, low_open=True,
                  doc="impact speed at which e = e0"),
            Param("e_min", "1", 0.01, 0.0, 1.0, low_open=True, doc="lower bound of e(v)")),
    history=(HistoryLeaf("v_imp", (), 0.0),),
    doc="restitution falling with the impact speed: e0 (v_imp / v_ref)^(-k_e)"))
