"""Rolling resistance for one contact.

* Model C (elastic-plastic spring-dashpot, Ai et al. 2011; LIGGGHTS ``rolling_friction epsd``):
  incremental spring torque M_k += -k_r w_r dt with k_r = 2.25 k_n mu_r^2 R*^2, limited to
  mu_r R* |F_n|; viscous damping M_d = -eta_r 2 sqrt(I_r k_r) w_r while the spring is not fully
  mobilised, none once it is. k_n is the Hertz secant stiffness F_n / d = 4/3 E* sqrt(R* d), the
  choice LIGGGHTS makes, so the rolling spring scales with the normal contact the same way.
  I_r = 1 / (1/(I_i + m_i r_i^2) + 1/(I_j + m_j r_j^2)) is the inertia about the contact point.
* Model A (constant directional torque, EDEM's "standard rolling friction"):
  M = -mu_r R* |F_n| w_r / |w_r|.

w_r is the relative angular velocity w_i - w_j with its twisting (normal) component removed.
Both return the torque on body i (body j receives the opposite).
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxdem.contact.registry import Entry, HistoryLeaf, register
from jaxdem.contact.vec import cap_length, project_tangent, safe_norm, safe_sqrt


def rolling_elastic_plastic(props, k_n, f_n, normal, omega_rel, m_prev, dt):
    """Model C. Returns (torque_on_i [3], new spring torque history [3])."""
    w_r = omega_rel - jnp.dot(omega_rel, normal) * normal
    k_r = 2.25 * k_n * props.rolling_friction**2 * props.r_eff**2
    m_k = project_tangent(m_prev, normal) - k_r * w_r * dt
    m_limit = props.rolling_friction * props.r_eff * jnp.abs(f_n)
    m_k, mobilised = cap_length(m_k, m_limit)
    c_r = props.rolling_damping * 2.0 * safe_sqrt(props.i_roll * k_r)
    m_d = jnp.where(mobilised, 0.0, -c_r) * w_r
    return m_k + m_d, m_k


def rolling_constant_torque(props, f_n, normal, omega_rel):
    """Model A. Returns torque_on_i [3]."""
    w_r = omega_rel - jnp.dot(omega_rel, normal) * normal
    mag = safe_norm(w_r)
    unit = w_r / jnp.where(mag > 0, mag, 1.0)
    return -props.rolling_friction * props.r_eff * jnp.abs(f_n) * unit


def _model_c(props, c, k_n, f_n, history, dt):
    torque, m = rolling_elastic_plastic(props, k_n, f_n, c.normal, c.omega_rel, history["m"], dt)
    return torque, {"m": m}


def _model_a(props, c, k_n, f_n, history, dt):
    return rolling_constant_torque(props, f_n, c.normal, c.omega_rel), {}


def _none(props, c, k_n, f_n, history, dt):
    return jnp.zeros_like(c.omega_rel), {}


register(Entry("C", "rolling", _model_c, history=(HistoryLeaf("m", (3,)),),
               doc="elastic-plastic spring-dashpot (Ai et al. 2011), spring torque history"))
register(Entry("A", "rolling", _model_a, doc="constant directional torque"))
register(Entry("none", "rolling", _none, doc="no rolling resistance"))
