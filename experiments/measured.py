"""The paper's measured KPIs and its own simulated (EDEM) KPIs, shipped as data files.

``experiments/data/measured_kpis.csv`` (lab, Tables 4, 5, 6, 10, 11) and
``experiments/data/paper_simulated_kpis.csv`` (the calibrated EDEM model, Tables 10-11): one row
per (material, H, kpi) with mean, sd, n and the source table; ``#`` lines are comments holding
the source and the caveats of the transcription. Units: t_d s, m_h kg, H_c m, phi_h -.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

from experiments.kpis import registry
from experiments.materials import MATERIALS

DATA_DIR = Path(__file__).with_name("data")
MEASURED_CSV = DATA_DIR / "measured_kpis.csv"
PAPER_SIMULATED_CSV = DATA_DIR / "paper_simulated_kpis.csv"

_COLUMNS = ["material", "H", "kpi", "mean", "sd", "n", "source"]


@dataclass(frozen=True, slots=True)
class KPIRecord:
    """One tabulated KPI: ``mean`` +- ``sd`` over ``n`` repeats at discharge height ``H`` [m]."""

    material: str
    H: float
    kpi: str
    mean: float
    sd: float
    n: int
    source: str


def load_kpi_table(path: str | Path) -> list[KPIRecord]:
    """Records of a KPI CSV (columns ``material,H,kpi,mean,sd,n,source``, ``#`` comments).

    Raises:
        ValueError: wrong header, unknown material or kpi, non-numeric or out-of-range values,
            naming the file, line, key and value.
    """
    path = Path(path)
    lines = [
        (i, ln)
        for i, ln in enumerate(path.read_text().splitlines(), 1)
        if ln.strip() and not ln.lstrip().startswith("#")
    ]
    if not lines or next(csv.reader([lines[0][1]])) != _COLUMNS:
        raise ValueError(f"{path}: header must be {','.join(_COLUMNS)}")
    records = []
    for lineno, row in zip((i for i, _ in lines[1:]), csv.reader(ln for _, ln in lines[1:])):
        where = f"{path}:{lineno}"
        if len(row) != len(_COLUMNS):
            raise ValueError(f"{where}: expected {len(_COLUMNS)} fields, got {len(row)}")
        rec = dict(zip(_COLUMNS, row))
        if rec["material"] not in MATERIALS:
            raise ValueError(f"{where}: material={rec['material']!r} is not one of {MATERIALS}")
        kpi = registry.canonical(rec["kpi"])  # a registered KPI, any accepted spelling
        if kpi is None or registry.get(kpi).kind != registry.SCALAR:
            raise ValueError(f"{where}: kpi={rec['kpi']!r} is not one of "
                             f"{registry.scalar_names()}")
        rec["kpi"] = kpi
        try:
            values = {k: float(rec[k]) for k in ("H", "mean", "sd")}
            n = int(rec["n"])
        except ValueError as err:
            raise ValueError(f"{where}: non-numeric H/mean/sd/n in {row}: {err}") from err
        for key, value in values.items():
            if not math.isfinite(value) or value < 0.0 or (key == "H" and value == 0.0):
                raise ValueError(f"{where}: {key}={rec[key]!r} must be finite and >= 0 (H > 0)")
        if n < 1:
            raise ValueError(f"{where}: n={rec['n']!r} must be >= 1")
        records.append(
            KPIRecord(material=rec["material"], kpi=rec["kpi"], n=n, source=rec["source"], **values)
        )
    keys = [(r.material, r.H, r.kpi) for r in records]
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise ValueError(f"{path}: duplicate (material, H, kpi) = {dup}")
    return records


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
