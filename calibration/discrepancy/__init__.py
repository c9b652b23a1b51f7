"""Model discrepancy, diagnosis: where and how the simulation's KPIs differ from the lab's.

Numpy/scipy only (no JAX). Entry point :func:`diagnose`; the statistics are plain functions
(:mod:`.statistics`, :mod:`.contours`); :mod:`.report` writes ``report.md``/``report.json``;
``jaxdem discrepancy`` is in :mod:`.commands`.
"""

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
    "BiasTest",
    "ConditionRow",
    "ContourShape",
    "Diagnosis",
    "Finding",
    "KPIRecord",
    "KPITable",
    "Matched",
    "PooledRow",
    "PooledTest",
    "Profile",
    "SpreadTest",
    "TrendRow",
    "TrendTest",
    "brown_forsythe",
    "contour_shape",
    "diagnose",
    "holm",
    "match_conditions",
    "read_contours",
    "read_kpi_table",
    "stouffer",
    "toe_radius",
    "variance_ratio",
    "vocabulary",
    "welch",
    "welch_slope",
    "wls_slope",
]
