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
import jax.numpy as jnp
import numpy as np

from jaxdem.model import Model
from jaxdem.stepping.step import compute_forces, make_batched_step, model_axes


def prime_forces(model: Model, state):
    """Evaluate the loads of the current configuration (Verlet's start), every member."""
    return jax.vmap(compute_forces, in_axes=(model_axes(model), 0))(model, state)


def rollout(model: Model, state, nl_fns, n_steps: int, observe: Callable | None = None,
            prime: bool = True, checkpoint_every: int | None = None):
    """Advance every member ``n_steps`` (a static int). Returns (final state, trace).

    observe: optional f(model_member, state_member) -> pytree, evaluated after every step
    (vmapped over members); the trace stacks it to [n_steps, B, ...]. None: trace is None.
    checkpoint_every: reverse mode then keeps one state per that many steps and recomputes
    each stretch in the backward pass (``jax.checkpoint``), instead of keeping every step's
    intermediates: memory grows like n_steps / checkpoint_every + checkpoint_every steps'
    worth (least near sqrt(n_steps)), for about one more forward pass of compute. The values
    and gradients are those of the plain rollout.
    """
    if checkpoint_every is not None and (not isinstance(checkpoint_every, int)
                                         or isinstance(checkpoint_every, bool)
                                         or checkpoint_every < 1):
        raise ValueError(f"checkpoint_every = {checkpoint_every!r}: must be an int >= 1")
    step = make_batched_step(model, nl_fns)
    if prime and model.integrator == "verlet":
        state = prime_forces(model, state)
    obs = None if observe is None else jax.vmap(observe, in_axes=(model_axes(model), 0))

    def stretch(s, length: int):
        if obs is None:
            return jax.lax.fori_loop(0, length, lambda i, x: step(model, x), s), None

        def body(x, _):
            x = step(model, x)
            return x, obs(model, x)

        return jax.lax.scan(body, s, None, length=length)

    if checkpoint_every is None or checkpoint_every >= n_steps:
        return stretch(state, n_steps)
    k = checkpoint_every
    n_chunks, rest = divmod(n_steps, k)
    chunk = jax.checkpoint(lambda s, _: stretch(s, k))
    state, trace = jax.lax.scan(chunk, state, None, length=n_chunks)
    if obs is not None:  # [n_chunks, k, B, ...] -> [n_chunks * k, B, ...]
        trace = jax.tree.map(lambda a: a.reshape((n_chunks * k, *a.shape[2:])), trace)
    if rest:
        state, tail = stretch(state, rest)
        if obs is not None:
            trace = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), trace, tail)
    return state, trace


def check_no_overflow(state) -> None:
    """Raise if any member overflowed a buffer (rollout does not grow them)."""
    flags = np.asarray(state.overflow)
    if np.any(flags):
        raise RuntimeError(f"neighbour buffers overflowed during a rollout: flags {flags}; "
                           "build with larger capacities")
