"""The statistics side of a campaign step: KPI values of stored records, the RSM fits, the
Table 10/11 rows and the propagated uncertainty of a calibrated point."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from experiments.kpis.registry import contour_kpis

from ..rsm import RSMResult, fit_rsm
from ..store import Record
from .config import CampaignError, StepSpec


# ---- analysis ----------------------------------------------------------------------------
def kpi_value(r: Record, kpi: str, contour: tuple | None) -> float:
    """A record's KPI; a contour KPI (the MSE) is eq. 3 of its contour against the measured
    contour."""
    if not contour_kpis([kpi]):
        return float(r.kpis.get(kpi, math.nan))
    if contour is None or r.contour_h is None:
        return math.nan
    if r.contour_h.shape != contour[1].shape:
        raise CampaignError(f"{r.key}: contour has {r.contour_h.size} points, the measured "
                            f"one {contour[1].size}")
    return float(np.mean((r.contour_h - contour[1]) ** 2))


def paper_measured(spec: StepSpec) -> dict[float, dict[str, Any]]:
    from experiments.measured import load_measured, lookup

    recs = load_measured()
    out: dict[float, dict[str, Any]] = {}
    for H in spec.heights:
        row = {}
        for k in spec.kpi_names:
            try:
                r = lookup(recs, spec.material, H, k)
            except KeyError:
                continue
            row[k] = (r.mean, r.sd, r.n)
        out[H] = row
    return out


def fit_models(spec: StepSpec, records: Sequence[Record], contour) -> tuple[
        dict[str, RSMResult], dict[str, list[str]]]:
    models, excluded = {}, {}
    for k in spec.kpi_names:
        rows, left = [], []
        for r in records:
            v = kpi_value(r, k, contour) if r.usable else math.nan
            if r.usable and math.isfinite(v):
                rows.append((r.coded, v))
            else:
                left.append(f"{r.key} ({r.text if not r.usable else k + ' not finite'})")
        excluded[k] = left
        if len(rows) < 2 * len(spec.levels) + 2:
            raise CampaignError(f"step {spec.name!r}, KPI {k!r}: only {len(rows)} usable "
                                "results, too few to fit a response surface")
        x = np.array([c for c, _ in rows])
        y = np.array([v for _, v in rows])
        tr = spec.transforms.get(k, 1.0)
        models[k] = fit_rsm(x, y, factors=spec.levels.names, response=k, terms="full",
                            select=spec.select, transform=tr, levels=spec.levels)
    return models, excluded


def verification_rows(spec: StepSpec, records: Sequence[Record], measured, contours
                      ) -> list[dict[str, Any]]:
    """Table 10/11 analogue: per height and KPI, measured and simulated mean +- SD, diff %."""
    rows = []
    for H in spec.heights:
        rs = [r for r in records if r.H == H and r.usable]
        for k in spec.kpi_names:
            v = np.array([kpi_value(r, k, contours.get(H)) for r in rs], float)
            v = v[np.isfinite(v)]
            meas = measured.get(H, {}).get(k)
            sim_mean = float(v.mean()) if v.size else math.nan
            sim_sd = float(v.std(ddof=1)) if v.size > 1 else math.nan
            diff = (100 * (sim_mean - meas[0]) / meas[0]
                    if meas is not None and v.size and meas[0] != 0 else math.nan)
            rows.append(dict(H=H, kpi=k, measured=None if meas is None else meas[0],
                             measured_sd=None if meas is None else meas[1],
                             simulated=sim_mean, simulated_sd=sim_sd, n=int(v.size),
                             difference_pct=diff))
    return rows


def propagated_sigma(models: dict[str, RSMResult], measured: dict[str, Any],
                     x: np.ndarray) -> np.ndarray:
    """(k,) coded 1-sigma uncertainty of a calibrated point from the KPIs' uncertainty.

    Linearised: the KPI sensitivities G (m, k) at ``x`` (central differences of the fitted
    surfaces), each KPI's variance = (measured SD)^2 / n + the RSM's mean prediction
    variance sigma^2 p / n; information G^T W G, covariance its inverse (inf where singular).
    """
    rows, w = [], []
    for k, m in models.items():
        if k not in measured:
            continue
        s = m.surface()
        g = np.array([(s(x + h)[0] - s(x - h)[0]) / 2e-3 for h in 1e-3 * np.eye(x.size)])
        sd, n = measured[k][1], measured[k][2]
        resid = np.var(m.y - m.transform.inverse(m.fit.fitted), ddof=0) * len(m.terms) / m.y.size
        rows.append(g)
        w.append(1.0 / max(sd**2 / n + resid, 1e-300))
    if not rows:
        return np.full(x.size, np.inf)
    G = np.array(rows)
    info = G.T @ (np.array(w)[:, None] * G)
    ev, V = np.linalg.eigh(info)
    ok = ev > 1e-12 * max(float(ev.max()), 1e-300)
    # a direction the KPIs cannot see at all leaves the parameters along it unbounded
    free = (np.abs(V[:, ~ok]) > 0.1).any(axis=1)
    var = ((V[:, ok] ** 2) / ev[ok]).sum(axis=1)
    return np.where(free, np.inf, np.sqrt(var))
