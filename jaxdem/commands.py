"""The simulator's own subcommand: ``run``."""

from __future__ import annotations

import argparse
import json
import sys


def _run(args) -> int:
    from jaxdem.driver.runner import run_scenario
    from jaxdem.setup.scenario import ScenarioError, load_scenario

    try:
        scn = load_scenario(args.scenario, enable_x64=True)
        res = run_scenario(scn, args.replicates, args.output, progress=not args.no_progress,
                           end_time=args.end_time)
    except (ScenarioError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    n = sum(res.info.n_spheres)
    summary = {
        "output": args.output, "members": res.info.n_members, "steps": res.steps,
        "dt": res.info.dt, "rayleigh_dt": res.info.rayleigh_dt,
        "dt_fraction_of_rayleigh": res.info.dt / res.info.rayleigh_dt,
        "wall_seconds": res.wall_seconds,
        "particle_steps_per_s": n * res.steps / max(res.wall_seconds, 1e-9),
        "rebuild_fraction": (res.rebuilds / max(res.steps, 1)).tolist(),
        "failed_members": [dict(member=r.member, reason=r.reason, step=r.step, time=r.time,
                                particle=r.particle) for r in res.reports],
    }
    if args.json:
        print(json.dumps(summary))
    else:
        for k, v in summary.items():
            print(f"{k:>26}: {v}")
    return 1 if res.reports else 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a scenario file")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("-o", "--output", help="HDF5 output file (an XDMF sidecar is written)")
    p.add_argument("--replicates", type=int, default=1, help="batch members (seeds differ)")
    p.add_argument("--end-time", type=float, default=None, help="override simulation.end_time")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true", help="print one JSON summary line")
    p.set_defaults(func=_run)
