"""Stream compaction (``jaxdem.search.compaction``) against its brute-force twin,
``np.flatnonzero``.

The blocked triangular prefix count has edge cases at the block size (64) and its multiples,
at one level and at two (64 * 64 = 4096), and the packing must drop true entries past the
capacity while still counting them (the caller's overflow test)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdem.search.compaction import compact, prefix_count


@pytest.mark.parametrize("n", [1, 63, 64, 65, 4096, 4161, 9000])
def test_compact_matches_flatnonzero(n):
    rng = np.random.default_rng(n)
    masks = [rng.random(n) < p for p in (0.0, 0.05, 0.5, 1.0)]
    for size in sorted({1, n // 3 + 1, n, n + 5}):
        fn = jax.jit(lambda m, size=size: (*compact(m, size, -1), prefix_count(m)))
        for m in masks:
            idx, count, running = (np.asarray(a) for a in fn(jnp.asarray(m)))
            want = np.full(size, -1)
            hits = np.flatnonzero(m)[:size]
            want[:hits.size] = hits
            np.testing.assert_array_equal(idx, want)
            assert count == m.sum()
            np.testing.assert_array_equal(running, np.cumsum(m))
