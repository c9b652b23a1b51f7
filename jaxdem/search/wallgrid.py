"""Static triangle grids for finding sphere-triangle candidates.

Each wall group (walls sharing one rigid motion) gets a uniform grid in its own frame, built
once on the host: a triangle is registered in every cell whose centre lies within
``reach + half the cell diagonal`` of it, with ``reach`` = largest sphere radius + skin. A sphere
then needs only the one cell it is in to see every triangle it can touch before the next
neighbour-list rebuild. Lookup runs under jit at rebuild time.
"""

from __future__ import annotations

import numpy as np
import trimesh

from jaxdem.walls.geometry import PreparedWalls

TARGET_CELLS = 200_000


def _cell_size(lo, hi, reach):
    vol = float(np.prod(np.maximum(hi - lo, reach)))
    return max(2.0 * reach, (vol / TARGET_CELLS) ** (1.0 / 3.0))


def build_group_grid(triangles: np.ndarray, reach: float):
    """Grid for one group's triangles [n, 3, 3] (their indices are 0..n-1).

    Returns (origin [3], cell size, dims (nx, ny, nz), list of triangle-index lists per cell).
    """
    lo = triangles.min(axis=(0, 1)) - reach
    hi = triangles.max(axis=(0, 1)) + reach
    h = _cell_size(lo, hi, reach)
    dims = np.maximum(np.ceil((hi - lo) / h).astype(int), 1)
    cells: list[list[int]] = [[] for _ in range(int(np.prod(dims)))]
    limit = reach + 0.5 * np.sqrt(3.0) * h
    for t, tri in enumerate(triangles):
        c0 = np.clip(np.floor((tri.min(0) - reach - lo) / h).astype(int), 0, dims - 1)
        c1 = np.clip(np.floor((tri.max(0) + reach - lo) / h).astype(int), 0, dims - 1)
        ii, jj, kk = np.meshgrid(*(np.arange(a, b + 1) for a, b in zip(c0, c1)), indexing="ij")
        ijk = np.stack([ii.ravel(), jj.ravel(), kk.ravel()], 1)
        centres = lo + (ijk + 0.5) * h
        closest = trimesh.triangles.closest_point(np.repeat(tri[None], len(ijk), 0), centres)
        near = np.linalg.norm(closest - centres, axis=1) <= limit
        for i, j, k in ijk[near]:
            cells[(i * dims[1] + j) * dims[2] + k].append(t)
    return lo, h, tuple(int(d) for d in dims), cells


def build_grids(walls: PreparedWalls, reach: float):
    """All groups' grids packed into one table.

    Returns dict with origin [G, 3], inv_cell [G], dims (static tuple per group), offsets
    (static tuple), table [n_cells_total + 1, capacity] of global triangle ids, padded with
    T (the dummy triangle); the last row is the empty row used for spheres outside a grid.
    """
    n_tri = len(walls.triangles)
    n_groups = len(walls.group_velocity)
    origins, inv, dims, offsets, rows = [], [], [], [], []
    off = 0
    for g in range(n_groups):
        ids = np.flatnonzero(walls.tri_group == g)
        lo, h, d, cells = build_group_grid(walls.triangles[ids], reach)
        origins.append(lo)
        inv.append(1.0 / h)
        dims.append(d)
        offsets.append(off)
        rows.extend([ids[c] for c in cells])
        off += len(cells)
    cap = max([len(r) for r in rows] + [1])
    table = np.full((off + 1, cap), n_tri, np.int32)
    for r, ids in enumerate(rows):
        table[r, : len(ids)] = ids
    return {
        "origin": np.array(origins, float).reshape(-1, 3),
        "inv_cell": np.array(inv, float),
        "dims": tuple(dims),
        "offsets": tuple(offsets),
        "table": table,
    }
