"""Refinement on the simulator: pathwise gradients against SPSA at the same budget.

    python -m benchmarks.refinement --config calibration/data/refine_tiny.toml \\
        --methods spsa gradient auto -o refine_bench --json

Runs the campaign once per method (the first run's store is copied into the next, so the
design, the lab and the verification are simulated once and shared) and prints one line per
method: the start and end points, the hidden values, D on the fresh replicates at both ends
and their paired gain, the path (loss, gradient and its SE per iteration), why it stopped,
the simulations and the wall time of the refinement. Every method spends 2 x replicates
simulations per iteration (the pathwise one: the hard KPIs at the point and the Jacobian's
forward-mode runs of the same replicates).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="calibration/data/refine_tiny.toml")
    ap.add_argument("--methods", nargs="+", default=["spsa", "gradient"],
                    choices=["spsa", "gradient", "auto"])
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("-o", "--output", default="refine_bench")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    import jax

    from calibration.campaign import ScenarioRef, load_campaign, run_campaign, with_refinement

    out = Path(args.output)
    previous = None
    for method in args.methods:
        folder = out / method
        folder.mkdir(parents=True, exist_ok=True)
        if previous is not None and not (folder / "campaign.h5").exists():
            shutil.copy(previous / "campaign.h5", folder / "campaign.h5")
        cfg = with_refinement(load_campaign(args.config, output=folder), method,
                              args.iterations)
        marks: list[float] = []

        def log(msg: str, marks=marks) -> None:
            if "refinement on the simulator" in msg:
                marks.append(time.perf_counter())

        t0 = time.perf_counter()
        res = run_campaign(cfg, progress=False, log=log)
        wall = time.perf_counter() - t0
        for o in res.steps:
            r = o.refinement
            f = r.fresh
            line = dict(case=f"{cfg.name}_refinement", method=method, used=r.used,
                        reason=r.reason, step=r.step, start=r.start, end=r.end,
                        hidden=r.hidden, stopped=r.stopped, simulations=r.simulations,
                        D_start=f["start"]["D_mean"], D_start_sd=f["start"]["D_sd"],
                        D_end=f["end"]["D_mean"], D_end_sd=f["end"]["D_sd"],
                        D_gain=f["gain_mean"], D_gain_se=f["gain_se"], fresh_n=f["n"],
                        path=[dict(iteration=p.iteration, physical=p.physical, loss=p.loss,
                                   gradient=p.gradient, gradient_se=p.gradient_se)
                              for p in r.path],
                        surrogate_error=r.surrogate_error,
                        refine_wall_s=(time.perf_counter() - marks[0]) if marks else None,
                        campaign_wall_s=wall, device=str(jax.devices()[0]),
                        dtype=ScenarioRef(cfg.scenario, cfg.scenario_overrides).load()
                        .simulation.get("dtype", "float32"))
            print(json.dumps(line) if args.json else line, flush=True)
        previous = folder
    return 0


if __name__ == "__main__":
    sys.exit(main())
