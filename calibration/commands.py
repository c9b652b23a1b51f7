"""``jaxdem rsm fit`` and ``jaxdem rsm optimise``.

fit:      design CSV (run + factor columns) + results CSV (run [+ replicate] + KPI columns)
          -> fitted models as JSON (``--out``), a readable summary, or one JSON document.
optimise: fitted models JSON + targets (a step TOML with ``kpis``) -> calibrated parameters.
"""

from __future__ import annotations

import json
import sys
import tomllib
from pathlib import Path

import numpy as np


def add_commands(subparsers) -> None:
    rsm = subparsers.add_parser("rsm", help="response surfaces and desirability calibration")
    sub = rsm.add_subparsers(dest="rsm_command", metavar="SUBCOMMAND")
    rsm.set_defaults(func=lambda a: (rsm.print_help(), 2)[1])

    f = sub.add_parser("fit", help="fit response surface models")
    f.add_argument("--design", required=True, help="design CSV: run + factor columns")
    f.add_argument("--results", required=True, help="results CSV: run [+ replicate] + KPIs")
    f.add_argument("--levels", help="levels CSV (Table 3 format) or a step TOML")
    f.add_argument("--model", help="model name to pick from a Table 3 levels CSV")
    f.add_argument("--physical", action="store_true", help="design holds physical values")
    f.add_argument("--kpi", action="append", help="KPI column to fit (repeatable; default all)")
    f.add_argument("--select", default="stepwise",
                   choices=["stepwise", "backward", "aicc", "none"])
    f.add_argument("--alpha-enter", type=float)
    f.add_argument("--alpha-remove", type=float)
    f.add_argument("--terms", action="append", metavar="[KPI=]TERMS",
                   help="full | linear | interaction | comma list such as x1,x2,x1:x2,x1^2; "
                        "KPI=TERMS sets one KPI's terms (repeatable; default full)")
    f.add_argument("--transform", default="none",
                   help="none | log | boxcox | boxcox-raw | a power such as 0.384")
    f.add_argument("--out", help="write the fitted models here (JSON, input of optimise)")
    f.add_argument("--plots", help="directory for contour and predicted-vs-observed PNGs")
    f.add_argument("--json", action="store_true", help="print one JSON document")
    f.set_defaults(func=cmd_fit)

    o = sub.add_parser("optimise", aliases=["optimize"], help="maximise overall desirability")
    o.add_argument("--models", required=True, help="JSON written by 'rsm fit --out'")
    o.add_argument("--targets", required=True,
                   help="TOML with [[kpis]] (name, kind, target, L, U, s, w), e.g. a step file")
    o.add_argument("--grid", type=int, default=21)
    o.add_argument("--starts", type=int, help="refinement starts (default: optimise's)")
    o.add_argument("--fraction", type=float, default=0.9, help="solution-set threshold")
    o.add_argument("--plots", help="directory for the desirability landscape PNG")
    o.add_argument("--json", action="store_true", help="print one JSON document")
    o.set_defaults(func=cmd_optimise)

    from .calibrate_commands import add_commands as add_calibrate  # `jaxdem calibrate` (issue 6)

    add_calibrate(subparsers)

    from .discrepancy.commands import add_commands as add_discrepancy  # `jaxdem discrepancy`

    add_discrepancy(subparsers)


def _levels(args, factors):
    from .levels import Levels

    if not args.levels:
        return None
    p = Path(args.levels)
    if p.suffix == ".toml":
        with open(p, "rb") as fh:
            lv = Levels.from_records(tomllib.load(fh)["levels"])
    else:
        lv = Levels.from_csv(p, args.model)
    if [f.lower() for f in factors] != lv.names:
        lv = lv.subset([f.lower() for f in factors])
    return lv


def cmd_fit(args) -> int:
    from .design import Design
    from .rsm import fit_rsm
    from .tables import align_results, read_table
    from .transforms import parse_spec

    try:
        tr = parse_spec(args.transform)
        dt = read_table(args.design)
        factors = [c for c in dt.columns if c != "run"]
        lv = _levels(args, factors)
        design = Design.from_table(dt, factors, levels=lv, physical=args.physical)
        resp = align_results(design.runs, read_table(args.results), args.kpi)
        terms = terms_by_kpi(args.terms or [], resp.kpis)
        x = design.x[resp.run_index]
        models = [fit_rsm(x, resp.y[k], factors=[f.lower() for f in factors], response=k,
                          terms=terms[k], select=None if args.select == "none" else args.select,
                          alpha_enter=args.alpha_enter, alpha_remove=args.alpha_remove,
                          transform=tr, levels=lv) for k in resp.kpis]
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    for m in models:
        for a in m.selection.aliased if m.selection else []:
            print(f"warning: {m.response}: candidate {a}; left out of the selection",
                  file=sys.stderr)
    doc = dict(models=[m.to_dict() for m in models],
               surfaces=[m.surface().to_dict() for m in models],
               levels=None if lv is None else lv.to_records())
    if args.out:
        Path(args.out).write_text(json.dumps(_finite(doc), indent=1))
    if args.plots:
        from .plots import contour_slices, predicted_vs_observed

        out = Path(args.plots)
        out.mkdir(parents=True, exist_ok=True)
        for m in models:
            fig = contour_slices(m.surface(), factors=m.factors)
            fig.savefig(out / f"contour_{m.response}.png")
        predicted_vs_observed(models).savefig(out / "predicted_vs_observed.png")
    if args.json:
        print(json.dumps(_finite({"models": doc["models"]}), allow_nan=False))
    else:
        for m in models:
            print(m.summary())
            print()
    return 0


def terms_by_kpi(specs: list[str], kpis: list[str]) -> dict[str, str]:
    """``--terms`` values to one term spec per KPI: ``KPI=TERMS`` for that KPI, a bare
    ``TERMS`` (at most one) for every other KPI, ``full`` by default."""
    default, own = None, {}
    for spec in specs:
        kpi, sep, value = spec.partition("=")
        if not sep:
            if default is not None:
                raise ValueError(f"--terms {spec!r}: a second list for all KPIs (after "
                                 f"{default!r}); write KPI=TERMS for one KPI")
            default = spec
        elif kpi.strip() not in kpis:
            raise ValueError(f"--terms {spec!r}: no KPI {kpi.strip()!r} among the fitted "
                             f"ones {kpis}")
        elif kpi.strip() in own:
            raise ValueError(f"--terms {spec!r}: KPI {kpi.strip()!r} given twice")
        else:
            own[kpi.strip()] = value
    return {k: own.get(k, default or "full") for k in kpis}


def cmd_optimise(args) -> int:
    from .desirability import Desirability
    from .levels import Levels
    from .optimise import optimise
    from .surface import QuadraticSurface

    try:
        doc = json.loads(Path(args.models).read_text())
        surfs = [QuadraticSurface.from_dict(s) for s in doc["surfaces"]]
        with open(args.targets, "rb") as fh:
            tg = tomllib.load(fh)
        if "kpis" not in tg:
            raise ValueError(f"{args.targets}: no 'kpis' table")
        des = [Desirability.from_mapping(k, row=n + 1) for n, k in enumerate(tg["kpis"])]
        lv = Levels.from_records(doc["levels"]) if doc.get("levels") else None
        res = optimise(surfs, des, levels=lv, factors=doc["models"][0]["factors"],
                       grid=args.grid, set_fraction=args.fraction,
                       **({} if args.starts is None else {"n_starts": args.starts}))
    except (ValueError, FileNotFoundError, KeyError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.plots:
        from .plots import desirability_landscape

        out = Path(args.plots)
        out.mkdir(parents=True, exist_ok=True)
        desirability_landscape(surfs, des, factors=res.factors, at=res.best_coded,
                               best=res.best_coded).savefig(out / "desirability.png")
    if args.json:
        print(json.dumps(_finite(res.to_dict()), allow_nan=False))
    else:
        print(res.summary())
    return 0


def _finite(o):
    """JSON has no NaN: replace non-finite floats by None."""
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_finite(v) for v in o]
    if isinstance(o, float | np.floating):
        return float(o) if np.isfinite(o) else None
    return o
