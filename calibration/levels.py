"""Factor levels (the paper's Table 3 format) and coded <-> physical conversion."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .tables import read_records


@dataclass(frozen=True)
class Factor:
    """One factor: design column ``name`` (e.g. ``x6``), physical ``parameter`` and its levels."""

    name: str
    parameter: str
    low: float
    mid: float
    high: float

    def __post_init__(self) -> None:
        if not self.low < self.high:
            raise ValueError(f"factor {self.name}: low {self.low} must be below high {self.high}")
        if not np.isclose(self.mid, 0.5 * (self.low + self.high)):
            raise ValueError(
                f"factor {self.name}: mid {self.mid} is not halfway between {self.low} and "
                f"{self.high}; coded levels must be equally spaced"
            )

    @property
    def half_range(self) -> float:
        return 0.5 * (self.high - self.low)


@dataclass(frozen=True)
class Levels:
    """Ordered factors of one model. Coded ``x = (p - mid) / half_range``."""

    factors: tuple[Factor, ...]

    @property
    def names(self) -> list[str]:
        return [f.name for f in self.factors]

    @property
    def parameters(self) -> list[str]:
        return [f.parameter for f in self.factors]

    @property
    def mid(self) -> np.ndarray:
        return np.array([f.mid for f in self.factors])

    @property
    def half(self) -> np.ndarray:
        return np.array([f.half_range for f in self.factors])

    def __len__(self) -> int:
        return len(self.factors)

    def to_coded(self, physical: np.ndarray, *, bound: float | None = 1.0,
                 rows: Sequence[int] | None = None, source: str = "design") -> np.ndarray:
        """Physical (n, k) -> coded (n, k). ``bound``: largest |coded| accepted (None: any)."""
        p = np.atleast_2d(np.asarray(physical, dtype=float))
        x = (p - self.mid) / self.half
        if bound is not None:
            self._check(x, p, bound, rows, source)
        return x

    def to_physical(self, coded: np.ndarray) -> np.ndarray:
        """Coded (n, k) or (k,) -> physical, same shape."""
        x = np.asarray(coded, dtype=float)
        return self.mid + x * self.half

    def _check(self, x, p, bound, rows, source, coded_input=False) -> None:
        bad = np.argwhere(~(np.abs(x) <= bound + 1e-9))
        if bad.size:
            r, c = (int(v) for v in bad[0])
            f = self.factors[c]
            row = rows[r] if rows is not None else r + 1
            lo, hi = f.mid - bound * f.half_range, f.mid + bound * f.half_range
            where = f"{source} row {row}, column {f.name!r} ({f.parameter})"
            if coded_input:
                raise ValueError(f"{where}: coded value {x[r, c]:g} (physical {p[r, c]:g}) is "
                                 f"outside [{-bound:g}, {bound:g}] (physical [{lo:g}, {hi:g}])")
            raise ValueError(f"{where}: value {p[r, c]:g} is outside its levels [{lo:g}, "
                             f"{hi:g}] (coded {x[r, c]:g})")

    def check_coded(self, x: np.ndarray, *, bound: float = 1.0,
                    rows: Sequence[int] | None = None, source: str = "design") -> None:
        """Raise ValueError naming row and column if any coded value exceeds ``bound``."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        self._check(x, self.to_physical(x), bound, rows, source, coded_input=True)

    def subset(self, names: Sequence[str]) -> Levels:
        by = {f.name: f for f in self.factors}
        missing = [n for n in names if n not in by]
        if missing:
            raise ValueError(f"levels: no factor(s) {missing} (the levels have {self.names}); "
                             f"the factor names must match the design columns")
        return Levels(tuple(by[n] for n in names))

    @classmethod
    def from_records(cls, records: Sequence[Mapping[str, object]]) -> Levels:
        """From dicts with keys factor (or name), parameter, low, mid (optional), high."""
        out = []
        for n, r in enumerate(records, start=1):
            try:
                low, high = float(r["low"]), float(r["high"])  # type: ignore[arg-type]
                mid = float(r.get("mid", 0.5 * (low + high)))  # type: ignore[arg-type]
                name = str(r.get("factor", r.get("name"))).lower()
                out.append(Factor(name, str(r.get("parameter", name)), low, mid, high))
            except KeyError as err:
                raise ValueError(f"levels row {n}: missing column {err.args[0]!r}") from None
        return cls(tuple(out))

    @classmethod
    def from_csv(cls, path: str | Path, model: str | None = None) -> Levels:
        """Table 3 format (model, factor, parameter, low, mid, high); ``model`` filters rows."""
        recs = read_records(path)
        if model is not None:
            recs = [r for r in recs if r.get("model") == model]
            if not recs:
                raise ValueError(f"{path}: no factors for model {model!r}")
        return cls.from_records(recs)

    def to_records(self) -> list[dict[str, object]]:
        return [dict(factor=f.name, parameter=f.parameter, low=f.low, mid=f.mid, high=f.high)
                for f in self.factors]
