"""A fingerprint of the B1 state, to show that a change moved code and not physics.

    python -m benchmarks.b1_state --to 0.9 --steps 300 --json

runs B1 (seed 1 by default) to ``--to`` seconds, then ``--steps`` more steps, and prints one
JSON line: the SHA-256 (first 16 hex digits) of the body state (pos, vel, angmom, quat, force,
torque, in that order, as raw bytes), the time and step reached, the growths and the buffers.
Two commits whose lines carry the same hash stepped B1 bit for bit alike.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time

FIELDS = ("pos", "vel", "angmom", "quat", "force", "torque")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--to", type=float, default=0.9, help="simulated time first [s]")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from jaxdem.driver import xla_flags

    xla_flags.apply()  # the setting benchmarks.b1 runs with
    import jax
    import numpy as np

    from benchmarks.b1 import SCENARIO
    from jaxdem.driver.run import Simulation
    from jaxdem.setup.build import build
    from jaxdem.setup.scenario import load_scenario

    scn = load_scenario(SCENARIO, overrides={"seed": args.seed})
    members, seeds = scn.members(1)
    model, body, info = build(scn.materials, scn.interactions, scn.walls, members, scn.config,
                              seeds=seeds)
    sim = Simulation(model, body, info)
    t0 = time.perf_counter()
    sim.run(args.to, progress=False)
    state = sim.advance(args.steps)
    digest = hashlib.sha256()
    for k in FIELDS:
        digest.update(np.asarray(getattr(state, k)).tobytes())
    out = dict(case="B1_state", seed=args.seed, to=args.to, steps=args.steps,
               hash=digest.hexdigest()[:16], t=float(state.t[0]), step=int(state.step[0]),
               growths=sim.growths, buffers=sim.buffers(), wall_seconds=time.perf_counter() - t0,
               device=str(jax.devices()[0]), dtype=scn.config.dtype)
    print(json.dumps(out) if args.json else out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
