"""Campaign config files (``calibration/data/campaign_*.toml``): validated before anything runs.

Every error names the key and the value (``CampaignError``). Paths are relative to the file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from experiments.materials import MATERIALS

from ..desirability import Desirability
from ..levels import Factor, Levels
from ..refine import RefineError, RefineSpec
from ..workflow import STEPS, load_step

REAL_RUNNER = "experiments.api:run_replicates"
EXECUTORS = ("auto", "local", "sharded", "dask")
DESIGNS = ("box-behnken", "factorial")
_TOP = {"name", "scenario", "replicates", "seed", "output", "executor", "cluster", "batch_size",
        "max_batch_size", "memory_fraction", "runner", "runner_options", "scenario_overrides",
        "steps", "store_final_state", "dask_workers", "progress", "grid"}
_STEP = {"name", "material", "config", "factors", "levels", "design", "center_points", "H",
         "verify_H", "verify_replicates", "kpis", "fixed", "select", "transforms", "measured",
         "synthetic", "fix_from_previous", "u_from_scatter", "refine"}
_LAB = {"hidden", "replicates", "seed"}


class CampaignError(ValueError):
    """A campaign config value is missing or invalid (the message names key and value)."""


def known_parameters() -> list[str]:
    """Factor names of ``calibration/data/{pellet,sinter,mixture}.toml``, the two fixed
    wall restitutions of the paper's Table 2 and the contact effects' parameters per pair
    (``k_e_PP``, ...) and the model extensions' factors (``asperity_amp``, ``valve_t``, ...;
    ``experiments.extensions``): the names ``experiments.api`` accepts."""
    from experiments.extensions import factor_params
    from experiments.scenario import effect_factors

    names: list[str] = []
    for s in STEPS:
        names += load_step(s).levels.parameters
    return [*names, "e_PW", "e_SW", *effect_factors(), *factor_params()]


def check_physical(name: str, value: float, where: str) -> float:
    """Restitution in (0, 1], friction >= 0, an effect parameter or a model extension's
    factor within its bounds, always finite."""
    from experiments.extensions import check_factor, factor_params
    from experiments.scenario import effect_factors

    if name in factor_params():
        try:
            return check_factor(name, value, f"{where}: {name}")
        except ValueError as err:
            raise CampaignError(str(err)) from None
    factors = effect_factors()
    if name in factors:
        from jaxdem.contact import registry

        effect, param, _ = factors[name]
        try:
            return registry.lookup("effect", effect, name).param(param, name).check(
                value, f"{where}: {name}")
        except ValueError as err:
            raise CampaignError(str(err)) from None
    v = float(value)
    if not math.isfinite(v):
        raise CampaignError(f"{where}: {name} = {value!r} is not a finite number")
    if name.startswith("e_") and not 0.0 < v <= 1.0:
        raise CampaignError(f"{where}: {name} = {value!r} is a restitution coefficient and "
                            "must be in (0, 1]")
    if name.startswith("mu_") and v < 0.0:
        raise CampaignError(f"{where}: {name} = {value!r} is a friction coefficient and "
                            "must be >= 0")
    return v


@dataclass(frozen=True)
class LabSpec:
    """The synthetic lab: "measured" KPIs are simulations at ``hidden`` (physical) parameters."""

    hidden: dict[str, float]
    replicates: int = 3
    seed: int = 9001


@dataclass(frozen=True)
class StepSpec:
    """One calibration step: a design over ``levels`` of one material at drop height ``H``."""

    name: str
    material: str
    levels: Levels
    kpis: list[dict[str, Any]]  # desirability mappings; target None = from the measurements
    H: float
    verify_H: list[float]
    verify_replicates: int
    design: str = "box-behnken"
    center_points: int | None = None
    fixed: dict[str, float] = field(default_factory=dict)
    fix_from_previous: bool = True
    select: str | None = "stepwise"
    transforms: dict[str, float] = field(default_factory=dict)
    measured: str = "paper"  # "paper" (experiments.measured) | "synthetic"
    lab: LabSpec | None = None
    u_from_scatter: float = 0.0  # U_k >= this x the relative SE of the measured mean
    refine: RefineSpec | None = None  # refinement on the simulator after verification

    def refine_bounds(self) -> dict[str, tuple[float, float]]:
        """Physical bounds of the refinement: the levels unless ``refine.bounds`` widens or
        narrows them."""
        out = {f.parameter: (float(f.low), float(f.high)) for f in self.levels.factors}
        if self.refine is not None:
            out.update(self.refine.bounds)
        return out

    @property
    def parameters(self) -> list[str]:
        return self.levels.parameters

    @property
    def kpi_names(self) -> list[str]:
        return [k["name"] for k in self.kpis]

    @property
    def heights(self) -> list[float]:
        """Calibration height first, then the other verification heights."""
        return [self.H] + [h for h in self.verify_H if not math.isclose(h, self.H)]

    def desirabilities(self, targets: Mapping[str, float],
                       rel_se: Mapping[str, float] | None = None) -> list[Desirability]:
        """Desirabilities with measured targets filled in; with ``u_from_scatter`` a target
        KPI's U is at least that multiple of the measured mean's relative standard error
        (a limit tighter than the measurement's own uncertainty would chase its noise)."""
        out = []
        for n, k in enumerate(self.kpis, 1):
            m = dict(k)
            if (self.u_from_scatter and rel_se and k["name"] in rel_se
                    and m.get("kind", "target") == "target"):
                m["U"] = max(float(m.get("U", 0.05)), self.u_from_scatter * rel_se[k["name"]])
            if m.get("kind", "target") == "target" and m.get("target") is None:
                if k["name"] not in targets:
                    raise CampaignError(f"steps.{self.name}.kpis[{n}]: no measured value of "
                                        f"{k['name']!r} at H = {self.H:g} m to target")
                m["target"] = targets[k["name"]]
            out.append(Desirability.from_mapping(m, row=n))
        return out


@dataclass(frozen=True)
class CampaignConfig:
    name: str
    path: Path | None
    scenario: str  # shipped name or absolute path
    scenario_hash: str
    replicates: int
    seed: int
    steps: list[StepSpec]
    output: Path
    executor: str = "auto"
    cluster: str | None = None
    dask_workers: int = 2
    batch_size: int = 0  # 0: from the memory estimate
    max_batch_size: int = 64
    memory_fraction: float = 0.5
    runner: str = REAL_RUNNER
    runner_options: dict[str, Any] = field(default_factory=dict)
    scenario_overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    store_final_state: bool = False  # keep each member's final particle state in the store
    progress: bool = True
    grid: int = 21
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def real_runner(self) -> bool:
        return self.runner == REAL_RUNNER


def _int(d: Mapping, key: str, where: str, default: int, lo: int = 1) -> int:
    v = d.get(key, default)
    if not isinstance(v, int) or isinstance(v, bool) or v < lo:
        raise CampaignError(f"{where}{key} = {v!r}: must be an integer >= {lo}")
    return v


def _float(d: Mapping, key: str, where: str, default: Any = ...) -> float:
    if key not in d:
        if default is ...:
            raise CampaignError(f"{where}{key}: missing")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise CampaignError(f"{where}{key} = {v!r}: must be a finite number")
    return float(v)


def _bool(d: Mapping, key: str, default: bool) -> bool:
    v = d.get(key, default)
    if not isinstance(v, bool):
        raise CampaignError(f"{key} = {v!r}: must be true or false")
    return v


def _unknown(d: Mapping, allowed: set[str], where: str) -> None:
    bad = sorted(set(d) - allowed)
    if bad:
        raise CampaignError(f"{where or 'campaign'}: unknown key(s) {bad} (known: "
                            f"{', '.join(sorted(allowed))})")


def scenario_file(scenario: str, base: Path) -> Path | None:
    """The scenario's TOML path: relative to the config, or a shipped name (None if absent)."""
    p = (base / scenario) if not Path(scenario).is_absolute() else Path(scenario)
    if p.is_file():
        return p.resolve()
    shipped = Path(__file__).resolve().parents[2] / "experiments" / "scenarios" / f"{scenario}.toml"
    return shipped if shipped.is_file() else None


def file_hash(path: Path | None, text: str = "") -> str:
    h = hashlib.sha256()
    h.update(path.read_bytes() if path is not None else text.encode())
    return h.hexdigest()[:16]


def _levels(m: Mapping, where: str, known: list[str]) -> Levels:
    base = None
    if "config" in m:
        try:
            base = load_step(m["config"])
        except (OSError, ValueError) as err:
            raise CampaignError(f"{where}config = {m['config']!r}: {err}") from None
    if "levels" in m:
        try:
            lv = Levels.from_records(m["levels"])
        except (ValueError, TypeError) as err:
            raise CampaignError(f"{where}levels: {err}") from None
    elif base is not None:
        lv = base.levels
    else:
        raise CampaignError(f"{where}: give 'levels' or a step 'config' (pellet, sinter, mixture)")
    if "factors" in m:  # a subset of the levels, by parameter or factor name
        by = {f.parameter: f for f in lv.factors} | {f.name: f for f in lv.factors}
        miss = [f for f in m["factors"] if f not in by]
        if miss:
            raise CampaignError(f"{where}factors: {miss} not among the levels' parameters "
                                f"{lv.parameters}")
        lv = Levels(tuple(by[f] for f in m["factors"]))
    for f in lv.factors:
        if f.parameter not in known:
            raise CampaignError(f"{where}levels: unknown parameter {f.parameter!r} (factor "
                                f"{f.name}; known: {', '.join(known)})")
        for lvl in ("low", "high"):
            check_physical(f.parameter, getattr(f, lvl), f"{where}levels.{f.name}.{lvl}")
    # Design columns are named x1.. within the campaign; the parameter keeps the physical name.
    return Levels(tuple(Factor(f"x{i + 1}", f.parameter, f.low, f.mid, f.high)
                        for i, f in enumerate(lv.factors)))


def _kpis(m: Mapping, where: str) -> list[dict[str, Any]]:
    from experiments.kpis import registry

    raw = m.get("kpis")
    if raw is None and "config" in m:
        raw = [dict(name=k.name, kind=k.kind, L=k.L, U=k.U, s=k.s, w=k.w,
                    **({"target": k.target} if k.kind == "target" else {}))
               for k in load_step(m["config"]).kpis]
        if m.get("measured", "paper") == "synthetic":  # targets come from the synthetic lab
            for k in raw:
                k.pop("target", None)
    if not raw:
        raise CampaignError(f"{where}kpis: give at least one KPI")
    out = []
    for n, k in enumerate(raw, 1):
        if not isinstance(k, Mapping) or "name" not in k:
            raise CampaignError(f"{where}kpis[{n}]: needs a 'name'")
        # a campaign fits the registry's scalar KPIs; those with a contour reference (the
        # MSE, eq. 3) it forms from the stored contour and the measured one
        name = registry.canonical(k["name"])
        if name is None or registry.get(name).kind != registry.SCALAR:
            raise CampaignError(f"{where}kpis[{n}].name = {k['name']!r}: unknown KPI (known: "
                                f"{', '.join(registry.scalar_names())})")
        d = dict(k, name=name)
        try:  # validate everything but a missing target now
            Desirability.from_mapping({**d, "target": d.get("target", 1.0)}, row=n)
        except ValueError as err:
            raise CampaignError(f"{where}{err}") from None
        out.append(d)
    return out


def _step(m: Mapping, n: int, known: list[str], replicates: int) -> StepSpec:
    name = str(m.get("name", f"step{n}"))
    where = f"steps.{name}."
    _unknown(m, _STEP, where.rstrip("."))
    material = m.get("material", name)
    if material not in MATERIALS:
        raise CampaignError(f"{where}material = {material!r}: must be one of {MATERIALS}")
    lv = _levels(m, where, known)
    H = _float(m, "H", where)
    if not H > 0:
        raise CampaignError(f"{where}H = {H!r}: the drop height must be > 0 m")
    vh = m.get("verify_H", [H])
    if not isinstance(vh, list) or not vh:
        raise CampaignError(f"{where}verify_H = {vh!r}: a non-empty list of heights [m]")
    vh = [_float({"h": h}, "h", f"{where}verify_H ") for h in vh]
    if any(h <= 0 for h in vh):
        raise CampaignError(f"{where}verify_H = {vh!r}: heights must be > 0 m")
    fixed = {}
    for k, v in dict(m.get("fixed", {})).items():
        if k not in known:
            raise CampaignError(f"{where}fixed.{k}: unknown parameter (known: {', '.join(known)})")
        fixed[k] = check_physical(k, v, f"{where}fixed")
    measured = m.get("measured", "paper")
    if measured not in ("paper", "synthetic"):
        raise CampaignError(f"{where}measured = {measured!r}: 'paper' or 'synthetic'")
    refine = _refine(m.get("refine"), where, lv) if "refine" in m else None
    lab = None
    if measured == "synthetic":
        s = m.get("synthetic")
        if not isinstance(s, Mapping) or "hidden" not in s:
            raise CampaignError(f"{where}synthetic.hidden: a synthetic lab needs the hidden "
                                "parameters (a table parameter = value)")
        _unknown(s, _LAB, f"{where}synthetic")
        hidden = {}
        for k, v in dict(s["hidden"]).items():
            if k not in known:
                raise CampaignError(f"{where}synthetic.hidden.{k}: unknown parameter (known: "
                                    f"{', '.join(known)})")
            hidden[k] = check_physical(k, v, f"{where}synthetic.hidden")
        for f in lv.factors:
            if f.parameter not in hidden:
                raise CampaignError(f"{where}synthetic.hidden: missing {f.parameter!r} (every "
                                    "calibrated factor needs a hidden value)")
            lo, hi = (f.low, f.high) if refine is None else refine.bounds.get(
                f.parameter, (f.low, f.high))
            if not min(lo, f.low) <= hidden[f.parameter] <= max(hi, f.high):
                raise CampaignError(f"{where}synthetic.hidden.{f.parameter} = "
                                    f"{hidden[f.parameter]!r} lies outside its levels "
                                    f"[{f.low:g}, {f.high:g}] and refinement bounds")
        lab = LabSpec(hidden, _int(s, "replicates", f"{where}synthetic.", 3),
                      _int(s, "seed", f"{where}synthetic.", 9001, lo=0))
    design = m.get("design", "box-behnken")
    if design not in DESIGNS:
        raise CampaignError(f"{where}design = {design!r}: one of {DESIGNS}")
    if design == "box-behnken" and not 3 <= len(lv) <= 7:
        raise CampaignError(f"{where}levels: Box-Behnken needs 3 to 7 factors, got {len(lv)}")
    if design == "factorial" and not 1 <= len(lv) <= 7:
        raise CampaignError(f"{where}levels: a factorial takes 1 to 7 factors, got {len(lv)}")
    select = m.get("select", "stepwise")
    if select not in ("stepwise", "backward", "aicc", "none"):
        raise CampaignError(f"{where}select = {select!r}: stepwise, backward, aicc or none")
    base_tr = load_step(m["config"]).transforms if "config" in m else {}
    return StepSpec(
        name=name, material=material, levels=lv, kpis=_kpis(m, where), H=H, verify_H=vh,
        verify_replicates=_int(m, "verify_replicates", where, replicates),
        center_points=(None if "center_points" not in m
                       else _int(m, "center_points", where, 3, lo=0)),
        fixed=fixed, fix_from_previous=bool(m.get("fix_from_previous", True)),
        select=None if select == "none" else select,
        transforms={**base_tr, **{k: float(v) for k, v in dict(m.get("transforms", {})).items()}},
        measured=measured, lab=lab, u_from_scatter=_float(m, "u_from_scatter", where, 0.0),
        design=design, refine=refine)


def _refine(m: Any, where: str, lv: Levels) -> RefineSpec:
    """A step's ``refine`` table: settings checked, bounds on the step's parameters only and
    physically valid."""
    if not isinstance(m, Mapping):
        raise CampaignError(f"{where}refine = {m!r}: a table (method, iterations, ...)")
    try:
        spec = RefineSpec.from_mapping(m, f"{where}refine")
    except RefineError as err:
        raise CampaignError(str(err)) from None
    for p, (lo, hi) in spec.bounds.items():
        if p not in lv.parameters:
            raise CampaignError(f"{where}refine.bounds.{p}: not a factor of this step "
                                f"({', '.join(lv.parameters)})")
        for v in (lo, hi):
            check_physical(p, v, f"{where}refine.bounds")
    return spec


def parse_campaign(raw: Mapping[str, Any], path: Path | None = None, *,
                   output: str | Path | None = None) -> CampaignConfig:
    base = path.parent if path is not None else Path.cwd()
    _unknown(raw, _TOP, "")
    if "scenario" not in raw:
        raise CampaignError("scenario: missing (a shipped name such as 'tiny' or a TOML path)")
    scn = str(raw["scenario"])
    spath = scenario_file(scn, base)
    if spath is None:
        raise CampaignError(f"scenario = {scn!r}: no such file (relative to {base}) and not a "
                            "shipped scenario name")
    reps = _int(raw, "replicates", "", 3)
    known = known_parameters()
    steps_raw = raw.get("steps")
    if not isinstance(steps_raw, list) or not steps_raw:
        raise CampaignError("steps: give at least one [[steps]] table")
    steps = [_step(s, n + 1, known, reps) for n, s in enumerate(steps_raw)]
    names = [s.name for s in steps]
    if len(set(names)) != len(names):
        raise CampaignError(f"steps: duplicate step names {names}")
    ex = raw.get("executor", "auto")
    if ex not in EXECUTORS:
        raise CampaignError(f"executor = {ex!r}: one of {EXECUTORS}")
    cluster = raw.get("cluster") or None
    if cluster is not None and ex in ("local", "sharded"):
        raise CampaignError(f"cluster = {cluster!r} needs executor = 'dask' (got {ex!r})")
    runner = str(raw.get("runner", REAL_RUNNER))
    if ":" not in runner:
        raise CampaignError(f"runner = {runner!r}: give 'module:function'")
    ov = {k: dict(v) for k, v in dict(raw.get("scenario_overrides", {})).items()}
    bad = sorted(set(ov) - {"procedure", "simulation"})
    if bad:
        raise CampaignError(f"scenario_overrides: unknown table(s) {bad} (procedure, simulation)")
    out = Path(output) if output is not None else (base / str(raw.get("output", "campaign_out")))
    mf = _float(raw, "memory_fraction", "", 0.5)
    if not 0 < mf <= 1:
        raise CampaignError(f"memory_fraction = {mf!r}: must be in (0, 1]")
    return CampaignConfig(
        name=str(raw.get("name", path.stem if path else "campaign")), path=path,
        scenario=str(spath), scenario_hash=file_hash(spath) + (
            "+" + hashlib.sha256(repr(sorted(ov.items())).encode()).hexdigest()[:8] if ov else ""),
        replicates=reps, seed=_int(raw, "seed", "", 0, lo=0), steps=steps, output=out,
        executor=ex, cluster=cluster, dask_workers=_int(raw, "dask_workers", "", 2),
        batch_size=_int(raw, "batch_size", "", 0, lo=0),
        max_batch_size=_int(raw, "max_batch_size", "", 64), memory_fraction=mf, runner=runner,
        runner_options=dict(raw.get("runner_options", {})), scenario_overrides=ov,
        store_final_state=_bool(raw, "store_final_state", False),
        progress=_bool(raw, "progress", True),
        grid=_int(raw, "grid", "", 21, lo=3), raw=dict(raw))


def with_refinement(cfg: CampaignConfig, method: str | None,
                    iterations: int | None = None) -> CampaignConfig:
    """The config with every step refined by ``method`` (the command line's ``--refine``;
    other settings from the step's ``refine`` table or the defaults); None: unchanged."""
    if method is None:
        return cfg
    steps = []
    for s in cfg.steps:
        base = s.refine or RefineSpec()
        kw = dict(method=method) | ({} if iterations is None else dict(iterations=iterations))
        try:
            steps.append(dataclasses.replace(s, refine=dataclasses.replace(base, **kw)))
        except RefineError as err:
            raise CampaignError(f"--refine: {err}") from None
    return dataclasses.replace(cfg, steps=steps)


def load_campaign(path: str | Path, **kw) -> CampaignConfig:
    p = Path(path)
    if not p.is_file():
        raise CampaignError(f"campaign config not found: {str(p)!r}")
    try:
        raw = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as err:
        raise CampaignError(f"{p}: not valid TOML: {err}") from None
    return parse_campaign(raw, p.resolve(), **kw)
