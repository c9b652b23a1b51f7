"""Model extensions: candidate causes of a model-data discrepancy, for the pipeline to enumerate.

Each extension is one physical cause missing from (or fixed in) the paper's model, with one or
two parameters (``jaxdem.contact.registry.Param``: unit, neutral value, physical range). A
parameter is a factor name accepted wherever ``e_PP`` is (``[parameters]``, ``--params``,
campaign levels), validated against its range by ``experiments.scenario.check_parameters``
before any compute; at its neutral value the run is today's model bit for bit.

Where the parameters live:

* ``velocity_restitution``, ``wall_asperities`` (and the ``cohesion`` decoy): contact effects of
  ``jaxdem.contact``; the extension's factor (``k_e``, ``asperity_amp``) is an alias that sets
  the effect's per-pair factors it names (``k_e_PP`` ... ``k_e_SW``; ``asperity_amp_PW``,
  ``asperity_amp_SW``), per member. The asperity field's seed is the member's seed unless
  ``asperity_seed`` pins one realisation for every member.
* ``air_drag``: a body force of the engine (``jaxdem.model.body_drag``), C_d per member.
* ``valve_opening``: the valve's motion (``Rig.valve_time``), per member (a wall's motion is,
  ``build(wall_motion=...)``).
* ``misalignment``: the rig's walls (``Rig.hopper_dx``), which a batch shares:
  ``per_member=False``, every member of a batch must give the same value (``prepare_batch``
  refuses a batch that mixes them), so the pipeline batches members by it.

``decoy=True`` marks an extension that is deliberately not a candidate: tests that hide an
effect in synthetic data switch it on, and the pipeline must not find it among its causes.
The one decoy is ``psd_shift`` (the size table scaled at the same mass, per member); cohesion,
the other decoy of the issue, is not implemented (an effect can change a contact's properties,
not add a force).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from jaxdem.contact.registry import Param

PAIRS = ("PP", "SS", "PS", "PW", "SW")
WALL_PAIRS = ("PW", "SW")
# the hopper walls of every rig copy of a batch (copies are tagged "@k")
HOPPER_WALLS = ("hopper", "hopper@*")


@dataclass(frozen=True)
class Extension:
    """A candidate cause. ``params``: its factors (name, unit, neutral ``default``, range);
    ``kind``: where it acts ('contact_effect', 'body_force', 'wall_motion', 'geometry',
    'particles');
    ``effect``: the contact effect it switches on; ``aliases``: factor -> the per-pair effect
    factors it sets; ``per_member``: whether members of one batch may differ in it."""

    name: str
    kind: str
    params: tuple[Param, ...]
    doc: str
    per_member: bool = True
    decoy: bool = False
    effect: str | None = None
    aliases: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    effect_choice: Mapping | None = None  # how the effect is selected ({name, on, walls})

    def param(self, name: str) -> Param:
        return {p.name: p for p in self.params}[name]

    @property
    def factors(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)

    def neutral(self) -> dict[str, float]:
        return {p.name: p.default for p in self.params}


def _alias(param: str, codes: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(f"{param}_{c}" for c in codes)


_EXTENSIONS = (
    Extension(
        "velocity_restitution", "contact_effect",
        (Param("k_e", "1", 0.0, 0.0, 2.0, doc="exponent of e(v) = e0 (v / v_ref)^-k_e, every "
               "pair"),
         Param("v_ref", "m/s", 1.0, 0.0, 1e3, low_open=True,
               doc="impact speed at which e = e0 (the speed of the e0 measurement)")),
        "restitution falling with the impact speed (jaxdem.contact.restitution)",
        effect="velocity_restitution",
        aliases={"k_e": _alias("k_e", PAIRS), "v_ref": _alias("v_ref", PAIRS)}),
    Extension(
        "wall_asperities", "contact_effect",
        (Param("asperity_amp", "1", 0.0, 0.0, 1.0,
               doc="relative standard deviation of the hopper wall friction"),
         Param("asperity_len", "m", 0.02, 0.001, 1.0, doc="correlation length of the field")),
        "welds and grooves: the hopper's particle-wall friction times (1 + a f(x)), f a "
        "smooth random field drawn per member (jaxdem.contact.asperity)",
        effect="wall_asperities",
        aliases={"asperity_amp": _alias("asperity_amp", WALL_PAIRS),
                 "asperity_len": _alias("asperity_len", WALL_PAIRS),
                 "asperity_seed": _alias("asperity_seed", WALL_PAIRS)},
        effect_choice={"name": "wall_asperities", "on": ["wall"], "walls": list(HOPPER_WALLS)}),
    Extension(
        "valve_opening", "wall_motion",
        (Param("valve_t", "s", 0.0, 0.0, 1.0, doc="time the valve takes to slide out"),),
        "finite valve opening: the valve slides out in +x over valve_t from t_open, the "
        "outlet opening growing linearly (Rig.valve_motion)"),
    Extension(
        "air_drag", "body_force",
        (Param("drag_cd", "1", 0.0, 0.0, 3.0, doc="drag coefficient of every body"),),
        "quadratic air drag -1/2 rho_air C_d A |v| v, A = pi r_eq^2, rho_air = 1.2 kg/m^3 "
        "(jaxdem.model.body_drag)"),
    Extension(
        "misalignment", "geometry",
        (Param("hopper_dx", "m", 0.0, -0.05, 0.05,
               doc="hopper and valve axis offset in x from the plate centre"),),
        "rig misalignment: hopper, valve and fill shifted by hopper_dx, the bench not "
        "(Rig.hopper_dx)", per_member=False),
    Extension(
        "psd_shift", "particles",
        (Param("psd_shift", "1", 0.0, -0.1, 0.1,
               doc="relative shift of every diameter of the size table, at the same mass"),),
        "DECOY: the size distribution shifted, d (1 + s) (procedure.draw_bodies); not a "
        "candidate cause, for the tests that hide an effect the pipeline must not find",
        decoy=True),
)


def extensions(decoys: bool = True) -> dict[str, Extension]:
    """{name: Extension}; ``decoys=False`` leaves out the decoys (the candidates only)."""
    return {e.name: e for e in _EXTENSIONS if decoys or not e.decoy}


def get(name: str) -> Extension:
    table = extensions()
    if name not in table:
        raise ValueError(f"unknown extension {name!r} (known: {', '.join(table)})")
    return table[name]


def factor_params() -> dict[str, tuple[Extension, Param]]:
    """{factor name: (extension, Param)} of every extension parameter and alias (the
    ``asperity_seed`` alias takes the effect's own seed range)."""
    out = {}
    for e in _EXTENSIONS:
        for p in e.params:
            out[p.name] = (e, p)
    from jaxdem.contact import asperity

    ext = get("wall_asperities")
    out["asperity_seed"] = (ext, Param("asperity_seed", "1", 0.0, 0.0, float(asperity.SEED_MAX),
                                       doc="pins one field realisation for every member"))
    return out


def check_factor(name: str, value, key: str) -> float:
    """``value`` of extension factor ``name`` checked against its range (ValueError naming
    ``key`` and the value); seeds must be integers."""
    _, p = factor_params()[name]
    v = p.check(value, key)
    if name == "asperity_seed" and v != math.floor(v):
        raise ValueError(f"{key} = {value!r} must be an integer")
    return v


def expand(params: Mapping[str, float]) -> dict[str, float]:
    """The per-pair effect factors that the aliases in ``params`` set (an alias sets every
    pair it names, over any per-pair value)."""
    out = {}
    for e in _EXTENSIONS:
        for alias, targets in e.aliases.items():
            if alias in params:
                out.update(dict.fromkeys(targets, params[alias]))
    return out


def batch_value(name: str, param_sets: list[Mapping[str, float]]) -> float:
    """The one value of a ``per_member=False`` factor in a batch (its neutral value where no
    member gives it); a ValueError when members differ."""
    ext, p = factor_params()[name]
    values = sorted({float(ps.get(name, p.default)) for ps in param_sets})
    if len(values) > 1:
        raise ValueError(f"params.{name}: the members of one batch give {values}, but "
                         f"{ext.name} acts on the walls a batch shares: batch members by "
                         f"{name}")
    return values[0] if values else p.default


def effect_choices() -> dict[str, Mapping]:
    """{effect: selection} of the extensions whose effect is selected in a particular way (the
    asperities on the hopper walls only)."""
    return {e.effect: e.effect_choice for e in _EXTENSIONS if e.effect_choice is not None}
