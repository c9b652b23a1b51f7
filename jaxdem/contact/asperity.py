"""Wall asperities, an effect (``registry``): welds and grooves as a random friction field.

mu(x) = max(mu0 (1 + a f(x)), 0) at the contact point x (in the wall's own frame), with f a
smooth random field of zero mean and unit variance,

    f(x) = sqrt(2 / N) sum_m cos(g_m . x / l + phi_m),   m = 1..N,

the random-phase form of a Gaussian field with covariance exp(-r^2 / (2 l^2)): the wave
vectors g_m / l are one fixed sample of N(0, I / l^2) (``WAVES``, the same for every member),
the phases phi_m are uniform in [0, 2 pi) and drawn from the pair's ``asperity_seed`` (threefry,
so the same on every machine). Over seeds f has mean 0, variance 1 and that covariance exactly
for the fixed wave vectors, (1/N) sum_m cos(g_m . r / l), which approaches the Gaussian as N
grows. A member with its own seed has its own welds, so replicates differ as two nominally
identical lab runs on a worn, dusty hopper do. a = 0 gives the base law bit for bit; a is the
relative standard deviation of the friction coefficient before the clip at zero.

The field is 3-D and sampled on the wall surface, so a plane sees a 2-D field of the same
covariance. It modulates the sliding friction only (not the restitution nor the rolling
friction). Restricted to named walls by ``EffectChoice.walls`` (the hopper shares its steel with
the valve and the plate in the rig).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxdem.contact.registry import Entry, Param, register
from jaxdem.pytree import replace

NAME = "wall_asperities"
N_MODES = 32
# one fixed sample of the spectrum (standard normal wave vectors, scaled by 1 / l in the field)
WAVES = np.random.default_rng(7_919_003).standard_normal((N_MODES, 3))
_SALT = 0x5EED_A5E  # keeps the phase stream apart from other uses of a member's seed
SEED_MAX = 2**24 - 1  # seeds are float leaves: integers up to 2^24 are exact in float32


def phases(seed, dtype=jnp.float32):
    """[N_MODES] phases in [0, 2 pi) of the field of ``seed`` (an integer-valued scalar)."""
    key = jax.random.fold_in(jax.random.PRNGKey(_SALT), jnp.asarray(seed).astype(jnp.uint32))
    return 2.0 * jnp.pi * jax.random.uniform(key, (N_MODES,), dtype)


def asperity_field(x, length, seed):
    """f(x) at points x [..., 3] for correlation length ``length`` [m] and ``seed``."""
    x = jnp.asarray(x)
    phi = phases(seed, x.dtype).reshape((1,) * (x.ndim - 1) + (N_MODES,))
    arg = jnp.tensordot(x, jnp.asarray(WAVES.T, x.dtype), axes=1) / length + phi
    return jnp.sqrt(2.0 / N_MODES) * jnp.sum(jnp.cos(arg), axis=-1)


def wall_asperities(props, c, history, dt):
    p = props.effects[NAME]
    a = p["asperity_amp"]
    f = asperity_field(c.point, p["asperity_len"], p["asperity_seed"])
    mu = jnp.where(a > 0, jnp.maximum(props.friction * (1.0 + a * f), 0.0), props.friction)
    return replace(props, friction=mu), history


register(Entry(
    NAME, "effect", wall_asperities,
    params=(Param("asperity_amp", "1", 0.0, 0.0, 1.0,
                  doc="relative standard deviation of the wall friction"),
            Param("asperity_len", "m", 0.02, 0.0, 1.0, low_open=True,
                  doc="correlation length of the field"),
            Param("asperity_seed", "1", 0.0, 0.0, float(SEED_MAX),
                  doc="integer seed of the field's phases (one realisation of the welds)")),
    kinds=("wall",),
    doc="friction of wall contacts modulated by a smooth random field: mu (1 + a f(x))"))
