"""Smooth KPI estimators, differentiable under ``jax.grad``, each beside its hard KPI.

The hard KPIs (``discharge``, ``heap``, ``contour``) count bodies with indicator functions and
take maxima, so their derivative with respect to a position (and through the simulator, to a
material parameter) is zero almost everywhere. Each estimator here replaces the indicator by a
logistic gate and the maximum by a log-sum-exp, with one softness per kind of quantity
(``Softness``). As every softness goes to zero each estimator tends to its hard twin; at a finite
softness it is biased by an amount that depends on the heap (measured, with the softness chosen
from it, by ``python -m benchmarks.smooth_kpis``):

* heap mass: sum_i m_i g_box(x_i) g_rest(|v_i|), g a product of logistic gates per box face
  (boxes sharing a face partition unity across it, so a body on the seam counts once);
* discharge time (``t_d_mass``): the time after the opening during which the hopper still
  holds more than (1 - fraction) of its filled mass, integrated over a soft indicator of the
  recorded hopper mass (``soft_mass_above`` gives that series from positions);
* contour and centre height: a soft upper envelope of the front-view discs of the heap's
  spheres, s log(1 + sum_i exp(w_i c_i(x) h_i(x) / s)), with w_i the soft heap membership,
  c_i a soft coverage of x by disc i and h_i its upper rim above the plate;
* porosity: 1 - m_h / (rho_p V), V the depth of the plate box times the integral of the soft
  contour over its length (a front-view volume: the hard KPI's alpha shape has no smooth twin).

All inputs are JAX arrays (or numpy); shapes are in each docstring.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .contour import contour_grid
from .heap import BenchScale


@dataclass(frozen=True)
class Softness:
    """The widths of the soft gates.

    length: [m] width of the position gates (boxes, the outlet plane) and temperature of the
        envelope's log-sum-exp; speed: [m/s] width of the rest-speed gate; mass: width of the
        discharge threshold as a fraction of the filled mass.
    """

    length: float
    speed: float
    mass: float

    def __post_init__(self) -> None:
        for name in ("length", "speed", "mass"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0 and v == v and v != float("inf")):
                raise ValueError(f"Softness.{name} = {v!r}: must be a finite number > 0")

    def scaled(self, factor: float) -> Softness:
        """Every width times ``factor``."""
        return dataclasses.replace(self, length=self.length * factor,
                                   speed=self.speed * factor, mass=self.mass * factor)


def soft_box(points, lo, hi, width: float):
    """[n] soft membership of ``points`` [n, 3] in the box [lo, hi] (each [3])."""
    p = jnp.asarray(points)
    lo, hi = jnp.asarray(lo, p.dtype)[None, :], jnp.asarray(hi, p.dtype)[None, :]
    gates = jax.nn.sigmoid((p - lo) / width) * jax.nn.sigmoid((hi - p) / width)
    return jnp.prod(gates, axis=-1)


def soft_on_scale(points, scale: BenchScale, width: float):
    """[n] soft membership of ``points`` [n, 3] in the bench scale's catch boxes (their sum:
    the boxes tile the catch region without overlap)."""
    return sum(soft_box(points, b.lo, b.hi, width) for b in scale.boxes)


def heap_weights(positions, velocities, scale: BenchScale, rest_speed: float, soft: Softness):
    """[n] soft heap membership of each body: on the scale and slower than ``rest_speed``.
    positions, velocities: [n, 3]."""
    # a floor under the square root: a body at rest has a finite speed gradient
    speed = jnp.sqrt(jnp.sum(jnp.asarray(velocities) ** 2, axis=-1) + (1e-3 * soft.speed) ** 2)
    resting = jax.nn.sigmoid((rest_speed - speed) / soft.speed)
    return soft_on_scale(positions, scale, soft.length) * resting


def soft_heap_mass(positions, velocities, masses, scale: BenchScale, rest_speed: float,
                   soft: Softness):
    """Smooth m_h [kg]: sum of body masses [n] weighted by ``heap_weights``."""
    return jnp.sum(jnp.asarray(masses) * heap_weights(positions, velocities, scale,
                                                      rest_speed, soft))


def soft_mass_above(positions, masses, outlet_height: float, width: float):
    """Smooth hopper mass [kg]: body masses [n] gated by their centre's height above the outlet
    (the smooth twin of ``discharge.mass_above``). positions: [n, 3]."""
    z = jnp.asarray(positions)[:, 2]
    return jnp.sum(jnp.asarray(masses) * jax.nn.sigmoid((z - outlet_height) / width))


def soft_discharge_time(t, hopper_mass, t_open: float, fraction: float, soft: Softness):
    """Smooth t_d_mass [s]: the trapezoid integral over the samples after ``t_open`` of a soft
    indicator that the hopper mass [n] exceeds (1 - fraction) x the filled mass (the last sample
    at or before ``t_open``). t: [n] sample times [s] (host values: the sampling is fixed).

    Once the hopper is empty the indicator is sigmoid(-(1 - fraction) / soft.mass), not 0, so
    the estimate gains that times the time recorded after the discharge: keep ``soft.mass``
    well below 1 - fraction (a tenth of it makes the gain 4.5e-5 of that time)."""
    t_host = np.asarray(t, dtype=float)
    m = jnp.asarray(hopper_mass)
    k_open = int(np.flatnonzero(t_host <= t_open)[-1])
    filled = m[k_open]
    target = (1.0 - fraction) * filled
    full = jax.nn.sigmoid((m - target) / (soft.mass * filled))
    # from t_open (where the hopper is full) to the last sample
    times = np.concatenate([[t_open], t_host[k_open + 1:]])
    g = jnp.concatenate([jnp.ones((1,), m.dtype), full[k_open + 1:]])
    dt = jnp.asarray(np.diff(times), m.dtype)
    return jnp.sum(0.5 * (g[1:] + g[:-1]) * dt)


def soft_envelope(centres, radii, weights, x, plate_z: float, width: float):
    """[N] smooth front-view heap contour above ``plate_z`` at ``x`` [N] [m].

    centres: [m, 3] sphere centres; radii: [m]; weights: [m] soft heap membership of each
    sphere (its body's ``heap_weights``). Each disc's upper rim above the plate is scaled by
    its weight and by a soft coverage of x, which is about 1 over the disc and falls to 0 within
    about 10 ``width`` outside it (a disc that does not cover x sits at the plate, whatever its
    height); the log-sum-exp of those heights and the bare plate's 0, at temperature ``width``,
    is the envelope."""
    c = jnp.asarray(centres)
    r = jnp.asarray(radii, c.dtype)
    xs = jnp.asarray(x, c.dtype)
    u = 1.0 - ((xs[:, None] - c[None, :, 0]) / r[None, :]) ** 2  # [N, m], > 0 inside disc
    # u changes by about 2 width / r over a distance ``width`` at the disc's edge
    edge = width / r[None, :]
    # a softplus keeps the square root's argument positive (a finite gradient at the edge)
    # (floored where it underflows, far from the disc, so that its gradient there is 0)
    rim = r[None, :] * jnp.sqrt(jnp.maximum(edge * jax.nn.softplus(u / edge),
                                            jnp.finfo(c.dtype).tiny))
    cover = jax.nn.sigmoid(u / edge + 10.0)  # 1 - 5e-5 at the edge itself
    height = jnp.asarray(weights, c.dtype)[None, :] * cover * (c[None, :, 2] - plate_z + rim)
    terms = jnp.concatenate([jnp.zeros((xs.shape[0], 1), c.dtype), height / width], axis=1)
    return width * jax.nn.logsumexp(terms, axis=1)


def soft_centre_height(centres, radii, weights, plate_z: float, x_centre: float,
                       width: float):
    """Smooth H_c [m]: the soft envelope at ``x_centre`` (arguments as ``soft_envelope``)."""
    return soft_envelope(centres, radii, weights, jnp.asarray([x_centre]), plate_z, width)[0]


def soft_contour_mse(envelope, reference_height):
    """Eq. (3) on the soft contour: mean of (envelope - reference)^2 over the grid [N]."""
    d = jnp.asarray(envelope) - jnp.asarray(reference_height)
    return jnp.mean(d * d)


def soft_porosity(heap_mass, centres, radii, weights, scale: BenchScale, particle_density,
                  width: float, n_points: int = 200):
    """Smooth phi_h: 1 - m_h / (rho_p V), V = the plate box's depth (y) times the trapezoid
    integral of ``soft_envelope`` over the plate box's length (x), on ``n_points`` points."""
    plate = scale.boxes[0]
    x = jnp.linspace(plate.lo[0], plate.hi[0], n_points)
    h = soft_envelope(centres, radii, weights, x, scale.plate_z, width)
    volume = (plate.hi[1] - plate.lo[1]) * jnp.trapezoid(h, x)
    return 1.0 - heap_mass / (particle_density * volume)


def default_softness(radius: float, rest_speed: float, fraction: float) -> Softness:
    """Widths scaled to the run: a twentieth of the smallest sphere radius [m], a tenth of the
    rest speed [m/s] and a tenth of the discharged remainder 1 - fraction."""
    return Softness(length=0.05 * radius, speed=0.1 * rest_speed, mass=0.1 * (1.0 - fraction))


def soft_heap_kpis(positions, velocities, masses, sphere_centres, sphere_radii, sphere_body,
                   t, hopper_mass, setup, soft: Softness, particle_density) -> dict:
    """The smooth twins of one run's KPIs: {"t_d_mass", "m_h", "H_c", "phi_h", "contour"}.

    positions, velocities: [n, 3] bodies at the end; masses: [n]; sphere_centres: [m, 3];
    sphere_radii: [m]; sphere_body: [m] int, each sphere's body; t, hopper_mass: [k] the
    recorded series; setup: the run's ``KPISetup``; particle_density: the heap's solid density
    (kg/m^3). The contour is on ``contour_grid(setup...)`` (the hard contour's grid)."""
    w_body = heap_weights(positions, velocities, setup.scale, setup.rest_speed, soft)
    m_h = jnp.sum(jnp.asarray(masses) * w_body)
    w = w_body[jnp.asarray(sphere_body)]
    plate_z = setup.scale.plate_z
    grid = contour_grid(setup.contour_centre, setup.contour_width, setup.n_contour)
    return dict(
        t_d_mass=soft_discharge_time(t, hopper_mass, setup.t_open, setup.mass_fraction, soft),
        m_h=m_h,
        H_c=soft_centre_height(sphere_centres, sphere_radii, w, plate_z, setup.contour_centre,
                               soft.length),
        phi_h=soft_porosity(m_h, sphere_centres, sphere_radii, w, setup.scale,
                            particle_density, soft.length),
        contour=soft_envelope(sphere_centres, sphere_radii, w, grid, plate_z, soft.length),
    )
