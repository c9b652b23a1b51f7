"""Quaternions (w, x, y, z; body -> world) and the free rigid-body rotation."""

from __future__ import annotations

import jax.numpy as jnp


def qmul(a, b):
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return jnp.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


def rotate(q, v):
    """R(q) v: body frame -> world frame. q [..., 4], v [..., 3]."""
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * jnp.cross(u, v)
    return v + w * t + jnp.cross(u, t)


def rotate_inv(q, v):
    """R(q)^T v: world frame -> body frame."""
    # conjugate without broadcasting a [4] constant against [..., 4] (the suite runs with
    # jax_numpy_rank_promotion = "raise", under which ``q * [1, -1, -1, -1]`` fails)
    conj = jnp.concatenate([q[..., :1], -q[..., 1:]], axis=-1)
    return rotate(conj, v)


def angular_velocity(q, angmom, inertia):
    """World angular velocity from world angular momentum and principal moments [..., 3]."""
    return rotate(q, rotate_inv(q, angmom) / inertia)


def _axis_step(q, lb, inertia, axis: int, h):
    """Exact rotation about body axis ``axis`` for time h under the split Hamiltonian."""
    theta = h * lb[..., axis] / inertia[..., axis]
    c, s = jnp.cos(0.5 * theta), jnp.sin(0.5 * theta)
    zero = jnp.zeros_like(c)
    parts = [c, zero, zero, zero]
    parts[axis + 1] = s
    q = qmul(q, jnp.stack(parts, axis=-1))
    # body-frame angular momentum turns the opposite way
    ct, st = jnp.cos(theta), jnp.sin(theta)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    li, lj = lb[..., i], lb[..., j]
    new_i = ct * li + st * lj
    new_j = -st * li + ct * lj
    lb = lb.at[..., i].set(new_i).at[..., j].set(new_j)
    return q, lb


def free_rotation(q, angmom, inertia, dt):
    """Advance orientation by dt with angular momentum fixed in the world frame.

    Symmetric splitting of the free rigid-body Hamiltonian into rotations about the principal
    axes (Dullweber, Leimkuhler & McLachlan 1997): symplectic, time-reversible, exact for
    spherical bodies, and it keeps the world angular momentum exactly.
    """
    lb = rotate_inv(q, angmom)
    for axis, frac in ((0, 0.5), (1, 0.5), (2, 1.0), (1, 0.5), (0, 0.5)):
        q, lb = _axis_step(q, lb, inertia, axis, frac * dt)
    return q / jnp.linalg.norm(q, axis=-1, keepdims=True)


def spin(q, omega, dt):
    """Rotate q by the world angular velocity omega [..., 3] held for dt (one exact rotation).

    For a body with isotropic inertia (a sphere) omega is constant in free flight, so this is
    what ``free_rotation`` computes, with one sine and cosine instead of five of each."""
    rate = jnp.sqrt(jnp.sum(omega * omega, axis=-1, keepdims=True))
    half = 0.5 * dt * rate
    # sin(half) / |omega| written through sinc, finite (and differentiable) at omega = 0
    dq = jnp.concatenate([jnp.cos(half), 0.5 * dt * jnp.sinc(half / jnp.pi) * omega], axis=-1)
    q = qmul(dq, q)
    return q / jnp.linalg.norm(q, axis=-1, keepdims=True)

