"""The paper's virtual experiment: hopper discharge + heap formation and its five KPIs.

Entry points: ``run_replicates`` / ``run_batch`` (``experiments.api``), the scenario files
(``experiments.scenario``), the rig (``experiments.rig``), the KPIs (``experiments.kpis``), the
lab side (``experiments.lab``) and the paper's data (``experiments.measured``).

The re-exports below are explicit but resolved on first use, so that ``jaxdem --help`` (which
imports ``experiments.commands``) does not import JAX.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "ReplicateResult": "experiments.replicate",
    "expand_runs": "experiments.api",
    "kpi_setup": "experiments.api",
    "run_batch": "experiments.api",
    "run_replicates": "experiments.api",
    "BenchScale": "experiments.kpis",
    "Box": "experiments.kpis",
    "Contour": "experiments.kpis",
    "DischargeSeries": "experiments.kpis",
    "HeapKPIs": "experiments.kpis",
    "HeapSnapshot": "experiments.kpis",
    "KPISetup": "experiments.kpis",
    "centre_height": "experiments.kpis",
    "compute_heap_kpis": "experiments.kpis",
    "contour_mse": "experiments.kpis",
    "discharge_time": "experiments.kpis",
    "heap_alpha_shape": "experiments.kpis",
    "heap_contour": "experiments.kpis",
    "mass_discharge_time": "experiments.kpis",
    "select_heap": "experiments.kpis",
    "contour_from_photo": "experiments.lab",
    "scan_porosity": "experiments.lab",
    "scan_volume": "experiments.lab",
    "KPIRecord": "experiments.measured",
    "load_measured": "experiments.measured",
    "load_paper_simulated": "experiments.measured",
    "lookup": "experiments.measured",
    "RunSpec": "experiments.procedure",
    "layered_fill": "experiments.procedure",
    "make_particles": "experiments.procedure",
    "BenchGeometry": "experiments.rig",
    "HopperGeometry": "experiments.rig",
    "Rig": "experiments.rig",
    "beverloo_outlet": "experiments.rig",
    "PAPER_PARAMETERS": "experiments.scenario",
    "Scenario": "experiments.scenario",
    "ScenarioError": "experiments.scenario",
    "load_scenario": "experiments.scenario",
    "resolve": "experiments.scenario",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'experiments' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
