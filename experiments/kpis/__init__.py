"""The paper's five KPIs as pure functions of simulation output (numpy / scipy / trimesh).

KPI 1 ``discharge_time`` / ``mass_discharge_time``; KPI 2 ``select_heap``; KPI 3
``heap_contour`` + ``contour_mse`` (eq. 3); KPI 4 ``centre_height``; KPI 5 ``heap_alpha_shape``
+ ``bulk_density_porosity`` (eqs. 1-2); all at once: ``compute_heap_kpis`` -> ``HeapKPIs``.
Names, units and kinds of every KPI (and KPIs added by users): ``registry``. Their smooth
twins for gradients (JAX, so imported from ``experiments.kpis.smooth`` only where wanted):
``smooth``.
Definitions, parameters and the alpha-radius study: ``experiments/KPIS.md``.
"""

from .alpha_shape import (
    AlphaShape,
    alpha_shape,
    circumradii,
    equivalent_radius,
    heap_alpha_shape,
    sphere_surface_points,
)
from .contour import (
    PAPER_CENTRE_X,
    PAPER_N_POINTS,
    PAPER_WIDTH,
    Contour,
    centre_height,
    contour_grid,
    contour_mse,
    heap_contour,
    resample,
    silhouette,
)
from .discharge import DischargeTime, MassDischarge, discharge_time, mass_above, mass_discharge_time
from .heap import (
    BenchScale,
    Box,
    HeapSelection,
    bulk_density_porosity,
    effective_density,
    select_heap,
)
from .registry import (
    KPI,
    KPIContext,
    all_kpis,
    canonical,
    get,
    register,
    registered,
    scalar_kpis,
    scalar_names,
    scalar_values,
    unregister,
)
from .result import DischargeSeries, HeapKPIs, HeapSnapshot, KPISetup, compute_heap_kpis

__all__ = [
    "KPI",
    "PAPER_CENTRE_X",
    "PAPER_N_POINTS",
    "PAPER_WIDTH",
    "AlphaShape",
    "BenchScale",
    "Box",
    "Contour",
    "DischargeSeries",
    "DischargeTime",
    "HeapKPIs",
    "HeapSelection",
    "HeapSnapshot",
    "KPIContext",
    "KPISetup",
    "MassDischarge",
    "all_kpis",
    "alpha_shape",
    "bulk_density_porosity",
    "canonical",
    "centre_height",
    "circumradii",
    "compute_heap_kpis",
    "contour_grid",
    "contour_mse",
    "discharge_time",
    "effective_density",
    "equivalent_radius",
    "get",
    "heap_alpha_shape",
    "heap_contour",
    "mass_above",
    "mass_discharge_time",
    "register",
    "registered",
    "resample",
    "scalar_kpis",
    "scalar_names",
    "scalar_values",
    "select_heap",
    "silhouette",
    "sphere_surface_points",
    "unregister",
]
