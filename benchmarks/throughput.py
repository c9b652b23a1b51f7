"""Throughput sweep: particle-steps/s of a settling bed against N and against batch size B.

    python -m benchmarks.throughput --n 1000 4000 16000 64000 --batch 1 --steps 200 --json
    python -m benchmarks.throughput --n 4000 --batch 1 2 4 8 --json

Each case: N spheres (8-12 mm, B1's pellet material and contact parameters) dropped from a
loose lattice into a box, run to let the bed form, then timed over ``--steps`` steps. One JSON
line per case with device, dtype, the rebuild fraction of the timed steps and the time of the
first (compiling) call.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax
import numpy as np


def bed_case(n: int, batch: int, seed: int = 0, dtype: str = "float32"):
    from jaxdem.setup.build import SimConfig, build
    from jaxdem.setup.fill import lattice_fill, sample_sizes
    from jaxdem.setup.materials import Interaction, Material
    from jaxdem.setup.particles import pellets
    from jaxdem.walls import primitives as pr
    from jaxdem.walls.geometry import Wall

    mats = [Material("pellet", 3602.0, 2.5e8, 0.25), Material("steel", 7800.0, 5.2e11, 0.3)]
    inter = {("pellet", "pellet"): Interaction(0.1, 0.57, 0.08),
             ("pellet", "steel"): Interaction(0.64, 0.86, 0.15)}
    side = 0.0126 * np.ceil(np.sqrt(n / 8.0)) + 0.02  # about 8 layers of lattice
    height = 0.0126 * (n / (side / 0.0126) ** 2 + 2) + 0.02
    walls = [Wall("box", pr.box((-side / 2, -side / 2, 0.0), (side / 2, side / 2, height)),
                  "steel")]
    members = []
    for b in range(batch):
        rng = np.random.default_rng(seed + b)
        d = sample_sizes([0.008, 0.010, 0.012], [1 / 3, 1 / 3, 1 / 3], rng, count=n)
        x = lattice_fill((-side / 2, -side / 2, 0.0), (side / 2, side / 2, height), d, rng)
        members.append(pellets(x, d / 2, "pellet"))
    return build(mats, inter, walls, members, SimConfig(dt=1e-5, dtype=dtype),
                 seeds=[seed + b for b in range(batch)])


def measure(n: int, batch: int, steps: int, settle: int, dtype: str) -> dict:
    from jaxdem.driver.run import Simulation

    model, body, info = bed_case(n, batch, dtype=dtype)
    t0 = time.perf_counter()
    sim = Simulation(model, body, info)
    sim.advance(1)
    jax.block_until_ready(sim.state.pos)
    first = time.perf_counter() - t0
    sim.advance(settle)
    jax.block_until_ready(sim.state.pos)
    r0 = np.asarray(sim.state.n_rebuilds).copy()
    t0 = time.perf_counter()
    sim.advance(steps)
    jax.block_until_ready(sim.state.pos)
    wall = time.perf_counter() - t0
    rebuilds = (np.asarray(sim.state.n_rebuilds) - r0).mean()
    return dict(case="settling_bed", n_per_member=n, batch=batch, steps=steps,
                particle_steps_per_s=n * batch * steps / wall,
                per_member_particle_steps_per_s=n * steps / wall,
                seconds_per_step=wall / steps, rebuild_fraction=float(rebuilds / steps),
                first_call_seconds=first, device=str(jax.devices()[0]).replace(" ", ""),
                platform=jax.default_backend(), dtype=dtype, cpu_count=os.cpu_count(),
                capacities=str(sim.model.capacities), xla_flags=os.environ.get("XLA_FLAGS", ""))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, nargs="+", default=[1000, 4000])
    ap.add_argument("--batch", type=int, nargs="+", default=[1])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--settle", type=int, default=2000)
    ap.add_argument("--dtype", default="float32")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from jaxdem.driver import xla_flags

    xla_flags.apply()  # the measured CPU setting (RESULTS.md); JAXDEM_KEEP_XLA_FLAGS=1 skips it
    for n in args.n:
        for b in args.batch:
            out = measure(n, b, args.steps, args.settle, args.dtype)
            print(json.dumps(out) if args.json else out, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
