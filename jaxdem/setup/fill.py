"""Filling a region with particles: sizes from a distribution, non-overlapping placement.

Placement is a jittered cubic lattice with spacing d_max (1 + gap) in a random order; it is
fast, never overlaps, and is reproducible from the seed. The packing is loose (the driver
settles it under gravity, as a DEM fill would).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np


def sample_sizes(diameters: Sequence[float], fractions: Sequence[float], rng,
                 count: int | None = None, mass: float | None = None, density: float = 1.0,
                 basis: str = "count") -> np.ndarray:
    """Diameters drawn from a discrete distribution.

    fractions are by number (basis='count') or by mass (basis='mass'); give either ``count``
    (number of particles) or ``mass`` (total mass, with ``density``).
    """
    d = np.asarray(diameters, float)
    f = np.asarray(fractions, float)
    if d.shape != f.shape or d.ndim != 1 or len(d) == 0:
        raise ValueError("size_distribution: diameters and fractions must be equal-length lists")
    if np.any(~(d > 0)):
        raise ValueError(f"size_distribution.diameters must be > 0, got {d.tolist()!r}")
    if np.any(f < 0) or abs(f.sum() - 1.0) > 1e-6:
        raise ValueError(f"size_distribution.fractions must be >= 0 and sum to 1, "
                         f"got sum {f.sum()!r}")
    if basis not in ("count", "mass"):
        raise ValueError(f"size_distribution.basis must be 'count' or 'mass', got {basis!r}")
    if (count is None) == (mass is None):
        raise ValueError("particles: give exactly one of count or mass")
    vol = np.pi / 6.0 * d**3
    number_frac = f if basis == "count" else (f / vol) / np.sum(f / vol)
    if count is None:
        count = round(mass / (density * np.sum(number_frac * vol)))
    # exact class counts (largest remainder), then shuffled
    raw = number_frac * count
    n = np.floor(raw).astype(int)
    n[np.argsort(raw - n)[::-1][: count - n.sum()]] += 1
    out = np.repeat(d, n)
    rng.shuffle(out)
    return out


def lattice_fill(lo, hi, diameters: np.ndarray, rng, gap: float = 0.05,
                 inside: Callable[[np.ndarray, float], np.ndarray] | None = None,
                 key: str = "particles.region") -> np.ndarray:
    """Centres [n, 3] for spheres of the given diameters inside the box lo..hi.

    inside(points [m, 3], margin) -> bool [m] restricts the lattice to a shaped region.
    Fills from the bottom up. Raises if the particles do not fit.
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    d = np.asarray(diameters, float)
    a = d.max() * (1.0 + gap)
    r = 0.5 * d.max()
    axes = [np.arange(lo[k] + r, hi[k] - r + 1e-12, a) for k in range(3)]
    if any(len(ax) == 0 for ax in axes):
        raise ValueError(f"{key}: box {lo.tolist()}..{hi.tolist()} is smaller than one particle")
    gx, gy, gz = np.meshgrid(*axes, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], 1)
    if inside is not None:
        pts = pts[inside(pts, r)]
    if len(pts) < len(d):
        raise ValueError(f"{key}: {len(d)} particles do not fit (room for {len(pts)} at "
                         f"spacing {a:.4g} m)")
    # bottom layers first, random order within a layer
    order = np.lexsort((rng.random(len(pts)), np.round(pts[:, 2] / a)))
    pts = pts[order[: len(d)]]
    jitter = (a - d[:, None]) * 0.5 * (rng.random((len(d), 3)) * 2 - 1) * 0.9
    return pts + jitter
