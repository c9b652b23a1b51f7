"""Campaign throughput: simulations per hour and aggregate particle-steps/s against batch size.

    .venv/bin/python benchmarks/campaign.py --sizes 1 4 8 16 --end-time 0.5 [--scenario tiny]
        [--shard]

One JSON line per batch size: members, particles, steps, wall seconds (build + compile + run
+ KPIs) and the engine's run time alone, sims/hour from both, aggregate particle-steps/s of
the run, the device and the dtype. Each size is a fresh batch of distinct parameter sets (one
compile each), the way the campaign runs them. ``--shard``: each batch as one program over all
local devices (``run_replicates(..., sharding=)``; padded to a multiple of the device count).
"""

from __future__ import annotations

import argparse
import json
import platform
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="tiny")
    ap.add_argument("--material", default="pellet")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 4, 8, 16])
    ap.add_argument("--end-time", type=float, default=0.5, help="simulated seconds per member")
    ap.add_argument("--H", type=float, default=None)
    ap.add_argument("--shard", action="store_true", help="shard batches over local devices")
    args = ap.parse_args(argv)
    import jax
    import numpy as np
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    from experiments.api import run_replicates
    from experiments.scenario import resolve

    dev = jax.devices()[0]
    dtype = resolve(args.scenario).simulation.get("dtype", "float32")
    sharding = (NamedSharding(Mesh(np.array(jax.local_devices()), ("batch",)),
                              PartitionSpec("batch")) if args.shard else None)
    ndev = len(jax.local_devices()) if args.shard else 1
    for n in args.sizes:
        params = [{"e_PP": 0.1 + 0.8 * i / max(n - 1, 1), "mu_s_PP": 0.3 + 0.2 * (i % 3)}
                  for i in range(n)]
        t0 = time.perf_counter()
        res = run_replicates(args.scenario, args.material, args.H, params, list(range(n)),
                             progress=False, end_time=args.end_time, sharding=sharding)
        wall = time.perf_counter() - t0
        run = res[0].wall_seconds
        particles = sum(r.n_particles for r in res)
        steps = res[0].steps
        print(json.dumps(dict(
            scenario=args.scenario, material=args.material, batch=n, particles=particles,
            steps=steps, end_time=args.end_time, wall_s=round(wall, 2), run_s=round(run, 2),
            sims_per_hour=round(3600 * n / wall, 1), sims_per_hour_run=round(3600 * n / run, 1),
            particle_steps_per_s=round(particles * steps / run, 1),
            failed=sum(r.status.failed for r in res), device=str(dev.device_kind),
            devices=ndev, dtype=dtype, host=platform.node())), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
