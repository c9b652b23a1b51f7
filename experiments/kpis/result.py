"""All five KPIs of one run from its final snapshot and its time series (``compute_heap_kpis``)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import as_array, count, in_open_unit, positive, same_length
from .alpha_shape import AlphaShape, equivalent_radius, heap_alpha_shape
from .contour import (
    PAPER_CENTRE_X,
    PAPER_N_POINTS,
    PAPER_WIDTH,
    Contour,
    centre_height,
    contour_mse,
    heap_contour,
)
from .discharge import discharge_time, mass_discharge_time
from .heap import BenchScale, bulk_density_porosity, effective_density, select_heap
from .registry import KPIContext, added_values, scalar_values


@dataclass(frozen=True)
class HeapSnapshot:
    """The final state of a run.

    Bodies (spheres, or clumps): ``positions`` [n, 3] m, ``velocities`` [n, 3] m/s, ``masses``
    [n] kg, ``densities`` [n] kg/m^3 (particle density rho_p of each body's material).
    Spheres drawn and sampled (a clump's constituent spheres): ``sphere_centres`` [m, 3] m,
    ``sphere_radii`` [m] m, ``sphere_body`` [m] index of the owning body. For plain spheres
    use ``HeapSnapshot.of_spheres``.
    """

    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    masses: NDArray[np.float64]
    densities: NDArray[np.float64]
    sphere_centres: NDArray[np.float64]
    sphere_radii: NDArray[np.float64]
    sphere_body: NDArray[np.intp]

    def __post_init__(self) -> None:
        p = as_array("positions", self.positions, 2, 3)
        v = as_array("velocities", self.velocities, 2, 3)
        m = as_array("masses", self.masses, 1)
        rho = as_array("densities", np.broadcast_to(self.densities, m.shape), 1)
        same_length(positions=p, velocities=v, masses=m, densities=rho)
        c = as_array("sphere_centres", self.sphere_centres, 2, 3)
        r = as_array("sphere_radii", self.sphere_radii, 1)
        owner = np.asarray(self.sphere_body)
        same_length(sphere_centres=c, sphere_radii=r, sphere_body=owner)
        if owner.size and (
            owner.dtype.kind not in "iu" or owner.min() < 0 or owner.max() >= m.size
        ):
            raise ValueError(
                f"sphere_body must index the {m.size} bodies, got {owner.dtype} "
                f"in [{owner.min()}, {owner.max()}]"
            )
        for key, val in (
            ("positions", p),
            ("velocities", v),
            ("masses", m),
            ("densities", rho),
            ("sphere_centres", c),
            ("sphere_radii", r),
            ("sphere_body", owner),
        ):
            object.__setattr__(self, key, val)

    @classmethod
    def of_spheres(
        cls,
        positions: ArrayLike,
        velocities: ArrayLike,
        radii: ArrayLike,
        masses: ArrayLike,
        densities: ArrayLike | float,
    ) -> HeapSnapshot:
        """A snapshot of plain spheres (each body is one sphere)."""
        p = np.asarray(positions, dtype=np.float64)
        m = np.asarray(masses, dtype=np.float64)
        return cls(
            positions=p,
            velocities=np.asarray(velocities, dtype=np.float64),
            masses=m,
            densities=np.broadcast_to(np.asarray(densities, dtype=np.float64), m.shape),
            sphere_centres=p,
            sphere_radii=np.asarray(radii, dtype=np.float64),
            sphere_body=np.arange(p.shape[0]),
        )


@dataclass(frozen=True)
class DischargeSeries:
    """Time series sampled during the run: ``t`` [n] s, ``max_height`` [n] m (highest particle
    z), ``hopper_mass`` [n] kg (mass above the outlet, ``discharge.mass_above``)."""

    t: NDArray[np.float64]
    max_height: NDArray[np.float64]
    hopper_mass: NDArray[np.float64]


@dataclass(frozen=True)
class KPISetup:
    """The rig geometry and the KPI parameters (SI units; paper defaults where it gives one).

    ``alpha_factor``: alpha radius = alpha_factor x the median volume-equivalent radius of the
    heap bodies (scale-free, so the tiny/mini/full rigs use one setting; see KPIS.md).
    """

    scale: BenchScale
    outlet_height: float
    t_open: float = 3.0
    contour_centre: float = PAPER_CENTRE_X
    contour_width: float = PAPER_WIDTH
    n_contour: int = PAPER_N_POINTS
    rest_speed: float = 0.05
    mass_fraction: float = 0.99
    alpha_factor: float = 5.0
    points_per_sphere: int = 48
    seed: int = 0

    def __post_init__(self) -> None:
        positive("contour_width", self.contour_width)
        count("n_contour", self.n_contour, minimum=2)
        positive("rest_speed", self.rest_speed)
        in_open_unit("mass_fraction", self.mass_fraction)
        positive("alpha_factor", self.alpha_factor)
        count("points_per_sphere", self.points_per_sphere, minimum=4)


@dataclass(frozen=True)
class HeapKPIs:
    """The five KPIs of one run, with flags. Units: s, kg, m, m^2, m^3, kg/m^3.

    A flag set means the affected values are ``nan`` (never a stand-in number):
    ``never_discharged`` -> ``t_d``; ``never_mass_discharged`` -> ``t_d_mass``;
    ``empty_heap`` -> ``H_c``, ``V_h``, ``rho_b``, ``phi_h``, ``MSE`` (``m_h`` is then 0 and the
    contour all zeros, which is what the scale and a photograph would show). ``added``: the
    values of KPIs registered beyond the built-in ones (``registry.register``).
    """

    t_d: float
    t_d_mass: float
    stuck_mass: float
    m_h: float
    contour: Contour
    H_c: float
    MSE: float
    V_h: float
    rho_b: float
    phi_h: float
    alpha: float
    n_heap: int
    n_moving_on_scale: int
    never_discharged: bool
    never_mass_discharged: bool
    empty_heap: bool
    heap_shape: AlphaShape | None = field(default=None, repr=False)
    added: Mapping[str, float] = field(default_factory=dict)

    @property
    def flags(self) -> list[str]:
        """Names of the flags that are set."""
        names = ("never_discharged", "never_mass_discharged", "empty_heap")
        return [k for k in names if getattr(self, k)]

    def require_valid(self) -> HeapKPIs:
        """``self`` if no flag is set, else ``ValueError`` listing the flags."""
        if self.flags:
            raise ValueError(f"KPIs are flagged: {', '.join(self.flags)} (n_heap={self.n_heap})")
        return self

    def scalars(self) -> dict[str, float | int | bool]:
        """The registered scalar KPIs, the heap diagnostics and the flags as a flat dict (for
        JSON / HDF5 attributes)."""
        diagnostics = ("alpha", "n_heap", "n_moving_on_scale", "never_discharged",
                       "never_mass_discharged", "empty_heap")
        return {**scalar_values(self), **{k: getattr(self, k) for k in diagnostics}}


def compute_heap_kpis(
    snapshot: HeapSnapshot,
    series: DischargeSeries,
    setup: KPISetup,
    reference_contour: Contour | None = None,
) -> HeapKPIs:
    """KPIs 1-5 of one run, then the added KPIs of the registry; ``MSE`` is ``nan`` without a
    ``reference_contour``."""
    td = discharge_time(series.t, series.max_height, setup.outlet_height, setup.t_open)
    tm = mass_discharge_time(series.t, series.hopper_mass, setup.t_open, setup.mass_fraction)
    sel = select_heap(
        snapshot.positions, snapshot.velocities, snapshot.masses, setup.scale, setup.rest_speed
    )
    spheres = sel.mask[snapshot.sphere_body]
    contour = heap_contour(
        snapshot.sphere_centres[spheres],
        snapshot.sphere_radii[spheres],
        setup.scale.plate_z,
        setup.contour_centre,
        setup.contour_width,
        setup.n_contour,
    )
    common = dict(
        t_d=td.t_d,
        t_d_mass=tm.t_d,
        stuck_mass=tm.stuck_mass,
        m_h=sel.mass,
        contour=contour,
        n_heap=sel.n_heap,
        n_moving_on_scale=sel.n_moving_on_scale,
        never_discharged=not td.discharged,
        never_mass_discharged=not tm.discharged,
    )
    if sel.n_heap == 0:
        heap = HeapKPIs(
            H_c=math.nan,
            MSE=math.nan,
            V_h=math.nan,
            rho_b=math.nan,
            phi_h=math.nan,
            alpha=math.nan,
            empty_heap=True,
            **common,
        )
        return _with_added(heap, snapshot, series, setup)
    masses = snapshot.masses[sel.mask]
    densities = snapshot.densities[sel.mask]
    alpha = setup.alpha_factor * float(np.median(equivalent_radius(masses, densities)))
    shape = heap_alpha_shape(
        snapshot.sphere_centres[spheres],
        snapshot.sphere_radii[spheres],
        alpha,
        setup.points_per_sphere,
        setup.seed,
    )
    rho_b, phi_h = bulk_density_porosity(
        sel.mass, shape.volume, effective_density(masses, densities)
    )
    mse = math.nan if reference_contour is None else contour_mse(contour, reference_contour)
    heap = HeapKPIs(
        H_c=centre_height(contour, setup.contour_centre),
        MSE=mse,
        V_h=shape.volume,
        rho_b=rho_b,
        phi_h=phi_h,
        alpha=alpha,
        empty_heap=False,
        heap_shape=shape,
        **common,
    )
    return _with_added(heap, snapshot, series, setup)


def _with_added(heap: HeapKPIs, snapshot: HeapSnapshot, series: DischargeSeries,
                setup: KPISetup) -> HeapKPIs:
    added = added_values(KPIContext(snapshot, series, setup, heap))
    return dataclasses.replace(heap, added=added) if added else heap
