"""The KPI registry: every KPI's name, unit, kind and extraction, in one place.

Everything that lists KPIs reads this table: the experiment's tables and JSON
(``HeapKPIs.scalars``), the measured-data files (``experiments.measured``), the campaign's
config, store records and report. Adding a KPI is one ``register`` call (and its test)::

    register(KPI("n_heap_bodies", "-", "bodies in the heap",
                 extract=lambda ctx: ctx.heap.n_heap))

A built-in KPI (``extract`` None) is the ``HeapKPIs`` field of its name, computed by
``compute_heap_kpis``; an added one is computed from a ``KPIContext`` after them.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Literal

SCALAR, PROFILE = "scalar", "profile"


@dataclass(frozen=True)
class KPIContext:
    """What an added KPI may read: the run's ``HeapSnapshot``, ``DischargeSeries`` and
    ``KPISetup``, and the built-in KPIs already computed (``HeapKPIs``)."""

    snapshot: Any
    series: Any
    setup: Any
    heap: Any


@dataclass(frozen=True)
class KPI:
    """One KPI.

    ``kind``: 'scalar' (one number per run) or 'profile' (the contour). ``reference``:
    'contour' for a KPI a campaign forms against the measured contour (eq. 3's MSE) rather
    than reading it from a run. ``aliases``: other spellings accepted in input files (campaign
    configs, measured-data CSVs, stored records); output always uses ``name``.
    """

    name: str
    unit: str
    description: str
    kind: Literal["scalar", "profile"] = SCALAR
    extract: Callable[[KPIContext], float] | None = None
    reference: str | None = None
    aliases: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in (SCALAR, PROFILE):
            raise ValueError(f"KPI {self.name!r}: kind={self.kind!r} is not one of "
                             f"{(SCALAR, PROFILE)}")
        if not self.name.isidentifier():
            raise ValueError(f"KPI name {self.name!r} must be an identifier")

    @property
    def builtin(self) -> bool:
        return self.extract is None


_BUILTIN = (
    KPI("t_d", "s", "discharge time: valve opening to the last particle leaving the outlet"),
    KPI("t_d_mass", "s", "discharge time from the hopper mass (a mass fraction discharged)"),
    KPI("stuck_mass", "kg", "mass left in the hopper at the end"),
    KPI("m_h", "kg", "heap mass on the plate, at rest"),
    KPI("H_c", "m", "heap centre height, from the contour"),
    KPI("phi_h", "-", "heap porosity, from the alpha-shape volume"),
    KPI("rho_b", "kg/m^3", "heap bulk density"),
    KPI("V_h", "m^3", "heap alpha-shape volume"),
    KPI("MSE", "m^2", "contour mean squared error against the measured contour (eq. 3)",
        reference="contour", aliases=("mse",)),
    KPI("contour", "m", "front-view heap contour h(x)", kind=PROFILE),
)
_REGISTRY: dict[str, KPI] = {k.name: k for k in _BUILTIN}


def register(kpi: KPI) -> KPI:
    """Add ``kpi``; a name or alias already taken is refused (``ValueError``)."""
    taken = {a: k.name for k in _REGISTRY.values() for a in (k.name, *k.aliases)}
    for n in (kpi.name, *kpi.aliases):
        if n in taken:
            raise ValueError(f"KPI {kpi.name!r}: name {n!r} is taken by KPI {taken[n]!r}")
    if kpi.builtin:
        raise ValueError(f"KPI {kpi.name!r}: an added KPI needs an extract function")
    _REGISTRY[kpi.name] = kpi
    return kpi


def unregister(name: str) -> None:
    """Remove an added KPI (built-in ones stay)."""
    kpi = get(name)
    if kpi.builtin:
        raise ValueError(f"KPI {name!r} is built in and cannot be removed")
    del _REGISTRY[kpi.name]


@contextmanager
def registered(kpi: KPI) -> Iterator[KPI]:
    """``kpi`` registered for the duration of a ``with`` block."""
    register(kpi)
    try:
        yield kpi
    finally:
        unregister(kpi.name)


def all_kpis() -> list[KPI]:
    return list(_REGISTRY.values())


def scalar_kpis() -> list[KPI]:
    return [k for k in _REGISTRY.values() if k.kind == SCALAR]


def scalar_names() -> tuple[str, ...]:
    """The scalar KPIs' names, in registry order (the order of tables and JSON)."""
    return tuple(k.name for k in scalar_kpis())


def canonical(name: str) -> str | None:
    """The registered name of ``name`` or of the KPI it is an alias of; None if unknown."""
    for k in _REGISTRY.values():
        if name == k.name or name in k.aliases:
            return k.name
    return None


def get(name: str) -> KPI:
    """The KPI named ``name`` (or an alias); ``KeyError`` listing the known names."""
    c = canonical(name)
    if c is None:
        raise KeyError(f"unknown KPI {name!r} (known: {', '.join(_REGISTRY)})")
    return _REGISTRY[c]


def contour_kpis(names: Iterable[str]) -> list[str]:
    """The KPIs among ``names`` that a campaign forms against the measured contour (the MSE),
    as registered names."""
    return [get(k).name for k in names if get(k).reference == "contour"]


def added_values(ctx: KPIContext) -> dict[str, float]:
    """The added (not built-in) scalar KPIs of one run."""
    return {k.name: float(k.extract(ctx)) for k in scalar_kpis() if not k.builtin}


def scalar_values(kpis: Any) -> dict[str, float]:
    """Every registered scalar KPI a result object holds: a field of its name, or an entry
    of its ``added`` mapping (``HeapKPIs``, or a stand-in runner's KPI object)."""
    added = getattr(kpis, "added", {}) or {}
    out = {}
    for k in scalar_kpis():
        if k.name in added:
            out[k.name] = float(added[k.name])
        elif hasattr(kpis, k.name):
            out[k.name] = float(getattr(kpis, k.name))
    return out
