"""``jaxdem experiment``: run the virtual experiment's replicates as one batch, print and save.

    jaxdem experiment tiny --material pellet --H 0.15 0.45 --replicates 3 -o out.h5 --json
    jaxdem experiment full --material sinter --dry-run

Files next to ``-o out.h5``: ``out.h5`` (run settings, series, final state, KPIs per member),
``out_m<k>.png`` (front view of member k's heap with its contour), ``out_m<k>.stl`` (the
heap's alpha shape), ``out.xdmf`` (ParaView: the final spheres of every member, from out.h5).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from experiments.materials import MATERIALS


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("experiment", help="hopper discharge + heap: the paper's five KPIs",
                       description=__doc__.splitlines()[0])
    p.add_argument("scenario", help="scenario TOML path or shipped name (full, mini, tiny)")
    p.add_argument("--material", required=True, choices=MATERIALS)
    p.add_argument("--H", type=float, nargs="+", default=None,
                   help="drop height(s) outlet -> plate [m]; default: the scenario's")
    p.add_argument("--replicates", type=int, default=3, help="seeds per H (default 3)")
    p.add_argument("--seeds", type=int, nargs="+", default=None, help="explicit seeds")
    p.add_argument("--params", default=None, help="TOML/JSON: factor -> value (or a list)")
    p.add_argument("--compare", default=None, help="measured KPI CSV (Table 10 layout)")
    p.add_argument("--dry-run", action="store_true", help="validate, print counts, no run")
    p.add_argument("--end-time", type=float, default=None, help="override the end time [s]")
    p.add_argument("-o", "--output", default=None, help="HDF5 output (plus PNG/STL/XDMF)")
    p.add_argument("--kpi-csv", default=None, metavar="OUT.csv",
                   help="write the members' KPIs in the measured layout "
                        "(material,H,kpi,replicate,value; replicate = the seed)")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=main)


def load_params(path: str | None) -> dict | list[dict]:
    """Factor values from a TOML table or a JSON object/list (validated later by name)."""
    if path is None:
        return {}
    from experiments.scenario import ScenarioError

    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"--params: file not found: {path!r}")
    try:
        data = tomllib.loads(p.read_text()) if p.suffix == ".toml" else json.loads(p.read_text())
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as err:
        raise ScenarioError(f"--params {path!r}: cannot parse: {err}") from None
    if isinstance(data, dict) and "parameters" in data:
        data = data["parameters"]
    if not isinstance(data, dict | list):
        raise ScenarioError(f"--params {path!r}: expected a table of factor -> value")
    return data


def dry_run(scn, material: str, heights, seeds) -> list[dict]:
    from experiments.memory import memory_estimate
    from experiments.procedure import make_particles, sim_config
    from experiments.scenario import check_H

    rows = []
    for H in heights:
        check_H(H, scn.rig, "H")
        ps, fill = make_particles(scn, material, H, seeds[0])
        cfg = sim_config(scn, [ps])
        from jaxdem.stepping.timestep import choose_time_step, members_rayleigh_step

        ray = members_rayleigh_step([ps], scn.materials)
        dt = choose_time_step(cfg.dt, ray, cfg.force_dt)
        mem = memory_estimate(scn, material)
        rows.append({"H": H, "seed": seeds[0], **fill, "dt": dt, "rayleigh_dt": ray,
                     "steps": math.ceil(scn.procedure.end_time / dt),
                     "memory_bytes_per_replicate": mem,
                     "members": len(seeds), "memory_bytes_batch": mem * len(seeds)})
    return rows


def _print_dry(rows, scn, material, out=None) -> None:
    out = out or sys.stdout
    for d in rows:
        print(f"{scn.name} {material} H={d['H']:g} m (seed {d['seed']}): {d['n_bodies']} bodies, "
              f"{d['n_spheres']} spheres, {d['mass']:.4g} kg", file=out)
        print(f"  fill: loose top z = {d['loose_top_z']:.4g} m, settled level z ~ "
              f"{d['settled_level_z']:.4g} m (bin top {d['bin_top_z']:.4g} m)", file=out)
        print(f"  dt = {d['dt']:.3g} s ({d['dt'] / d['rayleigh_dt']:.0%} of Rayleigh "
              f"{d['rayleigh_dt']:.3g} s), {d['steps']} steps to {scn.procedure.end_time:g} s",
              file=out)
        print(f"  memory ~ {d['memory_bytes_per_replicate'] / 2**20:.3g} MiB per replicate, "
              f"{d['memory_bytes_batch'] / 2**20:.3g} MiB for {d['members']}", file=out)


def _strict(v: Any) -> Any:
    """JSON-safe copy: numpy scalars to Python, nan/inf to null."""
    if isinstance(v, dict):
        return {str(k): _strict(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_strict(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


# ---- main --------------------------------------------------------------------------------
def main(args: argparse.Namespace) -> int:
    from experiments.scenario import ScenarioError, resolve

    try:
        return _main(args, resolve(args.scenario))
    except ScenarioError as err:
        print(f"jaxdem experiment: error: {err}", file=sys.stderr)
        return 2


def _check_files(args) -> None:
    """The output path and the --compare table, checked before the run rather than after it."""
    from experiments.measured import load_kpi_table
    from experiments.scenario import ScenarioError
    from jaxdem.output.io import check_writable

    if args.output:
        try:
            check_writable(args.output, "-o", parents=True)  # write_hdf5 makes the folders
        except ValueError as err:
            raise ScenarioError(str(err)) from None
    if getattr(args, "kpi_csv", None):
        try:
            check_writable(args.kpi_csv, "--kpi-csv", parents=True)
        except ValueError as err:
            raise ScenarioError(str(err)) from None
    if args.compare:
        try:
            load_kpi_table(args.compare)
        except (OSError, ValueError) as err:
            raise ScenarioError(f"--compare: {err}") from None


def _main(args, scn) -> int:
    from experiments.api import expand_runs, run_batch
    from experiments.memory import check_memory
    from experiments.output import write_outputs
    from experiments.scenario import ScenarioError
    from experiments.summary import compare, print_tables, summarise

    heights = args.H or [scn.H]
    if args.replicates < 1 and not args.seeds:
        raise ScenarioError(f"--replicates must be >= 1, got {args.replicates}")
    seeds = args.seeds or list(range(1, args.replicates + 1))
    if getattr(args, "kpi_csv", None) and len(set(seeds)) != len(seeds):
        # the seed is the replicate label of the KPI table: it must be unique per height
        raise ScenarioError(f"--seeds {seeds}: repeated seeds cannot label the replicates of "
                            f"--kpi-csv {args.kpi_csv!r}")
    params = load_params(args.params)
    if args.dry_run:
        rows = dry_run(scn, args.material, heights, seeds)
        if args.json:
            print(json.dumps(_strict({"scenario": scn.name, "material": args.material,
                                      "dry_run": rows})))
        else:
            _print_dry(rows, scn, args.material)
        return 0
    _check_files(args)
    runs = []
    for H in heights:
        runs += expand_runs(scn, args.material, H, params, seeds)
    check_memory(scn, args.material, len(runs))
    results = run_batch(scn, runs, progress=not args.no_progress, end_time=args.end_time)
    summary = summarise(results)
    rows = compare(summary, args.material, args.compare) if args.compare else []
    files = write_outputs(args.output, scn, results) if args.output else []
    if getattr(args, "kpi_csv", None):
        from experiments.measured import replicate_rows, write_replicate_table

        kpi_rows, left_out = replicate_rows(results)
        files.append(write_replicate_table(
            args.kpi_csv, kpi_rows, [f"jaxdem experiment {scn.name} --material {args.material}"
                                     f": replicate = seed", *(f"left out: {x}"
                                                               for x in left_out)]))
    if args.json:
        doc = {"scenario": scn.name, "material": args.material,
               "members": [{"H": r.H, "seed": r.seed, "status": r.status.label,
                            "status_code": int(r.status), "message": r.message,
                            "n_particles": r.n_particles, "n_spheres": r.n_spheres,
                            "steps": r.steps, "wall_seconds": r.wall_seconds,
                            "m_on_plate": r.m_on_plate, "params": r.params,
                            "kpis": r.kpis.scalars() if r.kpis else None} for r in results],
               "summary": {str(H): v for H, v in summary.items()}, "compare": rows,
               "files": [str(f) for f in files], "batch": results[0].batch}
        print(json.dumps(_strict(doc)))
    else:
        print_tables(results, summary, rows)
        for f in files:
            print("wrote", f)
    return 0
