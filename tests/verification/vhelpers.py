"""Shared set-up for the verification tests: analytic Hertz references and batch builders.

Every test family is one batch (one compile): cases are members with their own contact
parameters (``member_params``), gravity and time step (``Model.gravity`` and ``Model.dt`` are
per-member leaves), so a whole benchmark sweep costs one compilation.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxdem.driver.run import Simulation
from jaxdem.model import Capacities, body_inertia
from jaxdem.search.neighbors import placeholder_nbrs
from jaxdem.setup.build import SimConfig, build
from jaxdem.setup.materials import Interaction, Material, build_contact_params
from jaxdem.stepping.rollout import check_no_overflow, rollout
from jaxdem.stepping.rotation import angular_velocity
from jaxdem.stepping.step import model_axes, rebuild

# --- Chung & Ooi (2011) materials (values as in their tables; also in YADE's scripts) ---------
GLASS = dict(density=2800.0, youngs=4.8e10, poisson=0.20)  # test 1
AL_ALLOY = dict(density=2699.0, youngs=7.0e10, poisson=0.30)  # test 2
ALUMINA = dict(density=4000.0, youngs=3.8e11, poisson=0.23)  # tests 3-4
RIGID = dict(density=7800.0, youngs=1.0e24, poisson=0.30)  # "rigid plane": E* = E/(1-nu^2)


def e_star(a, b):
    return 1.0 / ((1 - a["poisson"] ** 2) / a["youngs"] + (1 - b["poisson"] ** 2) / b["youngs"])


def g_star(a, b):
    return 1.0 / (2 * (2 - a["poisson"]) * (1 + a["poisson"]) / a["youngs"]
                  + 2 * (2 - b["poisson"]) * (1 + b["poisson"]) / b["youngs"])


def sphere_mass(mat, r):
    return mat["density"] * 4.0 / 3.0 * np.pi * r**3


def hertz_max_overlap(m_eff, r_eff, es, v):
    """delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5), v the normal approach speed."""
    return (15.0 * m_eff * v * v / (16.0 * es * np.sqrt(r_eff))) ** 0.4


def hertz_duration(m_eff, r_eff, es, v):
    """t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5) (elastic Hertz contact time)."""
    return 2.868 * (m_eff**2 / (r_eff * es**2 * v)) ** 0.2


def hertz_static_overlap(weight, r_eff, es):
    """Overlap under a constant load: W = 4/3 E* sqrt(R*) d^1.5."""
    return (weight / (4.0 / 3.0 * es * np.sqrt(r_eff))) ** (2.0 / 3.0)


def params(mats: dict, inter: dict, effects=()):
    """ContactParams from {name: dict(density, youngs, poisson)} and {(a, b): Interaction}
    (``effects``: the selected effects' names)."""
    return build_contact_params([Material(n, **{"density": m["density"],
                                               "youngs_modulus": m["youngs"],
                                               "poisson_ratio": m["poisson"]})
                                 for n, m in mats.items()], inter, dtype=np.float64,
                                effects=effects)


def material_list(mats: dict):
    return [Material(n, m["density"], m["youngs"], m["poisson"]) for n, m in mats.items()]


def inter(e, mu, mu_r=0.0, eta_r=0.3):
    return Interaction(restitution=e, friction=mu, rolling_friction=mu_r, rolling_damping=eta_r)


@dataclasses.dataclass
class Batch:
    sim: Simulation
    model: object
    state: object

    @property
    def nl_fns(self):
        return self.sim.nl_fns


def make_batch(mats, inter_table, walls, members, member_params, *, dt_build, dts=None,
               gravities=None, skin, caps, rolling="C", domain=None, integrator="verlet",
               capacity_multiplier=1.5, min_neighbors=None, tangential="liggghts", effects=()):
    """Build a float64 batch and set per-member dt and gravity (leaves of the Model)."""
    cfg = SimConfig(dt=dt_build, gravity=(0.0, 0.0, 0.0), skin=skin, dtype="float64",
                    capacities=Capacities(*caps), rolling_model=rolling, domain=domain,
                    integrator=integrator, max_overlap=0.2, tangential=tangential,
                    effects=tuple(effects))
    model, body, info = build(material_list(mats), inter_table, walls, members, cfg,
                              member_params=member_params)
    sim = Simulation(model, body, info, capacity_multiplier=capacity_multiplier)
    if min_neighbors is not None:
        # the jax-md list is sized from the initial positions: spheres that start apart get
        # zero neighbour columns. Simulation grows it on overflow (redoing the chunk); a pure
        # rollout cannot, so allocate room for ``min_neighbors`` neighbours up front.
        st = sim.state
        old = jax.tree.map(lambda x: x[0], st.nbrs)
        nbrs = placeholder_nbrs(sim.nl_fns, st.sphere_pos, sim.model.cell_origin,
                                minimum=(min_neighbors,
                                         max(old.cell_list_capacity or 0, min_neighbors)))
        reb = jax.jit(jax.vmap(lambda mm, ss: rebuild(mm, ss, sim.nl_fns),
                               in_axes=(model_axes(sim.model), 0)))
        sim.state = reb(sim.model, dataclasses.replace(st, nbrs=nbrs))
    m = sim.model
    if dts is not None:
        m = dataclasses.replace(m, dt=jnp.asarray(dts, jnp.float64))
    if gravities is not None:
        m = dataclasses.replace(m, gravity=jnp.asarray(gravities, jnp.float64))
    return Batch(sim, m, sim.state)


def observe_bodies(m, s):
    """Per step: body positions, velocities, world angular velocities, forces."""
    w = angular_velocity(s.quat, s.angmom, body_inertia(m))
    return dict(pos=s.pos, vel=s.vel, omega=w, force=s.force, t=s.t)


def run_trace(batch: Batch, n_steps: int, observe=observe_bodies):
    fn = jax.jit(lambda m, s: rollout(m, s, batch.nl_fns, n_steps, observe))
    final, trace = fn(batch.model, batch.state)
    check_no_overflow(final)
    assert np.all(np.asarray(final.status) == 0), np.asarray(final.status)
    return final, jax.tree.map(np.asarray, trace)


def contact_window(overlap, times):
    """(max overlap, contact duration) from a sampled overlap series [n], with linear
    interpolation of the two zero crossings (first into contact, last out of it)."""
    on = np.flatnonzero(overlap > 0)
    assert len(on) > 2, "no contact happened"
    k0, k1 = on[0], on[-1]
    assert k0 > 0 and k1 < len(overlap) - 1, "contact not resolved inside the trace"
    # every sample in between must be in contact (one contact, no chatter)
    assert np.all(overlap[k0:k1 + 1] > 0)

    def cross(a, b):
        ta, tb, ya, yb = times[a], times[b], overlap[a], overlap[b]
        return ta + (tb - ta) * (0.0 - ya) / (yb - ya)

    return overlap.max(), cross(k1, k1 + 1) - cross(k0 - 1, k0)
