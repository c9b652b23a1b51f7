"""The rebuild's pair search: jax-md's Dense list against a half-stencil search on a sorted
cell list, on B1 discharging at t = 0.9 s (the stored state of ``traffic.b1_dense``).

    python -m benchmarks.pair_search --json

Both give the half list of candidate pairs (i < j, different bodies, within r_i + r_j + skin)
sorted by owner. jax-md's Dense list gathers the 27 cells around each sphere (27 x cell
capacity candidates, each distance computed), compacts them into [S, neighbours] and our table
tests those again (``neighbors.single_tables`` + ``compact_rows``). The half-stencil search
sorts the spheres by cell, and each sphere visits its own cell (partners after it) and the 13
cells on one side of it: 14 x cell capacity candidates, one distance each, compacted straight
into the half list and sorted by (owner, partner). It is a prototype: it gives the same set of
pairs (checked) but not jax-md's order within an owner's row, so it is not in the engine.
Prints one JSON line per search: bytes and flops per sphere (XLA cost analysis), CPU time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

# the 13 cell offsets (dx, dy, dz) after (0, 0, 0) in (dz, dy, dx) order, then the own cell
HALF = (*((dx, dy, dz) for dz in (-1, 0, 1) for dy in (-1, 0, 1) for dx in (-1, 0, 1)
          if (dz, dy, dx) > (0, 0, 0)), (0, 0, 0))


def half_stencil_pairs(pos, radius, body, valid, skin: float, origin, box, cutoff: float,
                       cap: int, capacity: int):
    """Half list of P = ``capacity`` slots from a sorted cell list (periodic grid of ``box``
    from ``origin``, cells of at least ``cutoff``, at most ``cap`` spheres each).

    pos [S, 3], radius [S], body [S], valid [S]. Distances from pos itself, as
    ``neighbors.pair_mask`` takes them (a pair at the margin falls on the same side).
    Returns (pair_i [P], pair_j [P]) sorted by (i, j), S = empty; pairs found; the most spheres
    in one cell (more than ``cap``: overflow)."""
    import jax
    import jax.numpy as jnp

    from jaxdem.search.compaction import compact

    n = pos.shape[0]
    dims = np.maximum(np.floor(np.asarray(box) / cutoff).astype(int), 3)
    size = jnp.asarray(np.asarray(box) / dims, pos.dtype)
    n_cells = int(np.prod(dims))
    dims_j = jnp.asarray(dims, jnp.int32)

    def cell_id(c):
        return c[..., 0] + dims[0] * (c[..., 1] + dims[1] * c[..., 2])

    c = jnp.mod(jnp.floor((pos - jnp.asarray(origin, pos.dtype)) / size).astype(jnp.int32),
                dims_j)
    h = jnp.where(valid, cell_id(c), n_cells)
    order = jnp.argsort(h, stable=True).astype(jnp.int32)
    start = jnp.searchsorted(h[order], jnp.arange(n_cells + 1, dtype=h.dtype)).astype(jnp.int32)
    count = start[1:] - start[:-1]
    near = cell_id(jnp.mod(c[:, None, :] + jnp.asarray(HALF, jnp.int32)[None], dims_j))  # [S, 14]
    k = jnp.arange(cap, dtype=jnp.int32)
    inside = k < count[near][..., None]  # [S, 14, cap]
    j = order[jnp.minimum(start[near][..., None] + k, n - 1)]
    i = jnp.arange(n, dtype=jnp.int32)[:, None, None]
    own = (jnp.arange(len(HALF)) == len(HALF) - 1)[None, :, None]
    dist = jnp.linalg.norm(pos[j] - pos[:, None, None, :], axis=-1)
    keep = (inside & valid[:, None, None] & valid[j] & (~own | (j > i))
            & (body[j] != body[:, None, None]) & (dist < radius[:, None, None] + radius[j] + skin))
    flat = keep.reshape(-1)
    idx, found = compact(flat, capacity, flat.shape[0])
    used = idx < flat.shape[0]
    src = jnp.minimum(idx, flat.shape[0] - 1)
    # owner and partner of the kept candidates only (the row is the owner)
    own_i, own_j = src // (len(HALF) * cap), j.reshape(-1)[src]
    lo = jnp.where(used, jnp.minimum(own_i, own_j), n)
    hi = jnp.where(used, jnp.maximum(own_i, own_j), n)
    lo, hi = jax.lax.sort((lo, hi), num_keys=2)
    return lo, hi, found, jnp.max(count)


def _jaxmd_pairs(nl_fns, nbrs, pos, particles, origin, skin: float, capacity: int):
    from jaxdem.search.neighbors import compact_rows, single_tables

    nbrs, tables, _, _ = single_tables(nl_fns, nbrs, pos, particles, origin, skin)
    return compact_rows(tables, pos.shape[0], capacity)


def _cost(compiled) -> dict:
    ca = compiled.cost_analysis()
    ca = ca[0] if isinstance(ca, (list, tuple)) else ca
    return dict(bytes=float(ca.get("bytes accessed", 0.0)), flops=float(ca.get("flops", 0.0)))


def _time(f, *args, repeats: int = 5) -> float:
    import jax

    jax.block_until_ready(f(*args))
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from jaxdem.driver import xla_flags

    xla_flags.apply()
    import jax

    from benchmarks.traffic import b1_dense_sim, commit

    sim, _ = b1_dense_sim()
    model, state = sim.model, jax.tree.map(lambda x: x[0], sim.state)
    p = jax.tree.map(lambda x: x[0], model.particles)
    origin = np.asarray(model.cell_origin)
    pos = state.sphere_pos
    cap_p = model.capacities.pairs
    nb = state.nbrs
    cap_cell = int(nb.cell_list_capacity)
    skin, cutoff, n = float(model.skin), float(sim.info.cutoff), int(pos.shape[0])

    def ours(nbrs, x):
        return _jaxmd_pairs(sim.nl_fns, nbrs, x, p, origin, skin, cap_p)

    def half(x):
        return half_stencil_pairs(x, p.radius, p.sphere_body, p.sphere_valid, skin, origin,
                                  model.cell_box, cutoff, cap_cell, cap_p)

    a = jax.jit(ours).lower(nb, pos).compile()
    b = jax.jit(half).lower(pos).compile()
    ai, aj, af = a(nb, pos)
    bi, bj, bf, most = b(pos)
    pairs = lambda i, j: set(zip(np.asarray(i)[np.asarray(i) < n].tolist(),  # noqa: E731
                                 np.asarray(j)[np.asarray(i) < n].tolist()))
    same = pairs(ai, aj) == pairs(bi, bj)
    if not same:  # the pairs one search has and the other not, with their margins
        pos_h = np.asarray(pos, np.float64)
        rad = np.asarray(p.radius, np.float64)
        for name, d in (("only_jaxmd", pairs(ai, aj) - pairs(bi, bj)),
                        ("only_half", pairs(bi, bj) - pairs(ai, aj))):
            print(name, [(i, j, float(np.linalg.norm(pos_h[i] - pos_h[j]) - rad[i] - rad[j]
                                       - skin)) for i, j in sorted(d)[:5]], file=sys.stderr)
    for name, comp, call in (("jaxmd_dense", a, (nb, pos)), ("half_stencil", b, (pos,))):
        c = _cost(comp)
        out = dict(case="b1_dense", search=name, n_spheres=n, pairs_found=int(af if
                   name == "jaxmd_dense" else bf), pair_capacity=cap_p, cell_capacity=cap_cell,
                   bytes_per_sphere=c["bytes"] / n, flops_per_sphere=c["flops"] / n,
                   ms=_time(comp, *call) * 1e3, same_pairs=bool(same),
                   most_in_a_cell=int(most), platform=jax.default_backend(),
                   dtype=str(pos.dtype), commit=commit())
        print(json.dumps(out) if args.json else out, flush=True)
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
