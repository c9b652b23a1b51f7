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


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("experiment", help="hopper discharge + heap: the paper's five KPIs",
                       description=__doc__.splitlines()[0])
    p.add_argument("scenario", help="scenario TOML path or shipped name (full, mini, tiny)")
    p.add_argument("--material", required=True, choices=("pellet", "sinter", "mixture"))
    p.add_argument("--H", type=float, nargs="+", default=None,
                   help="drop height(s) outlet -> plate [m]; default: the scenario's")
    p.add_argument("--replicates", type=int, default=3, help="seeds per H (default 3)")
    p.add_argument("--seeds", type=int, nargs="+", default=None, help="explicit seeds")
    p.add_argument("--params", default=None, help="TOML/JSON: factor -> value (or a list)")
    p.add_argument("--compare", default=None, help="measured KPI CSV (Table 10 layout)")
    p.add_argument("--dry-run", action="store_true", help="validate, print counts, no run")
    p.add_argument("--end-time", type=float, default=None, help="override the end time [s]")
    p.add_argument("-o", "--output", default=None, help="HDF5 output (plus PNG/STL/XDMF)")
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


# ---- statistics and tables ---------------------------------------------------------------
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


# ---- files -------------------------------------------------------------------------------
def write_hdf5(path, scn, results) -> Path:
    """Settings, series, final state and KPIs of every member (groups /members/<k>)."""
    import h5py

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as f:
        f.attrs["scenario"] = scn.name
        f.attrs["scenario_toml"] = scn.path.read_text() if scn.path else ""
        for k, r in enumerate(results):
            g = f.create_group(f"members/{k}")
            for key in ("material", "H", "seed", "message", "n_particles", "n_spheres",
                        "steps", "wall_seconds", "m_on_plate"):
                g.attrs[key] = getattr(r, key)
            g.attrs["status"], g.attrs["status_code"] = r.status.label, int(r.status)
            g.attrs["params"] = json.dumps(r.params)
            g.attrs["fill"] = json.dumps(r.fill)
            for key, v in r.series.items():
                g[f"series/{key}"] = v
            s = r.snapshot
            for key in ("positions", "velocities", "masses", "sphere_centres", "sphere_radii",
                        "sphere_body"):
                g[f"final/{key}"] = getattr(s, key)
            if r.kpis is not None:
                kg = g.create_group("kpis")
                for key, v in r.kpis.scalars().items():
                    kg.attrs[key] = v
                kg["contour_x"] = r.kpis.contour.x
                kg["contour_height"] = r.kpis.contour.height
    return path


def write_xdmf(path, h5_path, results) -> Path:
    """ParaView reader file: one point grid (sphere centres, radius) per member."""
    from jaxdem.io import write_points_xdmf

    return Path(write_points_xdmf(str(path), str(h5_path), [
        (f"member{k}", r.snapshot.sphere_radii.shape[0], f"/members/{k}/final/sphere_centres",
         f"/members/{k}/final/sphere_radii") for k, r in enumerate(results)]))


def write_front_png(path, scn, r) -> Path:
    """Front view (x-z) of one member: spheres near the plate, heap contour, rig outline."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    b = scn.rig.bench
    s = r.snapshot
    c, rad = s.sphere_centres, s.sphere_radii
    near = (c[:, 2] > b.floor_z - 0.05) & (c[:, 2] < b.window_height * 1.5)
    fig, ax = plt.subplots(figsize=(8, 4), dpi=120)
    ax.add_collection(PatchCollection([Circle((x, z), q) for (x, _, z), q in
                                       zip(c[near], rad[near])], facecolor="0.45",
                                      edgecolor="none"))
    ax.plot(b.plate_x, [0, 0], "k-", lw=2, label="plate")
    for x in b.window_x:
        ax.axvline(x, color="tab:brown", lw=1)
    if r.kpis is not None:
        ax.plot(r.kpis.contour.x, r.kpis.contour.height, "r-", lw=1.5,
                label=f"contour, H_c = {r.kpis.H_c:.4g} m")
    x0, x1 = b.window_x[0] - 0.1 * b.window_height, b.window_x[1] + 0.1 * b.window_height
    ax.set(xlim=(x0, x1), ylim=(b.floor_z, 1.5 * b.window_height), aspect="equal",
           xlabel="x [m]", ylabel="z [m]",
           title=f"{scn.name} {r.material} H = {r.H:g} m seed {r.seed}: {r.message}")
    ax.legend(loc="upper right", fontsize=8)
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def write_outputs(out, scn, results) -> list[Path]:
    out = Path(out)
    files = [write_hdf5(out, scn, results)]
    files.append(write_xdmf(out.with_suffix(".xdmf"), out, results))
    for k, r in enumerate(results):
        files.append(write_front_png(out.with_name(f"{out.stem}_m{k}.png"), scn, r))
        if r.kpis is not None and r.kpis.heap_shape is not None:
            stl = out.with_name(f"{out.stem}_m{k}.stl")
            r.kpis.heap_shape.export_stl(str(stl))
            files.append(stl)
    return files


# ---- dry run -----------------------------------------------------------------------------
def memory_estimate(scn, material: str) -> int:
    """Device bytes of one member of ``material`` (``jaxdem.sizing.member_bytes``), from the
    scenario alone: the padded counts and the buffer sizes every member of it gets."""
    from experiments.procedure import member_hint
    from jaxdem.sizing import bytes_before_build

    return bytes_before_build(member_hint(scn, material), scn.simulation.get("skin"))


def check_memory(scn, material: str, members: int, fraction: float = 0.9) -> None:
    """Refuse, before any compute, a batch whose estimate exceeds the device's memory."""
    from experiments.scenario import ScenarioError
    from jaxdem.sizing import memory_shortfall

    short = memory_shortfall(memory_estimate(scn, material) * members, fraction)
    if short is not None:
        raise ScenarioError(f"memory: {members} members of {scn.name} {material}: {short}; "
                            "run fewer replicates per call or a smaller scale")


def dry_run(scn, material: str, heights, seeds) -> list[dict]:
    from experiments.procedure import make_particles, sim_config
    from experiments.scenario import check_H

    rows = []
    for H in heights:
        check_H(H, scn.rig, "H")
        ps, fill = make_particles(scn, material, H, seeds[0])
        cfg = sim_config(scn, [ps])
        from jaxdem.timestep import choose_time_step, members_rayleigh_step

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
    from jaxdem.io import check_writable

    if args.output:
        try:
            check_writable(args.output, "-o", parents=True)  # write_hdf5 makes the folders
        except ValueError as err:
            raise ScenarioError(str(err)) from None
    if args.compare:
        try:
            load_kpi_table(args.compare)
        except (OSError, ValueError) as err:
            raise ScenarioError(f"--compare: {err}") from None


def _main(args, scn) -> int:
    from experiments.api import expand_runs, run_batch
    from experiments.scenario import ScenarioError

    heights = args.H or [scn.H]
    if args.replicates < 1 and not args.seeds:
        raise ScenarioError(f"--replicates must be >= 1, got {args.replicates}")
    seeds = args.seeds or list(range(1, args.replicates + 1))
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
