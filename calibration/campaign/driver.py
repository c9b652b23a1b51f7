"""The campaign: every step's simulations in batches, stored, fitted, optimised, verified.

Per step: (1) synthetic-lab and design members, packed into batches, run, committed to the
store batch by batch; failed members retried once with a remedy; (2) measured KPIs (lab
means, or the paper's measurements); (3) one RSM per KPI from all usable replicates;
(4) desirability optimisation with the solution set; (5) verification replicates at the
optimum at every height; (6) where the step asks for it, refinement on the simulator from
the optimum (``calibration.refine``). Later steps run with the earlier steps' desirability
optima fixed (not the refined points: a refinement reports, it does not re-plan).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from experiments.kpis.registry import contour_kpis

from ..optimise import OptimisationResult, optimise
from ..refine import RefinementResult
from ..rsm import RSMResult
from ..store import Record, Store
from .analysis import (
    fit_models,
    paper_measured,
    propagated_sigma,
    verification_rows,
)
from .config import CampaignConfig, CampaignError, StepSpec
from .executors import ScenarioRef, make_executor
from .plan import (
    Batch,
    Member,
    batch_capacity,
    design_members,
    pack,
    plan_fingerprint,
    verify_members,
)
from .refinement import check_refinement, refine_step


@dataclass
class StepOutcome:
    """Everything the report needs about one step."""

    spec: StepSpec
    measured: dict[float, dict[str, Any]]  # H -> {kpi: (mean, sd, n), 'contour': (x, h)}
    models: dict[str, RSMResult]
    excluded: dict[str, list[str]]  # kpi -> member keys left out of its fit (with reason)
    optimum: OptimisationResult
    fixed: dict[str, float]
    verification: list[dict[str, Any]]  # Table 10 rows
    identifiability: list[dict[str, Any]] = field(default_factory=list)
    failures: list[dict[str, Any]] = field(default_factory=list)
    desirabilities: list[dict[str, Any]] = field(default_factory=list)  # as used (U may grow)
    refinement: RefinementResult | None = None


@dataclass
class CampaignResult:
    config: CampaignConfig
    steps: list[StepOutcome]
    store: Store
    batches: list[dict[str, Any]]  # one per batch run by this invocation
    wall_seconds: float
    executor: str
    batch_size: int


def _log(msg: str) -> None:
    print(msg, flush=True)


# ---- pre-flight --------------------------------------------------------------------------
def preflight(cfg: CampaignConfig) -> int:
    """Checks that need the experiment (real runner): the scenario parses, every planned
    parameter set and height is accepted; returns the estimated bytes per member (0 if not
    known). Runs before any simulation, so bad input fails in seconds."""
    for s in cfg.steps:
        check_refinement(cfg, s)
    if not cfg.real_runner:
        return 0
    from experiments.scenario import ScenarioError, check_H, check_parameters

    try:
        scn = ScenarioRef(cfg.scenario, cfg.scenario_overrides).load()
        for i, s in enumerate(cfg.steps):
            for H in s.heights:
                check_H(H, scn.rig, f"steps.{s.name}.H/verify_H")
            for m in design_members(cfg, i, {}, {}):
                check_parameters(m.params, f"steps.{s.name}")
    except ScenarioError as err:
        raise CampaignError(str(err)) from None
    return member_bytes(scn, cfg.steps)


def member_bytes(scn, steps: Sequence[StepSpec]) -> int:
    """Largest per-member memory estimate over the steps (from the scenario alone)."""
    from experiments.memory import memory_estimate

    return max((memory_estimate(scn, s.material) for s in steps), default=0)


def check_memory(per_member: int, width: int, fraction: float) -> None:
    """Refuse, before any simulation, a batch that the estimate says cannot fit."""
    from jaxdem.setup.sizing import memory_shortfall

    short = memory_shortfall(per_member * width, fraction)
    if short is not None:
        raise CampaignError(f"memory: a batch of {width} at {per_member / 2**20:.1f} MiB per "
                            f"member: {short}; use a smaller scale or batch_size, or a larger "
                            "device")


def available_bytes() -> int:
    """Memory of the first device (GPU: XLA's limit; CPU: physical RAM or the stated host
    limit)."""
    from jaxdem.setup.sizing import device_memory

    return device_memory()[0]


# ---- running members ---------------------------------------------------------------------
class _Runner:
    """Runs phases of members through an executor into the store, with one retry each."""

    def __init__(self, cfg: CampaignConfig, store: Store, executor, size: int, bar, log):
        self.cfg, self.store, self.ex, self.size, self.bar, self.log = (
            cfg, store, executor, size, bar, log)
        self.batches: list[dict[str, Any]] = []

    def scenario_of(self, b: Batch) -> ScenarioRef:
        ov = {k: dict(v) for k, v in self.cfg.scenario_overrides.items()}
        rem = {key: val for table, key, val in b.overrides if table == "remedy"}
        if rem:
            ov["remedy"] = rem
        return ScenarioRef(self.cfg.scenario, ov)

    def _execute(self, batches: list[Batch], members_of: Callable[[Batch, list[dict]],
                                                                  list[Record]]) -> None:
        if not batches:
            return
        t0 = time.perf_counter()
        for n, (b, recs) in enumerate(self.ex.run(batches, self.scenario_of), 1):
            records = members_of(b, recs)
            wall = max((r["wall_seconds"] for r in recs), default=0.0)
            facts = next((r["batch"] for r in recs if r.get("batch")), {})
            shape = dict(width=facts.get("width", len(b)), growths=facts.get("growths", 0),
                         grown=facts.get("grown", []), compiles=facts.get("compiles", 0),
                         compile_seconds=facts.get("compile_seconds", 0.0),
                         cache_loads=facts.get("cache_loads", 0))
            self.store.commit(b.id, records, wall, b.label, stats=facts)
            nfail = sum(r.status.failed for r in records)
            self.batches.append(dict(id=b.id, label=b.label, size=len(b), wall_seconds=wall,
                                     failed=nfail, particles=sum(r.n_particles for r in records),
                                     steps=max((r.steps for r in records), default=0),
                                     **shape))
            if self.bar is not None:
                self.bar.update(len(b))
            what = "; ".join(", ".join(g) for g in shape["grown"])
            grew = f", buffers grew {shape['growths']}x ({what})" if shape["growths"] else ""
            self.log(f"  batch {n}/{len(batches)} [{b.label}] {len(b)} members (width "
                     f"{shape['width']}): {wall:.1f} s simulated-run wall, {nfail} failed, "
                     f"{shape['compiles']} step-program compiles "
                     f"({shape['compile_seconds']:.0f} s of compiling){grew} "
                     f"(elapsed {time.perf_counter() - t0:.0f} s)")

    def run(self, members: Sequence[Member], label: str) -> None:
        """First attempts (deterministic packing of the whole phase, so a resumed campaign
        redoes exactly the batches it lost), then one retry of each failure."""
        st = self.store
        fresh = {m.key for m in members
                 if (r := st.get(m.key)) is None or r.input_hash != m.input_hash}
        steps = {s.name: s for s in self.cfg.steps}
        heights = steps[members[0].step].heights if members else []
        todo = []
        for b in pack(members, self.size, label=label, heights=heights):
            left = tuple(m for m in b.members if m.key in fresh)
            if left:
                todo.append(b if len(left) == len(b) else
                            dataclasses.replace(b, members=left))
        if self.bar is not None:
            self.bar.update(len(members) - len(fresh))
        by_key = {m.key: m for m in members}

        def first(b: Batch, recs: list[dict]) -> list[Record]:
            out = []
            for m, r in zip(b.members, recs, strict=True):
                fail = r["status"].failed
                out.append(_record(m, r, b.id, attempts=1, final=not fail,
                                   reasons=[r["message"]] if fail else []))
            return out

        self._execute(todo, first)
        pending = [by_key[r.key] for r in (st.get(m.key) for m in members)
                   if r is not None and not r.final]
        if not pending:
            return
        groups: dict[tuple, list[Member]] = {}
        for m in pending:
            groups.setdefault(tuple(sorted(st.get(m.key).status.remedy.items())), []).append(m)
        self.log(f"  retrying {len(pending)} failed member(s): " + "; ".join(
            f"{m.key}: {st.get(m.key).message}" for m in pending))
        retry_batches = []
        for rem, ms in groups.items():
            ov = tuple(("remedy", k, float(v)) for k, v in rem)
            retry_batches += pack(ms, self.size, ov, f"{label} retry", heights)
        if self.bar is not None:
            self.bar.total += len(pending)
            self.bar.refresh()

        def second(b: Batch, recs: list[dict]) -> list[Record]:
            out = []
            rem = {k: v for _, k, v in b.overrides}
            for m, r in zip(b.members, recs, strict=True):
                prev = st.get(m.key)
                reasons = list(prev.reasons) + ([r["message"]] if r["status"].failed else [])
                out.append(_record(m, r, b.id, attempts=2, final=True, reasons=reasons,
                                   remedy=rem))
            return out

        self._execute(retry_batches, second)


def _record(m: Member, r: dict, batch: str, *, attempts: int, final: bool,
            reasons: list[str], remedy: dict | None = None) -> Record:
    return Record(key=m.key, step=m.step, kind=m.kind, run=m.run, replicate=m.replicate, H=m.H,
                  material=m.material, seed=m.seed, coded=np.asarray(m.coded, np.float64),
                  params=dict(m.params), input_hash=m.input_hash, scenario_hash=m.scenario_hash,
                  status=r["status"], message=r["message"], kpis=dict(r["kpis"]),
                  contour_x=r["contour_x"],
                  contour_h=r["contour_h"], attempts=attempts, reasons=reasons,
                  remedy=dict(remedy or {}), final=final, batch=batch,
                  wall_seconds=r["wall_seconds"], n_particles=r["n_particles"], steps=r["steps"],
                  state=r.get("state"))


# ---- one step's calibration ---------------------------------------------------------------
@dataclass
class StepCalibration:
    """What a step's design and lab records give: the measured KPIs, the fitted surfaces, the
    desirability optimum and (synthetic lab) the recovery of the hidden parameters."""

    measured: dict[float, dict[str, Any]]
    contours: dict[float, Any]
    models: dict[str, RSMResult]
    excluded: dict[str, list[str]]
    desirabilities: list
    optimum: OptimisationResult
    identifiability: list[dict[str, Any]]


def calibrate_step(cfg: CampaignConfig, spec: StepSpec, records: Sequence[Record]
                   ) -> StepCalibration:
    """Measured KPIs (lab means, or the paper's), one RSM per KPI from the design records,
    the desirability optimum, and the identifiability rows against the lab's hidden values.
    Pure: no simulation, so a resampling study can call it on any subset of records."""
    from ..synthetic_lab import identifiability, lab_measurements

    lab = [r for r in records if r.kind == "lab"]
    measured = (lab_measurements(lab, spec.kpi_names) if spec.lab is not None
                else paper_measured(spec))
    contours = {H: m["contour"] for H, m in measured.items() if "contour" in m}
    targets = {k: v[0] for k, v in measured.get(spec.H, {}).items() if k != "contour"}
    for k in contour_kpis(spec.kpi_names):
        targets[k] = 0.0
    at_h = measured.get(spec.H, {})
    rel_se = {k: v[1] / np.sqrt(v[2]) / abs(v[0]) for k, v in at_h.items()
              if k != "contour" and v[2] > 1 and v[0] != 0}
    des = spec.desirabilities(targets, rel_se)
    models, excluded = fit_models(spec, [r for r in records if r.kind == "design"],
                                  contours.get(spec.H))
    opt = optimise([m.surface() for m in models.values()], des, levels=spec.levels,
                   grid=cfg.grid)
    ident = []
    if spec.lab is not None:
        ident = identifiability(
            spec.lab.hidden, dict(zip(opt.parameters, opt.best_physical.tolist(), strict=True)),
            opt.solution_set.spread, {f.parameter: f.half_range for f in spec.levels.factors},
            sigma=dict(zip(spec.parameters, propagated_sigma(
                models, at_h, np.asarray(opt.best_coded)).tolist(), strict=True)))
    return StepCalibration(measured, contours, models, excluded, des, opt, ident)


# ---- the campaign ------------------------------------------------------------------------
def run_campaign(cfg: CampaignConfig, *, on_mismatch: str = "refuse",
                 executor: str | None = None, cluster: str | None = None,
                 batch_size: int | None = None, progress: bool | None = None,
                 log: Callable[[str], None] = _log) -> CampaignResult:
    """Run (or resume) a whole campaign; the store is ``cfg.output / 'campaign.h5'``."""
    t0 = time.perf_counter()
    progress = cfg.progress if progress is None else progress
    for s in cfg.steps:
        for k in contour_kpis(s.kpi_names) if s.lab is None else ():
            raise CampaignError(f"steps.{s.name}.kpis: {k} needs a measured contour, which only "
                                "the synthetic lab provides (the paper's is a figure)")
    per_member = preflight(cfg)
    kind = executor or cfg.executor
    cl = cluster if cluster is not None else cfg.cluster
    if cl and kind in ("auto", "local", "sharded"):
        kind = "dask"
    ex = make_executor(kind, cfg.runner, cfg.runner_options, cluster=cl,
                       workers=cfg.dask_workers, progress=progress,
                       store_state=cfg.store_final_state)
    try:
        size = batch_size or cfg.batch_size
        if per_member:
            check_memory(per_member, size or 1, cfg.memory_fraction)
        if not size:
            ndev = len(getattr(ex, "devices", [None]))
            size = batch_capacity(per_member, available_bytes() if per_member else 0,
                                  cfg.memory_fraction, cfg.max_batch_size) * ndev
        store = Store(cfg.output / "campaign.h5", plan_fingerprint(cfg), on_mismatch=on_mismatch)
        log(f"campaign {cfg.name!r}: executor {ex.name}, batches of <= {size} members"
            + (f" (estimate {per_member / 2**20:.1f} MiB per member)" if per_member else "")
            + f", store {store.path}")
        bar = None
        if progress:
            from tqdm.auto import tqdm

            total = sum(len(design_members(cfg, i, {}, {})) + len(s.heights) * s.verify_replicates
                        + (0 if s.refine is None else 2 * (s.refine.iterations * s.refine.replicates
                                                           + s.refine.fresh_replicates))
                        for i, s in enumerate(cfg.steps))
            bar = tqdm(total=total, unit="sim", desc="campaign", position=1, leave=True)
        runner = _Runner(cfg, store, ex, size, bar, log)
        outcomes = []
        fixed: dict[str, float] = {}
        truth: dict[str, float] = {}
        for i, spec in enumerate(cfg.steps):
            step_fixed = dict(fixed) if spec.fix_from_previous else {}
            log(f"step {spec.name!r} ({spec.material}, {len(spec.levels)} factors, H = "
                f"{spec.H:g} m)")
            members = design_members(cfg, i, step_fixed, truth)
            runner.run(members, f"{spec.name} design")
            recs = [store.get(m.key) for m in members]
            cal = calibrate_step(cfg, spec, recs)
            vm = verify_members(cfg, i, np.asarray(cal.optimum.best_physical), step_fixed)
            runner.run(vm, f"{spec.name} verify")
            vrec = [store.get(m.key) for m in vm]
            rows = verification_rows(spec, vrec, cal.measured, cal.contours)
            refined = None
            if spec.refine is not None:
                log(f"step {spec.name!r}: refinement on the simulator ({spec.refine.method})")
                refined = refine_step(cfg, i, cal, step_fixed, runner, log)
                # its members' failures are reported with the step's
                vrec += [r for r in (store.get(k) for k in refined.keys) if r is not None]
            failures = [dict(key=r.key, status=r.status.label, message=r.message,
                             attempts=r.attempts, reasons=r.reasons,
                             remedy=r.remedy, excluded=not r.usable)
                        for r in recs + vrec if r.reasons]
            opt = cal.optimum
            outcomes.append(StepOutcome(spec, cal.measured, cal.models, cal.excluded, opt,
                                        step_fixed, rows, cal.identifiability, failures,
                                        [dict(name=d.name, kind=d.kind, target=d.target, L=d.L,
                                              U=d.U, s=d.s, w=d.w) for d in cal.desirabilities],
                                        refined))
            fixed.update(zip(opt.parameters, opt.best_physical.tolist(), strict=True))
            if spec.lab is not None:
                truth.update(spec.lab.hidden)
        if bar is not None:
            bar.close()
    finally:
        ex.close()
    return CampaignResult(cfg, outcomes, store, runner.batches, time.perf_counter() - t0,
                          ex.name, size)
