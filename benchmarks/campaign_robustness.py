"""How often the tiny campaign's calibration identifies each parameter, over many draws.

    python -m benchmarks.campaign_robustness -o OUT --replicates 6 --lab-replicates 12 \
        --draws 400 --json

Runs the shipped tiny campaign (``calibration/data/campaign_tiny.toml``) once with a pool of
``--replicates`` replicates per design run and ``--lab-replicates`` synthetic-lab replicates
per height (the members of the shipped campaign are among them: seeds depend on the replicate
index, not on the count), then draws ``--draws`` campaigns of the shipped size from the pool
(2 design replicate indices, the same for every run, as the shipped common random numbers;
the shipped number of lab replicates per height) and calibrates each exactly as the campaign does
(``calibration.campaign.driver.calibrate_step``). A draw differs from another seed's campaign
only in that its members come from a finite pool: the rates are those of the campaign's
statistics over fill and rounding scatter, not of one machine's numbers.

``--sizes`` evaluates other campaign sizes on the same pool (more design or lab replicates).
Prints one JSON line per size: per parameter the share of draws in which it is identified (3
sigma + one grid step < 1 coded unit), the share recovered within 3, 4, 5 sigma + one grid
step when identified, the quantiles of the coded error; the share of draws in which the
end-to-end test's rule holds (e_PP identified and within 4 sigma + grid) and the earlier rule
(at least one identified, every identified one within 3 sigma); the pool's cost.
``--config`` takes another campaign file of the same form.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

CONFIG = Path(__file__).resolve().parents[1] / "calibration" / "data" / "campaign_tiny.toml"


def verdicts(rows: list[dict]) -> dict:
    """One calibration's identifiability rows judged by ``synthetic_lab.recovery``: per
    parameter identified and recovered within 3, 4, 5 sigma + one grid step; ``test``: the
    end-to-end test's rule (e_PP identified and within 4 sigma + grid); ``every_3_sigma``: at
    least one parameter identified and every identified one within 3 sigma + grid."""
    from calibration.synthetic_lab import recovery

    out = {r["parameter"]: dict(identified=recovery(r, 3)[0], error_coded=r["error_coded"],
                                **{f"within_{k}": recovery(r, k)[1] for k in (3, 4, 5)})
           for r in rows}
    ids = [v for v in out.values() if v["identified"]]
    return dict(params=out, test=out["e_PP"]["identified"] and out["e_PP"]["within_4"],
                every_3_sigma=bool(ids) and all(v["within_3"] for v in ids))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(CONFIG))
    ap.add_argument("-o", "--output", required=True, help="folder of the pool's store")
    ap.add_argument("--replicates", type=int, default=6)
    ap.add_argument("--lab-replicates", type=int, default=12)
    ap.add_argument("--draws", type=int, default=400)
    ap.add_argument("--sizes", default=None,
                    help="design,lab replicates per drawn campaign, e.g. '2,3 3,6' (default: "
                         "the config's); each pair is evaluated on the same pool")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from jaxdem.driver import compile_cache

    compile_cache.enable()
    from calibration.campaign import load_campaign, run_campaign
    from calibration.campaign.driver import calibrate_step

    shipped = load_campaign(args.config, output=args.output)
    spec = shipped.steps[0]
    pool_cfg = dataclasses.replace(
        shipped, replicates=args.replicates,
        steps=[dataclasses.replace(spec, lab=dataclasses.replace(
            spec.lab, replicates=args.lab_replicates))])
    t0 = time.perf_counter()
    res = run_campaign(pool_cfg, progress=False, log=lambda m: None)
    pool_seconds = time.perf_counter() - t0
    recs = [r for r in res.store.records.values() if r.step == spec.name]
    design = [r for r in recs if r.kind == "design"]
    lab = [r for r in recs if r.kind == "lab"]
    heights = sorted({r.H for r in lab})
    sizes = ([tuple(int(v) for v in p.split(",")) for p in args.sizes.split()] if args.sizes
             else [(shipped.replicates, spec.lab.replicates)])
    for n_design, n_lab in sizes:
        if n_design > args.replicates or n_lab > args.lab_replicates:
            raise SystemExit(f"--sizes {n_design},{n_lab}: the pool holds {args.replicates} "
                             f"design and {args.lab_replicates} lab replicates")
        rng = np.random.default_rng(args.seed)
        draws = []
        t1 = time.perf_counter()
        for d in range(args.draws):
            if d == 0:  # the replicates a campaign of this size runs itself
                keep_d = set(range(1, n_design + 1))
                keep_l = {H: set(range(1, n_lab + 1)) for H in heights}
            else:
                keep_d = set(rng.choice(args.replicates, n_design, replace=False) + 1)
                keep_l = {H: set(rng.choice(args.lab_replicates, n_lab, replace=False) + 1)
                          for H in heights}
            subset = ([r for r in design if r.replicate in keep_d]
                      + [r for r in lab if r.replicate in keep_l[r.H]])
            draws.append(verdicts(calibrate_step(shipped, spec, subset).identifiability))
        per = {}
        for p in spec.parameters:
            v = [x["params"][p] for x in draws]
            ident = [x for x in v if x["identified"]]
            err = np.array([x["error_coded"] for x in v])
            per[p] = dict(identified=len(ident) / len(v),
                          # |error| <= k sigma + grid among the identified draws
                          coverage={k: (sum(x[f"within_{k}"] for x in ident) / len(ident)
                                        if ident else None) for k in (3, 4, 5)},
                          error_coded_quantiles=dict(zip(
                              ("q005", "q05", "q50", "q95", "q995"),
                              np.quantile(err, [0.005, 0.05, 0.5, 0.95, 0.995]).round(3).tolist(),
                              strict=True)))
        doc = dict(case="tiny_campaign_robustness", draws=args.draws,
                   design_replicates=n_design, lab_replicates=n_lab,
                   pool=dict(replicates=args.replicates, lab_replicates=args.lab_replicates,
                             simulations=len(recs), seconds=pool_seconds),
                   analysis_seconds=time.perf_counter() - t1,
                   test_rule_holds=sum(x["test"] for x in draws) / len(draws),
                   every_3_sigma_holds=sum(x["every_3_sigma"] for x in draws) / len(draws),
                   own_draw=draws[0], parameters=per, hidden=spec.lab.hidden)
        print(json.dumps(doc) if args.json else doc, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
