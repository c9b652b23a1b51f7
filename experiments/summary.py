"""The experiment's KPI tables: per-height statistics over replicates and the paper's Table 10
rows against a measured-data file."""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np


def summarise(results) -> dict[float, dict[str, dict[str, Any]]]:
    """H -> kpi -> {values, mean, sd} over the members at that H (nan for flagged ones)."""
    from experiments.kpis import scalar_names, scalar_values

    out: dict[float, dict] = {}
    for H in sorted({r.H for r in results}):
        rs = [r for r in results if r.H == H]
        out[H] = {}
        for k in scalar_names():
            v = np.array([scalar_values(r.kpis).get(k, math.nan) if r.kpis else math.nan
                          for r in rs], float)
            ok = v[np.isfinite(v)]
            out[H][k] = {"values": v.tolist(),
                         "mean": float(ok.mean()) if ok.size else math.nan,
                         "sd": float(ok.std(ddof=1)) if ok.size > 1 else math.nan}
    return out


def compare(summary, material: str, path: str) -> list[dict]:
    """Rows of the paper's Table 10 (every KPI the measured file has): measured, simulated,
    difference [%]."""
    from experiments.kpis import scalar_names
    from experiments.measured import load_kpi_table

    records = load_kpi_table(path)
    rows = []
    for H, kp in summary.items():
        for k in scalar_names():
            rec = next((r for r in records if r.material == material and r.kpi == k
                        and math.isclose(r.H, H, abs_tol=1e-6)), None)
            if rec is None:
                continue
            sim = kp[k]
            rows.append({"H": H, "kpi": k, "measured": rec.mean, "measured_sd": rec.sd,
                         "simulated": sim["mean"], "simulated_sd": sim["sd"],
                         "difference_pct": 100.0 * (sim["mean"] - rec.mean) / rec.mean})
    return rows


def _fmt(v: float) -> str:
    return "nan" if not math.isfinite(v) else f"{v:.4g}"


def print_tables(results, summary, rows, out=None) -> None:
    from experiments.kpis import scalar_kpis

    out = out or sys.stdout
    for r in results:
        print(f"member H={r.H:g} m seed={r.seed}: {r.message}; {r.n_particles} bodies, "
              f"{r.n_spheres} spheres, {r.steps} steps, batch wall {r.wall_seconds:.1f} s",
              file=out)
    for H, kp in summary.items():
        print(f"\nH = {H:g} m", file=out)
        print(f"{'KPI':<11}{'unit':<8}{'values':<40}{'mean':>10}{'SD':>10}", file=out)
        for kpi in scalar_kpis():
            k, unit, s = kpi.name, kpi.unit, kp[kpi.name]
            vals = ", ".join(_fmt(v) for v in s["values"])
            print(f"{k:<11}{unit:<8}{vals:<40}{_fmt(s['mean']):>10}{_fmt(s['sd']):>10}",
                  file=out)
    if rows:
        print("\nKPI        H      Exp.                Sim.                Difference", file=out)
        for c in rows:
            print(f"{c['kpi']:<11}{c['H']:<7g}{_fmt(c['measured']):>8} ± "
                  f"{_fmt(c['measured_sd']):<8}{_fmt(c['simulated']):>8} ± "
                  f"{_fmt(c['simulated_sd']):<8}{c['difference_pct']:+.2f}%", file=out)
