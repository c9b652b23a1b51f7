"""Hertz-Mindlin (no-slip) normal and tangential force for one contact.

As EDEM and LIGGGHTS define it (``pair gran model hertz tangential history``):

* normal: F_n = 4/3 E* sqrt(R*) d^1.5 + 2 sqrt(5/6) (-beta) sqrt(S_n m*) v_n,
  S_n = 2 E* sqrt(R* d), beta = ln e / sqrt(ln^2 e + pi^2). The damped force is not clipped at
  zero (LIGGGHTS' default): with this damping the measured restitution then equals e exactly.
* tangential: spring S_t = 8 G* sqrt(R* d) on the accumulated tangential displacement xi
  (history, rotated into the current tangent plane, length kept), damping of the same form with
  S_t; Coulomb limit mu_s |F_n| on the spring force. When sliding, the force is the Coulomb force
  along the spring direction without damping and xi is reset to match it (LIGGGHTS'
  ``tangential_model_history``).

Two registry entries (role ``tangential``) use it:

* ``liggghts`` (the default): as above. The limit uses the damped |F_n|, which nears zero or
  turns tensile at the start and end of a damped contact, and a sticking contact's spring plus
  damping force is not capped, so the tangential impulse of a gross-sliding impact exceeds
  mu_s times the normal impulse once e < 1 (``docs/physics.md``).
* ``strict``: no tension and no friction beyond Coulomb. The normal force is clipped at zero
  (a damped contact would otherwise pull at its end), with the damping coefficient chosen so
  that the clipped contact still has restitution e (``strict_beta``); the whole tangential
  force (spring plus damping) is capped at mu_s F_n. So the tangential impulse of a
  gross-sliding impact is exactly mu_s times the normal impulse (rigid-body impact theory).
"""

from __future__ import annotations

import functools
import math

import jax.numpy as jnp
import numpy as np

from jaxdem.contact.registry import Entry, HistoryLeaf, register
from jaxdem.contact.vec import cap_length, project_tangent, safe_sqrt
from jaxdem.pytree import replace

_SQRT_5_6 = (5.0 / 6.0) ** 0.5


def _stiffness(props, overlap):
    """(d, k_n secant, S_n, S_t, gamma_n, gamma_t) of the Hertz-Mindlin contact."""
    d = jnp.maximum(overlap, 0.0)
    sqrt_rd = safe_sqrt(props.r_eff * d)
    k_n = 4.0 / 3.0 * props.e_eff * sqrt_rd
    s_n = 2.0 * props.e_eff * sqrt_rd
    s_t = 8.0 * props.g_eff * sqrt_rd
    gamma_n = -2.0 * _SQRT_5_6 * props.beta * safe_sqrt(s_n * props.m_eff)
    gamma_t = -2.0 * _SQRT_5_6 * props.beta * safe_sqrt(s_t * props.m_eff)
    return d, k_n, s_n, s_t, gamma_n, gamma_t


def hertz_mindlin_force(props, overlap, normal, v_rel, xi, dt):
    """Force on body i from one contact.

    Args:
      props: PairProps (E*, G*, R*, m*, beta, friction, ...), scalars.
      overlap: scalar d > 0 (callers mask out non-contacts).
      normal: [3] unit normal from i towards j (or towards the wall).
      v_rel: [3] velocity of i's contact point relative to j's.
      xi: [3] accumulated tangential displacement (history).
      dt: time step.

    Returns: (force_on_i [3], normal force magnitude F_n (signed, >0 repulsive), new xi [3],
      secant normal stiffness k_n = F_n,elastic / d).
    """
    d, k_n, _, s_t, gamma_n, gamma_t = _stiffness(props, overlap)
    v_n = jnp.dot(v_rel, normal)
    f_n = k_n * d + gamma_n * v_n
    v_t = v_rel - v_n * normal

    xi = project_tangent(xi, normal) + v_t * dt
    f_spring = -s_t * xi
    f_limit = props.friction * jnp.abs(f_n)
    f_slide, sliding = cap_length(f_spring, f_limit)
    f_t = jnp.where(sliding, f_slide, f_spring - gamma_t * v_t)
    xi = jnp.where(sliding, -f_slide / jnp.where(s_t > 0, s_t, 1.0), xi)
    return -f_n * normal + f_t, f_n, xi, k_n


def _clipped_restitution(c: float) -> float:
    """Restitution of the dimensionless no-tension Hertz contact x'' = -x^1.5 - c x^0.25 x',
    x(0) = 0, x'(0) = 1, left when the force reaches zero (the speed then kept)."""
    from scipy.integrate import solve_ivp

    def rhs(t, y):
        x = max(y[0], 0.0)
        return [y[1], -(x**1.5) - c * x**0.25 * y[1]]

    def force(t, y):
        x = max(y[0], 0.0)
        return x**1.5 + c * x**0.25 * y[1] if t > 1e-9 else 1.0

    force.terminal, force.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 100.0), [0.0, 1.0], events=force, method="DOP853",
                    rtol=1e-11, atol=1e-13)
    return float(-sol.y_events[0][0][1])


@functools.lru_cache(maxsize=1)
def _strict_table() -> tuple[np.ndarray, np.ndarray]:
    """(ln e ascending, c) of the no-tension contact, c from 0 to 40 (e from 1 to ~1e-3)."""
    c = np.concatenate([[0.0], np.geomspace(1e-3, 40.0, 240)])
    ln_e = np.log([_clipped_restitution(v) for v in c])
    return ln_e[::-1].copy(), c[::-1].copy()


def strict_beta(restitution):
    """The damping parameter beta (as in F_n's dashpot -2 sqrt(5/6) beta sqrt(S_n m*)) that
    gives restitution e to a contact whose normal force is clipped at zero. In dimensionless
    form the clipped contact depends on c = -sqrt(5) beta alone, so e(c) is tabulated once
    and inverted by interpolation in ln e; e below the table's end (about 1e-3) gets its end."""
    ln_e, c = _strict_table()
    return -jnp.interp(jnp.log(restitution), ln_e, c) / math.sqrt(5.0)


def hertz_mindlin_strict_force(props, overlap, normal, v_rel, xi, dt):
    """No tension, Coulomb on the whole tangential force: F_n = max(elastic + damping, 0) with
    the damping for restitution e under that clip (``strict_beta``), and the tangential spring
    plus damping capped at mu_s F_n; when capped, xi is reset so that the spring alone gives
    it."""
    props = replace(props, beta=strict_beta(props.restitution))
    d, k_n, _, s_t, gamma_n, gamma_t = _stiffness(props, overlap)
    v_n = jnp.dot(v_rel, normal)
    f_n = jnp.maximum(k_n * d + gamma_n * v_n, 0.0)
    v_t = v_rel - v_n * normal
    xi = project_tangent(xi, normal) + v_t * dt
    f_trial = -s_t * xi - gamma_t * v_t
    f_t, sliding = cap_length(f_trial, props.friction * f_n)
    xi = jnp.where(sliding, -f_t / jnp.where(s_t > 0, s_t, 1.0), xi)
    return -f_n * normal + f_t, f_n, xi, k_n


def _entry(force_fn):
    def fn(props, c, history, dt):
        force, f_n, xi, k_n = force_fn(props, c.overlap, c.normal, c.v_rel, history["xi"], dt)
        return force, f_n, {"xi": xi}, k_n
    return fn


_XI = (HistoryLeaf("xi", (3,)),)  # accumulated tangential displacement [m]
register(Entry("liggghts", "tangential", _entry(hertz_mindlin_force), history=_XI,
               doc="Hertz-Mindlin no-slip, Coulomb limit on the spring (LIGGGHTS' history)"))
register(Entry("strict", "tangential", _entry(hertz_mindlin_strict_force), history=_XI,
               doc="Hertz-Mindlin no-slip, whole tangential force capped at mu_s max(F_n, 0)"))
