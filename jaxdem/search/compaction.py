"""Stream compaction: the indices of the true entries of a mask, packed into a fixed size.

Every step packs the touching pairs and wall slots into the contact law's buffers, so this
sits on the hot path. ``jnp.nonzero(mask, size=K)`` does it with two cumulative sums and a
bincount (a scatter-add); on XLA:CPU a cumulative sum is a reduce-window, the costliest of
the three. Here it is one prefix count and one scatter: the
prefix count of a 0/1 mask is a product with a triangular matrix, done in blocks of 64
(inner block sums, then the block totals the same way), exact in float32 because every
partial sum is an integer below 2^24. Other platforms keep ``jnp.cumsum`` (on GPU a
dedicated scan kernel).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

_BLOCK = 64
_EXACT = 1 << 24  # float32 holds every integer up to here


def _triangular_prefix(x):
    """Inclusive prefix sums of x [n] float32 (integer values) by blocked triangular matmuls."""
    n = x.shape[0]
    if n <= _BLOCK:
        return x @ jnp.triu(jnp.ones((n, n), x.dtype))
    rows = -(-n // _BLOCK)
    blocks = jnp.pad(x, (0, rows * _BLOCK - n)).reshape(rows, _BLOCK)
    inner = blocks @ jnp.triu(jnp.ones((_BLOCK, _BLOCK), x.dtype))
    totals = inner[:, -1]
    before = _triangular_prefix(totals) - totals  # exclusive prefix of the block totals
    return (inner + before[:, None]).reshape(-1)[:n]


def prefix_count(mask):
    """Inclusive running count of a 1-D bool mask [n], int32: out[i] = sum(mask[:i + 1])."""
    if mask.shape[0] >= _EXACT:
        return jnp.cumsum(mask, dtype=jnp.int32)
    return jax.lax.platform_dependent(
        mask,
        cpu=lambda m: _triangular_prefix(m.astype(jnp.float32)).astype(jnp.int32),
        default=lambda m: jnp.cumsum(m, dtype=jnp.int32))


def compact(mask, size: int, fill: int):
    """The indices of mask's true entries in order, packed into ``size`` slots.

    mask [n] bool. Returns (indices [size] int32, ``fill`` where unused; how many entries are
    true, which may exceed ``size``: the caller's overflow test). Same indices as
    ``jnp.nonzero(mask, size=size, fill_value=fill)``."""
    n = mask.shape[0]
    if n == 0:
        return jnp.full((size,), fill, jnp.int32), jnp.zeros((), jnp.int32)
    count = prefix_count(mask)
    idx = jnp.arange(n, dtype=jnp.int32)
    # false entries go past the end (dropped), each to its own place: true entries take
    # count - 1 <= i < n, false ones max(n, size) + i, so every index is distinct
    slot = jnp.where(mask, count - 1, max(n, size) + idx)
    out = jnp.full((size,), fill, jnp.int32).at[slot].set(idx, mode="drop", unique_indices=True)
    return out, count[-1]
