"""Campaign members (one simulation each), their seeds, and their packing into batches."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from ..design import Design, box_behnken, full_factorial
from .config import CampaignConfig, StepSpec

KINDS = ("lab", "design", "verify", "refine")


@dataclass(frozen=True)
class Member:
    """One (run, replicate) simulation.

    kind: 'lab' (synthetic-lab measurement at the hidden parameters), 'design' (a design run),
    'verify' (at the calibrated optimum), 'refine' (a point of the refinement on the simulator,
    ``calibration.refine``). ``coded`` (k,) are the step's factors in coded units;
    ``params`` the full physical parameter set handed to the runner.
    """

    step: str
    kind: str
    run: int
    replicate: int
    H: float
    material: str
    seed: int
    coded: tuple[float, ...]
    params: dict[str, float] = field(hash=False)
    scenario_hash: str = ""

    @property
    def key(self) -> str:
        return f"{self.step}/{self.kind}/r{self.run:03d}/k{self.replicate}/H{self.H:.6g}"

    @property
    def input_hash(self) -> str:
        """Identity of the simulation itself: same hash, same physics and seed."""
        doc = json.dumps([self.material, round(self.H, 12), self.seed, self.scenario_hash,
                          sorted((k, round(v, 12)) for k, v in self.params.items())])
        return hashlib.sha256(doc.encode()).hexdigest()[:20]

    def to_dict(self) -> dict:
        return asdict(self)


def member_seed(base: int, step: int, kind: str, replicate: int, H: float,
                repeat: int = 0) -> int:
    """Seeds shared by all design runs of one replicate (common random numbers: run-to-run
    differences then come from the parameters, not from the fill); lab and verification
    replicates get their own streams so the 'measurement' never shares a fill with a run.
    ``repeat`` k > 0 marks the k-th repeat of a design point (the centre points): with one
    seed per replicate those would be the same simulation, adding copies to the pure error
    instead of information (and one jammed fill would exclude them all)."""
    ss = np.random.SeedSequence([base, step, KINDS.index(kind), replicate, round(H * 1e6)]
                                + ([repeat] if repeat else []))
    return int(ss.generate_state(1, np.uint32)[0] >> 1)


def step_design(spec: StepSpec) -> Design:
    if spec.design == "factorial":
        return full_factorial(len(spec.levels), 1 if spec.center_points is None
                              else spec.center_points, factors=spec.levels.names)
    return box_behnken(len(spec.levels), spec.center_points,
                       factors=spec.levels.names)


def _params(spec: StepSpec, physical: np.ndarray, fixed: dict[str, float]) -> dict[str, float]:
    return {**fixed, **spec.fixed, **{p: float(v) for p, v in
                                      zip(spec.parameters, physical, strict=True)}}


def design_members(cfg: CampaignConfig, i: int, fixed: dict[str, float],
                   truth: dict[str, float]) -> list[Member]:
    """Every (run, replicate) of step i's design, plus its synthetic-lab members.

    ``fixed``: earlier steps' calibrated parameters (the design runs use them); ``truth``:
    earlier steps' hidden parameters (the synthetic lab's world uses those instead)."""
    spec = cfg.steps[i]
    out = []
    if spec.lab is not None:
        hidden = spec.lab.hidden
        phys = np.array([hidden[p] for p in spec.parameters])
        coded = tuple(float(v) for v in spec.levels.to_coded(phys, bound=None)[0])
        lab_fixed = {**truth, **hidden}  # the lab's world: hidden truths throughout
        for H in spec.heights:
            for r in range(1, spec.lab.replicates + 1):
                out.append(Member(spec.name, "lab", 0, r, H, spec.material,
                                  member_seed(spec.lab.seed, i, "lab", r, H), coded,
                                  _params(spec, phys, lab_fixed), cfg.scenario_hash))
    d = step_design(spec)
    phys = spec.levels.to_physical(d.x)
    seen: dict[tuple, int] = {}
    for run, x, p in zip(d.runs, d.x, phys, strict=True):
        point = tuple(float(v) for v in x)
        repeat = seen[point] = seen.get(point, -1) + 1
        for r in range(1, cfg.replicates + 1):
            out.append(Member(spec.name, "design", int(run), r, spec.H, spec.material,
                              member_seed(cfg.seed, i, "design", r, spec.H, repeat),
                              tuple(float(v) for v in x), _params(spec, p, fixed),
                              cfg.scenario_hash))
    return out


def verify_members(cfg: CampaignConfig, i: int, best_physical: np.ndarray,
                   fixed: dict[str, float]) -> list[Member]:
    """Replicates at the calibrated optimum at every verification height."""
    spec = cfg.steps[i]
    coded = tuple(float(v) for v in spec.levels.to_coded(best_physical[None], bound=None)[0])
    return [Member(spec.name, "verify", 0, r, H, spec.material,
                   member_seed(cfg.seed, i, "verify", r, H), coded,
                   _params(spec, best_physical, fixed), cfg.scenario_hash)
            for H in spec.heights for r in range(1, spec.verify_replicates + 1)]


def refine_members(cfg: CampaignConfig, i: int, physical: np.ndarray, run: int, repeat: int,
                   replicates: int, fixed: dict[str, float]) -> list[Member]:
    """The replicates of one refinement point at the calibration height: run ``run`` (one
    per point), seeds from the stream ``repeat`` (points sharing it share their fills)."""
    spec = cfg.steps[i]
    coded = tuple(float(v) for v in spec.levels.to_coded(physical[None], bound=None)[0])
    return [Member(spec.name, "refine", run, r, spec.H, spec.material,
                   member_seed(cfg.seed, i, "refine", r, spec.H, repeat), coded,
                   _params(spec, physical, fixed), cfg.scenario_hash)
            for r in range(1, replicates + 1)]


def plan_fingerprint(cfg: CampaignConfig) -> dict:
    """What a store must agree with to be resumed: scenario, designs, replicates, seeds."""
    steps = []
    for s in cfg.steps:
        steps.append(dict(name=s.name, material=s.material, H=s.H, heights=s.heights,
                          levels=s.levels.to_records(), design=step_design(s).x.tolist(),
                          fixed=s.fixed, lab=None if s.lab is None else asdict(s.lab),
                          verify_replicates=s.verify_replicates))
    return dict(scenario_hash=cfg.scenario_hash, replicates=cfg.replicates, seed=cfg.seed,
                runner=cfg.runner, runner_options=cfg.runner_options, steps=steps)


# ---- batches -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Batch:
    """Members run as one vmapped call: one material, one set of scenario overrides."""

    members: tuple[Member, ...]
    overrides: tuple[tuple[str, str, float], ...] = ()  # remedy: (table, key, value)
    label: str = ""
    # the shape every batch of a campaign shares (one compiled program): members padded to
    # ``width`` (0: none) and the rig copies of all the step's heights
    width: int = 0
    heights: tuple[float, ...] = ()

    @property
    def id(self) -> str:
        doc = json.dumps([[m.key for m in self.members], list(self.overrides)])
        return hashlib.sha256(doc.encode()).hexdigest()[:12]

    @property
    def material(self) -> str:
        return self.members[0].material

    def __len__(self) -> int:
        return len(self.members)


def batch_capacity(member_bytes: int, available_bytes: int, fraction: float,
                   cap: int) -> int:
    """Members per batch that fit ``fraction`` of the device memory, at most ``cap``."""
    if member_bytes <= 0:
        return cap
    return max(1, min(cap, int(fraction * available_bytes // member_bytes)))


def pack(members: Sequence[Member], size: int, overrides=(), label: str = "",
         heights: Sequence[float] = ()) -> list[Batch]:
    """Members in order, in the fewest batches of at most ``size``, balanced (sizes differ by
    at most one) so no small tail batch pays a compile of its own for little work. Members of
    different materials never share a batch. Deterministic: the same list packs the same way,
    which is what lets a resumed campaign redo exactly the batch it lost. Every batch is
    padded to ``size`` members and builds the rig at every one of ``heights``, so that all
    batches of a material share one compiled program."""
    out: list[Batch] = []
    by_mat: dict[str, list[Member]] = {}
    for m in members:
        by_mat.setdefault(m.material, []).append(m)
    for group in by_mat.values():
        nb = math.ceil(len(group) / max(1, size))
        bounds = np.linspace(0, len(group), nb + 1).round().astype(int)
        out += [Batch(tuple(group[a:b]), tuple(overrides), label, size,
                      tuple(float(h) for h in heights))
                for a, b in itertools.pairwise(bounds) if b > a]
    return out
