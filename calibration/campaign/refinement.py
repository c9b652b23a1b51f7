"""A campaign step's refinement on the simulator (``calibration.refine``), wired to the store.

Every point's replicates are campaign members of kind 'refine' (stored, retried once, packed
into batches of the campaign's shape, so they reuse its compiled program); a resumed
campaign replays the same path from the store. The pathwise Jacobians (method 'gradient' or
'auto') run in this process on the simulator (``experiments.pathwise``).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence

import numpy as np

from ..refine import Evaluation, RefinementResult, refine
from .analysis import kpi_value
from .config import CampaignConfig, CampaignError, StepSpec
from .executors import ScenarioRef
from .plan import _params, refine_members


def check_refinement(cfg: CampaignConfig, spec: StepSpec) -> None:
    """Before any simulation: the method's needs (the real runner, smooth twins of the KPIs,
    a gradient path for every parameter)."""
    r = spec.refine
    if r is None or r.method == "spsa":
        return
    where = f"steps.{spec.name}.refine"
    if not cfg.real_runner:
        raise CampaignError(f"{where}.method = {r.method!r}: pathwise gradients need the "
                            f"simulator, not the runner {cfg.runner!r}; use 'spsa'")
    from experiments.pathwise import check_twins, parameter_tangents
    from experiments.scenario import ScenarioError

    try:
        check_twins(spec.kpi_names, f"{where}.method = {r.method!r}: steps.{spec.name}.kpis")
        scn = ScenarioRef(cfg.scenario, cfg.scenario_overrides).load()
        mid = np.array([(a + b) / 2 for a, b in spec.refine_bounds().values()])
        parameter_tangents(scn, scn.parameters | _params(spec, mid, {}), spec.parameters,
                           f"{where}: steps.{spec.name}.factors")
    except ScenarioError as err:
        raise CampaignError(str(err)) from None


def refine_step(cfg: CampaignConfig, i: int, cal, fixed: dict[str, float], runner,
                log: Callable[[str], None]) -> RefinementResult:
    """Refine step i from its desirability optimum (``cal``: the step's ``StepCalibration``)."""
    spec = cfg.steps[i]
    rs = spec.refine
    assert rs is not None
    store = runner.store
    counter = itertools.count(1)  # one run number per refinement point
    contour = cal.contours.get(spec.H)

    def evaluate(points: np.ndarray, label: str, repeat: int, replicates: int
                 ) -> list[Evaluation]:
        groups = [refine_members(cfg, i, np.asarray(p, float), next(counter), repeat,
                                 replicates, fixed) for p in points]
        runner.run([m for g in groups for m in g], f"{spec.name} {label}")
        out = []
        for p, g in zip(points, groups, strict=True):
            recs = [store.get(m.key) for m in g]
            kp = {k: np.array([kpi_value(r, k, contour) if r.usable else np.nan
                               for r in recs], float) for k in spec.kpi_names}
            out.append(Evaluation(np.asarray(p, float), kp, [m.seed for m in g],
                                  [m.key for m in g]))
        return out

    pathwise = None
    if rs.method != "spsa":
        from experiments.pathwise import smooth_jacobian

        scn = ScenarioRef(cfg.scenario, cfg.scenario_overrides).load()
        end = cfg.runner_options.get("end_time")

        def pathwise(physical: np.ndarray, seeds: Sequence[int]) -> dict[str, np.ndarray]:
            return smooth_jacobian(scn, spec.material, spec.H, _params(spec, physical, fixed),
                                   spec.parameters, seeds, end_time=end).jacobian

    opt = cal.optimum
    spread = opt.solution_set.spread
    return refine(spec.parameters, np.asarray(opt.best_physical, float), spec.refine_bounds(),
                  spec.kpi_names, cal.desirabilities, rs, evaluate, pathwise, step=spec.name,
                  predicted=opt.predicted,
                  solution_width={p: None if spread[p]["min"] is None else
                                  spread[p]["max"] - spread[p]["min"] for p in spread},
                  hidden=None if spec.lab is None else spec.lab.hidden, log=log)
