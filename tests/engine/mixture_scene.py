"""A small pellet-clump mixture for the size-class tests: two batch members of different size.

Pellets (r 6-8 mm), clumps of 1-1.5 mm spheres, clumps with a 6 mm core and small end spheres
(one body with spheres in both size classes) and clusters of eight free 1-1.5 mm spheres, on a
jittered 17 mm lattice. About
10 % of the lattice sites are left empty at random, so the members differ in sphere and body
counts and the smaller one is padded.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxdem.setup.build import SimConfig, build
from jaxdem.setup.materials import Interaction, Material
from jaxdem.setup.particles import ParticleSet, clumps, pellets

MATS = [Material("rock", 3000.0, 1e7, 0.25)]
INTER = {("rock", "rock"): Interaction(0.5, 0.5, 0.05)}
SPACING, N_SIDE = 0.017, 4


@dataclasses.dataclass
class Template:
    centres: np.ndarray
    radii: np.ndarray
    volume: float
    inertia_per_density: np.ndarray


def _template(centres, radii) -> Template:
    """Rough mass properties are enough here: the tests compare searches, not dynamics."""
    c, r = np.asarray(centres, float), np.asarray(radii, float)
    c = c - c.mean(0)
    v = float(np.sum(4 / 3 * np.pi * r ** 3))
    return Template(c, r, v, np.full(3, 0.4 * v * (np.max(np.abs(c)) + r.max()) ** 2))


TEMPLATES = [
    _template([[0, 0, 0], [0.0065, 0, 0], [-0.0065, 0, 0], [0, 0.0065, 0], [0, -0.0065, 0],
               [0, 0, 0.0065], [0, 0, -0.0065]],
              [0.0015, 0.0012, 0.001, 0.0014, 0.001, 0.0015, 0.0011]),
    _template([[0, 0, 0], [0.0062, 0, 0], [-0.0062, 0, 0]], [0.006, 0.0012, 0.0015]),
]


def member(seed: int) -> ParticleSet:
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(*[np.arange(N_SIDE)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = (g + 0.5) * SPACING + rng.uniform(-2e-4, 2e-4, g.shape)
    # 0 pellet, 1 and 2 the clump templates, 3 a cluster of 8 free 1-1.5 mm spheres
    kind = rng.choice(4, len(x), p=[0.3, 0.3, 0.2, 0.2])
    keep = rng.random(len(x)) < 0.9
    x, kind = x[keep], kind[keep]
    corners = np.stack(np.meshgrid(*[[-0.0016, 0.0016]] * 3, indexing="ij"), -1).reshape(-1, 3)
    grains = (x[kind == 3][:, None, :] + corners[None]).reshape(-1, 3)
    x = np.concatenate([x[kind == 0], grains, x[(kind == 1) | (kind == 2)]])
    n_pel, n_cl = (kind == 0).sum() + len(grains), ((kind == 1) | (kind == 2)).sum()
    r_pel = np.concatenate([rng.uniform(0.006, 0.008, (kind == 0).sum()),
                            rng.uniform(0.001, 0.0015, len(grains))])
    # a common drift makes the lists rebuild often; the relative motion is gentle
    v = np.array([1.5, 0.0, 0.0]) + rng.normal(0.0, 0.15, (len(x), 3))
    # the grain clusters collapse, so that contacts last across rebuilds
    v[(kind == 0).sum():n_pel] -= 0.2 * np.tile(corners / np.linalg.norm(corners[0]),
                                                ((kind == 3).sum(), 1))
    q = rng.normal(size=(n_cl, 4))
    return (pellets(x[:n_pel], r_pel, "rock", velocities=v[:n_pel])
            + clumps(x[n_pel:], q, TEMPLATES, kind[(kind == 1) | (kind == 2)] - 1, "rock",
                     velocities=v[n_pel:]))


def build_mixture(size_classes: str, seeds=(0, 1), skin: float = 0.002, capacities=None):
    """(model, body state, info) of the mixture in free space, float64, no gravity.

    max_overlap is loose: a 1 mm clump sphere hit by a pellet may overlap by a fifth of its
    radius, which is harmless for comparing two searches."""
    cfg = SimConfig(dt="auto", skin=skin, dtype="float64", size_classes=size_classes,
                    capacities=capacities, gravity=(0.0, 0.0, 0.0), max_overlap=0.5)
    return build(MATS, INTER, [], [member(s) for s in seeds], cfg)
