"""Hidden cases on the real simulator: the confusion matrix of ``jaxdem discrepancy``'s loop.

Each case hides one effect in synthetic "measured" data made by the simulator (3 replicates,
seeds the loop never uses) and runs the whole loop (``calibration.discrepancy.loop``):
a candidate cause at a drawn magnitude, the decoy (``psd_shift``, not a candidate), a shift of
the re-fitted base parameter, or nothing. ``--loops`` loop seeds, each with its own simulator
(its emulator designs and diagnosis runs drawn once and shared by that seed's cases, which do
not depend on the data), and one case of each kind per loop seed.

Right: the hidden cause named with its parameter within 3 se (candidates); not explained
(decoy; 'unexplained' is the verdict expected, 'none' means recalibration absorbed it);
'none' (base shift, nothing). A false attribution is 'explained' with a cause not hidden.

``python -m benchmarks.discrepancy_cases --config calibration/data/discrepancy_cases.toml
--loops 4 --json``: one JSON line per case, then a summary line (confusion counts per kind,
rates, power against magnitude, cost). ``--kinds valve_opening decoy --fixed
valve_opening=0.1 decoy=0.1 --config calibration/data/discrepancy_tiny.toml`` measures, over
loop seeds, the rate of what ``tests/calibration/test_discrepancy_real.py`` asserts.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

import numpy as np

KINDS = ("valve_opening", "velocity_restitution", "decoy", "base", "none")
# drawn magnitudes: candidates over their fitted ranges' upper part, the decoy both signs
DRAWS = {"valve_opening": ("valve_t", 0.04, 0.15), "velocity_restitution": ("k_e", 0.2, 0.5),
         "decoy": ("psd_shift", 0.05, 0.1)}


def draw(kind: str, rng: np.random.Generator, refit, fixed: dict[str, float]
         ) -> tuple[dict[str, float], float]:
    """The hidden factors of one case and its magnitude (``fixed``: kind -> magnitude)."""
    if kind in fixed:
        return ({DRAWS[kind][0] if kind in DRAWS else refit[0].name: fixed[kind]}
                if kind != "none" else {}), fixed[kind]
    if kind in DRAWS:
        name, lo, hi = DRAWS[kind]
        m = float(rng.uniform(lo, hi)) * (float(rng.choice([-1, 1])) if kind == "decoy" else 1)
        return {name: m}, m
    if kind == "base":
        p = refit[0]  # away from the calibrated value, inside the re-fit bounds
        side = rng.choice([0, 1])
        lo, hi = ((p.low, p.default - 0.5 * (p.default - p.low)) if side == 0 else
                  (p.default + 0.5 * (p.high - p.default), p.high))
        m = float(rng.uniform(lo, hi))
        return {p.name: m}, m
    return {}, 0.0


def judge(kind: str, hidden: dict[str, float], verdict: dict) -> dict:
    status, cause = verdict["status"], verdict.get("cause")
    out = dict(status=status, cause=cause, value=None, se=None)
    if kind in DRAWS and kind != "decoy":
        name = DRAWS[kind][0]
        p = (verdict.get("params") or {}).get(name)
        if status == "explained" and cause == kind and p is not None:
            out.update(value=p["value"], se=p["se"])
            right = abs(p["value"] - hidden[name]) <= 3.0 * p["se"]
        else:
            right = False
        outcome = ("right cause" if right else "wrong cause" if status == "explained" and
                   cause != kind else "right cause, parameter off" if status == "explained"
                   else status)
    elif kind == "decoy":
        right, outcome = status != "explained", status
    else:
        right, outcome = status == "none", status
    out.update(right=bool(right), outcome=outcome,
               false_attribution=bool(status == "explained" and cause != kind))
    return out


def main(argv=None) -> None:
    from calibration.discrepancy.loop import Synthetic, load_config, loop_simulator, run_loop

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="calibration/data/discrepancy_cases.toml")
    ap.add_argument("--loops", type=int, default=4, help="loop seeds (one case of each kind)")
    ap.add_argument("--first-loop", type=int, default=0)
    ap.add_argument("--seed", type=int, default=2026, help="draws of the hidden cases")
    ap.add_argument("--kinds", nargs="+", default=list(KINDS), choices=KINDS)
    ap.add_argument("--fixed", nargs="*", default=[], metavar="KIND=VALUE",
                    help="a fixed magnitude instead of a drawn one (e.g. valve_opening=0.1)")
    ap.add_argument("--emulator-replicates", type=int, default=None,
                    help="replicates per emulator design point (the config's budget)")
    ap.add_argument("--kpis", nargs="+", default=None, help="KPIs per condition (the config's)")
    ap.add_argument("--out", default=None, help="keep the reports here")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    base = load_config(a.config)
    if a.emulator_replicates is not None:
        base = dataclasses.replace(base, budget={**base.budget,
                                                 "emulator_replicates": a.emulator_replicates})
    if a.kpis is not None:
        base = dataclasses.replace(base, kpis=list(a.kpis))
    fixed = {k: float(v) for k, v in (x.split("=") for x in a.fixed)}
    out = Path(a.out or tempfile.mkdtemp(prefix="discrepancy_cases_"))
    rows = []
    t0 = time.perf_counter()
    for loop in range(a.first_loop, a.first_loop + a.loops):
        cfg0 = dataclasses.replace(base, seed=loop)
        sim = loop_simulator(cfg0, progress=False)
        rng = np.random.default_rng([a.seed, loop])
        for k, kind in enumerate(a.kinds):
            hidden, mag = draw(kind, rng, base.refit, fixed)
            syn = Synthetic(hidden, base.synthetic.replicates, 10_000 + 100 * loop + k)
            cfg = dataclasses.replace(cfg0, synthetic=syn)
            t = time.perf_counter()
            res = run_loop(cfg, out / f"loop{loop}_{kind}", progress=False, plots=False,
                           sim=sim)
            v = res.attribution.verdict
            row = dict(loop=loop, kind=kind, hidden=hidden, magnitude=mag,
                       **judge(kind, hidden, v), base=v.get("base"),
                       members=res.cost["members"], seconds=time.perf_counter() - t,
                       compile_seconds=res.cost["compile_seconds"])
            rows.append(row)
            print(json.dumps(row) if a.json else row, flush=True)
    summary = dict(config=a.config, loops=a.loops, cases=len(rows), budget=base.budget,
                   wall_seconds=time.perf_counter() - t0,
                   members=sum(r["members"] for r in rows), dtype="float32", device="cpu")
    for kind in a.kinds:
        rs = [r for r in rows if r["kind"] == kind]
        counts: dict[str, int] = {}
        for r in rs:
            counts[r["outcome"]] = counts.get(r["outcome"], 0) + 1
        summary[kind] = dict(n=len(rs), right=sum(r["right"] for r in rs),
                             false_attributions=sum(r["false_attribution"] for r in rs),
                             outcomes=counts,
                             magnitudes=[[r["magnitude"], r["right"]] for r in rs])
    print(json.dumps(summary) if a.json else summary, flush=True)


if __name__ == "__main__":
    main()
