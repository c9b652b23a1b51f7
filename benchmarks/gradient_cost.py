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


def discharge_arguments(doc: str, members: int) -> argparse.ArgumentParser:
    """The options of a benchmark that starts from ``discharge_start``."""
    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("--scenario", default="tiny")
    ap.add_argument("--H", type=float, default=0.3)
    ap.add_argument("--members", type=int, default=members)
    ap.add_argument("--steps", type=int, nargs="+", default=[100, 400, 1600])
    ap.add_argument("--json", action="store_true")
    return ap


def discharge_start(scenario, H: float, members: int, steps: int):
    """A batch of ``members`` pellet replicates (seeds 1..B) of ``scenario`` at ``H``, run to the
    valve opening with the host driver, its buffers grown for ``steps`` more steps. Returns
    (simulation, model, the state at the opening, body masses [B, Nb] with padding weighing
    nothing, a gate width of half the smallest sphere radius)."""
    import jax.numpy as jnp
    import numpy as np

    from experiments.api import expand_runs
    from experiments.procedure import prepare_batch
    from experiments.scenario import resolve
    from jaxdem.driver.run import Simulation, programs
    from jaxdem.setup.build import build

    scn = resolve(scenario)
    kwargs, _ = prepare_batch(scn, expand_runs(scn, "pellet", H, None,
                                               list(range(1, members + 1))))
    sim = Simulation(*build(**kwargs))
    sim.run(scn.procedure.t_open, progress=False)
    start = sim.state
    sim.advance(steps)  # grows the buffers the longest rollout needs
    model = sim.model
    if sim.growths:  # the opening state's lists in the grown sizes
        start = programs(model, sim.nl_fns).rebuild(model, start)
    p = model.particles
    masses = (jnp.asarray(model.params.density)[jnp.arange(members)[:, None], p.body_material]
              * p.volume * p.body_valid)  # padded bodies, parked above the domain
    width = 0.5 * float(np.min(np.asarray(p.radius)[np.asarray(p.sphere_valid)]))
    return sim, model, start, masses, width


def main(argv=None) -> int:
    ap = discharge_arguments(__doc__, members=2)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args(argv)

    import dataclasses

    import jax
    import jax.numpy as jnp
    import numpy as np

    from experiments.kpis.smooth import soft_mass_above
    from jaxdem.stepping.rollout import rollout

    sim, model, start_state, masses, width = discharge_start(args.scenario, args.H,
                                                             args.members, max(args.steps))
    p = model.particles
    outlet = args.H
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
