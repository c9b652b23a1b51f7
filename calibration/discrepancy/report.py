"""``report.md`` and ``report.json`` of a diagnosis, or of an attribution (its diagnosis at the
calibrated base plus the candidates and the verdict).

JSON keys: ``diagnosis`` (one row per matched condition), ``trends``, ``pooled``,
``findings`` (the ranked table), ``contours``, ``unmatched``, and the keys that the later
stages of the discrepancy workflow fill: ``candidates`` (causes tried; empty for a diagnosis
only), ``verdict`` and ``gain``. ``verdict.status``: 'none' when nothing is flagged,
'unexplained' when something is flagged and no candidate cause explains it (for a diagnosis
only: none was tried), 'explained' when one does. With an attribution
(:func:`~.attribution.attribute`), ``candidates`` has one row per candidate (``name, params,
delta_aicc, p_lrt, heldout_before, heldout_after`` and more), ``verdict`` carries ``cause``
and the fitted ``params`` with their se, ``gain`` the winner's gain (null unless explained),
and ``attribution`` the baseline fits. Non-finite numbers are written as null.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from .attribution import Attribution
from .diagnosis import Diagnosis
from .table import fmt

Result = Diagnosis | Attribution


def _split(res: Result) -> tuple[Diagnosis, Attribution | None]:
    return (res.diagnosis, res) if isinstance(res, Attribution) else (res, None)


def verdict(diag: Diagnosis) -> dict[str, Any]:
    """The verdict of a diagnosis without candidate causes."""
    if not diag.flagged:
        return dict(status="none", cause=None, params={},
                    note="no test is significant after the Holm correction")
    return dict(status="unexplained", cause=None, params={},
                note="diagnosis only: no candidate cause was tried")


def to_json(res: Result) -> dict[str, Any]:
    diag, att = _split(res)

    def cond(c):
        return dict(material=c.material, H=c.H, kpi=c.kpi, where=c.where)

    doc = dict(
        measured=diag.measured_path, simulated=diag.simulated_path, alpha=diag.alpha,
        n_tests=diag.n_tests, spread_tested=diag.spread_tested,
        diagnosis=[r.to_dict() for r in diag.rows],
        trends=[t.to_dict() for t in diag.trends],
        pooled=[p.to_dict() for p in diag.pooled],
        findings=[f.to_dict() for f in diag.findings],
        contours=[asdict(c) for c in diag.contours],
        unmatched=dict(measured_only=[cond(c) for c in diag.only_measured],
                       simulated_only=[cond(c) for c in diag.only_simulated]),
        candidates=[], verdict=verdict(diag), gain=None, notes=diag.notes,
    )
    if att is not None:
        a = att.to_dict()
        doc.update(candidates=a.pop("candidates"), verdict=a.pop("verdict"),
                   gain=a.pop("gain"), attribution=a)
    return finite(doc)


def _p(p: float) -> str:
    return "-" if not math.isfinite(p) else f"{p:.1e}" if p < 1e-3 else f"{p:.3f}"


def markdown(res: Result, plots: list[str] | None = None) -> str:
    diag, att = _split(res)
    v = verdict(diag) if att is None else att.verdict
    out = [
        "# Model discrepancy: diagnosis", "",
        f"Measured `{diag.measured_path}` against simulated `{diag.simulated_path}`: "
        f"{len(diag.rows)} matched conditions, {diag.n_tests} tests, Holm-adjusted at "
        f"alpha = {diag.alpha:g}. Differences are simulated - measured.", "",
        f"**Verdict: {v['status']}**" + (f" ({v['cause']})" if v.get("cause") else "")
        + f": {v['note']}", "",
        *([] if att is None else _attribution_md(att)),
        "## What the simulation gets wrong (ranked)", "",
        "| | test | material | H [m] | kpi | p | p (Holm) | effect | what |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for f in diag.findings:
        out.append(f"| {'**flagged**' if f.flagged else ''} | {f.kind} | "
                   f"{f.material or 'all'} | {'all' if f.H is None else f'{f.H:g}'} | "
                   f"{f.kpi} | {_p(f.p)} | {_p(f.p_adj)} | {fmt(f.effect)} | {f.text} |")
    out += ["", "Effect sizes: bias |Hedges g|, spread |ln(sd_sim/sd_meas)|, trend |slope x H "
            "range| / mean se, pooled |mean z| (Stouffer).", "",
            "## Per condition", "",
            "| material | H | kpi | measured | simulated | bias | bias_z | p_bias | sd_ratio | "
            "p_sd | p_bf |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in diag.rows:
        d = r.to_dict()
        out.append(
            f"| {r.material} | {r.H:g} | {r.kpi} | {fmt(d['mean_meas'])} +- {fmt(d['sd_meas'])}"
            f" (n {d['n_meas']}) | {fmt(d['mean_sim'])} +- {fmt(d['sd_sim'])} (n {d['n_sim']})"
            f" | {fmt(d['bias'])} | {fmt(d['bias_z'])} | {_p(d['p_bias'])} | "
            f"{fmt(d['sd_ratio'])} | {_p(d['p_sd'])} | {_p(d['p_bf'])} |")
    if diag.trends:
        out += ["", "## Trends of the residual over H", "",
                "| material | kpi | k | slope [per m] | 95% CI | p | p (Holm) | p, se as known | "
                "method |", "|---|---|---|---|---|---|---|---|---|"]
        for t in diag.trends:
            d = t.to_dict()
            out.append(f"| {t.material} | {t.kpi} | {d['k']} | {fmt(d['slope'])} | "
                       f"[{fmt(d['ci_low'])}, {fmt(d['ci_high'])}] | {_p(d['p'])} | "
                       f"{_p(d['p_adj'])} | {_p(d['p_known_se'])} | "
                       f"{d['method'] or d['note']} |")
    if diag.contours:
        out += ["", "## Contour residual shape (descriptive)", "",
                "| material | H | offset [m] | rmse [m] | asymmetry [m] | tilt | toe meas [m] | "
                "toe sim [m] |", "|---|---|---|---|---|---|---|---|"]
        for c in diag.contours:
            out.append(f"| {c.material} | {c.H:g} | {fmt(c.offset)} | {fmt(c.rmse)} | "
                       f"{fmt(c.asymmetry)} | {fmt(c.tilt)} | {fmt(c.toe_meas)} | "
                       f"{fmt(c.toe_sim)} |")
    unmatched = [("measured", c) for c in diag.only_measured]
    unmatched += [("simulated", c) for c in diag.only_simulated]
    if unmatched:
        out += ["", "## Unmatched conditions (one side only, not tested)", ""]
        out += [f"- {side} only: {c.material} H={c.H:g} {c.kpi} ({c.where})"
                for side, c in unmatched]
    if diag.notes:
        out += ["", *[f"- {n}" for n in diag.notes]]
    if plots:
        out += ["", "## Plots", "", *[f"![{p}]({p})" for p in plots]]
    return "\n".join(out) + "\n"


def _attribution_md(att: Attribution) -> list[str]:
    out = ["## Naming the cause", "",
           f"Fitted at H = {', '.join(f'{h:g}' for h in att.calibration_heights)} m, held out "
           + (f"H = {', '.join(f'{h:g}' for h in att.heldout_heights)} m"
              if att.heldout_heights else "none") + ". Each candidate against "
           "the baseline with the base re-fitted: likelihood-ratio test (Holm), AICc, held-out "
           "RMS standardised error and log predictive density, fit p (bootstrap).", "",
           "| | candidate | params (+- se) | LR | p | p (Holm) | dAICc | held-out rms z | "
           "held-out lpd | fit p | why |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in att.candidates:
        j = c.joint
        ps = ", ".join(f"{n} {fmt(j.values[n])} +- {fmt(j.se[n])}" for n in c.params)
        out.append(f"| {'**chosen**' if c.name == att.verdict.get('cause') else ''} | "
                   f"{c.name} | {ps} | {fmt(c.lr)} | {_p(c.p_lrt)} | {_p(c.p_lrt_adj)} | "
                   f"{fmt(c.delta_aicc)} | {fmt(c.null.heldout_rms)} -> {fmt(j.heldout_rms)} | "
                   f"{fmt(c.null.heldout_lpd)} -> {fmt(j.heldout_lpd)} | {_p(j.gof_p)} | "
                   f"{c.reason} |")
    return [*out, "", *[f"- {n}" for n in att.notes], ""]


def write_report(res: Result, out: str | Path, plots: bool = True) -> tuple[Path, Path]:
    """Write ``out/report.md``, ``out/report.json`` and (``plots``) one PNG per KPI."""
    diag, _ = _split(res)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = []
    if plots:
        from .plots import contour_residuals, measured_vs_simulated

        for kpi in dict.fromkeys(r.kpi for r in diag.rows):
            fig = measured_vs_simulated(diag, kpi)
            names.append(f"discrepancy_{kpi}.png")
            fig.savefig(out / names[-1])
        if diag.contour_profiles:
            contour_residuals(diag.contour_profiles).savefig(out / "contour_residuals.png")
            names.append("contour_residuals.png")
    md, js = out / "report.md", out / "report.json"
    md.write_text(markdown(res, names))
    js.write_text(json.dumps(to_json(res), indent=1, allow_nan=False))
    return md, js


def finite(o):
    """JSON has no NaN or infinity: replace non-finite floats by None."""
    if isinstance(o, dict):
        return {k: finite(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [finite(v) for v in o]
    if isinstance(o, bool | np.bool_):
        return bool(o)
    if isinstance(o, float | np.floating):
        return float(o) if np.isfinite(o) else None
    if isinstance(o, np.integer):
        return int(o)
    return o
