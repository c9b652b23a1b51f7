"""Bias of the smooth KPIs against the hard KPIs on simulated runs, against the softness.

    python -m benchmarks.smooth_kpis --scenario tiny --seeds 1 2 3 4 --H 0.3 0.45 --json

Runs the scenario's pellet members (one batch), computes each member's hard KPIs and their
smooth twins (``experiments.kpis.smooth.soft_heap_kpis``) at the default softness
(``default_softness``) times each ``--factors``, and prints per KPI and factor the mean and SD
over members of (smooth - hard), next to the members' SD of the hard KPI (the replicate
scatter the bias is to be judged against). The smooth t_d_mass is computed from the recorded
hard hopper-mass series (its position gate is checked on hand-built cases in the tests).
Smooth porosity is a front-view volume, the hard one an alpha shape: their difference is a
definition, not a softness, and is reported as such.
"""

from __future__ import annotations

import argparse
import json
import sys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="tiny")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--H", type=float, nargs="+", default=[0.3, 0.45])
    ap.add_argument("--factors", type=float, nargs="+", default=[0.3, 1.0, 3.0])
    ap.add_argument("--end-time", type=float, default=None)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    import jax
    import numpy as np

    from experiments.api import expand_runs, kpi_setup, run_batch
    from experiments.kpis import effective_density
    from experiments.kpis.smooth import default_softness, soft_heap_kpis
    from experiments.scenario import resolve

    scn = resolve(args.scenario)
    runs = [r for H in args.H for r in expand_runs(scn, "pellet", H, None, args.seeds)]
    res = [r for r in run_batch(scn, runs, progress=False, end_time=args.end_time)
           if r.kpis is not None]
    names = ("t_d_mass", "m_h", "H_c", "phi_h")
    for factor in args.factors:
        diffs, hard = {}, {}
        for r in res:
            setup = kpi_setup(scn, r.H)
            s = r.snapshot
            radius = float(np.min(s.sphere_radii))
            soft = default_softness(radius, setup.rest_speed, setup.mass_fraction).scaled(factor)
            rho = effective_density(s.masses, s.densities)
            got = soft_heap_kpis(s.positions, s.velocities, s.masses, s.sphere_centres,
                                 s.sphere_radii, s.sphere_body, r.series["t"],
                                 r.series["hopper_mass"], setup, soft, rho)
            for k in names:
                diffs.setdefault((k, r.H), []).append(float(got[k]) - float(getattr(r.kpis, k)))
                hard.setdefault((k, r.H), []).append(float(getattr(r.kpis, k)))
        for (k, H), d in diffs.items():
            d, h = np.asarray(d), np.asarray(hard[k, H])
            sd = float(h.std(ddof=1)) if len(h) > 1 else float("nan")
            out = dict(case=f"{args.scenario}_smooth_kpis", kpi=k, H=H, factor=factor,
                       n=len(d), bias_mean=float(d.mean()),
                       bias_sd=float(d.std(ddof=1)) if len(d) > 1 else float("nan"),
                       hard_mean=float(h.mean()), hard_sd=sd, bias_over_sd=float(d.mean()) / sd,
                       device=str(jax.devices()[0]),
                       dtype=scn.simulation.get("dtype", "float32"))
            print(json.dumps(out) if args.json else out, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
