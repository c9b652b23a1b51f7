"""Sphere-triangle contacts: candidates at rebuild time, features and history every step.

Each sphere near a wall gets a row of Kw candidate triangles. Every step, for each candidate:
the closest point and its Voronoi region (face, edge or vertex). A sphere that touches two
triangles of one surface across a shared edge or vertex would otherwise feel the force twice
(a bump when rolling over a tessellated plane). Rule: an edge or vertex contact is dropped when
another candidate triangle that contains that edge or vertex is closer; exact ties go to the
face, then to the lower triangle index. What remains is one contact per feature region, the
closest point of the surface, so a sphere on a tessellated plane feels exactly the analytic
plane. Contacts with separate walls (no shared vertices) are all kept.

Which candidates of a row share which vertices depends only on the row's triangles, so it is
worked out at rebuild time (``shared_vertices``, a 3-bit mask per slot pair); each step only
compares it with the bits of the feature that was hit, and only for touching slots: the caller
(``forces.wall_forces``) compacts those first and asks ``dominated`` of each.

History is keyed by smooth-patch id, not by triangle or slot, so it survives a sphere moving
from one triangle of a patch to the next, and any rebuild.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxdem.contact.triangle import FACE, VERT_C, closest_point_triangle
from jaxdem.contact.vec import safe_norm
from jaxdem.driver.status import OVERFLOW_WALL_CANDIDATES, OVERFLOW_WALL_ROWS, OVERFLOW_WALL_SLOTS
from jaxdem.search.compaction import compact


def _local_point(walls, x, tri, t):
    """x in the frame of the triangle's wall group (the grid and t = 0 vertices)."""
    return x - walls.displacement(t)[walls.tri_group[tri]]


def closest(walls, x, tri, t):
    """Closest point (world), region and distance from x [3] to triangle index ``tri``."""
    shift = walls.displacement(t)[walls.tri_group[tri]]
    v = walls.tri[tri]
    p, region = closest_point_triangle(x - shift, v[0], v[1], v[2])
    return p + shift, region, safe_norm(x - shift - p)


def lookup_candidates(walls, x, t):
    """[G * cap] triangle ids from the grid cell of x in each group's frame (T = none)."""
    n_empty = walls.grid_table.shape[0] - 1
    rows = []
    disp = walls.displacement(t)
    active = walls.active(t)
    for g, (dims, off) in enumerate(zip(walls.grid_dims, walls.grid_offsets)):
        cell = jnp.floor((x - disp[g] - walls.grid_origin[g]) * walls.grid_inv_cell[g])
        cell = cell.astype(jnp.int32)
        d = jnp.asarray(dims, jnp.int32)
        inside = jnp.all((cell >= 0) & (cell < d)) & active[g]
        flat = off + (cell[0] * d[1] + cell[1]) * d[2] + cell[2]
        rows.append(walls.grid_table[jnp.where(inside, flat, n_empty)])
    if not rows:  # no walls
        return jnp.full((1,), walls.n_tri, jnp.int32)
    return jnp.concatenate(rows)


def _compact_rows(mask, values, fill, capacity):
    """Per row, the values where mask holds, packed left into ``capacity`` slots."""
    slot = jnp.where(mask, jnp.cumsum(mask, axis=-1) - 1, capacity)
    rows = jnp.broadcast_to(jnp.arange(mask.shape[0])[:, None], mask.shape)
    out = jnp.full((mask.shape[0], capacity), fill, values.dtype)
    return out.at[rows, slot].set(values, mode="drop"), jnp.max(jnp.sum(mask, axis=-1))


def shared_vertices(verts, valid):
    """[Kw, Kw] int32: bit b of [j, k] says triangle k has vertex b (a, b, c) of triangle j.

    verts [Kw, 3] global vertex ids of a row's candidates, valid [Kw]; zero on the diagonal
    and for empty slots."""
    has = jnp.any(verts[:, None, :, None] == verts[None, :, None, :], axis=-1)  # [j, k, b]
    bits = has[..., 0] * 1 + has[..., 1] * 2 + has[..., 2] * 4
    other = valid[:, None] & valid[None, :] & ~jnp.eye(verts.shape[0], dtype=bool)
    return jnp.where(other, bits, 0).astype(jnp.int32)


def rebuild_walls(walls, state, particles, skin: float, n_rows: int, n_slots: int,
                  n_listed: int, inits):
    """New near-wall rows and candidate slots; histories follow their sphere.

    n_listed: F, the capacity of the packed list of filled slots (``wall_flat``); inits: the
    history leaves' initial values (``contact.law.history_inits``).
    Returns (wall_sphere [M], wall_tri [M, Kw], wall_share [M, Kw, Kw], wall_key, wall_hist,
    wall_flat [F], flags, (rows needed, slots needed, filled slots)).
    """
    n = state.sphere_pos.shape[0]
    n_tri = walls.n_tri
    t = state.t
    cand = jax.vmap(lookup_candidates, in_axes=(None, 0, None))(walls, state.sphere_pos, t)
    dist = jax.vmap(jax.vmap(lambda x, c: closest(walls, x, c, t)[2], in_axes=(None, 0)))(
        state.sphere_pos, cand)
    near = ((cand < n_tri) & particles.sphere_valid[:, None]
            & (dist < particles.radius[:, None] + skin))
    # one triangle can appear in several groups' cells only once (one group each), so no dedup
    tri_rows, max_slots = _compact_rows(near, cand, n_tri, n_slots)
    has = jnp.any(near, axis=1)
    row_of = jnp.where(has, jnp.cumsum(has) - 1, n_rows)
    sphere_ids = jnp.arange(n, dtype=jnp.int32)
    wall_sphere = jnp.full((n_rows,), n, jnp.int32).at[row_of].set(sphere_ids, mode="drop")
    safe = jnp.minimum(wall_sphere, n - 1)
    wall_tri = jnp.where((wall_sphere < n)[:, None], tri_rows[safe], n_tri)
    wall_share = jax.vmap(shared_vertices)(walls.tri_verts[wall_tri], wall_tri < n_tri)
    # a row holds a few candidates and Kw is sized for the most crowded one, so each step's
    # closest points run on this packed list of the filled slots only
    wall_flat, n_filled = compact((wall_tri < n_tri).reshape(-1), n_listed, n_rows * n_slots)

    # carry histories: the old row of each sphere, matched later by patch key
    old_rows = state.wall_sphere.shape[0]
    inv = jnp.full((n + 1,), old_rows, jnp.int32).at[state.wall_sphere].set(
        jnp.arange(old_rows, dtype=jnp.int32), mode="drop")
    src = inv[jnp.minimum(wall_sphere, n)]

    def take(h, fill):
        pad = jnp.full((1, *h.shape[1:]), fill, h.dtype)
        h = jnp.concatenate([h, pad])[src]
        extra = n_slots - h.shape[1]
        if extra > 0:
            h = jnp.concatenate([h, jnp.full((h.shape[0], extra, *h.shape[2:]), fill, h.dtype)], 1)
        return h[:, :n_slots]

    n_has = jnp.sum(has, dtype=jnp.int32)
    flags = (jnp.where(n_has > n_rows, OVERFLOW_WALL_ROWS, 0)
             | jnp.where(max_slots > n_slots, OVERFLOW_WALL_SLOTS, 0)
             | jnp.where(n_filled > n_listed, OVERFLOW_WALL_CANDIDATES, 0))
    return (wall_sphere, wall_tri, wall_share, take(state.wall_key, -1),
            jax.tree.map(take, state.wall_hist, inits), wall_flat, flags,
            (n_has, max_slots, n_filled))


# vertex bits (a = 1, b = 2, c = 4) of each region's feature; zero for the face
_FEATURE_BITS = (0, 1, 2, 4, 3, 6, 5)  # FACE, VERT_A..C, EDGE_AB, EDGE_BC, EDGE_CA


def dominated(slot, tris, region, dist, point, share, valid, tol, tol_point):
    """Whether the contact of candidate ``slot`` duplicates another candidate of its row.

    Two cases: (a) its edge/vertex contact is shadowed by a closer (or tied, better-ranked)
    triangle that contains that edge/vertex; (b) an adjacent triangle (sharing a vertex)
    reports the same closest point. (b) catches what (a) cannot: a centre exactly above a
    shared edge of coplanar triangles projects onto the edge, and rounding can put it inside
    *both* faces (two FACE contacts, no edge to shadow): without (b) the sphere felt the plane
    force twice (measured: a 6.7e-8 m jump on the first step across a vertex of an 8 x 8
    plate). Ranking: face before edge before vertex, then the lower triangle index.

    slot: scalar index in the row; tris, region, dist, valid [Kw], point [Kw, 3]: the row's
    candidates; share [Kw]: the slot's row of ``shared_vertices``. Only a touching slot needs
    asking: a slot that shadows a touching one is within ``tol`` of touching itself."""
    cls = jnp.where(region == FACE, 0, jnp.where(region <= VERT_C, 2, 1))
    feat = jnp.asarray(_FEATURE_BITS, jnp.int32)[region[slot]]
    other = valid & (share != 0)
    shares = (feat != 0) & ((share & feat) == feat) & other
    dj, cj, tj = dist[slot], cls[slot], tris[slot]
    ranks_before = (cls < cj) | ((cls == cj) & (tris < tj))
    wins = (dist < dj - tol) | ((jnp.abs(dist - dj) <= tol) & ranks_before)
    gap = point - point[slot][None, :]
    same_point = gap[:, 0] ** 2 + gap[:, 1] ** 2 + gap[:, 2] ** 2 <= tol_point**2
    return jnp.any(shares & wins) | jnp.any(other & same_point & ranks_before)


def tie_tolerances(x, radius):
    """Distance and point tolerances for ties between candidates of a sphere at x [3]."""
    eps = jnp.finfo(x.dtype).eps
    scale = jnp.max(jnp.abs(x)) + radius
    # closest points computed from two triangles differ by a few roundings of the coordinates
    return 4.0 * eps * scale, 64.0 * eps * scale


def candidates_closest(walls, x, tris, t):
    """Per candidate (sphere centre x [K, 3], triangle tris [K], n_tri = none): closest
    point [K, 3], region [K], distance [K], valid [K] (a real triangle of an active wall)."""
    # materialised here, not fused into the dedupe tests that read them, which would
    # recompute them per test
    p, region, dist = jax.lax.optimization_barrier(
        jax.vmap(lambda xk, c: closest(walls, xk, c, t))(x, tris))
    valid = (tris < walls.n_tri) & walls.active(t)[walls.tri_group[tris]]
    return p, region, dist, valid


def wall_row_geometry(walls, x, radius, tris, share, t):
    """Per slot of one row: (contact point [Kw,3], normal [Kw,3], overlap [Kw], keep [Kw]).

    The whole row at once; the engine asks ``dominated`` of touching slots only."""
    p, region, dist, valid = candidates_closest(
        walls, jnp.broadcast_to(x, (tris.shape[0], 3)), tris, t)
    tol, tol_point = tie_tolerances(x, radius)
    slots = jnp.arange(tris.shape[0])
    shadow = jax.vmap(dominated, in_axes=(0, None, None, None, None, 0, None, None, None))(
        slots, tris, region, dist, p, share, valid, tol, tol_point)
    overlap = radius - dist
    keep = valid & (overlap > 0) & ~shadow
    normal = (p - x[None, :]) / jnp.where(dist > 0, dist, 1.0)[:, None]
    return p, normal, overlap, keep


def match_history(keys_prev, hist_prev, key_now, init=0.0):
    """The history leaf stored under patch key ``key_now`` in a row (``init`` if none).
    keys_prev [Kw], hist_prev [Kw, ...], key_now scalar (-1: none)."""
    match = keys_prev == key_now
    return jnp.where(jnp.any(match), hist_prev[jnp.argmax(match)], init)
