"""Cost of one gradient through the simulator against one forward run, against rollout length.

    python -m benchmarks.gradient_cost --scenario tiny --steps 100 400 1600 --json

A batch of ``--members`` replicates of the scenario's pellet run is filled and run to the
valve opening with the host driver (buffers grown there and through one forward pass of the
longest rollout). From that state, for each rollout length L: the forward rollout, reverse mode
(``jax.grad``) with every step's intermediates kept, reverse mode with one state kept per
~sqrt(L) steps (``rollout(..., checkpoint_every=)``), and forward mode (``jax.jvp``, one
parameter direction). The objective is the members' mean smooth hopper mass at the end
(``experiments.kpis.smooth.soft_mass_above``), differentiated with respect to the
particle-particle restitution and sliding friction. Each line: the compiled program's
temporary memory (XLA's memory analysis), the compile time and the best of ``--repeats``
warm runs.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time


def _timed(fn, *args, repeats: int):
    import jax

    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    mem = compiled.memory_analysis()
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        best = min(best, time.perf_counter() - t0)
    return dict(compile_s=compile_s, run_s=best,
                temp_bytes=None if mem is None else int(mem.temp_size_in_bytes))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="tiny")
    ap.add_argument("--H", type=float, default=0.3)
    ap.add_argument("--members", type=int, default=2)
    ap.add_argument("--steps", type=int, nargs="+", default=[100, 400, 1600])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    import dataclasses

    import jax
    import jax.numpy as jnp
    import numpy as np

    from experiments.api import expand_runs
    from experiments.kpis.smooth import soft_mass_above
    from experiments.procedure import prepare_batch
    from experiments.scenario import resolve
    from jaxdem.driver.run import Simulation
    from jaxdem.setup.build import build
    from jaxdem.stepping.rollout import rollout

    scn = resolve(args.scenario)
    runs = expand_runs(scn, "pellet", args.H, None, list(range(1, args.members + 1)))
    kwargs, _ = prepare_batch(scn, runs)
    sim = Simulation(*build(**kwargs))
    sim.run(scn.procedure.t_open, progress=False)
    start_state = sim.state
    sim.advance(max(args.steps))  # grows the buffers the longest rollout needs
    model = sim.model
    if sim.growths:  # the start state's lists in the grown sizes
        from jaxdem.driver.run import programs

        start_state = programs(model, sim.nl_fns).rebuild(model, start_state)
    p = model.particles
    masses = (jnp.asarray(model.params.density)[jnp.arange(args.members)[:, None],
                                                p.body_material] * p.volume
              * p.body_valid)  # padded bodies, parked above the domain, weigh nothing
    outlet, width = args.H, 0.5 * float(np.min(np.asarray(p.radius)[np.asarray(p.sphere_valid)]))
    p0 = {"e": model.params.restitution, "mu": model.params.friction}

    def objective(prm, n, every):
        m = dataclasses.replace(model, params=dataclasses.replace(
            model.params, restitution=prm["e"], friction=prm["mu"]))
        final, _ = rollout(m, start_state, sim.nl_fns, n, prime=False, checkpoint_every=every)
        above = jax.vmap(lambda pos, mass: soft_mass_above(pos, mass, outlet, width))(
            final.pos, masses)
        return jnp.mean(above), final.overflow

    device = str(jax.devices()[0])
    dtype = str(start_state.pos.dtype)
    for n in args.steps:
        every = max(1, round(math.sqrt(n)))
        def value_of(prm, n=n, every=None):
            return objective(prm, n, every)[0]

        rows = {
            "forward": _timed(value_of, p0, repeats=args.repeats),
            "reverse": _timed(jax.grad(value_of), p0, repeats=args.repeats),
            "reverse_checkpointed": _timed(
                jax.grad(lambda q, n=n, k=every: value_of(q, n, k)), p0, repeats=args.repeats),
            "forward_mode": _timed(
                lambda q, f=value_of: jax.jvp(f, (q,), (jax.tree.map(jnp.ones_like, q),)),
                p0, repeats=args.repeats),
        }
        value, overflow = jax.jit(lambda q, n=n: objective(q, n, None))(p0)
        if np.any(np.asarray(overflow)):
            raise RuntimeError(f"a buffer overflowed in the {n}-step rollout: flags {overflow}")
        out = dict(case=f"{args.scenario}_gradient_cost", steps=n, checkpoint_every=every,
                   members=args.members, n_spheres=int(p.radius.shape[1]),
                   objective=float(value), device=device, dtype=dtype,
                   growths=sim.growths,
                   **{f"{k}_{f}": v[f] for k, v in rows.items() for f in v},
                   reverse_over_forward=rows["reverse"]["run_s"] / rows["forward"]["run_s"],
                   checkpointed_over_forward=(rows["reverse_checkpointed"]["run_s"]
                                              / rows["forward"]["run_s"]))
        print(json.dumps(out) if args.json else out, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
