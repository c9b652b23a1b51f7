"""Overlap-free initial placement of spheres and multi-sphere clumps in a shaped region (host).

``layered_fill`` stacks horizontal lattice layers from the bottom up, one size class per layer,
classes interleaved in proportion to what is left of them. A layer's sites are spaced by the
largest *slot* diameter of its class: for a sphere the slot is its diameter; for a clump it
may be smaller than the clump's bounding sphere (an elongated clump is ~1.6 d_eq long but
~0.6 d_eq thick), which packs far denser than bounding spheres would. Because slots may then
be too small for some orientations, every layer is checked sphere by sphere (KD-trees, scipy)
against the walls, the layers below and itself; a body in conflict gets a new random
orientation and jitter, up to ``retries`` times, and is otherwise put back in its queue for a
later layer. Spheres at slot = diameter never conflict, so for them this is the plain lattice.
Everything random comes from ``rng``: the packing repeats exactly for a seed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

Inside = Callable[[np.ndarray, np.ndarray | float], np.ndarray]


class PackingError(ValueError):
    """The bodies do not fit the region (the message names the key)."""


@dataclass(frozen=True)
class BodyShapes:
    """Sphere layout of n bodies in their body frames, padded to S spheres.

    centres: [n, S, 3] sphere centres relative to the body origin [m];
    radii: [n, S] sphere radii [m] (0 marks padding).
    """

    centres: np.ndarray
    radii: np.ndarray

    @classmethod
    def from_lists(cls, centres: Sequence[np.ndarray], radii: Sequence[np.ndarray]
                   ) -> BodyShapes:
        """From per-body arrays ([s_k, 3] centres, [s_k] radii)."""
        s = max(len(r) for r in radii)
        c = np.zeros((len(radii), s, 3))
        r = np.zeros((len(radii), s))
        for k, (ck, rk) in enumerate(zip(centres, radii)):
            c[k, : len(rk)], r[k, : len(rk)] = ck, rk
        return cls(c, r)

    @classmethod
    def spheres(cls, diameters: np.ndarray) -> BodyShapes:
        """One sphere per body, centred on it."""
        d = np.asarray(diameters, float)
        return cls(np.zeros((len(d), 1, 3)), 0.5 * d[:, None])

    @property
    def bound_diameter(self) -> np.ndarray:
        """[n] diameter of the smallest origin-centred sphere holding each body [m]."""
        return 2.0 * np.max(np.linalg.norm(self.centres, axis=2) + self.radii, axis=1)

    def world(self, idx: np.ndarray, pos: np.ndarray, quat: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Sphere centres [m, 3], radii [m] and owners [m] (position in ``idx`` [k]) of bodies
        ``idx`` with all bodies at ``pos`` [n, 3], unit quaternions ``quat`` [n, 4] (w, x, y,
        z); padding dropped."""
        c, r = self.centres[idx], self.radii[idx]
        rot = Rotation.from_quat(quat[idx][:, [1, 2, 3, 0]]).as_matrix()  # [n, 3, 3]
        x = pos[idx][:, None, :] + np.einsum("nij,nsj->nsi", rot, c)
        keep = r > 0
        body = np.broadcast_to(np.arange(len(idx))[:, None], r.shape)
        return x[keep], r[keep], body[keep]


def random_quaternions(n: int, rng: np.random.Generator) -> np.ndarray:
    """[n, 4] uniformly random unit quaternions (w, x, y, z)."""
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def conflicts(x: np.ndarray, r: np.ndarray, owner: np.ndarray, n: int, inside: Inside | None,
              fixed: Sequence[tuple[cKDTree, np.ndarray]] = (), tol: float = 1e-3
              ) -> np.ndarray:
    """[n] bool: new bodies that cannot stay where they are.

    x [m, 3], r [m], owner [m] in 0..n-1: the spheres of n new bodies. A body conflicts if a
    sphere leaves the region (``inside(points, margins)``), overlaps a fixed sphere (each
    ``(tree of centres, radii [k])`` in ``fixed``), or overlaps a sphere of a lower-numbered
    new body (so the bodies not flagged never overlap one another). ``tol``: relative
    clearance, so touching spheres count as overlapping.
    """
    bad = np.zeros(n, bool)
    if inside is not None:
        bad[owner[~inside(x, r)]] = True
    tree = cKDTree(x)
    for other, r_other in fixed:
        p = tree.sparse_distance_matrix(other, r.max() + r_other.max(), output_type="ndarray")
        hit = p["v"] < (r[p["i"]] + r_other[p["j"]]) * (1.0 + tol)
        bad[owner[p["i"][hit]]] = True
    i, j = tree.query_pairs(2.0 * r.max(), output_type="ndarray").T
    cross = owner[i] != owner[j]
    i, j = i[cross], j[cross]
    hit = np.linalg.norm(x[i] - x[j], axis=1) < (r[i] + r[j]) * (1.0 + tol)
    bad[np.maximum(owner[i[hit]], owner[j[hit]])] = True
    return bad


def size_classes(d: np.ndarray, n_classes: int, max_ratio: float) -> np.ndarray:
    """[n] class of each size d [n]: ``n_classes`` count quantiles, each split into geometric
    sub-classes until none spans more than ``max_ratio`` (largest / smallest).

    Count quantiles alone put a wide coarse tail (sinter: 16-31.5 mm) in one class whose
    lattice, spaced by its largest body, then holds the rest very loosely.
    """
    edges = np.quantile(d, np.linspace(0.0, 1.0, n_classes + 1)[1:-1])
    cls = np.searchsorted(edges, d, side="left")
    out = np.zeros(len(d), int)
    k = 0
    for c in range(n_classes):
        sel = cls == c
        if not sel.any():
            continue
        lo, hi = d[sel].min(), d[sel].max()
        parts = max(1, int(np.ceil(np.log(hi / lo) / np.log(max_ratio) - 1e-9)))
        sub = np.minimum((np.log(d[sel] / lo) / np.log(hi / lo) * parts).astype(int)
                         if parts > 1 else 0, parts - 1)
        out[sel] = k + sub
        k += parts
    return out


def layered_fill(shapes: BodyShapes, slot_d: np.ndarray, quat: np.ndarray, inside: Inside,
                 centre_x: float, half: float, z0: float, z_top: float,
                 rng: np.random.Generator, gap: float = 0.05, n_classes: int = 4,
                 max_ratio: float = 1.25, retries: int = 8, key: str = "particles"
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Centres [n, 3] and orientations [n, 4] of n bodies, no two spheres overlapping.

    shapes: the bodies' spheres; slot_d [n]: lattice slot diameter of each body [m] (its
    diameter for a sphere; a clump's may be below its bounding diameter); quat [n, 4]: the
    starting orientations (redrawn for bodies in conflict). ``inside(points [m, 3], margin
    [m] or scalar) -> [m]`` bounds the region; the square lattice spans ``centre_x +- half``
    in x and ``+- half`` in y; layers start at ``z0``. Raises ``PackingError`` naming
    ``key`` if the bodies do not fit below ``z_top``.
    """
    n = len(slot_d)
    quat = np.array(quat, float)
    bound = shapes.bound_diameter
    order = rng.permutation(n)
    cls = size_classes(slot_d, n_classes, max_ratio)
    n_classes = int(cls.max()) + 1
    queues = [order[cls[order] == c] for c in range(n_classes)]
    totals = np.array([max(len(q), 1) for q in queues], float)
    pos = np.zeros((n, 3))
    placed: list[tuple[np.ndarray, np.ndarray, float]] = []  # sphere centres, radii, top z
    z_prev, r_prev = z0, 0.0
    while any(len(q) for q in queues):
        left = np.array([len(q) for q in queues])
        c = int(np.argmax(left / totals))
        q = queues[c]
        dmax = float(slot_d[q].max())
        a, r = dmax * (1.0 + gap), 0.5 * dmax
        z = z_prev + (r_prev + r) * (1.0 + gap) if r_prev else z0 + r * (1.0 + gap)
        if z + r > z_top:
            raise PackingError(
                f"{key}: {n} bodies do not fit: {int(left.sum())} left at z = {z:.4g} m, "
                f"above the top z = {z_top:.4g} m")
        phase = rng.random(2) * a
        g = np.arange(-half + r, half - r + 1e-12, a)
        gx, gy = np.meshgrid(g + phase[0] - 0.5 * a, g + phase[1] - 0.5 * a, indexing="ij")
        sites = np.stack([gx.ravel() + centre_x, gy.ravel(), np.full(gx.size, z)], 1)
        sites = sites[inside(sites, r * (1.0 + 0.5 * gap))]
        if len(sites) == 0:  # the frustum is narrower than this class here: step up
            z_prev, r_prev = z_prev + 0.25 * r, r_prev or 1e-12
            continue
        # a class that cannot fill the layer lends its spare sites to smaller classes
        pieces = [q[: len(sites)]]
        for c2 in range(c - 1, -1, -1):
            room = len(sites) - sum(len(p) for p in pieces)
            if room <= 0:
                break
            pieces.append(queues[c2][:room])
        take = np.concatenate(pieces)
        m = len(take)
        site = sites[rng.permutation(len(sites))[:m]]
        slack = (a - np.minimum(slot_d[take], a))[:, None] * 0.45
        pos[take] = site + slack * rng.uniform(-1.0, 1.0, (m, 3)) * np.array([1.0, 1.0, 0.0])
        # only the layers a body of this layer can reach are checked against
        placed = [p for p in placed if p[2] > z - 0.5 * bound.max()]  # out of reach for good
        reach = z - 0.5 * bound[take].max()
        below = [(x[sel], rr[sel]) for x, rr, top in placed
                 if top > reach and (sel := x[:, 2] + rr > reach).any()]
        fixed = [(cKDTree(x), rr) for x, rr in below]
        pending = np.arange(m)
        for attempt in range(retries + 1):
            x, rr, owner = shapes.world(take[pending], pos, quat)
            bad = conflicts(x, rr, owner, len(pending), inside, fixed)
            ok = ~bad[owner]
            if ok.any():
                fixed.append((cKDTree(x[ok]), rr[ok]))
                placed.append((x[ok], rr[ok], float(np.max(x[ok, 2] + rr[ok]))))
            pending = pending[bad]
            if len(pending) == 0 or attempt == retries:
                break
            # a new orientation and jitter for the bodies in conflict
            k = take[pending]
            quat[k] = random_quaternions(len(k), rng)
            pos[k] = site[pending] + slack[pending] * rng.uniform(-1.0, 1.0, (len(k), 3)) * \
                np.array([1.0, 1.0, 0.0])
        failed = take[pending]
        for c2, p in zip(range(c, -1, -1), pieces):  # the failed wait for a later layer
            queues[c2] = np.concatenate([failed[cls[failed] == c2], queues[c2][len(p):]])
        z_prev, r_prev = z, r
    return pos, quat
