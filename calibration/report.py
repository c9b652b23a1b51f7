"""The campaign report: Markdown with plots, plus one JSON document.

Tables, as the paper's: Table 8 (per KPI: selected terms, adjusted R^2, lack-of-fit p),
Table 9 (calibrated parameters, D, the solution set), Table 10/11 (measured, simulated
mean +- SD, difference % at every height), and for a synthetic lab the hidden parameters
against the calibrated ones. Plots: heap contours measured against simulated (Fig. 22) where
a measured contour exists, predicted against observed KPIs per step.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .campaign.driver import CampaignResult, StepOutcome


def _f(v: Any, nd: int = 4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.{nd}g}"
    return str(v)


def table8(o: StepOutcome) -> list[dict[str, Any]]:
    rows = []
    for k, m in o.models.items():
        lof = m.lack_of_fit()
        rows.append(dict(kpi=k, n=int(m.y.size), transform=str(m.transform.kind) + (
            f" {m.transform.lam:g}" if m.transform.kind == "power" else ""),
            terms=[t for t in m.names if t != "1"], r2=m.rsquared, r2_adj=m.rsquared_adj,
            r2_pred=m.rsquared_pred, lack_of_fit_p=lof["p"], excluded=len(o.excluded[k])))
    return rows


def table9(o: StepOutcome) -> dict[str, Any]:
    opt = o.optimum
    r = o.refinement
    return dict(parameters={p: float(v) for p, v in zip(opt.parameters, opt.best_physical,
                                                         strict=True)},
                refined=None if r is None else dict(r.end),
                D=opt.D, d=opt.d, predicted=opt.predicted, fixed=o.fixed,
                desirabilities=o.desirabilities,
                solution_set=dict(size=opt.solution_set.size, fraction=opt.solution_set.fraction,
                                  spread=opt.solution_set.spread))


def to_json(res: CampaignResult) -> dict[str, Any]:
    steps = []
    for o in res.steps:
        steps.append(dict(
            name=o.spec.name, material=o.spec.material, H=o.spec.H, table8=table8(o),
            table9=table9(o), table10=o.verification, identifiability=o.identifiability,
            failures=o.failures, excluded=o.excluded,
            refinement=None if o.refinement is None else o.refinement.to_dict(),
            measured={str(H): {k: list(v) for k, v in m.items() if k != "contour"}
                      for H, m in o.measured.items()}))
    b = res.batches
    return dict(campaign=res.config.name, scenario=res.config.scenario,
                scenario_hash=res.config.scenario_hash, store=str(res.store.path),
                code_version=res.store.version, executor=res.executor, batch_size=res.batch_size,
                wall_seconds=res.wall_seconds, steps=steps,
                batches=dict(count=len(b), sizes=[x["size"] for x in b],
                             widths=[x.get("width", x["size"]) for x in b],
                             simulations=sum(x["size"] for x in b),
                             wall_seconds=sum(x["wall_seconds"] for x in b),
                             compiles=sum(x.get("compiles", 0) for x in b),
                             compile_seconds=sum(x.get("compile_seconds", 0.0) for x in b),
                             growths=sum(x.get("growths", 0) for x in b),
                             per_batch=b))


def table10_text(o: StepOutcome) -> str:
    """The Table 10/11 analogue as fixed-width text (what ``jaxdem calibrate`` prints)."""
    lines = [f"Step {o.spec.name} ({o.spec.material}): verification at the calibrated "
             "parameters",
             f"{'H [m]':>7} {'KPI':<7} {'measured':>18} {'simulated':>20} {'diff %':>8}"]
    for r in o.verification:
        meas = ("-" if r["measured"] is None else
                f"{r['measured']:.4g} +- {_f(r['measured_sd'], 2)}")
        sim = f"{_f(r['simulated'])} +- {_f(r['simulated_sd'], 2)} (n={r['n']})"
        lines.append(f"{r['H']:>7.4g} {r['kpi']:<7} {meas:>18} {sim:>20} "
                     f"{_f(r['difference_pct'], 3):>8}")
    return "\n".join(lines)


def markdown(res: CampaignResult, plots: dict[str, list[str]]) -> str:
    cfg = res.config
    nb = len(res.batches)
    sims = sum(b["size"] for b in res.batches)
    compiles = sum(b.get("compiles", 0) for b in res.batches)
    compile_s = sum(b.get("compile_seconds", 0.0) for b in res.batches)
    growths = sum(b.get("growths", 0) for b in res.batches)
    L = [f"# Calibration campaign `{cfg.name}`", "",
         f"Scenario `{cfg.scenario}` (hash {cfg.scenario_hash}); code {res.store.version}; "
         f"executor {res.executor}; store `{res.store.path}`.", "",
         f"This invocation ran {sims} simulations in {nb} batches (at most {res.batch_size} "
         f"members each, padded to one width) in {res.wall_seconds:.0f} s of wall time "
         f"(members already in the store were reused), with {compiles} compiles of the step "
         f"programs ({compile_s:.0f} s of compiling in all)" + (
             f" and **{growths} buffer growths** (the scenario's buffer estimate fell short: "
             "each growth recompiles; see `batches.per_batch` in report.json)" if growths
             else " and no buffer growth") + "." if nb else
         "Every member was already in the store: nothing was simulated "
         f"({res.wall_seconds:.0f} s).",
         ""]
    for o in res.steps:
        L += [f"## Step {o.spec.name} ({o.spec.material}, H = {o.spec.H:g} m)", ""]
        if o.fixed:
            L += ["Fixed from earlier steps: " + ", ".join(f"{k} = {v:.4g}"
                                                          for k, v in o.fixed.items()), ""]
        L += ["### Table 8 analogue: response surfaces", "",
              "| KPI | n | transform | terms | R² | adj. R² | pred. R² | lack-of-fit p "
              "| excluded |",
              "|---|---|---|---|---|---|---|---|---|"]
        for r in table8(o):
            L.append(f"| {r['kpi']} | {r['n']} | {r['transform']} | {', '.join(r['terms'])} | "
                     f"{_f(r['r2'], 3)} | {_f(r['r2_adj'], 3)} | {_f(r['r2_pred'], 3)} | "
                     f"{_f(r['lack_of_fit_p'], 3)} | {r['excluded']} |")
        t9 = table9(o)
        ss = t9["solution_set"]
        L += ["", f"### Table 9 analogue: calibrated parameters (D = {t9['D']:.3f})", "",
              "Desirability limits used: " + ", ".join(
                  f"{d['name']} U = {d['U']:.3g}" for d in t9["desirabilities"]), "",
              f"Solution set: {ss['size']} grid points with D >= {ss['fraction']:g} of the "
              "maximum.", "",
              "| parameter | calibrated | set min | set max | set share of range |"
              + (" refined on the simulator |" if t9["refined"] else ""),
              "|---|---|---|---|---|" + ("---|" if t9["refined"] else "")]
        for p, v in t9["parameters"].items():
            s = ss["spread"][p]
            L.append(f"| {p} | {v:.4g} | {s['min']:.4g} | {s['max']:.4g} | "
                     f"{s['range_fraction']:.2f} |"
                     + (f" {t9['refined'][p]:.4g} |" if t9["refined"] else ""))
        L += ["", "| KPI | target | predicted at optimum | d_i |", "|---|---|---|---|"]
        targets = {k: v[0] for k, v in o.measured.get(o.spec.H, {}).items() if k != "contour"}
        for k, v in t9["predicted"].items():
            L.append(f"| {k} | {_f(targets.get(k, 0.0 if k == 'MSE' else None))} | {_f(v)} | "
                     f"{t9['d'][k]:.3f} |")
        L += ["", "### Table 10/11 analogue: verification at the calibrated parameters", "",
              "| H [m] | KPI | measured | simulated (mean ± SD) | n | difference % |",
              "|---|---|---|---|---|---|"]
        for r in o.verification:
            meas = "-" if r["measured"] is None else \
                f"{r['measured']:.4g} ± {_f(r['measured_sd'], 2)}"
            L.append(f"| {r['H']:g} | {r['kpi']} | {meas} | {_f(r['simulated'])} ± "
                     f"{_f(r['simulated_sd'], 2)} | {r['n']} | {_f(r['difference_pct'], 3)} |")
        if o.refinement is not None:
            L += refinement_markdown(o.refinement)
        if o.identifiability:
            L += ["", "### Synthetic lab: hidden against calibrated parameters", "",
                  "| parameter | hidden | calibrated | error (coded) | propagated 1-sigma (coded) "
                  "| solution set | identified by the KPIs | hidden inside set | within 3 sigma |",
                  "|---|---|---|---|---|---|---|---|---|"]
            for r in o.identifiability:
                L.append(f"| {r['parameter']} | {r['hidden']:.4g} | {r['calibrated']:.4g} | "
                         f"{r['error_coded']:+.3f} | {_f(r.get('sigma_coded'), 3)} | "
                         f"{r['set_min']:.3g}-{r['set_max']:.3g} "
                         f"({r['range_fraction']:.0%} of range) | "
                         f"{'yes' if r['identified'] else 'no'} | "
                         f"{'yes' if r['hidden_in_set'] else 'no'} | "
                         f"{'yes' if r.get('within_3_sigma') else 'no'} |")
            free = [r["parameter"] for r in o.identifiability if not r["identified"]]
            L += ["", ("Not identified by these KPIs (the solution set spans at least half "
                       "of the range): " + ", ".join(free)) if free else
                  "Every calibrated parameter is identified (solution set under half its range)."]
        L += ["", "### Failures", ""]
        if o.failures:
            L += ["| member | first failure | remedy | final status | excluded from fits |",
                  "|---|---|---|---|---|"]
            for f in o.failures:
                L.append(f"| {f['key']} | {f['reasons'][0]} | {json.dumps(f['remedy'])} | "
                         f"{f['message']} | {'**yes**' if f['excluded'] else 'no'} |")
        else:
            L.append("None.")
        for p in plots.get(o.spec.name, []):
            L += ["", f"![{Path(p).stem}]({p})"]
        L.append("")
    return "\n".join(L)


def refinement_markdown(r) -> list[str]:
    """The refinement section of a step: the path, fresh-replicate D at start and end, the
    surrogate's error at the start, how far the optimum moved."""
    f = r.fresh
    L = ["", "### Refinement on the simulator", "",
         f"Method {r.method}" + (f" (ran {r.used}: {r.reason})" if r.method == "auto" else "")
         + f"; {len(r.path) - 1} iteration(s), {r.simulations} simulations in all"
         + (f"; **stopped**: {r.stopped}" if r.stopped else "") + ".", "",
         "| iteration | method | " + " | ".join(r.parameters) + " | L = -log D~ | "
         "dL/dx (coded) +- SE | simulations |",
         "|---|---|" + "---|" * len(r.parameters) + "---|---|---|"]
    for p in r.path:
        g = ", ".join(f"{a:+.3g} +- {b:.2g}" for a, b in zip(p.gradient, p.gradient_se,
                                                             strict=True)) or "-"
        L.append(f"| {p.iteration} | {p.method} | " + " | ".join(f"{v:.4g}" for v in p.physical)
                 + f" | {_f(p.loss)} | {g} | {p.simulations} |")
    L += ["", f"Fresh replicates (n = {f['n']}, seeds shared by start and end, none used on "
          "the path):", "",
          "| point | " + " | ".join(r.parameters) + " | D mean ± SD | D of the mean KPIs |",
          "|---|" + "---|" * len(r.parameters) + "---|---|"]
    for name, pt in (("start", r.start), ("end", r.end)):
        s = f[name]
        L.append(f"| {name} | " + " | ".join(f"{pt[p]:.4g}" for p in r.parameters)
                 + f" | {_f(s['D_mean'], 3)} ± {_f(s['D_sd'], 2)} | {_f(s['D_of_means'], 3)} |")
    L += ["", f"Paired gain in D (end - start): {_f(f['gain_mean'], 3)} ± "
          f"{_f(f['gain_se'], 2)} (SE).", "",
          "| KPI | target | surrogate at the start | simulated at the start (± SE) | "
          "error in SE |", "|---|---|---|---|---|"]
    for e in r.surrogate_error:
        L.append(f"| {e['kpi']} | {_f(e['target'])} | {_f(e['predicted'])} | "
                 f"{_f(e['simulated'])} ± {_f(e['simulated_se'], 2)} | "
                 f"{_f(e['error_in_se'], 3)} |")
    L += ["", "| parameter | shift | solution-set width | moved beyond the set |"
          + (" hidden |" if r.hidden else ""), "|---|---|---|---|" + ("---|" if r.hidden else "")]
    for p in r.parameters:
        m = r.moved[p]
        beyond = {None: "no set (D = 0)", True: "yes", False: "no"}[m["beyond_set"]]
        L.append(f"| {p} | {m['shift']:+.4g} | {_f(m['set_width'])} | {beyond} |"
                 + (f" {r.hidden[p]:.4g} |" if r.hidden else ""))
    return L


def contour_figure(o: StepOutcome, records):
    """Fig. 22 analogue: measured (synthetic-lab mean) against simulated contours per height."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    hs = [H for H in o.spec.heights if "contour" in o.measured.get(H, {})]
    if not hs:
        return None
    fig, axes = plt.subplots(1, len(hs), figsize=(4 * len(hs), 3), squeeze=False)
    for ax, H in zip(axes.ravel(), hs, strict=True):
        x, h = o.measured[H]["contour"]
        ax.plot(x, h, "k-", lw=2, label="measured (lab mean)")
        for n, r in enumerate(r for r in records if r.H == H and r.contour_h is not None):
            ax.plot(r.contour_x, r.contour_h, "-", lw=1, alpha=0.8,
                    label="simulated at optimum" if n == 0 else None)
        ax.set_title(f"{o.spec.name}, H = {H:g} m")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("heap height [m]")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def write_report(res: CampaignResult, out: str | Path | None = None) -> tuple[Path, Path]:
    """Write ``report.md``, ``report.json`` and the PNGs into ``out`` (default: the output
    directory of the campaign). Returns the Markdown and JSON paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plots import predicted_vs_observed

    out = Path(out or res.config.output)
    out.mkdir(parents=True, exist_ok=True)
    plots: dict[str, list[str]] = {}
    for o in res.steps:
        names = []
        fig = predicted_vs_observed(list(o.models.values()))
        p = f"{o.spec.name}_predicted_vs_observed.png"
        fig.savefig(out / p, dpi=90)
        plt.close(fig)
        names.append(p)
        fig = contour_figure(o, res.store.select(o.spec.name, "verify"))
        if fig is not None:
            p = f"{o.spec.name}_contours.png"
            fig.savefig(out / p, dpi=90)
            plt.close(fig)
            names.append(p)
        plots[o.spec.name] = names
    md = out / "report.md"
    md.write_text(markdown(res, plots))
    js = out / "report.json"
    js.write_text(json.dumps(_finite(to_json(res)), indent=1, allow_nan=False))
    return md, js


def _finite(o):
    if isinstance(o, dict):
        return {str(k): _finite(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_finite(v) for v in o]
    if isinstance(o, np.ndarray):
        return _finite(o.tolist())
    if isinstance(o, float | np.floating):
        return float(o) if np.isfinite(o) else None
    if isinstance(o, np.integer | np.bool_):
        return o.item()
    return o
