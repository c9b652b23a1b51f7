"""A batch of full-scale pellet replicates: sphere-steps/s over its first steps, device memory,
and the projected wall time of a 45-run x 3-replicate pellet campaign.

    python -m benchmarks.full_projection --scenario full --H 4.665 --replicates 3 --steps 20000

The batch is built as a campaign builds it (buffers from the scenario) and stepped ``--steps``
steps after its first (compiling) chunk. The projection: one batch of the replicates of a
design run needs the scenario's end time / dt steps; a campaign of ``--runs`` such batches at
the measured rate (the fill and discharge are not the same load as these first steps: the
projection is an estimate, stated as such in the output).
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def device_memory_in_use() -> dict:
    """Bytes in use and at peak on the first device, where the backend reports them."""
    import jax

    try:
        stats = jax.devices()[0].memory_stats() or {}
    except Exception:  # a backend without memory statistics (the CPU)
        stats = {}
    return {k: stats.get(k) for k in ("bytes_in_use", "peak_bytes_in_use", "bytes_limit")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="full")
    ap.add_argument("--H", type=float, default=4.665)
    ap.add_argument("--replicates", type=int, default=3)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--chunk", type=int, default=2000)
    ap.add_argument("--runs", type=int, default=45, help="design runs of the projected campaign")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    import jax
    import numpy as np

    from experiments.api import expand_runs
    from experiments.procedure import prepare_batch
    from experiments.scenario import resolve
    from jaxdem.driver.run import Simulation
    from jaxdem.setup.build import build

    scn = resolve(args.scenario)
    runs = expand_runs(scn, "pellet", args.H, None, list(range(1, args.replicates + 1)))
    t0 = time.perf_counter()
    kwargs, _ = prepare_batch(scn, runs)
    model, state, info = build(**kwargs)
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    sim = Simulation(model, state, info)
    sim.advance(min(args.chunk, args.steps))
    jax.block_until_ready(sim.state.pos)
    first_s = time.perf_counter() - t0
    done, t0 = 0, time.perf_counter()
    while done < args.steps:
        n = min(args.chunk, args.steps - done)
        sim.advance(n)
        done += n
    jax.block_until_ready(sim.state.pos)
    wall = time.perf_counter() - t0
    n_spheres = int(np.asarray(sim.model.particles.sphere_valid).sum())
    rate = n_spheres * done / wall
    dt = float(np.asarray(sim.model.dt)[0])
    steps_per_run = scn.procedure.end_time / dt
    batch_s = steps_per_run * wall / done
    out = dict(case=f"{args.scenario}_pellet_projection", H=args.H, replicates=args.replicates,
               n_spheres=n_spheres, steps=done, dt=dt, setup_s=setup_s, first_chunk_s=first_s,
               wall_s=wall, sphere_steps_per_s=rate,
               status=[int(s) for s in np.asarray(sim.state.status)], growths=sim.growths,
               steps_per_run=steps_per_run, projected_batch_hours=batch_s / 3600,
               projected_campaign_hours=args.runs * batch_s / 3600,
               projection=(f"{args.runs} batches of {args.replicates} replicates, each "
                           f"{steps_per_run:.0f} steps at the rate of the first {done} steps"),
               memory=device_memory_in_use(), device=str(jax.devices()[0]),
               dtype=str(sim.state.pos.dtype), buffers=sim.buffers())
    print(json.dumps(out) if args.json else out, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
