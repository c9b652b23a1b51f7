"""How far the pathwise gradient of a smooth KPI agrees with the finite-difference slope.

    python -m benchmarks.gradient_horizon --scenario tiny --members 8 --steps 100 400 1600 --json

A batch of ``--members`` replicates (seeds 1..B) of the scenario's pellet run is run to the
valve opening with the host driver; from there, for each rollout length L, the objective of
each member is its smooth hopper mass after L steps (``soft_mass_above``: the discharge's
progress), and the parameters are relative changes of the restitution and sliding-friction
tables, theta = (d e / e, d mu / mu). Per L the line holds:

* the pathwise gradient d objective / d theta of each member (forward mode, two tangents), its
  mean and SD over the replicates;
* central finite differences at +-``--rel-step`` of the replicate mean (each member rerun at
  theta +- h with its own seed: common random numbers), with the standard error of the mean of
  the members' differences;
* agree: whether the mean pathwise gradient lies within 2 standard errors of the
  finite-difference slope (the SE of the members' paired differences) and that SE is below
  the slope itself (a comparison that resolves it: a gradient whose scatter has exploded
  "agrees" with anything).

Granular flow is chaotic: one trajectory's gradient grows with L once contacts reorder, while
the replicate-averaged slope stays finite; the horizon is the first L at which they disagree.
"""

from __future__ import annotations

import json
import math
import sys


def main(argv=None) -> int:
    from benchmarks.gradient_cost import discharge_arguments

    ap = discharge_arguments(__doc__, members=8)
    ap.add_argument("--rel-step", type=float, default=0.02)
    ap.add_argument("--dtype", default="float64", choices=("float32", "float64"))
    args = ap.parse_args(argv)

    import dataclasses

    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    import experiments.scenario
    from benchmarks.gradient_cost import discharge_start
    from experiments.kpis.smooth import soft_mass_above
    from jaxdem.stepping.rollout import rollout

    scn = experiments.scenario.resolve(args.scenario)
    scn = dataclasses.replace(scn, simulation={**scn.simulation, "dtype": args.dtype})
    sim, model, start, masses, width = discharge_start(scn, args.H, args.members,
                                                       max(args.steps))
    e0, mu0 = model.params.restitution, model.params.friction

    def per_member(theta, n):
        m = dataclasses.replace(model, params=dataclasses.replace(
            model.params, restitution=e0 * (1 + theta[0]), friction=mu0 * (1 + theta[1])))
        final, _ = rollout(m, start, sim.nl_fns, n, prime=False)
        return jax.vmap(lambda pos, mass: soft_mass_above(pos, mass, args.H, width))(
            final.pos, masses), final.overflow

    zero = jnp.zeros(2, e0.dtype)
    h = args.rel_step
    for n in args.steps:
        f = jax.jit(lambda th, n=n: per_member(th, n))
        jac = jax.jit(jax.jacfwd(lambda th, n=n: per_member(th, n)[0]))(zero)  # [B, 2]
        value, overflow = f(zero)
        if np.any(np.asarray(overflow)):
            raise RuntimeError(f"a buffer overflowed in the {n}-step rollout: flags {overflow}")
        g = np.asarray(jac)
        for i, name in enumerate(("restitution", "friction")):
            step = np.zeros(2)
            step[i] = h
            plus = np.asarray(f(jnp.asarray(step, e0.dtype))[0])
            minus = np.asarray(f(jnp.asarray(-step, e0.dtype))[0])
            fd = (plus - minus) / (2 * h)  # [B]
            b = len(fd)
            se = float((g[:, i] - fd).std(ddof=1)) / math.sqrt(b)  # paired: same members
            out = dict(case=f"{args.scenario}_gradient_horizon", parameter=name, steps=n,
                       members=b, rel_step=h, objective_mean=float(np.mean(value)),
                       grad_mean=float(g[:, i].mean()), grad_sd=float(g[:, i].std(ddof=1)),
                       fd_mean=float(fd.mean()), fd_sd=float(fd.std(ddof=1)), se=float(se),
                       agree=bool(abs(g[:, i].mean() - fd.mean()) <= 2 * se
                                  and se < abs(fd.mean())),
                       device=str(jax.devices()[0]), dtype=str(start.pos.dtype))
            print(json.dumps(out) if args.json else out, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
