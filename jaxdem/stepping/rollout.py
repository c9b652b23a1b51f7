"""A pure, differentiable rollout: n steps of the batched step as one traced function.

``Simulation`` is the host driver (status checks, buffer growth, recording between chunks).
``rollout`` is what gradients and per-step traces need: no host logic, so it can sit under
``jax.jit``, ``jax.grad`` or ``jax.vjp``. It does not grow buffers: build with capacities large
enough and check ``state.overflow == 0`` afterwards (``check_no_overflow``).

    sim = Simulation(model, body_state, info)          # allocation and first rebuild
    final, trace = rollout(sim.model, sim.state, sim.nl_fns, 1000,
                           observe=lambda m, s: s.vel)  # trace: [1000, B, ...]

Velocity Verlet needs the forces of the initial state before its first half kick
(``Simulation.advance`` does this at step 0); ``prime=True`` does the same here. Pass
``prime=False`` to continue from a state whose ``force``/``torque`` are already current.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import numpy as np

from jaxdem.model import Model
from jaxdem.stepping.step import compute_forces, make_batched_step, model_axes


def prime_forces(model: Model, state):
    """Evaluate the loads of the current configuration (Verlet's start), every member."""
    return jax.vmap(compute_forces, in_axes=(model_axes(model), 0))(model, state)


def rollout(model: Model, state, nl_fns, n_steps: int, observe: Callable | None = None,
            prime: bool = True):
    """Advance every member ``n_steps`` (a static int). Returns (final state, trace).

    observe: optional f(model_member, state_member) -> pytree, evaluated after every step
    (vmapped over members); the trace stacks it to [n_steps, B, ...]. None: trace is None.
    """
    step = make_batched_step(model, nl_fns)
    if prime and model.integrator == "verlet":
        state = prime_forces(model, state)
    if observe is None:
        return jax.lax.fori_loop(0, n_steps, lambda i, s: step(model, s), state), None
    obs = jax.vmap(observe, in_axes=(model_axes(model), 0))

    def body(s, _):
        s = step(model, s)
        return s, obs(model, s)

    return jax.lax.scan(body, state, None, length=n_steps)


def check_no_overflow(state) -> None:
    """Raise if any member overflowed a buffer (rollout does not grow them)."""
    flags = np.asarray(state.overflow)
    if np.any(flags):
        raise RuntimeError(f"neighbour buffers overflowed during a rollout: flags {flags}; "
                           "build with larger capacities")
