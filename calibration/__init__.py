"""Calibration toolkit: Box-Behnken and other designs, response surface models with
selection, transforms and full statistics, desirability optimisation, the paper's step-wise
workflow. Works from the results of any DEM code (CSV), independent of the simulator;
``refine`` refines an optimum on the simulator (or any runner of replicates)."""

from .aliasing import estimable
from .design import Design, box_behnken, central_composite, full_factorial, latin_hypercube
from .desirability import Desirability, overall
from .levels import Factor, Levels
from .ols import OLSFit, ols
from .optimise import OptimisationResult, SolutionSet, desirability_at, optimise
from .refine import RefineError, RefinementResult, RefineSpec, refine
from .rsm import AnovaRow, Prediction, RSMResult, fit_rsm
from .selection import Selection, select_terms
from .surface import QuadraticSurface
from .tables import Responses, Table, align_results, read_table
from .terms import full_quadratic, letter, model_matrix, parse_term, term_name
from .transforms import BoxCox, Transform, boxcox
from .workflow import StepConfig, fit_step, load_step, run_step, run_workflow

__all__ = [
    "AnovaRow",
    "BoxCox",
    "Design",
    "Desirability",
    "Factor",
    "Levels",
    "OLSFit",
    "OptimisationResult",
    "Prediction",
    "QuadraticSurface",
    "RSMResult",
    "RefineError",
    "RefineSpec",
    "RefinementResult",
    "Responses",
    "Selection",
    "SolutionSet",
    "StepConfig",
    "Table",
    "Transform",
    "align_results",
    "box_behnken",
    "boxcox",
    "central_composite",
    "desirability_at",
    "estimable",
    "fit_rsm",
    "fit_step",
    "full_factorial",
    "full_quadratic",
    "latin_hypercube",
    "letter",
    "load_step",
    "model_matrix",
    "ols",
    "optimise",
    "overall",
    "parse_term",
    "read_table",
    "refine",
    "run_step",
    "run_workflow",
    "select_terms",
    "term_name",
]
