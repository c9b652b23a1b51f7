"""The model extensions on the ``tiny`` rig: what each does to the discharge (too slow for CI).

Cases (pellets, one batch per case, the same seeds in every case):

* ``asperities``: the replicate spread of t_d and t_d_mass at asperity_amp = 0 and at the given
  amplitudes (each member's welds from its own seed): the wall field should widen the spread.
* ``valve``: valve_t = 0 against valve_t > 0: the first mass leaves the hopper later, t_d
  grows (the opening grows linearly over valve_t).
* ``drag``: drag_cd = 0 against drag_cd > 0 (the fall of H = 0.3 m is too short for drag to
  matter much; the full rig's 4.665 m is where it can).
* ``misalignment``: hopper_dx = 0 against hopper_dx > 0: the heap's mass on the plate.

``python -m benchmarks.extensions --json [--case asperities] [--seeds 1 2 3 4]``: one JSON line
per case and value, with the per-member KPIs, their mean and standard deviation.

``--sweep FACTOR --levels ... --heights 0.15 0.3 0.45 --replicates 4``: every level at every
height in one batch; per level the heap KPIs per height and the slope of the heap porosity
against H, then the lab's pellet porosity against H.

``--sweep asperity_amp --levels 0 0.25 0.5 0.75 1 --replicates 16 [--scenario mini]``: every
level's replicates in ONE batch (one program; each member's welds from its own seed, the
discharge stopped once the bed is at rest): per level the t_d and t_d_mass mean, SD with its
95 % interval, coefficient of variation and the Brown-Forsythe p against the first level, the
cost per member; then the paper's t_d coefficients of variation, measured and simulated
(``experiments/data``), to set the spread beside.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from experiments.api import run_replicates

CASES = {
    "asperities": ("asperity_amp", (0.0, 0.3, 0.6)),
    "valve": ("valve_t", (0.0, 0.1)),
    "drag": ("drag_cd", (0.0, 1.0)),
    "misalignment": ("hopper_dx", (0.0, 0.01)),
}


def _first_leave(r, t_open: float) -> float:
    """Time after the opening at which the hopper mass first drops 1 % below its value then."""
    t, m = r.series["t"], r.series["hopper_mass"]
    m0 = np.interp(t_open, t, m)
    gone = np.flatnonzero((t > t_open) & (m < 0.99 * m0))
    return float(t[gone[0]] - t_open) if len(gone) else math.nan


def run_case(case: str, seeds: list[int], scenario: str = "tiny", H: float = 0.3) -> list[dict]:
    from experiments.scenario import resolve

    scn = resolve(scenario)
    factor, values = CASES[case]
    out = []
    for v in values:
        t0 = time.perf_counter()
        res = run_replicates(scn, "pellet", H, {factor: v}, seeds, progress=False)
        kpi = {k: [getattr(r.kpis, k) if r.kpis is not None else math.nan for r in res]
               for k in ("t_d", "t_d_mass", "m_h")}
        kpi["first_leave"] = [_first_leave(r, scn.procedure.t_open) for r in res]
        row = {"case": case, factor: v, "seeds": seeds, "seconds": time.perf_counter() - t0,
               "status": [r.message for r in res]}
        for k, xs in kpi.items():
            row[k] = xs
            row[f"{k}_mean"] = float(np.nanmean(xs))
            row[f"{k}_sd"] = float(np.nanstd(xs, ddof=1)) if len(xs) > 1 else math.nan
        out.append(row)
    return out


def sweep(factor: str, levels: list[float], replicates: int, scenario: str = "tiny",
          H: float | None = None, first_seed: int = 1, stop_ke: float | None = None,
          stop_empty: bool = False) -> list[dict]:
    """All levels x replicates as one batch; one row per level (see the module doc).
    ``stop_ke``: the early stop's KE per kg (J/kg) where the scenario has none (mini runs
    B1's fixed 4 s); ``stop_empty``: stop once every hopper is empty (t_d and t_d_mass only:
    the heap has not come to rest, so m_h is not reported)."""
    import dataclasses

    from scipy import stats

    from experiments.scenario import resolve

    scn = resolve(scenario)
    if stop_ke is not None or stop_empty:
        scn = dataclasses.replace(scn, procedure=dataclasses.replace(
            scn.procedure, stop_ke_per_kg=stop_ke or scn.procedure.stop_ke_per_kg,
            stop_when_empty=stop_empty))
    H = scn.H if H is None else H
    seeds = list(range(first_seed, first_seed + len(levels) * replicates))
    params = [{factor: v} for v in levels for _ in range(replicates)]
    t0 = time.perf_counter()
    res = run_replicates(scn, "pellet", H, params, seeds, progress=False)
    wall = time.perf_counter() - t0
    kpi = {k: np.array([getattr(r.kpis, k) if r.kpis is not None else math.nan for r in res])
           for k in ("t_d", "t_d_mass") + (() if stop_empty else ("m_h",))}
    rows = []
    for i, v in enumerate(levels):
        sl = slice(i * replicates, (i + 1) * replicates)
        row = {"sweep": factor, factor: v, "scenario": scn.name, "H": H, "replicates": replicates,
               "seeds": seeds[sl], "status": sorted({r.message for r in res[sl]}),
               "steps": [r.steps for r in res[sl]], "batch_members": len(res),
               "batch_wall_seconds": wall, "seconds_per_member": wall / len(res)}
        for k, xs in kpi.items():
            x = xs[sl][np.isfinite(xs[sl])]
            n, sd = len(x), float(np.std(x, ddof=1))
            lo, hi = (float(sd * math.sqrt((n - 1) / stats.chi2.ppf(q, n - 1)))
                      for q in (0.975, 0.025))
            row.update({f"{k}_mean": float(x.mean()), f"{k}_sd": sd, f"{k}_sd_ci": [lo, hi],
                        f"{k}_cv": sd / float(x.mean()), f"{k}_n": n})
            if i:
                x0 = kpi[k][:replicates][np.isfinite(kpi[k][:replicates])]
                row[f"{k}_bf_p"] = float(stats.levene(x0, x, center="median").pvalue)
        rows.append(row)
    return rows


def height_sweep(factor: str, levels: list[float], heights: list[float], replicates: int,
                 scenario: str = "tiny", first_seed: int = 1) -> list[dict]:
    """Every level x height x replicate in one batch; per level the heap KPIs per height and
    the slope of the heap porosity against H (least squares on the members, 95 % interval):
    can the extension make the porosity rise with the drop height, as the lab's pellets do?"""
    from scipy import stats

    from experiments.scenario import resolve

    scn = resolve(scenario)
    grid = [(v, h) for v in levels for h in heights for _ in range(replicates)]
    seeds = list(range(first_seed, first_seed + len(grid)))
    t0 = time.perf_counter()
    res = run_replicates(scn, "pellet", [h for _, h in grid], [{factor: v} for v, _ in grid],
                         seeds, progress=False)
    wall = time.perf_counter() - t0
    names = ("phi_h", "H_c", "m_h", "t_d_mass")
    val = {k: np.array([getattr(r.kpis, k) if r.kpis is not None else math.nan for r in res])
           for k in names}
    rows = []
    for v in levels:
        at = np.array([g[0] == v for g in grid])
        row = {"height_sweep": factor, factor: v, "scenario": scn.name, "heights": heights,
               "replicates": replicates, "batch_members": len(res), "batch_wall_seconds": wall,
               "status": sorted({r.message for r, a in zip(res, at) if a})}
        for k in names:
            per_h = []
            for h in heights:
                x = val[k][at & np.array([g[1] == h for g in grid])]
                x = x[np.isfinite(x)]
                per_h.append(dict(H=h, mean=float(x.mean()), sd=float(np.std(x, ddof=1)),
                                  n=int(x.size)))
            row[k] = per_h
            hs = np.array([g[1] for g in grid])[at]
            ok = np.isfinite(val[k][at])
            fit = stats.linregress(hs[ok], val[k][at][ok])
            q = stats.t.ppf(0.975, ok.sum() - 2)
            row[f"{k}_slope"] = dict(slope=fit.slope, ci=[fit.slope - q * fit.stderr,
                                                          fit.slope + q * fit.stderr],
                                     p=fit.pvalue)
        rows.append(row)
    return rows


def measured_porosity_trend() -> dict:
    """The lab's pellet heap porosity against H (``experiments/data``): means and their slope."""
    from experiments.measured import load_measured

    recs = sorted((r for r in load_measured() if r.material == "pellet" and r.kpi == "phi_h"),
                  key=lambda r: r.H)
    hs, ms = [r.H for r in recs], [r.mean for r in recs]
    return dict(H=hs, mean=ms, sd=[r.sd for r in recs],
                slope=float(np.polyfit(hs, ms, 1)[0]) if len(recs) > 1 else math.nan)


def paper_cv() -> dict:
    """t_d SD / mean of the paper's lab and of its calibrated model, per material (H 4.665)."""
    from experiments.measured import load_measured, load_paper_simulated

    out = {}
    for name, recs in (("measured", load_measured()), ("simulated", load_paper_simulated())):
        for r in recs:
            if r.kpi == "t_d":
                out[f"{r.material}_{name}"] = dict(mean=r.mean, sd=r.sd, n=r.n, cv=r.sd / r.mean)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", help="a factor swept over --levels in one batch")
    ap.add_argument("--levels", type=float, nargs="+", default=[0.0, 0.25, 0.5, 0.75, 1.0])
    ap.add_argument("--replicates", type=int, default=16)
    ap.add_argument("--H", type=float, default=None, help="sweep height (the scenario's)")
    ap.add_argument("--heights", type=float, nargs="+", default=None,
                    help="sweep: every level at each of these heights (the heap porosity "
                         "against H)")
    ap.add_argument("--stop-ke", type=float, default=None,
                    help="sweep: stop once every member's KE stays below this (J/kg)")
    ap.add_argument("--stop-empty", action="store_true",
                    help="sweep: stop once every hopper is empty (t_d and t_d_mass only)")
    ap.add_argument("--case", choices=sorted(CASES), action="append")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--scenario", default="tiny")
    ap.add_argument("--json", action="store_true", help="one JSON line per case and value")
    args = ap.parse_args(argv)
    if args.sweep and args.heights:
        for row in height_sweep(args.sweep, args.levels, args.heights, args.replicates,
                                args.scenario):
            print(json.dumps(row), flush=True)
        print(json.dumps({"measured_pellet_phi_h": measured_porosity_trend()}), flush=True)
        return
    if args.sweep:
        for row in sweep(args.sweep, args.levels, args.replicates, args.scenario, args.H,
                         stop_ke=args.stop_ke, stop_empty=args.stop_empty):
            print(json.dumps(row), flush=True)
        print(json.dumps({"paper_t_d_cv": paper_cv()}), flush=True)
        return
    for case in args.case or list(CASES):
        for row in run_case(case, args.seeds, args.scenario):
            if args.json:
                print(json.dumps(row), flush=True)
            else:
                factor = CASES[case][0]
                print(f"{case:13s} {factor}={row[factor]:<6g} t_d {row['t_d_mean']:.4f} "
                      f"+- {row['t_d_sd']:.4f} s, first leave {row['first_leave_mean']:.4f} s, "
                      f"m_h {row['m_h_mean']:.4f} kg ({row['seconds']:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
