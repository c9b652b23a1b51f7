"""Time integration of rigid bodies: kicks, drifts and the sphere positions they imply.

Translation: velocity Verlet (kick dt/2, drift, forces, kick dt/2) or the paper's symplectic
Euler (forces, kick dt, drift). Rotation: the torque kicks world angular momentum and the drift
is the exact-for-spheres splitting of ``rotation.free_rotation``, so clumps obey Euler's
equations with their full inertia tensor (stored in principal axes); a model of spheres only
takes the one exact rotation ``rotation.spin``.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxdem.model import Model, body_inertia, body_mass
from jaxdem.pytree import replace
from jaxdem.stepping.rotation import free_rotation, rotate, spin


def kick(model: Model, state, frac: float):
    p = model.particles
    h = frac * model.dt
    mass = jnp.where(p.body_valid, body_mass(model), 1.0)
    on = p.body_valid[:, None]
    vel = state.vel + jnp.where(on, state.force / mass[:, None], 0.0) * h
    angmom = state.angmom + jnp.where(on, state.torque, 0.0) * h
    return replace(state, vel=vel, angmom=angmom)


def drift(model: Model, state):
    p = model.particles
    on = p.body_valid[:, None]
    inertia = jnp.where(on, body_inertia(model), 1.0)
    pos = state.pos + jnp.where(on, state.vel, 0.0) * model.dt
    angmom = jnp.where(on, state.angmom, 0.0)
    if model.has_clumps:
        quat = free_rotation(state.quat, angmom, inertia, model.dt)
    else:  # spheres: isotropic inertia, omega = L / I is constant in the drift
        quat = spin(state.quat, angmom / inertia[:, :1], model.dt)
    # time from the step count, not by summing dt (a float32 sum drifts over a long run)
    t = (state.step + 1).astype(state.t.dtype) * model.dt
    return replace(state, pos=pos, quat=quat, t=t)


def sphere_positions(model: Model, pos, quat):
    """[S, 3] sphere centres from body poses."""
    p = model.particles
    if not model.has_clumps:
        return pos
    b = p.sphere_body
    return pos[b] + rotate(quat[b], p.offset)
