"""Buffers from the scenario against buffers fitted to the packing: one batch, both ways.

    python -m benchmarks.buffers --buffers estimate fit --width 18 --heights 0.3 0.45 --json

One JSON line per mode: the batch's total wall time (fills, build, compiles, run, KPIs), the
run alone, compiles and their seconds, cache loads, buffer growths (and which buffers grew),
each buffer's need and size (``sizes``), the device and dtype. ``estimate`` (the experiments'
default) sizes every buffer from the scenario alone (``jaxdem.setup.sizing``); ``fit`` from the
batch's own packing, growing as the heap forms. Run it twice with the same
``JAXDEM_COMPILE_CACHE`` to see the run without compiles (a fitted batch's growths then load
from the cache: the same seeds grow through the same sizes).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="tiny")
    ap.add_argument("--material", default="pellet")
    ap.add_argument("--buffers", nargs="+", default=["estimate", "fit"])
    ap.add_argument("--width", type=int, default=18)
    ap.add_argument("--end-time", type=float, default=0.7)
    ap.add_argument("--heights", type=float, nargs="*", default=None,
                    help="rig copies to build (a campaign builds every height of its step)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from jaxdem.driver import compile_cache

    compile_cache.enable()
    import jax
    import numpy as np

    import experiments.api as api
    from experiments.scenario import resolve

    base = resolve(args.scenario)
    rng = np.random.default_rng(5)  # the same design-like parameter sets for both modes
    params = [{"mu_s_PP": float(rng.uniform(0.3, 0.9)), "mu_r_PP": float(rng.uniform(0.05, 0.5)),
               "e_PP": float(rng.uniform(0.1, 0.7))} for _ in range(args.width)]
    for mode in args.buffers:
        scn = dataclasses.replace(base, simulation={**base.simulation, "buffers": mode})
        runs = api.expand_runs(scn, args.material, scn.H, params,
                               list(range(100, 100 + args.width)))
        t0 = time.perf_counter()
        res = api.run_batch(scn, runs, progress=False, end_time=args.end_time,
                            heights=args.heights)
        b = res[0].batch
        doc = dict(case=f"{args.scenario}_{args.material}_batch{args.width}", buffers=mode,
                   total_seconds=time.perf_counter() - t0, run_seconds=res[0].wall_seconds,
                   steps=res[0].steps, compiles=b["compiles"],
                   compile_seconds=b["compile_seconds"], cache_loads=b["cache_loads"],
                   growths=b["growths"], grown=b["grown"], sizes=b["buffers"],
                   rebuild_fraction=b["rebuilds"] / max(res[0].steps, 1),
                   failed=sum(r.status.failed for r in res),
                   device=str(jax.devices()[0]), dtype=scn.simulation.get("dtype", "float32"))
        print(json.dumps(doc) if args.json else doc, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
