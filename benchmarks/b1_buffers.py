"""What buffer sizes cost a B1 step: one state stepped with several sets of buffer sizes.

    python -m benchmarks.b1_buffers --to 0.9 --sizes run 6064,714,9,2048,431,878 fitted --json

runs B1 (seed 1) to ``--to`` seconds, then steps that state with each set of sizes, in one
process, alternating ``--steps``-step windows ``--rounds`` times (one compiled chunk per set,
so the host's drift falls on all of them alike). A set is ``run`` (the run's own buffers),
``fitted`` (each buffer 1.1 x what a window from this state needs, plus 8; wall slots: the
need plus 1) or six sizes in ``jaxdem.model.USAGE`` order. Prints one JSON line per set: the
sizes, min and median wall ms per step, and the growths a set needed (sizes below the need
grow as in any run, so its windows then time grown buffers).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--to", type=float, default=0.9, help="simulated time of the state [s]")
    ap.add_argument("--sizes", nargs="+", default=["run", "fitted"])
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from jaxdem.driver import xla_flags

    xla_flags.apply()  # the measured CPU setting (RESULTS.md); JAXDEM_KEEP_XLA_FLAGS=1 skips it
    import jax
    import jax.numpy as jnp
    import numpy as np

    from benchmarks.b1 import SCENARIO
    from jaxdem.driver.run import Simulation
    from jaxdem.model import USAGE, Capacities
    from jaxdem.setup.build import build
    from jaxdem.setup.scenario import load_scenario

    scn = load_scenario(SCENARIO, overrides={"seed": 1})
    members, seeds = scn.members(1)

    def simulation(caps, state=None):
        cfg = dataclasses.replace(scn.config, capacities=caps)
        model, body, info = build(scn.materials, scn.interactions, scn.walls, members, cfg,
                                  seeds=seeds)
        if state is not None:  # continue from state (the state's own buffers are rebuilt)
            body.update({k: getattr(state, k) for k in
                         ("pos", "quat", "vel", "angmom", "t", "step", "force", "torque")})
        return Simulation(model, body, info)

    sim = simulation(None)
    sim.run(args.to, progress=False)
    start = sim.state
    run_caps = sim.model.capacities
    probe = simulation(run_caps, start)
    probe.advance(args.steps)
    need = np.asarray(probe.state.usage).max(axis=0)
    fitted = Capacities(**{k: int(u) + 1 if k == "wall_slots" else int(1.1 * u) + 8
                           for k, u in zip(USAGE, need)})

    def sizes(spec):
        if spec == "run":
            return run_caps
        if spec == "fitted":
            return fitted
        return Capacities(*(int(v) for v in spec.split(",")))

    runs = []
    for spec in args.sizes:
        s = simulation(sizes(spec), start)
        s.advance(300)  # compile, and grow if the sizes are below the need
        jax.block_until_ready(s.state.pos)
        runs.append((spec, s, s.state, []))
    for _ in range(args.rounds):
        for _, s, s0, times in runs:
            s.state = s0
            t0 = time.perf_counter()
            s.advance(args.steps)
            jax.block_until_ready(s.state.pos)
            times.append((time.perf_counter() - t0) / args.steps * 1e3)
    for spec, s, _, times in runs:
        out = dict(case="B1", seed=1, t=float(jnp.asarray(start.t)[0]), set=spec,
                   sizes=dataclasses.asdict(s.model.capacities),
                   need=dict(zip(USAGE, need.tolist())), steps=args.steps,
                   rounds=args.rounds, wall_ms_min=min(times),
                   wall_ms_median=float(np.median(times)), growths=s.growths,
                   device=str(jax.devices()[0]), dtype=str(s.state.pos.dtype),
                   xla_flags=os.environ.get("XLA_FLAGS", ""))
        print(json.dumps(out) if args.json else out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
