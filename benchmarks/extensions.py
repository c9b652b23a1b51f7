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


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=sorted(CASES), action="append")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--scenario", default="tiny")
    ap.add_argument("--json", action="store_true", help="one JSON line per case and value")
    args = ap.parse_args(argv)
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
