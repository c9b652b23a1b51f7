"""Contact forces of one batch member: sphere pairs and sphere-wall slots, summed to bodies.

Pairs come from the half list, each evaluated once: its force goes to i and the opposite to
j in one segment sum, so momentum balance holds by construction. Wall contacts come in rows
(one per near-wall sphere) of candidate slots and are summed per row.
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
    omega = angular_velocity(state.quat, state.angmom, body_inertia(model))
    lever = state.sphere_pos - state.pos[b]
    return state.vel[b], omega[b], lever, mass[b]


def type_tables(params):
    """[M, M] effective moduli and coefficients, computed once per step (not per pair)."""
    e, nu = params.youngs, params.poisson
    return {
        "e_eff": effective_youngs(e[:, None], nu[:, None], e[None, :], nu[None, :]),
        "g_eff": effective_shear(e[:, None], nu[:, None], e[None, :], nu[None, :]),
        "beta": damping_beta(params.restitution),
        "friction": params.friction,
        "rolling_friction": params.rolling_friction,
        "rolling_damping": params.rolling_damping,
    }


def _props(tables, mi, mj, r_eff, m_eff, i_roll):
    return PairProps(r_eff=r_eff, m_eff=m_eff, i_roll=i_roll,
                     **{k: v[mi, mj] for k, v in tables.items()})


def _sphere_table(model: Model, state, kin):
    """[S, 14 (+7)] per-sphere data packed so each pair side is one gather: x, v, w, lever,
    r, m; for clumps also the body orientation and principal moments (effective mass)."""
    v_b, w_b, lever, m_b = kin
    cols = [state.sphere_pos, v_b, w_b, lever, model.particles.radius[:, None], m_b[:, None]]
    if model.has_clumps:
        b = model.particles.sphere_body
        cols += [state.quat[b], body_inertia(model)[b]]
    return jnp.concatenate(cols, axis=1)


def contact_mass(row, arm):
    """Effective mass of a body at a contact point along the normal.

    m_eff = 1 / (1/m + (c x n) . I^-1 (c x n)), c = lever from the COM to the contact point,
    so an eccentric clump impact has the restitution it is given (impulse theory). For a
    plain sphere c is parallel to n and m_eff = m. ``arm`` is the sphere-centre-to-contact
    vector (along n); row is a sphere-table row."""
    if row.shape[0] == 14:
        return row[13]
    lever = row[9:12] + arm
    nrm = arm / jnp.maximum(safe_norm(arm), 1e-30)
    k = rotate_inv(row[14:18], jnp.cross(lever, nrm))
    return 1.0 / (1.0 / row[13] + jnp.sum(k * k / row[18:21]))


def pair_forces(model: Model, state, kin, tables):
    """Sphere-sphere contacts over the half list. Returns force [S,3], torque about the
    sphere centre [S,3], new (xi, mroll) [P,3], and per-sphere max overlap ratio [S]."""
    p = model.particles
    n = p.n_spheres
    table = _sphere_table(model, state, kin)

    def one(a, b, mi, mj, valid, xi, mroll):
        xa, va, wa, la, ra, ma = a[0:3], a[3:6], a[6:9], a[9:12], a[12], a[13]
        xb, vb, wb, lb, rb, mb = b[0:3], b[3:6], b[6:9], b[9:12], b[12], b[13]
        dx = xb - xa
        dist = safe_norm(dx)
        nrm = dx / jnp.where(dist > 0, dist, 1.0)
        overlap = ra + rb - dist
        touch = valid & (overlap > 0)
        arm_i = (ra - 0.5 * overlap) * nrm
        arm_j = -(rb - 0.5 * overlap) * nrm
        v_rel = va + jnp.cross(wa, la + arm_i) - vb - jnp.cross(wb, lb + arm_j)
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

    i, j = state.pair_i, state.pair_j
    ii, jj = jnp.minimum(i, n - 1), jnp.minimum(j, n - 1)
    mat = p.sphere_material
    load_i, load_j, xi, mr, ratio = jax.vmap(one)(
        table[ii], table[jj], mat[ii], mat[jj], j < n, state.pair_xi, state.pair_mroll)
    loads = jax.ops.segment_sum(jnp.concatenate([load_i, load_j]), jnp.concatenate([i, j]),
                                n + 1)[:n]
    ratio_s = jnp.zeros((n,), table.dtype).at[i].max(ratio, mode="drop")
    return loads[:, :3], loads[:, 3:], xi, mr, ratio_s


def wall_forces(model: Model, state, kin, tables):
    """Sphere-wall contacts. Returns force [S,3], torque [S,3], new wall_key, wall_xi,
    wall_mroll [M,Kw(,3)], and per-sphere max overlap ratio [S]."""
    p, w = model.particles, model.walls
    v_b, w_b, lever, m_b = kin
    n = p.n_spheres
    t = state.t
    table = _sphere_table(model, state, kin) if model.has_clumps else None

    def row(s, tris, keys, xi_prev, mr_prev):
        ss = jnp.minimum(s, n - 1)
        x, r = state.sphere_pos[ss], p.radius[ss]
        point, nrm, overlap, keep = wall_row_geometry(w, x, r, tris, t)
        keep = keep & (s < n)
        key_now = jnp.where(keep, w.tri_patch[tris], -1)
        xi_h = match_history(keys, xi_prev, key_now)
        mr_h = match_history(keys, mr_prev, key_now)
        wall_vel = w.velocity[w.tri_group[tris]] * (
            (t > w.move_from[w.tri_group[tris]]) & (t < w.move_until[w.tri_group[tris]]))[:, None]
        mass = m_b[ss]
        i_roll = 1.4 * mass * r * r

        def slot(pt, nr, ov, vw, mat, xi, mr):
            arm = pt - x
            v_rel = v_b[ss] + jnp.cross(w_b[ss], lever[ss] + arm) - vw
            m_eff = contact_mass(table[ss], arm) if model.has_clumps else mass
            props = _props(tables, p.sphere_material[ss], mat, r, m_eff, i_roll)
            f, m_roll, _, xi_new, m_new = contact_force(
                model.law, props, ov, nr, v_rel, w_b[ss], xi, mr, model.dt)
            return f, jnp.cross(arm, f) + m_roll, xi_new, m_new

        f, tq, xi_new, mr_new = jax.vmap(slot)(point, nrm, overlap, wall_vel,
                                               w.tri_material[tris], xi_h, mr_h)
        on = keep[:, None]
        ratio = jnp.max(jnp.where(keep, overlap / r, 0.0))
        return (jnp.where(on, f, 0.0).sum(0), jnp.where(on, tq, 0.0).sum(0), key_now,
                jnp.where(on, xi_new, 0.0), jnp.where(on, mr_new, 0.0), ratio)

    f, tq, keys, xi, mr, ratio = jax.vmap(row)(
        state.wall_sphere, state.wall_tri, state.wall_key, state.wall_xi, state.wall_mroll)
    force = jnp.zeros((n, 3), f.dtype).at[state.wall_sphere].add(f, mode="drop")
    torque = jnp.zeros((n, 3), f.dtype).at[state.wall_sphere].add(tq, mode="drop")
    ratio_s = jnp.zeros((n,), f.dtype).at[state.wall_sphere].max(ratio, mode="drop")
    return force, torque, keys, xi, mr, ratio_s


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
