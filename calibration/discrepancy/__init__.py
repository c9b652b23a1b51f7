"""Model discrepancy: where and how the simulation's KPIs differ from the lab's, and why.

Numpy/scipy only (no JAX). Entry points :func:`diagnose` (what is wrong) and :func:`attribute`
(which candidate extension explains it: :mod:`.attribution`, with :mod:`.likelihood` and the
emulator of :mod:`.emulator`; a fast analytic world in :mod:`.standin`); the statistics are
plain functions (:mod:`.statistics`, :mod:`.contours`); :mod:`.report` writes
``report.md``/``report.json``; ``jaxdem discrepancy`` is in :mod:`.commands`.
"""

from .attribution import (
    Attribution,
    Candidate,
    CandidateRow,
    Condition,
    EmulatorCheck,
    Fit,
    Param,
    Simulator,
    attribute,
    bootstrap_lrt,
    fit_model,
    goodness_of_fit,
)
from .contours import ContourShape, Profile, contour_shape, read_contours, toe_radius
from .data import (
    KPIRecord,
    KPITable,
    Matched,
    match_conditions,
    read_kpi_table,
    vocabulary,
)
from .diagnosis import ConditionRow, Diagnosis, PooledRow, TrendRow, diagnose
from .emulator import (
    QuadraticEmulator,
    design_points,
    fit_emulator,
    fit_quadratics,
    quad_features,
    resample,
)
from .likelihood import aicc, chibar_sf, gauss_loglik
from .statistics import (
    BiasTest,
    PooledTest,
    SpreadTest,
    TrendTest,
    brown_forsythe,
    holm,
    stouffer,
    variance_ratio,
    welch,
    welch_slope,
    wls_slope,
)
from .table import Finding

__all__ = [
    "Attribution",
    "BiasTest",
    "Candidate",
    "CandidateRow",
    "Condition",
    "ConditionRow",
    "ContourShape",
    "Diagnosis",
    "EmulatorCheck",
    "Finding",
    "Fit",
    "KPIRecord",
    "KPITable",
    "Matched",
    "Param",
    "PooledRow",
    "PooledTest",
    "Profile",
    "QuadraticEmulator",
    "Simulator",
    "SpreadTest",
    "TrendRow",
    "TrendTest",
    "aicc",
    "attribute",
    "bootstrap_lrt",
    "brown_forsythe",
    "chibar_sf",
    "contour_shape",
    "design_points",
    "diagnose",
    "fit_emulator",
    "fit_model",
    "fit_quadratics",
    "gauss_loglik",
    "goodness_of_fit",
    "holm",
    "match_conditions",
    "quad_features",
    "read_contours",
    "read_kpi_table",
    "resample",
    "stouffer",
    "toe_radius",
    "variance_ratio",
    "vocabulary",
    "welch",
    "welch_slope",
    "wls_slope",
]
