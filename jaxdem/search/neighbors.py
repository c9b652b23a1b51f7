"""Neighbour lists: jax-md cell lists, our contact lists, the rebuild rule, history carry-over.

* jax-md (``partition.neighbor_list``, Dense) finds sphere pairs within 2 r_max + skin. It is
  built with ``dr_threshold = 0`` so that its ``update`` always rebuilds: the decision to rebuild
  is ours, taken once for the whole batch (``needs_rebuild`` + one ``lax.cond`` around the
  vmapped rebuild). Under ``vmap`` jax-md's own ``lax.cond`` would turn into a select and rebuild
  every member on every step.
* A *search* gives candidate tables (owner row, partner columns, keep mask) in global sphere
  indices: here one table from one jax-md list; ``classes.ClassSearch`` gives a fine and a coarse
  table for a mixture of very different sphere sizes. ``compact_rows`` turns the tables into a
  flat half list of P slots, sorted by owner, each pair once (forces are scattered to both
  spheres, so momentum balance is exact by construction).
* The rule: rebuild when any sphere has moved more than skin / 2 since the last rebuild, or any
  wall group has moved more than skin / 2. Until then no pair can come into contact unseen.
* History (every leaf of ``State.pair_hist``) follows the pair, not the slot:
  ``carry_pair_history`` finds each new pair in the old list.
* Overflow sets a sticky flag in the state; the driver grows the buffer and redoes the chunk.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax_md import partition, space
from jax_md.partition import PartitionError

from jaxdem.driver.status import OVERFLOW_CELLS, OVERFLOW_PAIRS


def _allow_rank_promotion(fn):
    """Run a jax-md function with implicit rank promotion allowed.

    jax-md broadcasts [N, 3] against [3] internally (cell-list capacity estimate, cell
    hashing); under ``jax_numpy_rank_promotion = "raise"`` (our test suite's strict mode, and
    any user's) its ``allocate`` and ``update`` would fail. The permission is scoped to the
    library call, so our own kernels stay under the strict rule."""

    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        with jax.numpy_rank_promotion("allow"):
            return fn(*args, **kwargs)

    return wrapped


def grown(size: int) -> int:
    """The next size of an overflowed jax-md buffer (neighbour or cell capacity)."""
    return int(size * 1.5) + 2


def neighbor_fns(box, r_cutoff: float, capacity_multiplier: float = 1.25):
    """jax-md Dense neighbour-list functions that always rebuild when updated.

    The same arguments give the same function objects, so that the programs compiled around
    them (``run.Simulation``) serve every later batch of the same shape in this process."""
    return _neighbor_fns(np.shape(box), tuple(float(v) for v in np.ravel(box)),
                         float(r_cutoff), float(capacity_multiplier), jax.config.jax_enable_x64)


@functools.lru_cache(maxsize=64)
def _neighbor_fns(shape: tuple, box: tuple, r_cutoff: float, capacity_multiplier: float,
                  x64: bool):
    displacement, _ = space.free()
    fns = partition.neighbor_list(
        displacement, jnp.asarray(np.reshape(box, shape)), r_cutoff, dr_threshold=0.0,
        capacity_multiplier=capacity_multiplier, format=partition.Dense,
    )
    return partition.NeighborListFns(_allow_rank_promotion(fns.allocate),
                                     _allow_rank_promotion(fns.update))


def dense_table(idx, members, pos, radius, body, valid, skin: float):
    """The candidate table of one jax-md Dense list, in global sphere indices.

    Args: idx [R, K] jax-md neighbours in local indices (R = empty); members [R] global index
      of each local row, ascending (S = empty slot); pos [S, 3], radius [S], body [S],
      valid [S]. Keeps each pair once (local j > local i, so also global j > i), of different
      bodies, within r_i + r_j + skin.
    Returns (owner [R], partner [R, K], keep [R, K]).
    """
    n, r = pos.shape[0], idx.shape[0]
    partner = jnp.concatenate([members, jnp.full((1,), n, members.dtype)])[idx]
    keep = (idx < r) & (idx > jnp.arange(r, dtype=idx.dtype)[:, None]) & (members < n)[:, None]
    return members, partner, keep & pair_mask(members, partner, pos, radius, body, valid, skin)


def pair_mask(owner, partner, pos, radius, body, valid, skin: float):
    """[R, K] bool: valid spheres of different bodies within r_i + r_j + skin.

    owner [R], partner [R, K] global indices (S = none; those entries are masked by the
    caller, here they only must not index out of range)."""
    n = pos.shape[0]
    i, j = jnp.minimum(owner, n - 1), jnp.minimum(partner, n - 1)
    dist = jnp.linalg.norm(pos[j] - pos[i][:, None, :], axis=-1)
    return (valid[i][:, None] & valid[j] & (body[j] != body[i][:, None])
            & (dist < radius[i][:, None] + radius[j] + skin))


def compact_rows(tables, n: int, capacity: int):
    """The half list of P slots from candidate tables, sorted by owner.

    tables: (owner [R], partner [R, K], keep [R, K]) each, global indices; a sphere owns rows
    in at most one table. A row's kept pairs go to consecutive slots starting at the number
    kept in all lower rows (CSR order), so the list is sorted by owner and every row is at
    most K long (the carry-over window).
    Returns (pair_i [P], pair_j [P]) (n = empty slot), the number of pairs found (more than
    P: overflow).
    """
    counts = jnp.zeros((n + 1,), jnp.int32)
    for owner, _, keep in tables:
        counts = counts.at[owner].add(jnp.sum(keep, axis=1, dtype=jnp.int32))
    start = jnp.cumsum(counts) - counts
    pair_i = pair_j = jnp.full((capacity,), n, jnp.int32)
    for owner, partner, keep in tables:
        slot = jnp.where(keep, start[owner][:, None] + jnp.cumsum(keep, axis=1) - 1, capacity)
        pair_i = pair_i.at[slot].set(jnp.broadcast_to(owner[:, None], slot.shape), mode="drop")
        pair_j = pair_j.at[slot].set(partner.astype(jnp.int32), mode="drop")
    return pair_i, pair_j, jnp.sum(counts[:n])


def carry_pair_history(n: int, old_i, old_j, new_i, new_j, window: int, histories, inits):
    """Move per-pair histories (a pytree of [P_old, ...] leaves) to the pairs (new_i, new_j)
    [P_new]; a pair not in the old list gets its leaf's initial value (``inits``, a pytree of
    floats of the same structure).

    n: number of spheres (the empty index). Both lists are sorted by i, so a pair's old entry,
    if any, lies among the at most ``window`` old entries of row i."""
    if window == 0:
        # a jax-md list with no neighbour columns (spheres all far apart at allocation) has
        # no pairs to carry; argmax over an empty window axis would fail
        return jax.tree.map(lambda h, v: jnp.full((new_i.shape[0], *h.shape[1:]), v, h.dtype),
                            histories, inits)
    counts = jnp.zeros((n + 1,), jnp.int32).at[old_i].add(1)
    start = jnp.cumsum(counts) - counts
    row = jnp.minimum(new_i, n)
    offs = jnp.arange(window)[None, :]
    q = jnp.minimum(start[row][:, None] + offs, old_i.shape[0] - 1)
    match = ((offs < counts[row][:, None]) & (old_j[q] == new_j[:, None])
             & (new_i < n)[:, None])
    found = jnp.any(match, axis=1)
    src = jnp.take_along_axis(q, jnp.argmax(match, axis=1)[:, None], axis=1)[:, 0]
    return jax.tree.map(
        lambda h, v: jnp.where(found.reshape((-1,) + (1,) * (h.ndim - 1)), h[src], v),
        histories, inits)


def max_displacement_sq(pos, ref, valid):
    d2 = jnp.sum((pos - ref) ** 2, axis=-1)
    return jnp.max(jnp.where(valid, d2, 0.0))


def single_tables(nl_fns, nbrs, pos, particles, cell_origin, skin: float):
    """One jax-md list over all spheres: (new list, [table], window, overflow flags)."""
    shifted = pos - jnp.asarray(cell_origin, pos.dtype)[None, :]
    nbrs = nl_fns.update(shifted, nbrs)
    table = dense_table(nbrs.idx, jnp.arange(pos.shape[0], dtype=jnp.int32), pos,
                        particles.radius, particles.sphere_body, particles.sphere_valid, skin)
    return nbrs, [table], nbrs.idx.shape[1], jnp.where(nbrs.did_buffer_overflow != 0,
                                                        OVERFLOW_CELLS, 0)


def rebuild_pairs(search, state, particles, cell_origin, skin: float, capacity: int, inits):
    """One member's candidate search, our compaction and history carry-over.

    search: jax-md ``NeighborListFns`` (one list) or a ``classes.ClassSearch``; inits: the
    history leaves' initial values (``contact.law.history_inits``)."""
    tables_fn = (functools.partial(single_tables, search)
                 if isinstance(search, partition.NeighborListFns) else search.tables)
    nbrs, tables, window, flags = tables_fn(state.nbrs, state.sphere_pos, particles,
                                            cell_origin, skin)
    n = state.sphere_pos.shape[0]
    pair_i, pair_j, found = compact_rows(tables, n, capacity)
    history = carry_pair_history(n, state.pair_i, state.pair_j, pair_i, pair_j, window,
                                 state.pair_hist, inits)
    return (nbrs, pair_i, pair_j, history,
            flags | jnp.where(found > capacity, OVERFLOW_PAIRS, 0), found)


def batch_needs_rebuild(member_disp_sq, wall_disp_sq, ok, skin: float):
    """One decision for the whole batch: any healthy member past skin / 2."""
    limit = (0.5 * skin) ** 2
    need = ((member_disp_sq > limit) | (wall_disp_sq > limit)) & ok
    return jnp.any(need)


def cell_box(extent, cutoff: float, target: int) -> tuple:
    """Size of jax-md's periodic cell grid: at most ``target`` cells of at least ``cutoff``.

    The grid wraps (jax-md's cell lists are periodic), so a box smaller than the domain is
    still exact: images of far-away particles only share cells, and the distance test with
    the free-space metric discards them. A compact grid keeps rebuilds O(N), not O(volume).
    """
    n = np.maximum(np.floor(np.asarray(extent) / cutoff).astype(int), 3)
    while np.prod(n) > target and np.any(n > 3):
        k = int(np.argmax(n))
        n[k] = max(3, int(n[k] * 0.9))
    return tuple(float(v) for v in n * cutoff * (1.0 + 1e-6))


def _list_need(pos, box, cutoff: float) -> tuple[int, int]:
    """(most neighbours within ``cutoff`` of a sphere, most spheres in one jax-md cell) for
    positions [S, 3] relative to the cell origin: what a jax-md list of ``box`` must hold."""
    from scipy.spatial import cKDTree

    pos = np.asarray(pos, np.float64)
    counts = cKDTree(pos).query_ball_point(pos, cutoff, return_length=True) - 1
    box = np.asarray(box, np.float64)
    cells = np.floor(box / cutoff).astype(np.int64)  # as jax-md grids its cells
    at = np.mod((pos / (box / cells)).astype(np.int64), cells)
    fill = np.unique(at[:, 0] + cells[0] * (at[:, 1] + cells[1] * at[:, 2]), return_counts=True)
    return int(counts.max(initial=0)), int(fill[1].max(initial=0))


def stack_neighbor_lists(template, n: int):
    """B copies of a jax-md NeighborList (same static capacities) for a vmapped update."""
    return jax.tree.map(lambda x: jnp.stack([x] * n), template)


MIN_NEIGHBORS = 12  # a fill that starts loose would otherwise allocate ~0 and regrow at once


def placeholder_nbrs(nl_fns, sphere_pos_b, cell_origin, extra_capacity: int = 0,
                     minimum=None, sized=None):
    """A batched jax-md NeighborList big enough for every member (host allocation).

    minimum: (neighbours per row, cell capacity) at least, over jax-md's sizes (the positions'
    need times its capacity multiplier). sized: (box, cutoff, neighbours, cell capacity) from
    ``sizing.estimate``: those sizes, unless the positions need more (then exactly that), so
    that every member and batch of a scenario gets the same list."""
    pos = np.asarray(sphere_pos_b)
    # in the positions' dtype, whatever JAX's x64 setting: the lists must keep the state's
    shifted = (pos - np.asarray(cell_origin)).astype(pos.dtype)
    # with the sizes given, jax-md's allocation only provides the template's layout
    lists = [nl_fns.allocate(jnp.asarray(x), extra_capacity=extra_capacity)
             for x in (shifted[:1] if sized is not None else shifted)]
    occ = max(nl.max_occupancy for nl in lists)
    cap = max(nl.cell_list_capacity or 0 for nl in lists)
    occ = max(occ, MIN_NEIGHBORS)
    if sized is not None:
        box, cutoff, occ, cap = sized
        for x in shifted:
            need_occ, need_cap = _list_need(x, box, cutoff)
            occ, cap = max(occ, need_occ), max(cap, need_cap)
    if minimum is not None:
        occ, cap = max(occ, minimum[0]), max(cap, minimum[1])
    occ = min(occ, shifted.shape[1] - 1) if shifted.shape[1] > 1 else 1
    template = dataclasses.replace(lists[0], max_occupancy=occ,
                                   cell_list_capacity=cap if lists[0].cell_list_fn else None,
                                   error=PartitionError(jnp.zeros((), jnp.uint8)))
    template = dataclasses.replace(template, idx=template.idx[:, :occ] if
                                   template.idx.shape[1] >= occ else
                                   jnp.pad(template.idx, ((0, 0), (0, occ - template.idx.shape[1])),
                                           constant_values=shifted.shape[1]))
    return stack_neighbor_lists(template, len(shifted))
