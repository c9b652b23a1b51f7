"""``jaxdem discrepancy --measured M.csv --simulated S.csv -o DIR [--json]``: diagnosis only
(no simulation). Prints the ranked table (or, with ``--json``, the report's JSON document)
and writes ``DIR/report.md``, ``DIR/report.json`` and the plots when ``-o`` is given.

``jaxdem discrepancy CONFIG.toml -o DIR [--json]``: the whole loop on the simulator
(:mod:`.loop`): measured or synthetic data, diagnosis, attribution among the candidate
extensions and, when explained, the extended model and its gain."""

from __future__ import annotations

import json
import sys


def add_commands(subparsers) -> None:
    d = subparsers.add_parser(
        "discrepancy", help="diagnose where the simulated KPIs differ from the measured ones")
    d.add_argument("config", nargs="?", metavar="CONFIG.toml",
                   help="the loop on the simulator (calibration/data/discrepancy_tiny.toml)")
    src = d.add_argument_group("tables (diagnosis only)")
    src.add_argument("--measured", metavar="M.csv",
                     help="measured KPIs: material,H,kpi,mean,sd,n[,source] or "
                          "material,H,kpi,replicate,value")
    src.add_argument("--simulated", metavar="S.csv", help="simulated KPIs, same layouts")
    d.add_argument("--contours", metavar="C.csv",
                   help="optional heap profiles: material,H,r,z_meas,z_sim")
    d.add_argument("-o", "--output", metavar="DIR", help="write report.md, report.json, plots")
    d.add_argument("--alpha", type=float, default=0.05, help="family-wise level (Holm)")
    d.add_argument("--no-spread", action="store_true",
                   help="skip the spread tests (allows n = 1 conditions)")
    d.add_argument("--no-pooled", action="store_true", help="no pooled (Stouffer) tests")
    d.add_argument("--no-plots", action="store_true", help="no PNGs in DIR")
    d.add_argument("--json", action="store_true", help="print the report's JSON document")
    d.add_argument("--no-progress", action="store_true", help="no progress bars (the loop)")
    d.set_defaults(func=cmd_discrepancy)


def cmd_discrepancy(args) -> int:
    from .diagnosis import diagnose
    from .report import to_json, write_report

    if getattr(args, "config", None):
        return cmd_loop(args)
    if not (args.measured and args.simulated):
        print("error: jaxdem discrepancy needs --measured M.csv and --simulated S.csv",
              file=sys.stderr)
        return 2
    if not 0.0 < args.alpha < 1.0:
        print(f"error: --alpha {args.alpha} must lie in (0, 1)", file=sys.stderr)
        return 2
    try:
        diag = diagnose(args.measured, args.simulated, alpha=args.alpha,
                        spread=not args.no_spread, pooled=not args.no_pooled,
                        contours=args.contours)
        if args.output:
            write_report(diag, args.output, plots=not args.no_plots)
    except (ValueError, FileNotFoundError, IsADirectoryError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(to_json(diag), allow_nan=False))
    else:
        print(diag.summary())
        if args.output:
            print(f"wrote {args.output}/report.md and report.json")
    return 0


def cmd_loop(args) -> int:
    from .loop import ConfigError, load_config, plan_text, run_loop
    from .report import finite
    from .simulator import SimulationFailed

    if args.measured or args.simulated or args.contours:
        print("error: CONFIG.toml names the measured data; --measured, --simulated and "
              "--contours are for the diagnosis of two tables", file=sys.stderr)
        return 2
    if not args.output:
        print(f"error: jaxdem discrepancy {args.config}: give -o DIR (the loop writes "
              "report.md, report.json and extended_params.toml there)", file=sys.stderr)
        return 2
    try:
        cfg = load_config(args.config)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(plan_text(cfg), file=sys.stderr)
    try:
        res = run_loop(cfg, args.output, progress=not args.no_progress,
                       plots=not args.no_plots)
    except SimulationFailed as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    if args.json:
        doc = json.loads((res.files[1]).read_text())
        print(json.dumps(finite(doc), allow_nan=False))
    else:
        print(res.attribution.summary())
        for f in res.files:
            print("wrote", f)
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m calibration.discrepancy.commands ...`` without the rest of the CLI."""
    import argparse

    parser = argparse.ArgumentParser(prog="discrepancy")
    add_commands(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["discrepancy", *(sys.argv[1:] if argv is None else argv)])
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
