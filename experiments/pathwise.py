"""Pathwise derivatives of a batch's smooth KPIs with respect to its contact parameters.

``smooth_jacobian(scn, material, H, params, names, seeds)``: the replicates (one member per
seed) are filled and run to the valve opening with the host driver; from there to the end a
pure ``rollout`` is differentiated in forward mode, one tangent per parameter, and each
member's smooth KPIs (``experiments.kpis.smooth``) and their Jacobian come back. The fill is
not differentiated (its state at the opening is taken as given); the contact set is piecewise
constant (rebuilds are not differentiated).

A parameter has a gradient path when it sets entries of the contact tables (restitution,
friction, rolling friction and damping, an effect's per-pair factors) and the tables are
affine in it; ``parameter_tangents`` checks that and refuses, by name, one that does not (a
seed, a size shift, a wall-motion factor, air drag).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .api import capacity_multiplier, expand_runs, kpi_setup
from .kpis import effective_density
from .kpis.smooth import default_softness, soft_heap_kpis, soft_mass_above
from .procedure import batch_effects, contact_params, prepare_batch
from .scenario import Scenario, ScenarioError, resolve

# smooth twins of the hard KPIs: a hard KPI's gradient is taken as its twin's (the twin's bias
# against it is about constant over a step's parameter range: benchmarks.smooth_kpis)
TWINS = {"t_d": "t_d_mass", "t_d_mass": "t_d_mass", "m_h": "m_h", "H_c": "H_c", "phi_h": "phi_h",
         "stuck_mass": "stuck_mass"}
FAR = 1.0e3  # [m] where padding bodies are put for the soft gates (outside every KPI box)


def check_twins(kpis: Sequence[str], where: str = "kpis") -> None:
    """A ScenarioError naming the first KPI without a smooth twin."""
    for k in kpis:
        if k not in TWINS:
            raise ScenarioError(f"{where}: {k!r} has no smooth twin, so no pathwise gradient "
                                f"(twins exist for {sorted(TWINS)}); refine it without "
                                "gradients")


def parameter_tangents(scn: Scenario, params: Mapping[str, float], names: Sequence[str],
                       where: str = "parameters") -> list:
    """d(contact tables)/d(parameter) for each name, as host ``ContactParams`` of one member.

    A ScenarioError, before any simulation, names a parameter that is a seed, that sets no
    table entry, or whose tables are not affine in it (no gradient path)."""
    effects = batch_effects(scn, [dict(params)])
    out = []
    for n in names:
        if n not in params:
            raise ScenarioError(f"{where}.{n}: not a parameter of this run")
        if "seed" in n:
            raise ScenarioError(f"{where}.{n}: a seed (an integer) has no gradient path")
        v = float(params[n])
        h = 1e-3 * max(abs(v), 1e-3)

        def tables(x, n=n):
            return contact_params(scn, {**params, n: x}, effects)

        try:
            lo, mid, hi = tables(v - h), tables(v), tables(v + h)
        except (ValueError, ScenarioError):
            raise ScenarioError(f"{where}.{n} = {v:g}: no gradient path (a step of {h:g} "
                                "leaves the parameter's valid range)") from None
        up, down = _difference(hi, mid), _difference(mid, lo)
        leaves = jax.tree.leaves(up)
        if not any(np.any(x != 0) for x in leaves):
            raise ScenarioError(f"{where}.{n}: no gradient path (it sets no entry of the "
                                "contact tables: a geometry, wall or fill choice)")
        if not all(np.allclose(a, b, rtol=1e-6, atol=1e-12 * h)
                   for a, b in zip(leaves, jax.tree.leaves(down), strict=True)):
            raise ScenarioError(f"{where}.{n}: no gradient path (the contact tables are not "
                                "affine in it)")
        out.append(jax.tree.map(lambda a, h=h: a / h, up))
    return out


def _difference(a, b):
    """a - b, leaf by leaf, of two host ``ContactParams``."""
    return jax.tree.map(lambda x, y: np.asarray(x) - np.asarray(y), a, b)


@dataclasses.dataclass
class SmoothJacobian:
    """Per member (B) and smooth KPI: the value [B] and d value / d parameter [B, P]."""

    names: list[str]
    values: dict[str, np.ndarray]
    jacobian: dict[str, np.ndarray]
    steps: int


COLUMNS = ("t_d_mass", "m_h", "H_c", "phi_h", "stuck_mass")


class Pathwise:
    """A batch at its start state (the valve opening, or ``start_time``) and the smooth KPIs
    of its rollout to ``end_time`` (or of ``steps`` steps) as a function of the contact
    tables.

    ``jacobian()``: values and forward-mode Jacobian (the primal once, the P tangents
    batched, as ``jax.jacfwd``); ``values(delta)``: the smooth KPIs [B, K] with the parameters
    moved by ``delta`` [P] (physical units) from the same start state, for finite
    differences."""

    def __init__(self, scenario: str | Scenario, material: str, H: float,
                 params: Mapping[str, float], names: Sequence[str], seeds: Sequence[int],
                 end_time: float | None = None, start_time: float | None = None,
                 checkpoint_every: int | None = None, steps: int | None = None):
        from jaxdem.driver.run import Simulation
        from jaxdem.setup.build import build

        scn = resolve(scenario)
        runs = expand_runs(scn, material, H, dict(params), list(seeds))
        self.names = list(names)
        tangents = parameter_tangents(scn, runs[0].params, names)
        t_start = scn.procedure.t_open if start_time is None else float(start_time)
        t_end = scn.procedure.end_time if end_time is None else float(end_time)
        if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int)
                                  or steps < 1):
            raise ScenarioError(f"steps = {steps!r}: must be an integer >= 1")
        if steps is None and not t_end > t_start:
            raise ScenarioError(f"end_time = {t_end:g} s: must be after the start of the "
                                f"differentiated rollout ({t_start:g} s)")
        kwargs, _ = prepare_batch(scn, runs)
        sim = Simulation(*build(**kwargs), capacity_multiplier=capacity_multiplier(scn))
        sim.run(t_start, progress=False)
        self.sim, self.H, self.checkpoint_every = sim, float(H), checkpoint_every
        model = sim.model
        dt = float(np.max(np.asarray(model.dt)))
        p = model.particles
        B = len(runs)
        rho = np.asarray(model.params.density)[np.arange(B)[:, None],
                                               np.asarray(p.body_material)]
        self.body_ok = np.asarray(p.body_valid)
        self.masses = np.where(self.body_ok, rho * np.asarray(p.volume), 0.0)
        self.radii = np.asarray(p.radius)
        self.sphere_ok = np.asarray(p.sphere_valid)
        setup = kpi_setup(scn, H)
        self.soft = default_softness(float(np.min(self.radii[self.sphere_ok])),
                                     setup.rest_speed, setup.mass_fraction)
        self.density = [effective_density(self.masses[b][self.body_ok[b]],
                                          rho[b][self.body_ok[b]]) for b in range(B)]
        t0 = float(np.min(np.asarray(sim.state.t)))
        self.steps = max(1, int(np.ceil((t_end - t0) / dt))) if steps is None else int(steps)
        self.t_samples = t0 + dt * np.arange(self.steps + 1)
        self.setup = dataclasses.replace(setup, t_open=t0)  # the series starts at t0
        self.start = sim.state
        self.dirs = jax.tree.map(lambda *xs: jnp.stack(xs),
                                 *[self._stacked(t) for t in tangents])
        # compiled on first use, retraced after a growth (the start's shapes change)
        self._jacobian = jax.jit(self._jac)
        self._values = jax.jit(self._forward)

    def _stacked(self, tan):  # one member's tables -> the batch's, in the run's dtype
        return jax.tree.map(lambda a, ref: jnp.broadcast_to(jnp.asarray(a, ref.dtype),
                                                            ref.shape),
                            tan, self.sim.model.params)

    def _kpis(self, cp, start):
        from jaxdem.stepping.rollout import rollout

        model, H, gate = self.sim.model, self.H, self.soft.length
        dtype = start.pos.dtype
        w = jnp.asarray(self.masses, dtype)

        def hopper(mm, s):
            mass = (jnp.asarray(mm.params.density, dtype)[mm.particles.body_material]
                    * mm.particles.volume * mm.particles.body_valid)
            return soft_mass_above(s.pos, mass, H, gate)

        final, trace = rollout(dataclasses.replace(model, params=cp), start, self.sim.nl_fns,
                               self.steps, observe=hopper, prime=False,
                               checkpoint_every=self.checkpoint_every)
        first = jax.vmap(lambda pos, mass: soft_mass_above(pos, mass, H, gate))(start.pos, w)
        series = jnp.concatenate([first[None], trace])  # [n + 1, B]

        def member(pos, vel, mass, cen, rad, body, hop, rho_b):
            k = soft_heap_kpis(pos, vel, mass, cen, rad, body, self.t_samples, hop,
                               self.setup, self.soft, rho_b)
            k["stuck_mass"] = hop[-1]  # the hopper's mass at the end (soft_mass_above)
            return jnp.stack([k[c] for c in COLUMNS])

        ok = jnp.asarray(self.body_ok)[..., None]
        sok = jnp.asarray(self.sphere_ok)[..., None]
        values = jax.vmap(member)(jnp.where(ok, final.pos, FAR), final.vel, w,
                                  jnp.where(sok, final.sphere_pos, FAR),
                                  jnp.asarray(self.radii, dtype),
                                  jnp.asarray(model.particles.sphere_body), series.T,
                                  jnp.asarray(self.density, dtype))
        return values, final.overflow  # [B, K], [B]

    def _jac(self, start):
        def one(d):
            (val, flags), (tan, _) = jax.jvp(lambda cp: self._kpis(cp, start),
                                              (self.sim.model.params,), (d,))
            return val, flags, tan

        val, flags, tan = jax.vmap(one, out_axes=(None, None, 0))(self.dirs)
        return val, jnp.moveaxis(tan, 0, -1), flags  # [B, K], [B, K, P], [B]

    def _grown(self) -> None:
        """Grow the buffers on a forward run from the start, and rebuild the start's lists in
        the grown sizes."""
        from jaxdem.driver.run import programs

        sim = self.sim
        sim.advance(self.steps)
        self.start = programs(sim.model, sim.nl_fns).rebuild(sim.model, self.start)

    def _checked(self, fn, *args):
        """fn(*args, start); a rollout that overflowed a buffer is redone once after growing
        them."""
        out = fn(*args, self.start)
        if np.any(np.asarray(out[-1])):
            self._grown()
            out = fn(*args, self.start)
            if np.any(np.asarray(out[-1])):
                raise RuntimeError("buffers overflowed in the differentiated rollout after "
                                   f"one growth: flags {np.asarray(out[-1])}")
        return out

    def _forward(self, delta, start):
        cp = jax.tree.map(lambda a, t: a + jnp.tensordot(delta.astype(a.dtype), t, 1),
                          self.sim.model.params, self.dirs)
        return self._kpis(cp, start)

    def jacobian(self) -> SmoothJacobian:
        values, tan, _ = self._checked(self._jacobian)
        values, tan = np.asarray(values, np.float64), np.asarray(tan, np.float64)
        return SmoothJacobian(self.names, {c: values[:, i] for i, c in enumerate(COLUMNS)},
                              {c: tan[:, i, :] for i, c in enumerate(COLUMNS)}, self.steps)

    def values(self, delta: Sequence[float]) -> dict[str, np.ndarray]:
        """{kpi: [B]} with the parameters at their values plus ``delta`` [P]."""
        d = jnp.asarray(np.asarray(delta, float), self.start.pos.dtype)
        values, _ = self._checked(self._values, d)
        values = np.asarray(values, np.float64)
        return {c: values[:, i] for i, c in enumerate(COLUMNS)}


def smooth_jacobian(scenario: str | Scenario, material: str, H: float,
                    params: Mapping[str, float], names: Sequence[str], seeds: Sequence[int],
                    end_time: float | None = None, start_time: float | None = None,
                    checkpoint_every: int | None = None) -> SmoothJacobian:
    """Forward-mode Jacobian of each member's smooth KPIs (``COLUMNS``) with
    respect to ``names`` (physical units), from the valve opening (or ``start_time``) to
    ``end_time``; one member per seed, all at ``params``. Buffers that overflow in the
    rollout are grown once by a forward run and the rollout redone."""
    return Pathwise(scenario, material, H, params, names, seeds, end_time, start_time,
                    checkpoint_every).jacobian()
