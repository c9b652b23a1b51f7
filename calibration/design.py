"""Experimental designs in coded units: Box-Behnken (3-7 factors), two-level full factorial,
central composite, Latin hypercube. Run order of the Box-Behnken designs is the paper's
(Tables B.1 and B.2)."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import qmc

from .levels import Levels
from .tables import Table

# Box & Behnken (1960) use all factor pairs for 3-5 factors; for 6 and 7 factors their designs
# combine a 2^3 factorial over blocks of three factors (0-based indices below).
_BBD_BLOCKS = {
    6: [(0, 1, 3), (1, 2, 4), (2, 3, 5), (0, 3, 4), (1, 4, 5), (0, 2, 5)],
    7: [(3, 4, 5), (0, 5, 6), (1, 4, 6), (0, 1, 3), (2, 3, 6), (0, 2, 4), (1, 2, 5)],
}


@dataclass
class Design:
    """Coded design points ``x`` (n_runs, k) with run ids ``runs`` (n_runs,), in run order.

    ``bound`` is the largest |coded| level the design uses (1 for Box-Behnken, alpha for a
    central composite design), so a levels check does not reject its axial points.
    """

    x: np.ndarray
    factors: list[str]
    runs: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    bound: float = 1.0
    kind: str = "custom"

    def __post_init__(self) -> None:
        self.x = np.asarray(self.x, dtype=float)
        if self.runs.size == 0:
            self.runs = np.arange(1, self.x.shape[0] + 1)
        if self.x.shape != (len(self.runs), len(self.factors)):
            raise ValueError(f"design: x {self.x.shape} does not match runs/factors")

    @property
    def n_runs(self) -> int:
        return self.x.shape[0]

    def randomised(self, seed: int) -> Design:
        """Same runs (and run ids) in a random execution order drawn from ``seed``."""
        perm = np.random.default_rng(seed).permutation(self.n_runs)
        return Design(self.x[perm], self.factors, self.runs[perm], self.bound, self.kind)

    def replicated(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Each run ``n`` times: (run ids (n_runs*n,), replicate index 1..n (n_runs*n,))."""
        return np.repeat(self.runs, n), np.tile(np.arange(1, n + 1), self.n_runs)

    def physical(self, levels: Levels) -> np.ndarray:
        return levels.to_physical(self.x)

    def to_csv(self) -> str:
        head = "run," + ",".join(self.factors)
        body = [f"{r}," + ",".join(f"{v:g}" for v in row) for r, row in zip(self.runs, self.x)]
        return "\n".join([head, *body]) + "\n"

    @classmethod
    def from_table(cls, table: Table, factors: Sequence[str] | None = None, *,
                   levels: Levels | None = None, physical: bool = False,
                   bound: float = 1.0) -> Design:
        """Design from a CSV table (``run`` + factor columns).

        ``physical``: columns hold physical values, converted with ``levels``. With ``levels``
        every value is checked against them (error names row and column).
        """
        factors = list(factors or [c for c in table.columns if c != "run"])
        raw = np.column_stack([table.col(f) for f in factors])
        runs = table.col("run")
        for r, v in enumerate(runs):
            if not float(v).is_integer():
                raise ValueError(f"{table.source} row {r + 1}, column 'run': {v:g} not an id")
        runs = runs.astype(int)
        dup = [r for r, v in enumerate(runs) if list(runs).index(v) != r]
        if dup:
            raise ValueError(f"{table.source} row {dup[0] + 1}, column 'run': duplicate run id "
                             f"{runs[dup[0]]}")
        if physical:
            if levels is None:
                raise ValueError("a design in physical units needs its levels")
            x = levels.to_coded(raw, bound=bound, source=table.source)
        else:
            x = raw
            if levels is not None:
                levels.check_coded(x, bound=bound, source=table.source)
        return cls(x, factors, runs, bound)


def _two_level(m: int) -> np.ndarray:
    """Full 2^m factorial in standard BBD order: the last factor changes fastest."""
    return np.array(list(itertools.product((-1.0, 1.0), repeat=m)))


def box_behnken(k: int, n_center: int | None = None, *, factors: Sequence[str] | None = None,
                seed: int | None = None) -> Design:
    """Box-Behnken design for 3 <= k <= 7 factors in the paper's run order.

    Edge points first (factor pairs in lexicographic order, or the Box-Behnken blocks for 6-7
    factors), then ``n_center`` centre points (default: k, as in Tables B.1 and B.2). ``seed``
    randomises the execution order while keeping run ids.
    """
    if not 3 <= k <= 7:
        raise ValueError(f"Box-Behnken designs are tabulated for 3 to 7 factors, not {k}")
    n_center = k if n_center is None else int(n_center)
    if n_center < 0:
        raise ValueError("n_center must be >= 0")
    blocks = _BBD_BLOCKS.get(k, list(itertools.combinations(range(k), 2)))
    rows = []
    for block in blocks:
        for signs in _two_level(len(block)):
            row = np.zeros(k)
            row[list(block)] = signs
            rows.append(row)
    rows.extend(np.zeros(k) for _ in range(n_center))
    d = Design(np.array(rows), list(factors or [f"x{i + 1}" for i in range(k)]),
               bound=1.0, kind="box-behnken")
    return d.randomised(seed) if seed is not None else d


def full_factorial(k: int, n_center: int = 1, *, factors: Sequence[str] | None = None,
                   seed: int | None = None) -> Design:
    """Two-level full factorial 2^k (1 <= k <= 7) in standard order, then ``n_center`` centre
    points: a screening design; its pure quadratic terms are aliased with each other (one
    for k = 1 with a centre point)."""
    if not 1 <= k <= 7:
        raise ValueError(f"a full factorial takes 1 to 7 factors, not {k}")
    if n_center < 0:
        raise ValueError("n_center must be >= 0")
    x = np.vstack([_two_level(k), np.zeros((n_center, k))])
    d = Design(x, list(factors or [f"x{i + 1}" for i in range(k)]), bound=1.0,
               kind="factorial")
    return d.randomised(seed) if seed is not None else d


def central_composite(k: int, n_center: int = 4, *, alpha: float | str = "rotatable",
                      factors: Sequence[str] | None = None, seed: int | None = None) -> Design:
    """Central composite design: 2^k factorial, 2k axial points at +-alpha, centre points.

    ``alpha``: a number, ``"rotatable"`` ((2^k)^(1/4)) or ``"face"`` (1, face-centred).
    """
    if k < 2:
        raise ValueError("a central composite design needs at least 2 factors")
    a = {"rotatable": (2.0**k) ** 0.25, "face": 1.0}.get(alpha, alpha)  # type: ignore[arg-type]
    a = float(a)
    axial = np.zeros((2 * k, k))
    for i in range(k):
        axial[2 * i, i], axial[2 * i + 1, i] = -a, a
    x = np.vstack([_two_level(k), axial, np.zeros((n_center, k))])
    d = Design(x, list(factors or [f"x{i + 1}" for i in range(k)]), bound=max(a, 1.0),
               kind="central-composite")
    return d.randomised(seed) if seed is not None else d


def latin_hypercube(k: int, n: int, *, seed: int = 0, factors: Sequence[str] | None = None,
                    optimization: str | None = None) -> Design:
    """Latin hypercube of ``n`` runs scaled to the coded cube [-1, 1]^k (scipy.stats.qmc)."""
    u = qmc.LatinHypercube(d=k, seed=seed, optimization=optimization).random(n)
    return Design(2.0 * u - 1.0, list(factors or [f"x{i + 1}" for i in range(k)]),
                  kind="latin-hypercube")
