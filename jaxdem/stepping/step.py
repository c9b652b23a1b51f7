"""One time step for a whole batch, as a recipe of (model, state) -> state stages.

    verlet: kick(1/2) -> drift -> spheres -> [rebuild] -> forces -> kick(1/2) -> status
    euler:  forces -> kick(1) -> drift -> spheres -> [rebuild] -> status

Every stage is written for one member and vmapped, except the rebuild decision, which is
taken once for the batch so that the vmapped rebuild sits under a real ``lax.cond``.

A member whose lists were never built (``n_rebuilds == 0``: as allocated) is started, not
moved: its step builds the lists and, under Verlet, evaluates the loads of its configuration
(the forces the first half kick needs), keeping its time, step count and kinematics. So the
driver starts a batch with the chunk program itself (one compiled program per layout, not a
second one for the start).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxdem.contact.law import history_inits
from jaxdem.driver import status as st
from jaxdem.model import MOTION, USAGE, Model, body_drag, body_mass
from jaxdem.pytree import replace
from jaxdem.search.neighbors import batch_needs_rebuild, max_displacement_sq, rebuild_pairs
from jaxdem.stepping.forces import (
    body_loads,
    pair_forces,
    sphere_kinematics,
    type_tables,
    wall_forces,
)
from jaxdem.stepping.integrate import drift, kick, sphere_positions
from jaxdem.walls.contacts import rebuild_walls


def live(model: Model, state) -> Model:
    """The model as this state sees it: a body past the domain (``model.bounds``) on its
    downhill side, where nothing can stop its fall, is lost and masked like padding (no loads,
    no motion, no contacts), as LIGGGHTS loses atoms that leave a fixed boundary. Otherwise a
    sphere that rolls off a catch floor falls for ever and, as the fastest sphere, forces a
    rebuild every few steps. Bodies
    that leave upwards or sideways may come back and are kept. The rule is per axis, so under
    tilted gravity a body is lost past every side gravity has a component towards (g_x < 0: the
    x-lo side too). A body whose centre enters a sink box (``model.sinks``) is lost the same way.
    """
    p = model.particles
    lo, hi = (jnp.asarray(v, state.pos.dtype)[None, :] for v in model.bounds)
    g = model.gravity[None, :]
    gone = jnp.any(((g < 0) & (state.pos < lo)) | ((g > 0) & (state.pos > hi)), axis=1)
    for box in model.sinks:  # none: the same program as before sinks existed
        s_lo, s_hi = (jnp.asarray(v, state.pos.dtype)[None, :] for v in box)
        gone = gone | jnp.all((state.pos >= s_lo) & (state.pos <= s_hi), axis=1)
    body_valid = p.body_valid & ~gone
    return replace(model, particles=replace(
        p, body_valid=body_valid, sphere_valid=p.sphere_valid & body_valid[p.sphere_body]))


def lose(model: Model, state):
    """Stop the bodies that have just left the domain or entered a sink (their velocity would
    otherwise stay)."""
    gone = ~live(model, state).particles.body_valid[:, None]
    return replace(state, vel=jnp.where(gone, 0.0, state.vel),
                   angmom=jnp.where(gone, 0.0, state.angmom))


def model_axes(model: Model) -> Model:
    """The vmap axes of a batched model: per member but the walls, of which only the groups'
    motion is per member."""
    walls = replace(jax.tree.map(lambda _: None, model.walls), **dict.fromkeys(MOTION, 0))
    return replace(model, params=0, particles=0, walls=walls, gravity=0, dt=0, drag=0)


def place_spheres(model: Model, state):
    return replace(state, sphere_pos=sphere_positions(model, state.pos, state.quat))


def compute_forces(model: Model, state):
    """Contact and gravity loads on bodies; updates histories and the overlap status."""
    model = live(model, state)
    kin = sphere_kinematics(model, state)
    tables = type_tables(model.params)
    f_p, t_p, pair_hist, ratio_p, n_p = pair_forces(model, state, kin, tables)
    f_w, t_w, keys, wall_hist, ratio_w, n_w = wall_forces(model, state, kin, tables)
    caps = model.capacities
    force, torque = body_loads(model, state, f_p + f_w, t_p + t_w)
    force = force + body_mass(model)[:, None] * model.gravity[None, :]
    if model.has_drag:  # static: a run without drag keeps its program bit for bit
        force = jnp.where(model.drag > 0, force + body_drag(model, state.vel), force)
    state = replace(state, force=force, torque=torque, pair_hist=pair_hist,
                    wall_key=keys, wall_hist=wall_hist,
                    overflow=state.overflow
                    | jnp.where(n_p > caps.evaluated(), st.OVERFLOW_CONTACTS, 0)
                    | jnp.where(n_w > caps.wall_evaluated(), st.OVERFLOW_WALL_CONTACTS, 0),
                    usage=_used(state, contacts=n_p, wall_contacts=n_w))
    (r_p, s_p), (r_w, s_w) = ratio_p, ratio_w
    sphere = jnp.where(r_p >= r_w, s_p, s_w)
    bad = jnp.maximum(r_p, r_w) > model.max_overlap
    return _fail(state, bad, st.OVERLAP, model.particles.sphere_body[sphere])


def _fail(state, cond, code, particle):
    first = cond & (state.status == st.OK)
    return replace(
        state,
        status=jnp.where(first, code, state.status),
        # the step that produced it (1-based: the state after it has t = step * dt)
        status_step=jnp.where(first, state.step + 1, state.status_step),
        status_particle=jnp.where(first, particle, state.status_particle).astype(jnp.int32),
    )


def check_finite(model: Model, state):
    ok = jnp.isfinite(state.pos).all(axis=1) & jnp.isfinite(state.vel).all(axis=1)
    ok = ok | ~model.particles.body_valid
    return _fail(state, ~jnp.all(ok), st.NONFINITE, jnp.argmin(ok))


def rebuild(model: Model, state, nl_fns):
    """Rebuild one member's pair and wall lists (positions as they are now)."""
    model = live(model, state)
    caps = model.capacities
    nbrs, pair_i, pair_j, pair_hist, f1, n_pairs = rebuild_pairs(
        nl_fns, state, model.particles, model.cell_origin, model.skin, caps.pairs,
        history_inits(model.law, "pair"))
    ws, wt, wsh, wk, wall_hist, wf, f2, (n_rows, n_slots, n_filled) = rebuild_walls(
        model.walls, state, model.particles, model.skin, caps.wall_rows, caps.wall_slots,
        caps.wall_listed(), history_inits(model.law, "wall"))
    return replace(
        state, nbrs=nbrs, pair_i=pair_i, pair_j=pair_j, pair_hist=pair_hist,
        wall_sphere=ws, wall_tri=wt, wall_share=wsh, wall_key=wk, wall_hist=wall_hist,
        wall_flat=wf, ref_pos=state.sphere_pos, ref_wall_disp=model.walls.displacement(state.t),
        n_rebuilds=state.n_rebuilds + 1, overflow=state.overflow | f1 | f2,
        usage=_used(state, pairs=n_pairs, wall_rows=n_rows, wall_slots=n_slots,
                    wall_candidates=n_filled),
    )


def _used(state, **counts):
    """``state.usage`` with the named buffers (``model.USAGE``) raised to ``counts``."""
    usage = state.usage
    for k, c in counts.items():
        i = USAGE.index(k)
        usage = usage.at[i].max(jnp.asarray(c, jnp.int32))
    return usage


def _displacements(model: Model, state):
    d_s = max_displacement_sq(state.sphere_pos, state.ref_pos, model.particles.sphere_valid)
    d_w = jnp.sum((model.walls.displacement(state.t) - state.ref_wall_disp) ** 2, axis=-1)
    return d_s, jnp.max(d_w, initial=0.0)


def make_batched_step(model: Model, nl_fns):
    """A function (model_b, state_b) -> state_b advancing every member by one dt."""
    axes = model_axes(model)
    # every stage sees the live model: lost bodies are padding from the step they leave
    vm = lambda f: jax.vmap(lambda m, s: f(live(m, s), s), in_axes=(axes, 0))  # noqa: E731
    v_place, v_forces, v_finite = vm(place_spheres), vm(compute_forces), vm(check_finite)
    v_rebuild = vm(lambda m, s: rebuild(m, s, nl_fns))
    v_disp = vm(_displacements)

    def maybe_rebuild(model_b, state_b, fresh):
        d_s, d_w = v_disp(model_b, state_b)
        need = batch_needs_rebuild(d_s, d_w, state_b.status == st.OK, model.skin)
        return jax.lax.cond(need | jnp.any(fresh), v_rebuild, lambda m, s: s, model_b, state_b)

    def advance(state_b, fresh):
        return replace(state_b, step=state_b.step + jnp.where(fresh, 0, 1))

    if model.integrator == "verlet":
        def step(model_b, state_b):
            fresh = state_b.n_rebuilds == 0
            moved = vm(lambda m, s: lose(m, drift(m, kick(m, s, 0.5))))(model_b, state_b)
            state_b = maybe_rebuild(model_b, v_place(model_b, unmoved(fresh, state_b, moved)),
                                    fresh)
            loaded = v_forces(model_b, state_b)
            kicked = vm(lambda m, s: kick(m, s, 0.5))(model_b, loaded)
            return advance(v_finite(model_b, unmoved(fresh, loaded, kicked)), fresh)
    else:
        def step(model_b, state_b):
            fresh = state_b.n_rebuilds == 0
            moved = vm(lambda m, s: lose(m, drift(m, kick(m, s, 1.0))))(
                model_b, v_forces(model_b, state_b))
            state_b = maybe_rebuild(model_b, v_place(model_b, unmoved(fresh, state_b, moved)),
                                    fresh)
            return advance(v_finite(model_b, state_b), fresh)
    return step


def unmoved(fresh, before, after):
    """``after`` with the kinematics (time, poses, velocities) of ``before`` for the members
    where ``fresh`` [B] is set."""
    def pick(a, b):
        return jnp.where(fresh.reshape(fresh.shape + (1,) * (a.ndim - 1)), a, b)

    return replace(after, **{k: pick(getattr(before, k), getattr(after, k))
                             for k in ("t", "pos", "quat", "vel", "angmom")})
