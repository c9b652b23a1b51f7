"""Materials, the pairwise interaction table, and effective contact properties.

Every physical parameter is an array leaf of :class:`ContactParams`, so a batch can carry one
parameter set per member (vmap) and any of them can be differentiated.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np

from jaxdem.pytree import pytree_dataclass


@dataclass(frozen=True)
class Material:
    """A bulk material (SI units)."""

    name: str
    density: float
    youngs_modulus: float
    poisson_ratio: float

    def validate(self, where: str = "materials") -> None:
        key = f"{where}[{self.name!r}]"
        if not np.isfinite(self.density) or self.density <= 0:
            raise ValueError(f"{key}.density must be > 0, got {self.density!r}")
        if not np.isfinite(self.youngs_modulus) or self.youngs_modulus <= 0:
            raise ValueError(f"{key}.youngs_modulus must be > 0, got {self.youngs_modulus!r}")
        if not -1.0 < self.poisson_ratio < 0.5:
            raise ValueError(
                f"{key}.poisson_ratio must be in (-1, 0.5), got {self.poisson_ratio!r}")


@dataclass(frozen=True)
class Interaction:
    """Contact coefficients for one (unordered) pair of materials."""

    restitution: float
    friction: float
    rolling_friction: float = 0.0
    rolling_damping: float = 0.3
    # values of effect parameters for this pair, {effect: {param: value}} (contact.registry);
    # a selected effect's parameters not given here take their defaults
    effects: Mapping[str, Mapping[str, float]] = field(default_factory=dict)

    def validate(self, key: str) -> None:
        if not 0.0 < self.restitution <= 1.0:
            raise ValueError(f"{key}.restitution must be in (0, 1], got {self.restitution!r}")
        if not self.friction >= 0.0:
            raise ValueError(f"{key}.friction must be >= 0, got {self.friction!r}")
        if not self.rolling_friction >= 0.0:
            raise ValueError(f"{key}.rolling_friction must be >= 0, got {self.rolling_friction!r}")
        if not self.rolling_damping >= 0.0:
            raise ValueError(f"{key}.rolling_damping must be >= 0, got {self.rolling_damping!r}")
        self.effect_values(key)

    def effect_values(self, key: str) -> dict[str, dict[str, float]]:
        """The effect parameters given, checked against the registry (names and bounds)."""
        from jaxdem.contact import registry  # the contact package imports this module

        out = {}
        for name, values in self.effects.items():
            entry = registry.lookup("effect", name, f"{key}.effects")
            if not isinstance(values, Mapping):
                raise ValueError(f"{key}.{name} must be a table of parameters, got {values!r}")
            out[name] = {p: entry.param(p, f"{key}.{name}").check(v, f"{key}.{name}.{p}")
                         for p, v in values.items()}
        return out


@pytree_dataclass
class ContactParams:
    """Material and interaction arrays for M material types.

    density, youngs, poisson: [M]; restitution, friction, rolling_friction, rolling_damping:
    [M, M], symmetric; effects: {effect: {param: [M, M]}} for the selected effects. A leading
    batch axis is allowed (one set per batch member).
    """

    density: jnp.ndarray
    youngs: jnp.ndarray
    poisson: jnp.ndarray
    restitution: jnp.ndarray
    friction: jnp.ndarray
    rolling_friction: jnp.ndarray
    rolling_damping: jnp.ndarray
    effects: dict = field(default_factory=dict)


def build_contact_params(
    materials: Sequence[Material],
    interactions: Mapping[tuple[str, str], Interaction],
    dtype=np.float64,
    effects: Sequence[str] = (),
) -> ContactParams:
    """Validate materials and interactions and pack them into arrays.

    Every unordered pair of materials that can touch needs an entry; a missing pair raises.
    effects: the names of the selected effects; their parameters default per pair to the
    registry's defaults, and an interaction may give values only for selected effects.
    """
    from jaxdem.contact import registry  # the contact package imports this module

    names = [m.name for m in materials]
    if len(set(names)) != len(names):
        raise ValueError(f"materials: duplicate material names in {names!r}")
    for m in materials:
        m.validate()
    index = {n: i for i, n in enumerate(names)}
    n = len(names)
    table = np.full((4, n, n), np.nan)
    for (a, b), inter in interactions.items():
        for name in (a, b):
            if name not in index:
                raise ValueError(f"interactions: unknown material {name!r} in pair ({a!r}, {b!r})")
        key = f"interactions[{a!r}, {b!r}]"
        inter.validate(key)
        for name in inter.effects:
            if name not in effects:
                raise ValueError(f"{key}.{name}: effect not selected (contact.effects: "
                                 f"{list(effects)})")
        vals = (inter.restitution, inter.friction, inter.rolling_friction, inter.rolling_damping)
        for k, v in enumerate(vals):
            i, j = index[a], index[b]
            if not np.isnan(table[k, i, j]) and table[k, i, j] != v:
                raise ValueError(
                    f"interactions: pair ({a!r}, {b!r}) given twice with different values")
            table[k, i, j] = table[k, j, i] = v
    effect_tables = {}
    for name in effects:
        entry = registry.lookup("effect", name, "contact.effects")
        effect_tables[name] = {p.name: np.full((n, n), p.default) for p in entry.params}
    for (a, b), inter in interactions.items():
        for name, values in inter.effect_values(f"interactions[{a!r}, {b!r}]").items():
            for p, v in values.items():
                t = effect_tables[name][p]
                t[index[a], index[b]] = t[index[b], index[a]] = v
    # Unspecified pairs are left NaN: using one is caught by `missing_pairs` at model build time.
    # numpy leaves here; ``system.build`` casts them to the run's dtype on the device
    return ContactParams(
        density=np.asarray([m.density for m in materials], dtype),
        youngs=np.asarray([m.youngs_modulus for m in materials], dtype),
        poisson=np.asarray([m.poisson_ratio for m in materials], dtype),
        restitution=table[0].astype(dtype),
        friction=table[1].astype(dtype),
        rolling_friction=table[2].astype(dtype),
        rolling_damping=table[3].astype(dtype),
        effects={name: {p: t.astype(dtype) for p, t in params.items()}
                 for name, params in effect_tables.items()},
    )


def missing_pairs(params: ContactParams, used: set[tuple[int, int]], names: Sequence[str]) -> None:
    """Raise if any material pair that can come into contact has no interaction entry."""
    rest = np.asarray(params.restitution)
    for i, j in sorted(used):
        if np.isnan(rest[..., i, j]).any():
            raise ValueError(
                f"interactions: no entry for the pair ({names[i]!r}, {names[j]!r}), "
                "which can come into contact"
            )


def effective_youngs(E1, nu1, E2, nu2):
    """E* = 1 / ((1 - nu1^2)/E1 + (1 - nu2^2)/E2)."""
    return 1.0 / ((1.0 - nu1**2) / E1 + (1.0 - nu2**2) / E2)


def effective_shear(E1, nu1, E2, nu2):
    """G* = 1 / (2(2 - nu1)(1 + nu1)/E1 + 2(2 - nu2)(1 + nu2)/E2), as in EDEM and LIGGGHTS."""
    return 1.0 / (2.0 * (2.0 - nu1) * (1.0 + nu1) / E1 + 2.0 * (2.0 - nu2) * (1.0 + nu2) / E2)


def reduced(a, b):
    """a b / (a + b): the effective radius or mass of two contacting bodies."""
    return a * b / (a + b)


def damping_beta(restitution):
    """beta = ln e / sqrt(ln^2 e + pi^2); 0 for e = 1."""
    le = jnp.log(restitution)
    return le / jnp.sqrt(le * le + jnp.pi**2)
