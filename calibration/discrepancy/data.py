"""KPI tables for the discrepancy diagnosis: reading, validation, matching of conditions.

Two layouts, told apart by the header (column order free, ``#`` lines are comments):

* summary rows ``material,H,kpi,mean,sd,n`` (an optional ``source`` column is ignored),
* replicate rows ``material,H,kpi,replicate,value`` (one row per repeat; mean, sd and n are
  computed from the values, and the values are kept for rank/median-based tests).

Every check runs before any statistics, and an error names the file, the line, the key and
the value.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SUMMARY_COLUMNS = ("material", "H", "kpi", "mean", "sd", "n")
REPLICATE_COLUMNS = ("material", "H", "kpi", "replicate", "value")
OPTIONAL_COLUMNS = ("source",)

# Units for the words of the report; a KPI missing here is printed without a unit.
UNITS = {"t_d": "s", "m_h": "kg", "H_c": "m", "phi_h": "", "MSE": ""}


def vocabulary() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The allowed ``(materials, kpis)``: the rig's materials and the KPI registry's scalar
    KPIs (``experiments.kpis.registry``; other accepted spellings are read as these)."""
    from experiments.kpis.registry import scalar_names
    from experiments.materials import MATERIALS

    return tuple(MATERIALS), scalar_names()


def _hkey(H: float) -> float:
    """Heights compare to 1e-9 m (the tables print at most a few decimals)."""
    return round(float(H), 9)


@dataclass(frozen=True)
class KPICondition:
    """One (material, H, kpi) cell of a KPI table: ``mean`` +- ``sd`` over ``n`` repeats.

    ``values`` holds the replicates (shape (n,)) when the table was replicate-level, else
    None. ``where`` is ``file:line`` of the (first) row, for error messages.
    """

    material: str
    H: float
    kpi: str
    mean: float
    sd: float
    n: int
    where: str
    values: np.ndarray | None = field(default=None, compare=False)

    @property
    def key(self) -> tuple[str, float, str]:
        return (self.material, _hkey(self.H), self.kpi)


@dataclass
class KPITable:
    """The conditions of one KPI file, in file order; ``layout`` is 'summary' or 'replicate'."""

    path: str
    layout: str
    conditions: list[KPICondition]

    def by_key(self) -> dict[tuple[str, float, str], KPICondition]:
        return {c.key: c for c in self.conditions}


def _number(where: str, key: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"{where}: {key}={text!r} is not a number") from None
    if not math.isfinite(v):
        raise ValueError(f"{where}: {key}={text!r} must be finite")
    return v


def read_kpi_table(path: str | Path) -> KPITable:
    """Read and check a KPI CSV in the summary or the replicate layout.

    Raises:
        ValueError: unknown header, material or kpi; non-numeric or non-finite values;
            H <= 0; sd < 0; n < 1 or not an integer; a duplicate condition (summary) or a
            duplicate replicate; each naming ``file:line``, the key and the value.
    """
    from experiments.kpis.registry import canonical

    path = Path(path)
    materials, kpis = vocabulary()
    rows = [(i, ln) for i, ln in enumerate(path.read_text().splitlines(), 1)
            if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows:
        raise ValueError(f"{path}: no header (expected {','.join(SUMMARY_COLUMNS)} or "
                         f"{','.join(REPLICATE_COLUMNS)})")
    head_line, head_text = rows[0]
    header = [h.strip() for h in next(csv.reader([head_text]))]
    cols = set(header) - set(OPTIONAL_COLUMNS)
    if cols == set(SUMMARY_COLUMNS) and len(header) == len(set(header)):
        layout = "summary"
    elif cols == set(REPLICATE_COLUMNS) and len(header) == len(set(header)):
        layout = "replicate"
    else:
        raise ValueError(f"{path}:{head_line}: header {','.join(header)!r} is neither "
                         f"{','.join(SUMMARY_COLUMNS)}[,source] nor "
                         f"{','.join(REPLICATE_COLUMNS)}[,source]")
    parsed = []
    for (lineno, _), fields in zip(rows[1:], csv.reader(t for _, t in rows[1:])):
        where = f"{path}:{lineno}"
        if len(fields) != len(header):
            raise ValueError(f"{where}: expected {len(header)} fields ({','.join(header)}), "
                             f"got {len(fields)}")
        rec = {k: v.strip() for k, v in zip(header, fields)}
        rec["kpi"] = canonical(rec["kpi"]) or rec["kpi"]  # e.g. 'mse' -> 'MSE'
        for key, allowed in (("material", materials), ("kpi", kpis)):
            if rec[key] not in allowed:
                raise ValueError(f"{where}: {key}={rec[key]!r} is not one of {allowed}")
        H = _number(where, "H", rec["H"])
        if H <= 0.0:
            raise ValueError(f"{where}: H={rec['H']!r} must be > 0")
        if layout == "summary":
            mean = _number(where, "mean", rec["mean"])
            sd = _number(where, "sd", rec["sd"])
            if sd < 0.0:
                raise ValueError(f"{where}: sd={rec['sd']!r} must be >= 0")
            try:
                n = int(rec["n"])
            except ValueError:
                raise ValueError(f"{where}: n={rec['n']!r} is not an integer") from None
            if n < 1:
                raise ValueError(f"{where}: n={rec['n']!r} must be >= 1")
            if n == 1 and sd > 0.0:
                # one repeat carries no spread; an sd given with it would come from elsewhere
                raise ValueError(f"{where}: sd={rec['sd']!r} with n=1: one repeat has no SD "
                                 f"(give sd=0 or the repeats)")
            parsed.append((where, rec["material"], H, rec["kpi"], mean, sd, n))
        else:
            parsed.append((where, rec["material"], H, rec["kpi"], rec["replicate"],
                           _number(where, "value", rec["value"])))
    if not parsed:
        raise ValueError(f"{path}: no data rows after the header")
    return KPITable(str(path), layout, _conditions(str(path), layout, parsed))


def _conditions(path: str, layout: str, parsed: list[tuple]) -> list[KPICondition]:
    if layout == "summary":
        out, seen = [], {}
        for where, mat, H, kpi, mean, sd, n in parsed:
            c = KPICondition(mat, H, kpi, mean, sd, n, where)
            if c.key in seen:
                raise ValueError(f"{where}: duplicate condition material={mat!r}, H={H:g}, "
                                 f"kpi={kpi!r} (first at {seen[c.key]})")
            seen[c.key] = where
            out.append(c)
        return out
    groups: dict[tuple, list] = {}
    reps: dict[tuple, str] = {}
    for where, mat, H, kpi, rep, value in parsed:
        key = (mat, _hkey(H), kpi)
        if (key, rep) in reps:
            raise ValueError(f"{where}: duplicate replicate={rep!r} for material={mat!r}, "
                             f"H={H:g}, kpi={kpi!r} (first at {reps[key, rep]})")
        reps[key, rep] = where
        groups.setdefault(key, []).append((where, H, value))
    out = []
    for (mat, _, kpi), items in groups.items():
        v = np.array([x for _, _, x in items])
        sd = float(np.std(v, ddof=1)) if v.size > 1 else 0.0
        out.append(KPICondition(mat, items[0][1], kpi, float(v.mean()), sd, int(v.size),
                                items[0][0], values=v))
    return out


@dataclass
class Matched:
    """Measured and simulated conditions paired by (material, H, kpi), in measured order;
    conditions found on one side only are listed, not dropped silently."""

    pairs: list[tuple[KPICondition, KPICondition]]  # (measured, simulated)
    only_measured: list[KPICondition]
    only_simulated: list[KPICondition]


def match_conditions(measured: KPITable, simulated: KPITable) -> Matched:
    """Pair the two tables' conditions.

    Raises:
        ValueError: no condition in common, naming both files and their first rows.
    """
    sim = simulated.by_key()
    meas = measured.by_key()
    pairs = [(m, sim[m.key]) for m in measured.conditions if m.key in sim]
    if not pairs:
        fm, fs = measured.conditions[0], simulated.conditions[0]
        raise ValueError(
            f"no (material, H, kpi) condition in common between {measured.path} and "
            f"{simulated.path} (e.g. {fm.where}: {fm.material}, H={fm.H:g}, {fm.kpi}; "
            f"{fs.where}: {fs.material}, H={fs.H:g}, {fs.kpi})")
    return Matched(pairs,
                   [m for m in measured.conditions if m.key not in sim],
                   [s for s in simulated.conditions if s.key not in meas])


def require_spread(pairs: Sequence[tuple[KPICondition, KPICondition]]) -> None:
    """A spread test needs n >= 2 on both sides; raise naming the first row that has n < 2."""
    for m, s in pairs:
        for side, c in (("measured", m), ("simulated", s)):
            if c.n < 2:
                raise ValueError(
                    f"{c.where}: n={c.n} for {side} material={c.material!r}, H={c.H:g}, "
                    f"kpi={c.kpi!r}: a spread test needs n >= 2 on both sides (skip the "
                    f"spread tests with spread=False / --no-spread)")
