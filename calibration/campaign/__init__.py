"""Calibration campaigns on the simulator (issue 6): config, members and batches, executors
(local, sharded over local devices, Dask), the driver that runs, stores, fits, verifies and
refines on the simulator."""

from .config import (
    CampaignConfig,
    CampaignError,
    LabSpec,
    StepSpec,
    load_campaign,
    parse_campaign,
    with_refinement,
)
from .driver import CampaignResult, StepOutcome, run_campaign
from .executors import DaskExecutor, LocalExecutor, ScenarioRef, ShardedExecutor, make_executor
from .plan import (
    Batch,
    Member,
    design_members,
    pack,
    plan_fingerprint,
    refine_members,
    verify_members,
)
from .refinement import refine_step

__all__ = [
    "Batch", "CampaignConfig", "CampaignError", "CampaignResult", "DaskExecutor", "LabSpec",
    "LocalExecutor", "Member", "ScenarioRef", "ShardedExecutor", "StepOutcome", "StepSpec",
    "design_members", "load_campaign", "make_executor", "pack", "parse_campaign",
    "plan_fingerprint", "refine_members", "refine_step", "run_campaign", "verify_members",
    "with_refinement",
]
