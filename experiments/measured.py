"""The measured-data layout, its one reader, and the paper's data files.

A KPI file holds, per (material, H, kpi), either summary rows ``material,H,kpi,mean,sd,n``
(an optional ``source`` column) or replicate rows ``material,H,kpi,replicate,value`` (mean,
sd and n computed from the values, which are kept); the header tells them apart (column order
free, ``#`` lines are comments holding sources and caveats). KPI names are the registry's
(``experiments.kpis.registry``; other accepted spellings read as the registered one).

Shipped: ``experiments/data/measured_kpis.csv`` (lab, Tables 4, 5, 6, 10, 11) and
``experiments/data/paper_simulated_kpis.csv`` (the calibrated EDEM model, Tables 10-11).
Units: t_d s, m_h kg, H_c m, phi_h -.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from experiments.kpis import registry
from experiments.materials import MATERIALS

DATA_DIR = Path(__file__).with_name("data")
MEASURED_CSV = DATA_DIR / "measured_kpis.csv"
PAPER_SIMULATED_CSV = DATA_DIR / "paper_simulated_kpis.csv"

SUMMARY_COLUMNS = ("material", "H", "kpi", "mean", "sd", "n")
REPLICATE_COLUMNS = ("material", "H", "kpi", "replicate", "value")
OPTIONAL_COLUMNS = ("source",)


def hkey(H: float) -> float:
    """Heights compare to 1e-9 m (the tables print at most a few decimals)."""
    return round(float(H), 9)


@dataclass(frozen=True)
class KPIRecord:
    """One (material, H [m], kpi) cell of a KPI table: ``mean`` +- ``sd`` over ``n`` repeats.

    ``values`` holds the replicates (shape (n,)) when the table was replicate-level, else
    None. ``where`` is ``file:line`` of the (first) row, for error messages; ``source`` the
    row's source column ('' without one).
    """

    material: str
    H: float
    kpi: str
    mean: float
    sd: float
    n: int
    where: str = ""
    source: str = ""
    values: np.ndarray | None = field(default=None, compare=False)

    @property
    def key(self) -> tuple[str, float, str]:
        return (self.material, hkey(self.H), self.kpi)


@dataclass
class KPITable:
    """The conditions of one KPI file, in file order; ``layout`` is 'summary' or 'replicate'."""

    path: str
    layout: str
    conditions: list[KPIRecord]

    def by_key(self) -> dict[tuple[str, float, str], KPIRecord]:
        return {c.key: c for c in self.conditions}


def number(where: str, key: str, text: str) -> float:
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
    path = Path(path)
    materials, kpis = MATERIALS, registry.scalar_names()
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
        rec["kpi"] = registry.canonical(rec["kpi"]) or rec["kpi"]  # e.g. 'mse' -> 'MSE'
        for key, allowed in (("material", materials), ("kpi", kpis)):
            if rec[key] not in allowed:
                raise ValueError(f"{where}: {key}={rec[key]!r} is not one of {allowed}")
        H = number(where, "H", rec["H"])
        if H <= 0.0:
            raise ValueError(f"{where}: H={rec['H']!r} must be > 0")
        if layout == "summary":
            mean = number(where, "mean", rec["mean"])
            sd = number(where, "sd", rec["sd"])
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
            parsed.append((where, rec["material"], H, rec["kpi"], mean, sd, n,
                           rec.get("source", "")))
        else:
            parsed.append((where, rec["material"], H, rec["kpi"], rec["replicate"],
                           number(where, "value", rec["value"])))
    if not parsed:
        raise ValueError(f"{path}: no data rows after the header")
    return KPITable(str(path), layout, _conditions(str(path), layout, parsed))


def _conditions(path: str, layout: str, parsed: list[tuple]) -> list[KPIRecord]:
    if layout == "summary":
        out, seen = [], {}
        for where, mat, H, kpi, mean, sd, n, source in parsed:
            c = KPIRecord(mat, H, kpi, mean, sd, n, where, source)
            if c.key in seen:
                raise ValueError(f"{where}: duplicate condition material={mat!r}, H={H:g}, "
                                 f"kpi={kpi!r} (first at {seen[c.key]})")
            seen[c.key] = where
            out.append(c)
        return out
    groups: dict[tuple, list] = {}
    reps: dict[tuple, str] = {}
    for where, mat, H, kpi, rep, value in parsed:
        key = (mat, hkey(H), kpi)
        if (key, rep) in reps:
            raise ValueError(f"{where}: duplicate replicate={rep!r} for material={mat!r}, "
                             f"H={H:g}, kpi={kpi!r} (first at {reps[key, rep]})")
        reps[key, rep] = where
        groups.setdefault(key, []).append((where, H, value))
    out = []
    for (mat, _, kpi), items in groups.items():
        v = np.array([x for _, _, x in items])
        sd = float(np.std(v, ddof=1)) if v.size > 1 else 0.0
        out.append(KPIRecord(mat, items[0][1], kpi, float(v.mean()), sd, int(v.size),
                                items[0][0], values=v))
    return out


def load_kpi_table(path: str | Path) -> list[KPIRecord]:
    """The records of a KPI file (``read_kpi_table``), in file order."""
    return read_kpi_table(path).conditions


def load_measured() -> list[KPIRecord]:
    """The paper's laboratory KPIs."""
    return load_kpi_table(MEASURED_CSV)


def load_paper_simulated() -> list[KPIRecord]:
    """The paper's calibrated-EDEM KPIs."""
    return load_kpi_table(PAPER_SIMULATED_CSV)


def lookup(records: list[KPIRecord], material: str, H: float, kpi: str) -> KPIRecord:
    """The record for (``material``, ``H`` [m], ``kpi``); ``KeyError`` naming it if absent."""
    for r in records:
        if r.material == material and r.kpi == kpi and math.isclose(r.H, H, abs_tol=1e-9):
            return r
    raise KeyError(f"no record for material={material!r}, H={H}, kpi={kpi!r}")


def replicate_rows(results) -> tuple[list[tuple[str, float, str, int, float]], list[str]]:
    """Replicate-layout rows ``(material, H, kpi, replicate, value)`` of run results
    (``ReplicateResult``: replicate = the member's seed), one per member with status ok and
    registered scalar KPI with a finite value; and one line per member left out (its status
    and message), so that a failed member is visible rather than silently missing."""
    from jaxdem.driver.status import Status

    rows, left_out = [], []
    for r in results:
        if r.status != Status.OK or r.kpis is None:
            left_out.append(f"material={r.material} H={r.H:g} seed={r.seed}: {r.message}")
            continue
        for kpi, v in registry.scalar_values(r.kpis).items():
            if math.isfinite(v):
                rows.append((r.material, float(r.H), kpi, int(r.seed), float(v)))
    return rows, left_out


def write_replicate_table(path: str | Path, rows, comments: list[str] = ()) -> Path:
    """Write ``rows`` (``replicate_rows``) as a replicate-layout CSV that ``read_kpi_table``
    reads back; ``comments`` become ``#`` lines above the header."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        for c in comments:
            f.write(f"# {c}\n")
        w = csv.writer(f)
        w.writerow(REPLICATE_COLUMNS)
        for mat, H, kpi, rep, value in rows:
            w.writerow([mat, repr(H), kpi, rep, repr(value)])
    return path
