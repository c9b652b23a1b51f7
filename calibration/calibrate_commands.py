"""``jaxdem calibrate CONFIG.toml``: the paper's whole step-wise workflow on the simulator.

Runs (or resumes) the campaign, prints the Table 10 analogue per step (and, with ``--refine``
or a step's ``refine`` table, the refinement on the simulator) and writes
``report.md`` + ``report.json`` (and the plots) next to the store in the output directory.
"""

from __future__ import annotations

import json
import sys


def add_commands(subparsers) -> None:
    c = subparsers.add_parser("calibrate", help="run a calibration campaign end to end")
    c.add_argument("config", help="campaign TOML (e.g. calibration/data/campaign_tiny.toml)")
    c.add_argument("-o", "--output", help="output directory (default: the config's 'output')")
    c.add_argument("--executor", choices=["auto", "local", "sharded", "dask"])
    c.add_argument("--cluster", help="Dask scheduler address (tcp://host:8786) or 'local'")
    c.add_argument("--batch-size", type=int, help="members per batch (default: from memory)")
    g = c.add_mutually_exclusive_group()
    g.add_argument("--restart", action="store_true",
                   help="a store of another plan is moved aside and the campaign starts anew")
    g.add_argument("--mix", action="store_true",
                   help="reuse a store of another plan: members with identical inputs are kept")
    c.add_argument("--refine", choices=["gradient", "spsa", "auto"],
                   help="after each step, refine its optimum on the simulator (pathwise "
                   "gradients, SPSA, or whichever agrees with a finite difference at the start)"
                   "; other settings from the step's [steps.refine] table")
    c.add_argument("--refine-iterations", type=int, help="iterations of the refinement")
    c.add_argument("--no-progress", action="store_true", help="no progress bars")
    c.add_argument("--json", action="store_true", help="print the report's JSON document")
    c.set_defaults(func=cmd_calibrate)


def cmd_calibrate(args) -> int:
    from jaxdem.output.io import check_writable

    from .campaign import CampaignError, load_campaign, run_campaign, with_refinement
    from .report import _finite, table10_text, to_json, write_report
    from .store import StoreError

    try:
        cfg = with_refinement(load_campaign(args.config, output=args.output), args.refine,
                              args.refine_iterations)
        try:  # the store opens after the preflight; a folder that cannot hold it fails first
            check_writable(str(cfg.output / "campaign.h5"), "output", parents=True)
        except ValueError as err:
            raise CampaignError(str(err)) from None
        res = run_campaign(cfg, on_mismatch="restart" if args.restart else
                           "mix" if args.mix else "refuse", executor=args.executor,
                           cluster=args.cluster, batch_size=args.batch_size,
                           progress=False if args.no_progress else None)
    except (CampaignError, StoreError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    md, js = write_report(res)
    if args.json:
        print(json.dumps(_finite(to_json(res)), allow_nan=False))
        return 0
    for o in res.steps:
        print()
        print(table10_text(o))
        if o.identifiability:
            print("  hidden vs calibrated: " + "; ".join(
                f"{r['parameter']} {r['hidden']:.3g} -> {r['calibrated']:.3g}"
                f" ({'identified' if r['identified'] else 'not identified'})"
                for r in o.identifiability))
        if o.refinement is not None:
            print(o.refinement.summary())
        bad = [f["key"] for f in o.failures if f["excluded"]]
        if bad:
            print(f"  EXCLUDED (failed twice): {', '.join(bad)}")
    print(f"\nreport: {md}\njson:   {js}\nwall time {res.wall_seconds:.0f} s")
    return 0
