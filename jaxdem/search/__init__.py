"""Neighbour search: jax-md"s cell and neighbour lists with the contact-history carry-over
(``neighbors``), the walls" triangle grid (``wallgrid``) and pair compaction (``compaction``).

Its names are resolved on first use (``jaxdem.lazy``).
"""

from __future__ import annotations

from jaxdem.lazy import exports

MODULES = ("neighbors", "wallgrid", "compaction")
_WHERE = {
    "batch_needs_rebuild": "neighbors",
    "build_grids": "wallgrid",
    "build_group_grid": "wallgrid",
    "carry_pair_history": "neighbors",
    "cell_box": "neighbors",
    "compact": "compaction",
    "compact_rows": "neighbors",
    "dense_table": "neighbors",
    "grown": "neighbors",
    "max_displacement_sq": "neighbors",
    "neighbor_fns": "neighbors",
    "pair_mask": "neighbors",
    "placeholder_nbrs": "neighbors",
    "prefix_count": "compaction",
    "rebuild_pairs": "neighbors",
    "single_tables": "neighbors",
    "stack_neighbor_lists": "neighbors",
}

__getattr__, __all__ = exports(__name__, MODULES, _WHERE)
