"""Contact forces of one batch member: sphere pairs and sphere-wall slots, summed to bodies.

Pairs come from the half list, each evaluated once: its force goes to i and the opposite to
j in one scatter, so momentum balance holds by construction. Wall contacts come in rows (one
per near-wall sphere) of candidate slots; their geometry is resolved per row.

Only touching pairs and kept wall slots go through the contact law: each step compacts them
(``jnp.nonzero`` with a static size, ``Capacities.contacts`` / ``wall_contacts``), so the
candidates inside the skin cost a distance test, not the law. More touching than that sets
an overflow flag and the driver grows the buffer and redoes the chunk, as for every other
buffer. Measured on B1 in discharge (1500 spheres, 6064 pair slots of which 1408 touch,
639 wall rows): 2.5 against 3.1-3.8 ms per step before (benchmarks/RESULTS.md).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .contact.law import PairProps, contact_force
from .contact.vec import safe_norm
from .materials import damping_beta, effective_shear, effective_youngs, reduced
from .model import Model, body_inertia, body_mass
from .rotation import angular_velocity, rotate_inv
from .wall_contacts import match_history, wall_row_geometry


def sphere_kinematics(model: Model, state):
    """Per sphere: body velocity, body angular velocity, lever from body COM, body mass."""
    p = model.particles
    b = p.sphere_body
    mass = body_mass(model)
    inertia = jnp.where(p.body_valid[:, None], body_inertia(model), 1.0)
    omega = (angular_velocity(state.quat, state.angmom, inertia) if model.has_clumps
             else state.angmom / inertia[:, :1])  # spheres: isotropic, no frame change
    if not model.has_clumps:  # each sphere is its own body, centred on it
        return state.vel, omega, jnp.zeros_like(state.vel), mass
    lever = state.sphere_pos - state.pos[b]
    return state.vel[b], omega[b], lever, mass[b]


_TABLE_KEYS = ("e_eff", "g_eff", "beta", "friction", "rolling_friction", "rolling_damping")


def type_tables(params):
    """[6, M * M] effective moduli and coefficients of each type pair (row order _TABLE_KEYS),
    computed once per step, not per pair; a pair reads its column in one gather."""
    e, nu = params.youngs, params.poisson
    cols = {
        "e_eff": effective_youngs(e[:, None], nu[:, None], e[None, :], nu[None, :]),
        "g_eff": effective_shear(e[:, None], nu[:, None], e[None, :], nu[None, :]),
        "beta": damping_beta(params.restitution),
        "friction": params.friction,
        "rolling_friction": params.rolling_friction,
        "rolling_damping": params.rolling_damping,
    }
    return jnp.stack([cols[k].reshape(-1) for k in _TABLE_KEYS])


def _props(tables, mi, mj, r_eff, m_eff, i_roll):
    n_types = round(tables.shape[1] ** 0.5)
    col = tables[:, mi * n_types + mj]
    return PairProps(r_eff=r_eff, m_eff=m_eff, i_roll=i_roll,
                     **{k: col[c] for c, k in enumerate(_TABLE_KEYS)})


def _sphere_table(model: Model, state, kin):
    """[S, 11 (+10)] per-sphere data packed so each pair side is one gather: x, v, w, r, m;
    for clumps also the lever from the body centre, the body orientation and principal
    moments (effective mass)."""
    v_b, w_b, lever, m_b = kin
    cols = [state.sphere_pos, v_b, w_b, model.particles.radius[:, None], m_b[:, None]]
    if model.has_clumps:
        b = model.particles.sphere_body
        cols += [lever, state.quat[b], body_inertia(model)[b]]
    return jnp.concatenate(cols, axis=1)


def _lever(row):
    """Body centre to sphere centre of a sphere-table row (zero for a plain sphere)."""
    return row[11:14] if row.shape[0] > 11 else jnp.zeros_like(row[0:3])


def contact_mass(row, arm):
    """Effective mass of a body at a contact point along the normal.

    m_eff = 1 / (1/m + (c x n) . I^-1 (c x n)), c = lever from the COM to the contact point,
    so an eccentric clump impact has the restitution it is given (impulse theory). For a
    plain sphere c is parallel to n and m_eff = m. ``arm`` is the sphere-centre-to-contact
    vector (along n); row is a sphere-table row."""
    if row.shape[0] == 11:
        return row[10]
    lever = row[11:14] + arm
    nrm = arm / jnp.maximum(safe_norm(arm), 1e-30)
    k = rotate_inv(row[14:18], jnp.cross(lever, nrm))
    return 1.0 / (1.0 / row[10] + jnp.sum(k * k / row[18:21]))


def worst_overlap(ratio, sphere):
    """(largest overlap ratio, its sphere) over contacts: ratio [K], sphere [K] (scalars out)."""
    k = jnp.argmax(ratio)
    return ratio[k], sphere[k]


def touching_slots(table, ii, jj, valid, capacity: int):
    """The first ``capacity`` slots of the list whose spheres overlap, in slot order.

    table [S, C] (columns 0-2 centre, 9 radius), ii, jj [P] clamped sphere indices, valid [P].
    Returns (slots [K], P where unused; overflow: more than K overlap). A candidate within
    the skin but not touching costs only this distance test, not the law. The test keeps a
    relative margin of 1e-6 so that it is never stricter than the law's own (overlap > 0)."""
    xr = table[:, jnp.asarray([0, 1, 2, 9])]
    a, b = xr[ii], xr[jj]
    reach = (a[:, 3] + b[:, 3]) * (1.0 + 1e-6)
    touch = valid & (jnp.sum((b[:, :3] - a[:, :3]) ** 2, axis=1) < reach * reach)
    (slots,) = jnp.nonzero(touch, size=capacity, fill_value=ii.shape[0])
    return slots, jnp.sum(touch) > capacity


def pair_forces(model: Model, state, kin, tables):
    """Sphere-sphere contacts over the half list. Returns force [S,3], torque about the
    sphere centre [S,3], new (xi, mroll) [P,3], the largest overlap ratio with its sphere,
    and whether more pairs touched than ``capacities.contacts``.

    Only touching slots (at most K, compacted) go through the law; the others' histories
    are zero, as a separated contact's are. (Vmapping the law over the last axis of [C, K]
    arrays instead ran 10-25 % faster on CPU, but a member-sharded batch then no longer
    matched its unsharded twin bit for bit: tests/test_experiments/test_sharding.py.)"""
    p = model.particles
    n = p.n_spheres
    n_slots = state.pair_i.shape[0]
    table = _sphere_table(model, state, kin)  # [S, C]
    i, j = state.pair_i, state.pair_j
    ci, cj = jnp.minimum(i, n - 1), jnp.minimum(j, n - 1)
    # sphere_valid also drops a lost sphere (step.live) before the next rebuild does
    slots, over = touching_slots(table, ci, cj, (j < n) & p.sphere_valid[ci] & p.sphere_valid[cj],
                                 model.capacities.evaluated())
    used = slots < n_slots
    src = jnp.minimum(slots, n_slots - 1)
    ii, jj = jnp.where(used, i[src], n), jnp.where(used, j[src], n)  # n: unused slot
    si, sj = jnp.minimum(ii, n - 1), jnp.minimum(jj, n - 1)

    def one(a, b, mi, mj, valid, xi, mroll):
        xa, va, wa, ra, ma = a[0:3], a[3:6], a[6:9], a[9], a[10]
        xb, vb, wb, rb, mb = b[0:3], b[3:6], b[6:9], b[9], b[10]
        dx = xb - xa
        dist = safe_norm(dx)
        nrm = dx / jnp.where(dist > 0, dist, 1.0)
        overlap = ra + rb - dist
        touch = valid & (overlap > 0)
        arm_i = (ra - 0.5 * overlap) * nrm
        arm_j = -(rb - 0.5 * overlap) * nrm
        v_rel = va + jnp.cross(wa, _lever(a) + arm_i) - vb - jnp.cross(wb, _lever(b) + arm_j)
        # rolling dashpot inertia about the contact point: 7/5 m r^2 per side
        props = _props(tables, mi, mj, reduced(ra, rb),
                       reduced(contact_mass(a, arm_i), contact_mass(b, arm_j)),
                       reduced(1.4 * ma * ra * ra, 1.4 * mb * rb * rb))
        f, m_roll, _, xi_new, m_new = contact_force(
            model.law, props, overlap, nrm, v_rel, wa - wb, xi, mroll, model.dt)
        f = jnp.where(touch, f, 0.0)
        m_roll = jnp.where(touch, m_roll, 0.0)
        ratio = jnp.where(touch, overlap / jnp.minimum(ra, rb), 0.0)
        load_i = jnp.concatenate([f, jnp.cross(arm_i, f) + m_roll])
        load_j = jnp.concatenate([-f, jnp.cross(arm_j, -f) - m_roll])
        return (load_i, load_j, jnp.where(touch, xi_new, 0.0), jnp.where(touch, m_new, 0.0),
                ratio)

    mat = p.sphere_material
    load_i, load_j, xi, mr, ratio = jax.vmap(one)(
        table[si], table[sj], mat[si], mat[sj], used, state.pair_xi[src], state.pair_mroll[src])
    loads = jnp.zeros((n + 1, 6), table.dtype).at[ii].add(load_i).at[jj].add(load_j)[:n]
    xi_all = jnp.zeros_like(state.pair_xi).at[slots].set(xi, mode="drop")
    mr_all = jnp.zeros_like(state.pair_mroll).at[slots].set(mr, mode="drop")
    return loads[:, :3], loads[:, 3:], xi_all, mr_all, worst_overlap(ratio, si), over


def wall_forces(model: Model, state, kin, tables):
    """Sphere-wall contacts. Returns force [S,3], torque [S,3], new wall_key, wall_xi,
    wall_mroll [M,Kw(,3)], the largest overlap ratio with its sphere, and whether more slots
    touched than ``capacities.wall_contacts``.

    Geometry (closest points, one contact per feature) runs on every candidate slot of each
    row; the law runs only on the kept touching slots, compacted to a flat list as for pairs.
    """
    p, w = model.particles, model.walls
    v_b, w_b, lever, m_b = kin
    n = p.n_spheres
    t = state.t
    n_rows, n_slots = state.wall_tri.shape

    def row(s, tris, share, keys, xi_prev, mr_prev):
        c = jnp.minimum(s, n - 1)
        point, nrm, overlap, keep = wall_row_geometry(w, state.sphere_pos[c], p.radius[c], tris,
                                                      share, t)
        keep = keep & (s < n) & p.sphere_valid[c]
        key_now = jnp.where(keep, w.tri_patch[tris], -1)
        return (point, nrm, overlap, keep, key_now, match_history(keys, xi_prev, key_now),
                match_history(keys, mr_prev, key_now))

    point, nrm, overlap, keep, keys, xi_h, mr_h = jax.vmap(row)(
        state.wall_sphere, state.wall_tri, state.wall_share, state.wall_key, state.wall_xi,
        state.wall_mroll)
    flat = n_rows * n_slots
    (slots,) = jnp.nonzero(keep.reshape(-1), size=model.capacities.wall_evaluated(),
                           fill_value=flat)
    over = jnp.sum(keep) > slots.shape[0]
    used = slots < flat
    src = jnp.minimum(slots, flat - 1)
    sphere = jnp.where(used, state.wall_sphere[src // n_slots], n)
    ss = jnp.minimum(sphere, n - 1)
    tris = state.wall_tri.reshape(-1)[src]
    group = w.tri_group[tris]
    moving = (t > w.move_from[group]) & (t < w.move_until[group])
    table = _sphere_table(model, state, kin)[ss] if model.has_clumps else None

    def one(k, pt, nr, ov, vw, mat, xi, mr):
        s = ss[k]
        r, mass = p.radius[s], m_b[s]
        arm = pt - state.sphere_pos[s]
        v_rel = v_b[s] + jnp.cross(w_b[s], lever[s] + arm) - vw
        m_eff = contact_mass(table[k], arm) if model.has_clumps else mass
        props = _props(tables, p.sphere_material[s], mat, r, m_eff, 1.4 * mass * r * r)
        f, m_roll, _, xi_new, m_new = contact_force(
            model.law, props, ov, nr, v_rel, w_b[s], xi, mr, model.dt)
        on = used[k]
        return (jnp.where(on, jnp.concatenate([f, jnp.cross(arm, f) + m_roll]), 0.0),
                jnp.where(on, xi_new, 0.0), jnp.where(on, m_new, 0.0),
                jnp.where(on, ov / r, 0.0))

    load, xi, mr, ratio = jax.vmap(one)(
        jnp.arange(slots.shape[0]), point.reshape(-1, 3)[src], nrm.reshape(-1, 3)[src],
        overlap.reshape(-1)[src], w.velocity[group] * moving[:, None], w.tri_material[tris],
        xi_h.reshape(-1, 3)[src], mr_h.reshape(-1, 3)[src])
    loads = jnp.zeros((n + 1, 6), load.dtype).at[sphere].add(load)[:n]
    back = lambda h: jnp.zeros((flat, 3), h.dtype).at[slots].set(h, mode="drop").reshape(  # noqa: E731
        n_rows, n_slots, 3)
    return (loads[:, :3], loads[:, 3:], keys, back(xi), back(mr), worst_overlap(ratio, ss),
            over)


def body_loads(model: Model, state, f_s, tq_s):
    """Sum sphere forces and torques (about sphere centres) into body force and torque."""
    p = model.particles
    if not model.has_clumps:
        return f_s, tq_s
    nb = p.n_bodies
    lever = state.sphere_pos - state.pos[p.sphere_body]
    force = jax.ops.segment_sum(f_s, p.sphere_body, nb)
    torque = jax.ops.segment_sum(tq_s + jnp.cross(lever, f_s), p.sphere_body, nb)
    return force, torque
