"""The Rayleigh time step and the time-step policy."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

DEFAULT_FRACTION = 0.10
MAX_FRACTION = 0.30


def rayleigh_time_step(radius, density, youngs, poisson):
    """dt_R = pi R sqrt(rho / G) / (0.1631 nu + 0.8766), G = E / (2 (1 + nu)); elementwise."""
    g = np.asarray(youngs) / (2.0 * (1.0 + np.asarray(poisson)))
    return np.pi * np.asarray(radius) * np.sqrt(np.asarray(density) / g) / (
        0.1631 * np.asarray(poisson) + 0.8766
    )


def members_rayleigh_step(members: Iterable[Any], materials: Mapping[str, Any]) -> float:
    """The smallest Rayleigh step of the spheres in use: per ``ParticleSet`` member and per
    material it holds, its smallest sphere (``materials``: name -> ``Material``)."""
    ray = math.inf
    for ps in members:
        for m in set(ps.material):
            mat = materials[m]
            r = ps.sphere_radius[np.asarray(ps.material)[ps.sphere_body] == m].min()
            ray = min(ray, float(rayleigh_time_step(r, mat.density, mat.youngs_modulus,
                                                    mat.poisson_ratio)))
    return ray


def choose_time_step(dt_requested, rayleigh: float, force: bool = False) -> float:
    """The run's dt: 10 % of the Rayleigh step by default; above 30 % only when forced."""
    if dt_requested is None or dt_requested == "auto":
        return DEFAULT_FRACTION * rayleigh
    dt = float(dt_requested)
    if not dt > 0 or not np.isfinite(dt):
        raise ValueError(f"simulation.dt must be > 0, got {dt_requested!r}")
    if dt > MAX_FRACTION * rayleigh and not force:
        raise ValueError(
            f"simulation.dt = {dt:.3g} s is {dt / rayleigh:.0%} of the Rayleigh time step "
            f"{rayleigh:.3g} s of the smallest sphere (limit {MAX_FRACTION:.0%}); "
            "set simulation.force_dt = true to run anyway"
        )
    return dt
