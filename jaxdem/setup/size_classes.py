"""Size classes in the neighbour search: fine and coarse spheres on their own cell grids.

One jax-md cell size is set by the largest spheres (cutoff 2 r_max + skin). In a mixture of
pellets and sinter clumps whose spheres are several times smaller, every cell then holds tens
of small spheres and each sphere gathers 27 cells of them. Here spheres are split by radius
(static per run, chosen at build time by ``plan_classes``):

* fine-fine pairs from a jax-md Dense list with cutoff 2 r_fine_max + skin;
* coarse-coarse pairs from a jax-md Dense list with cutoff 2 r_max + skin;
* fine-coarse pairs: each fine sphere queries a jax-md cell list of the coarse spheres (cells
  of at least r_fine_max + r_max + skin, 27 of them) and keeps its coarse partners in a row of
  ``cross_width`` columns (jax-md has no two-set neighbour list; this is that list).

A pair is owned by the sphere whose row holds it: the lower index for same-class pairs, the
fine sphere for fine-coarse pairs (``pair_i`` may then exceed ``pair_j``; forces do not mind).
Fine rows hold at most K_fine + cross_width pairs and coarse rows K_coarse, which bounds the
history carry-over window. Membership is recomputed from the radii at every rebuild; the class
sizes F and C (most spheres of a class in any member) are static, padded with S.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jax_md import partition

from jaxdem.driver.status import OVERFLOW_CELLS, OVERFLOW_COARSE, OVERFLOW_CROSS
from jaxdem.pytree import pytree_dataclass, static
from jaxdem.search.neighbors import (
    _allow_rank_promotion,
    cell_box,
    dense_table,
    grown,
    neighbor_fns,
    pair_mask,
    placeholder_nbrs,
)

MIN_GAIN = 2.0  # split only if the estimated candidate work drops by this factor
MIN_RATIO = 2.0  # ... and the coarse spheres are this much larger than the fine ones
MIN_CROSS = 4  # coarse partners per fine sphere allocated at least


@dataclass(frozen=True)
class SizeClasses:
    """The static plan: spheres with radius <= threshold are fine, the others coarse."""

    threshold: float
    n_fine: int  # F, most fine spheres in any member
    n_coarse: int  # C
    cutoffs: tuple[float, float, float]  # fine-fine, coarse-coarse, fine-coarse
    boxes: tuple[tuple, tuple, tuple]  # periodic cell boxes of the three grids
    park: tuple[float, float, float]  # lattice origin for empty class slots (above the domain)


def candidate_work(radius, skin: float):
    """Relative candidate counts of the single list and of every split of the sorted radii.

    radius [N] sorted ascending. Returns (single, split [N - 1]) where split[k] keeps spheres
    0..k fine: per sphere, 27 cells x (spheres per cell ~ count x cell volume)."""
    r = np.asarray(radius, float)
    n_f = np.arange(1, len(r), dtype=float)
    n_c = len(r) - n_f
    c_f, c_c, c_x = 2 * r[:-1] + skin, 2 * r[-1] + skin, r[:-1] + r[-1] + skin
    return len(r) ** 2 * c_c ** 3, n_f ** 2 * c_f ** 3 + n_c ** 2 * c_c ** 3 + n_f * n_c * c_x ** 3


def cell_capacity(pos, cell: float) -> int:
    """Most points of ``pos`` [N, 3] in one cube of side ``cell``: what jax-md allocates."""
    if len(pos) == 0:
        return 0
    _, counts = np.unique(np.floor(np.asarray(pos) / cell).astype(np.int64), axis=0,
                          return_counts=True)
    return int(counts.max())


def measured_work(members, threshold: float | None, skin: float) -> int:
    """Candidate gathers of one rebuild (27 cells x cell capacity per sphere, all lists),
    from the members' actual sphere centres: ``members`` [(pos [S, 3], radius [S])].

    The uniform-density estimate of ``candidate_work`` misses crowding, e.g. the 44 spheres of
    a small clump packed into one fine cell, where splitting gains nothing."""
    work = 0
    for pos, r in members:
        r_max = float(r.max())
        if threshold is None:
            work = max(work, 27 * len(r) * cell_capacity(pos, 2 * r_max + skin))
            continue
        fine = r <= threshold
        r_f = float(r[fine].max()) if fine.any() else 0.0
        n_f, n_c = int(fine.sum()), int((~fine).sum())
        work = max(work, 27 * (n_f * cell_capacity(pos[fine], 2 * r_f + skin)
                               + n_c * cell_capacity(pos[~fine], 2 * r_max + skin)
                               + n_f * cell_capacity(pos[~fine], r_f + r_max + skin)))
    return work


def choose_threshold(radii, skin: float, mode: str = "auto", members=None) -> float | None:
    """The fine/coarse radius threshold, or None for one list.

    radii: radii of the valid spheres of all members. mode "off": None; "on": the best split
    whenever two sizes exist; "auto": the best split if it cuts the candidate work by
    ``MIN_GAIN`` and the coarse spheres are ``MIN_RATIO`` times larger than the fine ones, and,
    when ``members`` [(pos [S, 3], radius [S])] are given, if it also cuts the work measured
    on their actual positions (``measured_work``) by ``MIN_GAIN``."""
    r = np.sort(np.asarray(radii, float))
    if mode == "off" or r[-1] <= r[0]:
        return None
    single, split = candidate_work(r, skin)
    split = np.where(r[:-1] < r[1:], split, np.inf)  # a threshold must fall between two sizes
    k = int(np.argmin(split))
    threshold = float(np.sqrt(r[k] * r[k + 1]))
    if mode == "auto" and (split[k] * MIN_GAIN > single or r[-1] < MIN_RATIO * r[k]):
        return None
    if mode == "auto" and members is not None and (
            measured_work(members, threshold, skin) * MIN_GAIN
            > measured_work(members, None, skin)):
        return None
    return threshold


def plan_classes(radius_b, valid_b, threshold: float, skin: float, extent, top) -> SizeClasses:
    """Class sizes and grids for a batch. radius_b [B, S], valid_b [B, S] (model dtype, so
    the comparison is the kernel's); extent [3] of the domain; top [3] its upper corner."""
    fine = np.asarray(valid_b) & (np.asarray(radius_b) <= threshold)
    coarse = np.asarray(valid_b) & ~fine
    r_f = float(np.max(np.asarray(radius_b)[fine]))
    r_c = float(np.max(np.asarray(radius_b)[coarse]))
    n_f, n_c = int(fine.sum(1).max()), int(coarse.sum(1).max())
    cuts = (2 * r_f + skin, 2 * r_c + skin, r_f + r_c + skin)
    boxes = tuple(cell_box(extent, c, max(64, 4 * k))
                  for c, k in zip(cuts, (n_f, n_c, n_c), strict=True))
    park = tuple(float(v) + 2 * cuts[1] for v in top)
    return SizeClasses(threshold, n_f, n_c, cuts, boxes, park)


@pytree_dataclass
class ClassLists:
    """One member's (or, stacked, a batch's) class neighbour lists."""

    fine: partition.NeighborList  # over the F fine slots
    coarse: partition.NeighborList  # over the C coarse slots
    cross_cells: int = static()  # cell capacity of the coarse grid the fine spheres query
    cross_width: int = static()  # coarse partners kept per fine sphere


class ClassSearch:
    """The three-part search; ``tables`` is what ``neighbors.rebuild_pairs`` calls."""

    def __init__(self, plan: SizeClasses, cell_origin, capacity_multiplier: float = 1.25):
        self.plan, self.origin = plan, cell_origin
        self.fine = neighbor_fns(plan.boxes[0], plan.cutoffs[0], capacity_multiplier)
        self.coarse = neighbor_fns(plan.boxes[1], plan.cutoffs[1], capacity_multiplier)
        cells = partition.cell_list(np.asarray(plan.boxes[2]), plan.cutoffs[2],
                                    capacity_multiplier)
        self.cross = partition.CellListFns(_allow_rank_promotion(cells.allocate),
                                           _allow_rank_promotion(cells.update))
        box = np.asarray(plan.boxes[2])
        self._cells_per_side = np.floor(box / plan.cutoffs[2]).astype(np.int32)  # as jax-md
        self._cell_size = box / self._cells_per_side

    # ---- one member (jit, vmap) --------------------------------------------------------
    def members(self, particles):
        """(fine [F], coarse [C]) ascending global indices of each class, S = empty slot."""
        n = particles.radius.shape[0]
        small = particles.radius <= self.plan.threshold
        pick = lambda m, size: jnp.nonzero(m, size=size, fill_value=n)[0].astype(jnp.int32)  # noqa: E731
        return (pick(particles.sphere_valid & small, self.plan.n_fine),
                pick(particles.sphere_valid & ~small, self.plan.n_coarse))

    def slot_positions(self, pos, members):
        """[R, 3] positions of a class's slots relative to the cell origin; empty slots sit on
        a lattice above the domain, apart from everything, so they crowd no cell."""
        n, r = pos.shape[0], members.shape[0]
        k = jnp.arange(r)
        side = max(1, int(np.ceil(r ** (1 / 3))))
        lattice = jnp.stack([k % side, (k // side) % side, k // (side * side)], axis=1)
        park = (jnp.asarray(self.plan.park, pos.dtype)[None, :]
                + 1.5 * self.plan.cutoffs[1] * lattice.astype(pos.dtype))
        out = jnp.where((members < n)[:, None], pos[jnp.minimum(members, n - 1)], park)
        return out - jnp.asarray(self.origin, pos.dtype)[None, :]

    def cross_rows(self, pos, particles, fine, coarse, cells, width: int, skin: float):
        """Each fine sphere's coarse partners: ([F, width] global ids (S = none), the largest
        row count, cell overflow). cells: the coarse jax-md cell list."""
        n = pos.shape[0]
        cap = cells.cell_capacity
        flat = cells.id_buffer.reshape(-1, cap)  # row = jax-md's cell hash
        cps = jnp.asarray(self._cells_per_side)[None, None, :]
        # the fine spheres' cells in the coarse grid, hashed exactly as jax-md hashes
        at = (self.slot_positions(pos, fine) / self._cell_size[None, :]).astype(jnp.int32)
        shifts = jnp.asarray(np.stack(np.meshgrid(*[[-1, 0, 1]] * 3, indexing="ij"),
                                      -1).reshape(-1, 3), jnp.int32)
        stencil = jnp.mod(at[:, None, :] + shifts[None, :, :], cps)
        nx, ny = (int(v) for v in self._cells_per_side[:2])
        hashes = stencil[..., 0] + nx * (stencil[..., 1] + ny * stencil[..., 2])
        local = flat[hashes].reshape(fine.shape[0], 27 * cap)  # coarse slots, C = empty
        c = coarse.shape[0]
        partner = jnp.concatenate([coarse, jnp.full((1,), n, coarse.dtype)])[local]
        keep = ((local < c) & (fine < n)[:, None]
                & pair_mask(fine, partner, pos, particles.radius, particles.sphere_body,
                            particles.sphere_valid, skin))
        col = jnp.where(keep, jnp.cumsum(keep, axis=1) - 1, width)
        rows = jnp.broadcast_to(jnp.arange(fine.shape[0])[:, None], col.shape)
        out = jnp.full((fine.shape[0], width), n, jnp.int32).at[rows, col].set(
            partner, mode="drop")
        return out, jnp.max(jnp.sum(keep, axis=1)), cells.did_buffer_overflow

    def tables(self, lists: ClassLists, pos, particles, cell_origin, skin: float):
        """(new lists, [fine table, coarse table], window, overflow flags) for one member."""
        del cell_origin  # the class grids were placed at build time
        fine, coarse = self.members(particles)
        nb_f = self.fine.update(self.slot_positions(pos, fine), lists.fine)
        nb_c = self.coarse.update(self.slot_positions(pos, coarse), lists.coarse)
        cells = self.cross.update(self.slot_positions(pos, coarse), lists.cross_cells)
        cross, most, cell_over = self.cross_rows(pos, particles, fine, coarse, cells,
                                                 lists.cross_width, skin)
        args = (pos, particles.radius, particles.sphere_body, particles.sphere_valid, skin)
        own_f, part_f, keep_f = dense_table(nb_f.idx, fine, *args)
        fine_t = (own_f, jnp.concatenate([part_f, cross], axis=1),
                  jnp.concatenate([keep_f, cross < pos.shape[0]], axis=1))
        flags = (jnp.where(nb_f.did_buffer_overflow != 0, OVERFLOW_CELLS, 0)
                 | jnp.where(nb_c.did_buffer_overflow != 0, OVERFLOW_COARSE, 0)
                 | jnp.where(cell_over | (most > lists.cross_width), OVERFLOW_CROSS, 0))
        window = max(nb_f.idx.shape[1] + lists.cross_width, nb_c.idx.shape[1])
        return (ClassLists(nb_f, nb_c, lists.cross_cells, lists.cross_width),
                [fine_t, dense_table(nb_c.idx, coarse, *args)], window, flags)

    # ---- a batch (host) ----------------------------------------------------------------
    def allocate(self, particles_b, sphere_pos_b, skin: float, old: ClassLists | None = None,
                 flags: int = 0) -> ClassLists:
        """Batched lists big enough for every member at sphere_pos_b [B, S, 3]; with ``old``,
        never smaller than it, and the buffers named in ``flags`` grown by 1.5."""

        fine, coarse = jax.vmap(self.members)(particles_b)
        slots = jax.vmap(self.slot_positions)
        pos_f, pos_c = slots(sphere_pos_b, fine), slots(sphere_pos_b, coarse)

        def at_least(size: int, bit: int) -> int:
            return grown(size) if flags & bit else size

        def minimum(lst, bit):
            if old is None:
                return None
            o = jax.tree.map(lambda x: x[0], lst)
            return at_least(o.max_occupancy, bit), at_least(o.cell_list_capacity or 0, bit)

        zero = (0.0,) * 3  # slot positions are already relative to the cell origin
        nb_f = placeholder_nbrs(self.fine, pos_f, zero,
                                minimum=minimum(old.fine if old else None, OVERFLOW_CELLS))
        nb_c = placeholder_nbrs(self.coarse, pos_c, zero,
                                minimum=minimum(old.coarse if old else None, OVERFLOW_COARSE))
        cap = max(self.cross.allocate(p).cell_capacity for p in pos_c)
        # the widest row at this capacity (27 cells x cap columns cannot overflow)
        rows = jax.jit(jax.vmap(
            lambda p, par, f, c: self.cross_rows(p, par, f, c, self.cross.update(
                self.slot_positions(p, c), cap), 27 * cap, skin)[1]))
        width = max(MIN_CROSS, int(np.max(rows(sphere_pos_b, particles_b, fine, coarse)) * 1.25))
        if old is not None:
            cap = max(cap, at_least(old.cross_cells, OVERFLOW_CROSS))
            width = max(width, at_least(old.cross_width, OVERFLOW_CROSS))
        return ClassLists(nb_f, nb_c, cap, width)


def describe(lists) -> dict:
    """Static sizes of a batch's neighbour structures (for benchmarks and logs)."""
    one = lambda nl: jax.tree.map(lambda x: x[0], nl)  # noqa: E731
    if not isinstance(lists, ClassLists):
        nl = one(lists)
        return dict(widths=[nl.max_occupancy], cell_capacities=[nl.cell_list_capacity],
                    index_bytes=int(4 * nl.idx.size))
    f, c = one(lists.fine), one(lists.coarse)
    return dict(widths=[f.max_occupancy, c.max_occupancy, lists.cross_width],
                cell_capacities=[f.cell_list_capacity, c.cell_list_capacity, lists.cross_cells],
                index_bytes=int(4 * (f.idx.size + c.idx.size)))

