"""Benchmark B1 (mini hopper discharge, shared/benchmarks/B1_mini_hopper.md).

    python -m benchmarks.b1 --seed 0 --json

prints one JSON line: t_d, m_h, n_on_plate, n_particles, particle_steps_per_s (the run after
the first compile, growth recompiles included; ``with_first_compile`` counts that too),
rebuild_fraction, device, dtype, wall seconds, compile seconds, the buffer growths (and which
buffers grew), the compiles of the step programs and of everything else, and the compile cache
used (``jaxdem.driver.compile_cache``: its folder and how many programs it held at the start).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time

import jax
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIO = os.path.join(HERE, "..", "examples", "b1_mini_hopper.toml")
OUTLET_Z = 0.60
VALVE_T = 0.5
PLATE = ((-0.125, 0.125), (-0.05, 0.05))


def discharge_time(times, max_z):
    """First recorded time after the valve opens with the highest centre below the outlet."""
    after = (times >= VALVE_T) & (max_z < OUTLET_Z)
    return float(times[np.argmax(after)] - VALVE_T) if after.any() else float("nan")


def heap_mass(pos, mass, valid):
    (x0, x1), (y0, y1) = PLATE
    on = valid & (pos[:, 2] > 0) & (pos[:, 0] >= x0) & (pos[:, 0] <= x1) \
        & (pos[:, 1] >= y0) & (pos[:, 1] <= y1)
    return float(mass[on].sum()), int(on.sum())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--replicates", type=int, default=1)
    ap.add_argument("--end-time", type=float, default=None, help="shorter run for a quick look")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--progress", action="store_true")
    ap.add_argument("--tangential", default=None,
                    help="tangential law from the contact registry (default: the scenario's)")
    args = ap.parse_args(argv)
    from jaxdem.driver import xla_flags

    xla_flags.apply()  # the measured CPU setting (RESULTS.md); JAXDEM_KEEP_XLA_FLAGS=1 skips it
    from jaxdem.driver import compile_cache

    # a warm cache skips the compiles (JAXDEM_COMPILE_CACHE=off: a cold run every time); the
    # entries found at the start say which kind of run this was
    cache = compile_cache.enable()
    cached = compile_cache.entries(cache)

    from jaxdem.driver.observers import max_z, n_lost
    from jaxdem.driver.run import STEP_PROGRAMS, Simulation
    from jaxdem.model import body_mass
    from jaxdem.setup.build import build
    from jaxdem.setup.scenario import load_scenario
    from jaxdem.stepping.step import model_axes

    scn = load_scenario(SCENARIO, overrides={"seed": args.seed})
    if args.tangential is not None:
        scn.config = dataclasses.replace(scn.config, tangential=args.tangential)
    members, seeds = scn.members(args.replicates)
    counts = compile_cache.compile_counts()
    t0 = time.perf_counter()
    model, body, info = build(scn.materials, scn.interactions, scn.walls, members, scn.config,
                              seeds=seeds)
    sim = Simulation(model, body, info)
    sim.advance(1)  # compile
    jax.block_until_ready(sim.state.pos)
    compile_s = time.perf_counter() - t0
    end = args.end_time or scn.end_time
    res = sim.run(end, observers={"max_z": max_z, "n_lost": n_lost}, record_every=0.01,
                  progress=args.progress)
    compiled = compile_cache.counts_since(counts, STEP_PROGRAMS)
    mass = np.asarray(jax.vmap(body_mass, in_axes=(model_axes(sim.model),))(sim.model))
    pos = np.asarray(sim.state.pos)
    valid = np.asarray(sim.model.particles.body_valid)
    out = []
    n = sum(info.n_spheres)
    for b in range(args.replicates):
        m_h, n_on = heap_mass(pos[b], mass[b], valid[b])
        out.append(dict(
            case="B1", seed=seeds[b], t_end=float(res.times[-1]),
            t_d=discharge_time(res.times, res.series["max_z"][:, b]), m_h=m_h,
            n_on_plate=n_on, n_particles=info.n_spheres[b],
            n_lost=int(res.series["n_lost"][-1, b]),
            particle_steps_per_s=n * res.steps / res.wall_seconds,
            with_first_compile=n * res.steps / (res.wall_seconds + compile_s),
            rebuild_fraction=float(res.rebuilds[b]) / max(res.steps + 1, 1),
            steps=res.steps, wall_seconds=res.wall_seconds, compile_seconds=compile_s,
            replicates=args.replicates, device=str(jax.devices()[0]).replace(" ", ""),
            tangential=scn.config.tangential,
            platform=jax.default_backend(), dtype=scn.config.dtype, dt=info.dt,
            cpu_count=os.cpu_count(), machine=platform.processor() or platform.machine(),
            xla_flags=os.environ.get("XLA_FLAGS", ""), growths=sim.growths, grown=sim.grown,
            compiles=compiled["compiles"], other_compiles=compiled["other_compiles"],
            compile_seconds_all=compiled["compile_seconds"],
            buffers=sim.buffers(), compile_cache=cache, cache_entries_at_start=cached,
            failed=[r.reason for r in res.reports if r.member == b]))
    for o in out:
        print(json.dumps(o) if args.json else o)
    return 0


if __name__ == "__main__":
    sys.exit(main())
