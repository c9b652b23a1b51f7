"""The registry of contact laws and effects: what a scenario can select, with its parameters
and its per-contact history.

An entry is written for one contact and vectorised by the driver (``forces``). It has a role:

* ``tangential``: the normal and tangential law, ``fn(props, contact, history, dt) ->
  (force_on_i [3], f_n, history, k_n)`` (f_n signed, > 0 repulsive; k_n the secant stiffness);
* ``rolling``: the rolling resistance, ``fn(props, contact, k_n, f_n, history, dt) ->
  (torque_on_i [3], history)``;
* ``effect``: an optional modifier applied before the laws, ``fn(props, contact, history, dt)
  -> (props, history)``; its own parameters arrive as ``props.effects[name][param]``.

Parameters of effects are per material pair (walls are materials, so a wall material's value is
its particle-wall pair's) and live in ``ContactParams.effects`` as array leaves with the batch
axis: they vary per member, are differentiable, and never recompile. History leaves live in
``State.pair_hist`` / ``State.wall_hist`` under the law's role or the effect's name, start at
their ``init`` value, follow a pair across neighbour-list rebuilds, and are reset to ``init``
when the contact opens.

Register a new entry with :func:`register`; scenario files, ``jaxdem experiment --params`` and
campaign factors then reach it by name (``docs/scenario.md``).
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

ROLES = ("tangential", "rolling", "effect")
KINDS = ("pair", "wall")  # sphere-sphere and sphere-wall contacts


@dataclass(frozen=True)
class Param:
    """One parameter of an effect: its value must lie in [low, high] ((low, high] if
    ``low_open``); ``default`` is the neutral value that leaves the base law unchanged."""

    name: str
    unit: str
    default: float
    low: float
    high: float = math.inf
    low_open: bool = False
    doc: str = ""

    def check(self, value, key: str) -> float:
        """The value as a float, or a ValueError naming ``key`` and the value."""
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{key} must be a number, got {value!r}") from None
        above = v > self.low if self.low_open else v >= self.low
        if not (math.isfinite(v) and above and v <= self.high):
            lo = "(" if self.low_open else "["
            raise ValueError(f"{key} = {value!r} is outside {lo}{self.low}, {self.high}] "
                             f"({self.unit})")
        return v


@dataclass(frozen=True)
class HistoryLeaf:
    """One per-contact history array: shape per contact, value before the first touch."""

    name: str
    shape: tuple[int, ...] = ()
    init: float = 0.0


@dataclass(frozen=True)
class Entry:
    name: str
    role: str
    fn: Callable
    params: tuple[Param, ...] = ()
    history: tuple[HistoryLeaf, ...] = ()
    kinds: tuple[str, ...] = KINDS  # contact kinds it can apply to
    doc: str = ""

    def param(self, name: str, key: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        known = ", ".join(p.name for p in self.params) or "none"
        raise ValueError(f"{key}: unknown parameter {name!r} of {self.role} {self.name!r} "
                         f"(known: {known})")


_REGISTRY: dict[str, dict[str, Entry]] = {role: {} for role in ROLES}


def register(entry: Entry) -> Entry:
    """Add ``entry`` (a name may be registered once per role; effect parameter names must be
    unique across effects, since campaign factors name them without their effect)."""
    if entry.role not in ROLES:
        raise ValueError(f"register: role must be one of {ROLES}, got {entry.role!r}")
    bad = [k for k in entry.kinds if k not in KINDS]
    if bad or not entry.kinds:
        raise ValueError(f"register: {entry.name!r} kinds must be among {KINDS}, got "
                         f"{entry.kinds!r}")
    table = _REGISTRY[entry.role]
    if entry.name in table:
        raise ValueError(f"register: a {entry.role} named {entry.name!r} already exists")
    if entry.role == "effect":
        taken = {p.name: e.name for e in table.values() for p in e.params}
        for p in entry.params:
            if p.name in taken:
                raise ValueError(f"register: parameter {p.name!r} of {entry.name!r} is "
                                 f"already a parameter of {taken[p.name]!r}")
    table[entry.name] = entry
    return entry


def unregister(role: str, name: str) -> None:
    """Remove an entry (tests that register toy entries clean up with this)."""
    _REGISTRY[role].pop(name, None)


def entries(role: str) -> Mapping[str, Entry]:
    return dict(_REGISTRY[role])


def lookup(role: str, name: str, key: str) -> Entry:
    """The entry, or a ValueError naming ``key``, the value and the known names."""
    table = _REGISTRY[role]
    if name not in table:
        raise ValueError(f"{key}: unknown {role} {name!r} (known: {', '.join(table)})")
    return table[name]


@dataclass(frozen=True)
class EffectChoice:
    """An effect selected for a run, the contact kinds it applies to and, for wall contacts,
    the walls (``fnmatch`` patterns of wall names; empty: every wall). Walls of one material
    share its particle-wall parameters, so a wall restriction is what confines an effect to,
    say, the hopper when the plate and the valve are of the same steel."""

    name: str
    kinds: tuple[str, ...] = field(default=KINDS)
    walls: tuple[str, ...] = ()

    def on_wall(self, wall_name: str) -> bool:
        return not self.walls or any(fnmatch.fnmatchcase(wall_name, p) for p in self.walls)


def choose_effect(spec, key: str) -> EffectChoice:
    """An effect from a name or a ``{name, on, walls}`` mapping, checked against the
    registry."""
    walls = ()
    if isinstance(spec, EffectChoice):
        name, kinds, walls = spec.name, spec.kinds, spec.walls
    elif isinstance(spec, str):
        name, kinds = spec, None
    elif (isinstance(spec, Mapping) and set(spec) <= {"name", "on", "walls"}
          and "name" in spec):
        name, kinds = spec["name"], spec.get("on")
        walls = spec.get("walls", ())
    else:
        raise ValueError(f"{key} must be an effect name or {{name, on, walls}}, got {spec!r}")
    entry = lookup("effect", name, f"{key}.name" if isinstance(spec, Mapping) else key)
    if isinstance(walls, str) or not all(isinstance(w, str) and w for w in walls):
        raise ValueError(f"{key}.walls must be a list of wall names (patterns), got {walls!r}")
    walls = tuple(walls)
    if kinds is None:
        kinds = entry.kinds
    elif isinstance(kinds, str) or not kinds:
        raise ValueError(f"{key}.on must be a non-empty list of {KINDS}, got {kinds!r}")
    for k in kinds:
        if k not in entry.kinds:
            raise ValueError(f"{key}.on: effect {name!r} does not apply to {k!r} contacts "
                             f"(it applies to {', '.join(entry.kinds)})")
    if walls and "wall" not in kinds:
        raise ValueError(f"{key}.walls: effect {name!r} is not applied to wall contacts")
    return EffectChoice(name, tuple(k for k in KINDS if k in kinds), walls)
