"""KPI tables for the discrepancy diagnosis: matching of measured and simulated conditions.

The files are read by ``experiments.measured.read_kpi_table`` (the measured-data layout,
summary or replicate rows; every check runs before any statistics, and an error names the
file, the line, the key and the value).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from experiments.kpis import registry
from experiments.materials import MATERIALS
from experiments.measured import KPIRecord, KPITable, hkey, number, read_kpi_table

__all__ = [
    "KPIRecord",
    "KPITable",
    "Matched",
    "hkey",
    "match_conditions",
    "number",
    "read_kpi_table",
    "require_spread",
    "unit",
    "vocabulary",
]


def unit(kpi: str) -> str:
    """The KPI's unit for the words of the report ('' for a dimensionless or unknown one)."""
    try:
        u = registry.get(kpi).unit
    except KeyError:
        return ""
    return "" if u == "-" else u


def vocabulary() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The allowed ``(materials, kpis)``: the rig's materials and the KPI registry's scalar
    KPIs (``experiments.kpis.registry``; other accepted spellings are read as these)."""
    return tuple(MATERIALS), registry.scalar_names()


@dataclass
class Matched:
    """Measured and simulated conditions paired by (material, H, kpi), in measured order;
    conditions found on one side only are listed, not dropped silently."""

    pairs: list[tuple[KPIRecord, KPIRecord]]  # (measured, simulated)
    only_measured: list[KPIRecord]
    only_simulated: list[KPIRecord]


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


def require_spread(pairs: Sequence[tuple[KPIRecord, KPIRecord]]) -> None:
    """A spread test needs n >= 2 on both sides; raise naming the first row that has n < 2."""
    for m, s in pairs:
        for side, c in (("measured", m), ("simulated", s)):
            if c.n < 2:
                raise ValueError(
                    f"{c.where}: n={c.n} for {side} material={c.material!r}, H={c.H:g}, "
                    f"kpi={c.kpi!r}: a spread test needs n >= 2 on both sides (skip the "
                    f"spread tests with spread=False / --no-spread)")
