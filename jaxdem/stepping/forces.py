"""Contact forces of one batch member: sphere pairs and sphere-wall slots, summed to bodies.

Pairs and walls go through one pipeline of named stages:

    compaction (the touching candidates, at most K) -> rows (``_pair_row`` / ``_wall_row``: the
    geometry of one contact as a ``Contacts`` row with its properties and history, then
    ``_law_row``: the registry's entries for that row; vmapped over the K rows together) ->
    scatter (loads to spheres, history back to its slots).

Pairs come from the half list, each evaluated once: its force goes to i and the opposite to
j in one scatter, so momentum balance holds by construction. Wall contacts come in rows (one
per near-wall sphere) of candidate slots; their geometry is resolved per row.

Only touching pairs and kept wall slots go through the contact law: each step compacts them
(``compaction.compact`` with a static size, ``Capacities.contacts`` / ``wall_contacts``), so the
candidates inside the skin cost a distance test, not the law. More touching than that sets
an overflow flag and the driver grows the buffer and redoes the chunk, as for every other
buffer.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from jaxdem.contact.law import Contacts, PairProps, contact_loads, history_inits, reset_history
from jaxdem.contact.vec import safe_norm
from jaxdem.model import Model, body_inertia, body_mass
from jaxdem.search.compaction import compact
from jaxdem.setup.materials import damping_beta, effective_shear, effective_youngs, reduced
from jaxdem.stepping.rotation import angular_velocity, rotate_inv
from jaxdem.walls.contacts import candidates_closest, dominated, match_history, tie_tolerances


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


_TABLE_KEYS = ("e_eff", "g_eff", "beta", "friction", "rolling_friction", "rolling_damping",
               "restitution")


def type_tables(params):
    """([7, M * M] effective moduli and coefficients of each type pair, row order _TABLE_KEYS;
    {effect: {param: [M * M]}}), computed once per step, not per pair; a pair reads its
    column in one gather."""
    e, nu = params.youngs, params.poisson
    cols = {
        "e_eff": effective_youngs(e[:, None], nu[:, None], e[None, :], nu[None, :]),
        "g_eff": effective_shear(e[:, None], nu[:, None], e[None, :], nu[None, :]),
        "beta": damping_beta(params.restitution),
        "friction": params.friction,
        "rolling_friction": params.rolling_friction,
        "rolling_damping": params.rolling_damping,
        "restitution": params.restitution,
    }
    return (jnp.stack([cols[k].reshape(-1) for k in _TABLE_KEYS]),
            jax.tree.map(lambda v: v.reshape(-1), params.effects))


def _props(tables, mi, mj, r_eff, m_eff, i_roll):
    table, effects = tables
    n_types = round(table.shape[1] ** 0.5)
    pair = mi * n_types + mj
    col = table[:, pair]
    return PairProps(r_eff=r_eff, m_eff=m_eff, i_roll=i_roll,
                     effects=jax.tree.map(lambda v: v[pair], effects),
                     **{k: col[c] for c, k in enumerate(_TABLE_KEYS)})


class Col:
    """Columns of the per-sphere table (``sphere_table``); clump columns only with clumps."""

    X, V, W, R, M = slice(0, 3), slice(3, 6), slice(6, 9), 9, 10
    LEVER, QUAT, INERTIA = slice(11, 14), slice(14, 18), slice(18, 21)
    SPHERE, CLUMP = 11, 21  # widths


def sphere_table(model: Model, state, kin):
    """[S, Col.SPHERE or Col.CLUMP] per-sphere data packed so that each pair side is one
    gather: centre, velocity, angular velocity, radius, mass; for clumps also the lever from
    the body centre, the body orientation and principal moments (effective mass)."""
    v_b, w_b, lever, m_b = kin
    cols = [state.sphere_pos, v_b, w_b, model.particles.radius[:, None], m_b[:, None]]
    if model.has_clumps:
        b = model.particles.sphere_body
        cols += [lever, state.quat[b], body_inertia(model)[b]]
    return jnp.concatenate(cols, axis=1)


def _lever(row):
    """Body centre to sphere centre of a sphere-table row (zero for a plain sphere)."""
    return row[Col.LEVER] if row.shape[0] > Col.SPHERE else jnp.zeros_like(row[Col.X])


def contact_mass(row, arm):
    """Effective mass of a body at a contact point along the normal.

    m_eff = 1 / (1/m + (c x n) . I^-1 (c x n)), c = lever from the COM to the contact point,
    so an eccentric clump impact has the restitution it is given (impulse theory). For a
    plain sphere c is parallel to n and m_eff = m. ``arm`` is the sphere-centre-to-contact
    vector (along n); row is a sphere-table row."""
    if row.shape[0] == Col.SPHERE:
        return row[Col.M]
    lever = row[Col.LEVER] + arm
    nrm = arm / jnp.maximum(safe_norm(arm), 1e-30)
    k = rotate_inv(row[Col.QUAT], jnp.cross(lever, nrm))
    return 1.0 / (1.0 / row[Col.M] + jnp.sum(k * k / row[Col.INERTIA]))


def worst_overlap(ratio, sphere):
    """(largest overlap ratio, its sphere) over contacts: ratio [K], sphere [K] (scalars out)."""
    k = jnp.argmax(ratio)
    return ratio[k], sphere[k]


def touching_slots(table, ii, jj, valid, capacity: int):
    """The first ``capacity`` slots of the list whose spheres overlap, in slot order.

    table [S, C] (``sphere_table``), ii, jj [P] clamped sphere indices, valid [P].
    Returns (slots [K], P where unused; how many overlap: more than K is an overflow). A
    candidate within the skin but not touching costs only this distance test. The test keeps a
    relative margin of 1e-6 so that it is never stricter than the law's own (overlap > 0)."""
    xr = table[:, jnp.asarray([0, 1, 2, Col.R])]
    a, b = xr[ii], xr[jj]
    reach = (a[:, 3] + b[:, 3]) * (1.0 + 1e-6)
    touch = valid & (jnp.sum((b[:, :3] - a[:, :3]) ** 2, axis=1) < reach * reach)
    return compact(touch, capacity, ii.shape[0])


# ---- stages written for one contact row -------------------------------------------------
def _pair_row(tables, i, j, a, b, mi, mj, valid, history):
    """Geometry of pair (i, j) from its two sphere-table rows: its Contacts row and its overlap
    ratio."""
    xa, va, wa, ra, ma = a[Col.X], a[Col.V], a[Col.W], a[Col.R], a[Col.M]
    xb, vb, wb, rb, mb = b[Col.X], b[Col.V], b[Col.W], b[Col.R], b[Col.M]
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
    ratio = jnp.where(touch, overlap / jnp.minimum(ra, rb), 0.0)
    return Contacts(i=i, j=j, valid=touch, normal=nrm, overlap=overlap, v_rel=v_rel,
                    omega_rel=wa - wb, arm_i=arm_i, arm_j=arm_j, point=xa + arm_i,
                    tags=jnp.zeros((), jnp.int32), props=props, history=history), ratio


def _wall_row(tables, state, model: Model, kin, table, used, s, k, slot, tri, row_tris,
              row_region, row_dist, row_point, row_valid, share, keys_prev, hist_prev, vw):
    """Geometry of one touching wall slot (entry k, sphere s): its Contacts row, its patch key
    (-1: dropped by the dedupe) and its overlap ratio."""
    p, w = model.particles, model.walls
    v_b, w_b, lever, m_b = kin
    x, r, mass = state.sphere_pos[s], p.radius[s], m_b[s]
    tol, tol_point = tie_tolerances(x, r)
    on = used & ~dominated(slot, row_tris, row_region, row_dist, row_point, share,
                           row_valid, tol, tol_point)
    key = jnp.where(on, w.tri_patch[tri], -1)
    pt, d = row_point[slot], row_dist[slot]
    nr, ov = (pt - x) / jnp.where(d > 0, d, 1.0), r - d
    arm = pt - x
    v_rel = v_b[s] + jnp.cross(w_b[s], lever[s] + arm) - vw
    m_eff = contact_mass(table[k], arm) if model.has_clumps else mass
    props = _props(tables, p.sphere_material[s], w.tri_material[tri], r, m_eff,
                   1.4 * mass * r * r)
    history = jax.tree.map(lambda h, v: match_history(keys_prev, h, key, v), hist_prev,
                           history_inits(model.law, "wall"))
    c = Contacts(i=s, j=tri, valid=on, normal=nr, overlap=ov, v_rel=v_rel,
                 omega_rel=w_b[s], arm_i=arm, arm_j=jnp.zeros_like(arm),
                 point=pt - w.displacement(state.t)[w.tri_group[tri]], tags=w.tri_tags[tri],
                 props=props, history=history)
    return c, key, jnp.where(on, ov / r, 0.0)


def _law_row(model: Model, kind: str, c: Contacts):
    """The contact law on one row: (force on i [3], rolling torque on i [3], history); zero,
    and the history at its initial value, where the row is not valid."""
    f, m_roll, history = contact_loads(model.law, kind, c, model.dt)
    return (jnp.where(c.valid, f, 0.0), jnp.where(c.valid, m_roll, 0.0),
            reset_history(model.law, kind, history, c.valid))


# ---- the pipeline: compaction -> rows (geometry, law) -> scatter ----------------------------
def pair_forces(model: Model, state, kin, tables):
    """Sphere-sphere contacts over the half list. Returns force [S,3], torque about the
    sphere centre [S,3], the new pair history ({key: {leaf: [P, ...]}}), the largest overlap
    ratio with its sphere, and how many pairs touch (more than ``capacities.contacts``: an
    overflow).

    Only touching slots (at most K, compacted) become rows; the others' histories return to
    their initial value, as a separated contact's do. Geometry and law run in one vmap over
    the rows: vmapped as two stages, with the [K] Contacts between them, the step moves the
    same bytes in more passes. (Vmapping over the last axis of [C, K] arrays instead breaks
    the bit-for-bit match of a member-sharded batch with its unsharded twin:
    tests/experiments/test_sharding.py; figures in benchmarks/RESULTS.md.)"""
    p = model.particles
    n = p.n_spheres
    n_slots = state.pair_i.shape[0]
    table = sphere_table(model, state, kin)  # [S, C]
    i, j = state.pair_i, state.pair_j
    ci, cj = jnp.minimum(i, n - 1), jnp.minimum(j, n - 1)
    # sphere_valid also drops a lost sphere (step.live) before the next rebuild does
    slots, n_touch = touching_slots(table, ci, cj,
                                    (j < n) & p.sphere_valid[ci] & p.sphere_valid[cj],
                                    model.capacities.evaluated())
    used = slots < n_slots
    src = jnp.minimum(slots, n_slots - 1)
    ii, jj = jnp.where(used, i[src], n), jnp.where(used, j[src], n)  # n: unused slot
    si, sj = jnp.minimum(ii, n - 1), jnp.minimum(jj, n - 1)

    def row(i, j, a, b, mi, mj, valid, history):
        c, ratio = _pair_row(tables, i, j, a, b, mi, mj, valid, history)
        f, m_roll, history = _law_row(model, "pair", c)
        load_i = jnp.concatenate([f, jnp.cross(c.arm_i, f) + m_roll])
        load_j = jnp.concatenate([-f, jnp.cross(c.arm_j, -f) - m_roll])
        return load_i, load_j, history, ratio

    mat = p.sphere_material
    load_i, load_j, history, ratio = jax.vmap(row)(
        ii, jj, table[si], table[sj], mat[si], mat[sj], used,
        jax.tree.map(lambda h: h[src], state.pair_hist))
    loads = jnp.zeros((n + 1, 6), table.dtype).at[ii].add(load_i).at[jj].add(load_j)[:n]
    history = jax.tree.map(
        lambda old, h, init: jnp.full_like(old, init).at[slots].set(h, mode="drop"),
        state.pair_hist, history, history_inits(model.law, "pair"))
    return loads[:, :3], loads[:, 3:], history, worst_overlap(ratio, si), n_touch


def wall_forces(model: Model, state, kin, tables):
    """Sphere-wall contacts. Returns force [S,3], torque [S,3], new wall_key [M, Kw], wall
    history ({key: {leaf: [M, Kw, ...]}}), the largest overlap ratio with its sphere, and how
    many slots touch (more than ``capacities.wall_contacts``: an overflow).

    Closest points run on the filled slots only (``state.wall_flat``, packed in row order at
    rebuild: a row is sized for the most crowded sphere, so most rows are mostly empty);
    their results go back into the [M, Kw] rows for the dedupe. The touching slots are
    compacted to a flat list (as for pairs), and only they are deduplicated against their row
    (one contact per feature, ``wall_contacts.dominated``) and become contact rows."""
    p, w = model.particles, model.walls
    n = p.n_spheres
    t = state.t
    n_rows, n_slots = state.wall_tri.shape
    flat = n_rows * n_slots
    n_listed = state.wall_flat.shape[0]

    listed = state.wall_flat < flat
    src_l = jnp.minimum(state.wall_flat, flat - 1)
    sphere_l = state.wall_sphere[src_l // n_slots]
    c_l = jnp.minimum(sphere_l, n - 1)
    tri_l = jnp.where(listed, state.wall_tri.reshape(-1)[src_l], w.n_tri)
    point, region, dist, valid = candidates_closest(w, state.sphere_pos[c_l], tri_l, t)
    touch = valid & (dist < p.radius[c_l]) & (sphere_l < n) & p.sphere_valid[c_l]
    entries, n_touch = compact(touch, model.capacities.wall_evaluated(), n_listed)
    used = entries < n_listed
    e = jnp.minimum(entries, n_listed - 1)
    src = src_l[e]
    r_of, k_of = src // n_slots, src % n_slots
    rows = functools.partial(to_rows, n_rows=n_rows, n_slots=n_slots)

    # the listed slots' closest points back in their rows (indices made distinct for XLA)
    at_l = jnp.where(listed, state.wall_flat, flat + jnp.arange(n_listed))
    point, region, dist, valid = (rows(at_l, v, fill, unique=True) for v, fill in
                                  ((point, 0.0), (region, 0), (dist, 0.0), (valid, False)))
    sphere = jnp.where(used, sphere_l[e], n)
    ss = jnp.minimum(sphere, n - 1)
    tri = tri_l[e]  # [K] the entry's triangle
    group = w.tri_group[tri]
    moving = (t > w.move_from[group]) & (t < w.move_until[group])
    table = sphere_table(model, state, kin)[ss] if model.has_clumps else None

    def row(k, *args):
        c, key, ratio = _wall_row(tables, state, model, kin, table, used[k], ss[k], k, *args)
        f, m_roll, history = _law_row(model, "wall", c)
        return key, jnp.concatenate([f, jnp.cross(c.arm_i, f) + m_roll]), history, ratio

    key, load, history, ratio = jax.vmap(row)(
        jnp.arange(entries.shape[0]), k_of, tri, state.wall_tri[r_of], region[r_of], dist[r_of],
        point[r_of], valid[r_of], state.wall_share[r_of, k_of], state.wall_key[r_of],
        jax.tree.map(lambda h: h[r_of], state.wall_hist), w.velocity[group] * moving[:, None])
    loads = jnp.zeros((n + 1, 6), load.dtype).at[sphere].add(load)[:n]
    at_e = jnp.where(used, src, flat)  # the evaluated entries' slots
    history = jax.tree.map(lambda h, init: rows(at_e, h, init), history,
                           history_inits(model.law, "wall"))
    return (loads[:, :3], loads[:, 3:], rows(at_e, key, -1), history,
            worst_overlap(ratio, ss), n_touch)


def to_rows(at, v, fill, n_rows: int, n_slots: int, unique: bool = False):
    """Flat values [K, ...] into [M, Kw, ...] rows at flat slots ``at`` (>= M * Kw: none)."""
    out = jnp.full((n_rows * n_slots, *v.shape[1:]), fill, v.dtype).at[at].set(
        v, mode="drop", unique_indices=unique)
    return out.reshape(n_rows, n_slots, *v.shape[1:])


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
