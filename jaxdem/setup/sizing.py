"""Buffer sizes decided before a run, from what the scenario says, not from a packing.

A buffer sized from a member's own packing differs from seed to seed and grows (recompiling)
as a heap forms, so every member and every batch of a campaign would compile programs of its
own. ``estimate`` sizes the buffers from a ``SizeHint`` (bounds on the counts, the sphere
radii, the number of spheres per solid volume) and the wall grid, so that every member of a
scenario gets the same sizes; growth (``run.Simulation``) stays as the fallback for what the
estimate misses, and is counted.

The bound is a coordination count in the densest packing a granular fill reaches:

* a sphere's candidate partners (within r_i + r_j + skin, the half list holds each pair once)
  are the sphere centres in that ball at the number density of a packing of solid fraction
  ``PHI_MAX``, less the sphere itself and its own clump's spheres (those never pair);
* touching pairs: at most ``Z_TOUCH`` per sphere, the contact number of a random packing of
  frictional spheres at rest (frictionless ones reach 6, frictional ones settle at 4-5);
* wall rows: every sphere may lie on a wall (a discharged bed spreads on the floor); wall
  candidate slots per sphere: at most what one wall-grid cell lists (a sphere only sees its
  cell), and the filled and touching slots at ``WALL_SLOTS`` and ``WALL_TOUCH`` per sphere;
* jax-md's Dense list: the full ball of the cutoff 2 r_max + skin, and its cells: the cell
  volume at the same number density, twice (the compact grid wraps, so one cell also holds
  the spheres of its images elsewhere in the domain).

Every figure then gets ``MARGIN``: head room for what the coordination bound misses, traded
against what larger buffers cost per step (``benchmarks/buffers.py`` measures both).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jaxdem.model import Capacities

PHI_MAX = 0.64  # random close packing: no poured fill or heap is denser
Z_TOUCH = 4.5  # touching neighbours per sphere, frictional random packing at rest
WALL_SLOTS = 3.0  # filled candidate slots per near-wall sphere (a flat face: 1-2 triangles)
WALL_TOUCH = 1.0  # touching slots per near-wall sphere
IMAGES = 2.0  # jax-md's grid wraps (neighbors.cell_box): a cell may hold two dense regions
MARGIN = 1.25


@dataclass(frozen=True)
class SizeHint:
    """What a scenario says about its largest member before any fill.

    n_bodies, n_spheres: bounds on the counts (the batch is padded to them); r_min, r_max:
    the smallest and largest sphere radius [m] a member can have; radii, weights: a histogram
    of the sphere radii (bin radius [m], share of spheres); spheres_per_solid: spheres per m^3
    of body volume (1 / sphere volume for solid spheres, more for overlapping clump spheres);
    spheres_per_body: of a clump (1 for spheres)."""

    n_bodies: int
    n_spheres: int
    r_min: float
    r_max: float
    radii: tuple[float, ...]
    weights: tuple[float, ...]
    spheres_per_solid: float
    spheres_per_body: float = 1.0

    def __post_init__(self):
        if self.n_bodies < 1 or self.n_spheres < self.n_bodies:
            raise ValueError(f"SizeHint: n_bodies = {self.n_bodies}, n_spheres = "
                             f"{self.n_spheres}: need 1 <= n_bodies <= n_spheres")
        if not 0 < self.r_min <= self.r_max:
            raise ValueError(f"SizeHint: r_min = {self.r_min}, r_max = {self.r_max}: need "
                             "0 < r_min <= r_max")
        if len(self.radii) != len(self.weights) or not self.radii:
            raise ValueError("SizeHint: radii and weights must be equal-length, non-empty")


def union(hints) -> SizeHint:
    """One hint bounding every member of a batch that mixes hints (materials): the largest
    counts, the widest radius range, the radius histograms pooled with equal shares, the
    densest spheres per solid volume and the fewest spheres per body (more partners)."""
    hints = list(hints)
    if len(hints) == 1:
        return hints[0]
    radii = tuple(r for h in hints for r in h.radii)
    weights = tuple(w / sum(h.weights) / len(hints) for h in hints for w in h.weights)
    return SizeHint(n_bodies=max(h.n_bodies for h in hints),
                    n_spheres=max(h.n_spheres for h in hints),
                    r_min=min(h.r_min for h in hints), r_max=max(h.r_max for h in hints),
                    radii=radii, weights=weights,
                    spheres_per_solid=max(h.spheres_per_solid for h in hints),
                    spheres_per_body=min(h.spheres_per_body for h in hints))


@dataclass(frozen=True)
class Estimate:
    """The sizes for one scenario: our contact buffers and jax-md's (neighbours per row and
    cell capacity), the same for every member."""

    capacities: Capacities
    neighbors: int
    cell_capacity: int


def _ball(r):
    return 4.0 / 3.0 * math.pi * np.asarray(r, float) ** 3


SKIN_FRACTION = 0.4  # the default neighbour skin, a share of the smallest radius


def default_skin(r_min: float) -> float:
    """The skin [m] a build takes when the config names none."""
    return SKIN_FRACTION * r_min


def bytes_before_build(hint: SizeHint, skin: float | None = None,
                       wall_cell_triangles: int = 8) -> int:
    """Device bytes of one member from its hint alone, before anything is built: the build's
    skin and cutoff, jax-md cells of one cutoff, ``wall_cell_triangles`` per wall-grid cell."""
    skin = default_skin(hint.r_min) if skin is None else float(skin)
    cutoff = 2.0 * hint.r_max + skin
    return member_bytes(hint, estimate(hint, skin, [cutoff] * 3, wall_cell_triangles))


def estimate(hint: SizeHint, skin: float, cell_size, wall_cell_triangles: int,
             margin: float = MARGIN) -> Estimate:
    """Buffer sizes for every member of a scenario (see the module doc).

    skin [m]; cell_size [3] of jax-md's cell grid [m]; wall_cell_triangles: the most triangles
    one wall-grid cell lists (0 without walls)."""
    n = PHI_MAX * hint.spheres_per_solid  # sphere centres per m^3, densest packing
    r = np.asarray(hint.radii, float)
    w = np.asarray(hint.weights, float) / np.sum(hint.weights)
    s = hint.n_spheres
    # partners of a sphere of each radius class, over the partner classes
    ball = n * (_ball(r[:, None] + r[None, :] + skin) * w[None, :]).sum(axis=1)
    partners = np.maximum(ball - hint.spheres_per_body, 0.0)
    pairs = margin * 0.5 * s * float(np.dot(w, partners))
    contacts = margin * 0.5 * s * Z_TOUCH
    cutoff = 2.0 * hint.r_max + skin
    neighbors = margin * n * float(_ball(cutoff))
    cell = margin * IMAGES * n * float(np.prod(np.asarray(cell_size, float)))
    rows = s
    slots = max(1, min(int(wall_cell_triangles), math.ceil(margin * 2 * WALL_SLOTS)))
    caps = Capacities(
        pairs=math.ceil(pairs) + 64, wall_rows=rows, wall_slots=slots,
        contacts=math.ceil(contacts) + 64,
        wall_contacts=min(rows * slots, math.ceil(margin * WALL_TOUCH * rows) + 32),
        wall_candidates=min(rows * slots, math.ceil(margin * WALL_SLOTS * rows) + 32))
    return Estimate(caps, min(math.ceil(neighbors), s - 1) if s > 1 else 1,
                    max(1, math.ceil(cell)))


HISTORY_FLOATS = 6  # per contact slot: the tangential spring and the rolling moment (3 each)


def member_bytes(hint: SizeHint, sizes: Estimate) -> int:
    """Device bytes of one member (float32 and int32), from its padded counts and buffer sizes:
    the body and sphere state, jax-md's neighbour table and cells, the pair and wall lists
    with their history, and the per-step contact rows; x3 for XLA's temporaries. A bound to
    plan batch widths with, not a measurement."""
    c = sizes.capacities
    word = 4
    # a wide size range splits the search into size classes (classes.py), whose tables stay
    # near the pair partners instead of the largest cutoff's ball
    table = min(sizes.neighbors, 4 * c.pairs // hint.n_spheres + 16)
    bodies = hint.n_bodies * (3 * 6 + 4 + 4)  # pos, vel, angmom, force, torque, ref; quat
    spheres = hint.n_spheres * (3 * 4 + 8 + table)  # positions, radii, ..., jax-md's table
    cells = 2 * hint.n_spheres * min(sizes.cell_capacity, table)  # one rebuild's gathers
    pairs = c.pairs * (2 + HISTORY_FLOATS)
    walls = c.wall_rows * c.wall_slots * (4 + HISTORY_FLOATS)
    law = (c.evaluated() + c.wall_evaluated()) * 32  # per-contact geometry and loads
    return int(3 * word * (bodies + spheres + cells + pairs + walls + law))


def device_memory() -> tuple[int, str]:
    """(bytes, name) of the first device's memory: XLA's limit on a GPU, the physical RAM
    for the CPU (``JAXDEM_HOST_MEMORY`` [bytes] states a lower host limit)."""
    import os

    import jax

    dev = jax.devices()[0]
    stats = {}
    try:
        stats = dev.memory_stats() or {}
    except Exception:  # a backend without memory statistics
        stats = {}
    if "bytes_limit" in stats:
        return int(stats["bytes_limit"]), str(dev)
    ram = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    limit = os.environ.get("JAXDEM_HOST_MEMORY")
    return (min(ram, int(float(limit))) if limit else ram), f"{dev} (host memory)"


def memory_shortfall(need: int, fraction: float) -> str | None:
    """None if ``need`` bytes fit ``fraction`` of the device's memory; else the sentence that
    says by how much (the estimate, the memory and the device), for the caller's error."""
    have, name = device_memory()
    if need <= fraction * have:
        return None
    return (f"the scenario's estimate is {need / 2**20:.1f} MiB, over {fraction:g} of the "
            f"{have / 2**20:.0f} MiB of {name}")
