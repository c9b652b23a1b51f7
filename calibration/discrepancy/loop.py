"""``jaxdem discrepancy CONFIG.toml -o DIR``: the whole loop on the real simulator.

Measured data (a CSV, or made by running the simulator with hidden factors), diagnosis at the
calibrated base, attribution among the candidate extensions (:func:`~.attribution.attribute`
through :class:`~.simulator.RigSimulator`), and, when the verdict is ``explained``, the extended
model: ``DIR/extended_params.toml`` and fresh replicates of the extended and of the baseline
model at every condition (the ``gain`` tables). The config (see
``calibration/data/discrepancy_tiny.toml``) is checked in full before any compute::

    scenario = "tiny"                 # a shipped name or a path (relative to this file)
    material = "pellet"
    heights = [0.15, 0.3]             # every condition [m]
    calibration = [0.15]              # fitted; the others are held out
    kpis = ["t_d", "m_h"]             # default t_d, m_h, H_c, phi_h
    end_time = 0.9                    # s; default the scenario's
    seed = 0
    candidates = ["air_drag"]         # extension names; default every non-decoy
    ranges = {drag_cd = [0.0, 3.0]}   # a candidate factor's fitted range (within its own)
    base = {mu_s_PP = 0.57}           # calibrated base parameters, or a report.json path
    measurement_sd = {t_d = 0.0}      # per kpi, the lab's measurement noise SD
    [refit]                           # base parameters re-fitted, with bounds
    mu_s_PP = [0.4, 0.7]
    [budget]                          # replicates per condition and emulator design
    emulator_levels = 3
    emulator_replicates = 2
    check_replicates = 2
    diagnosis_replicates = 2
    gain_replicates = 3
    batch_size = 32
    [synthetic]                       # or: measured = "M.csv"
    hidden = {drag_cd = 2.0}
    replicates = 3
    seed = 7
"""

from __future__ import annotations

import json
import math
import time
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from experiments import extensions as ext
from experiments.kpis import registry
from experiments.materials import MATERIALS
from experiments.measured import hkey

from .attribution import Attribution, Candidate, Condition, Param, attribute
from .data import KPIRecord, KPITable, read_kpi_table
from .emulator import design_points
from .simulator import DEFAULT_KPIS, RigSimulator

# fitted ranges of the candidate factors where the extension's own range is far wider than
# a quadratic emulator can follow; the shape factors (v_ref, asperity_len) stay at their
# neutral values unless ``ranges`` names them
DEFAULT_RANGES: dict[str, tuple[float, float]] = {
    "k_e": (0.0, 0.5), "asperity_amp": (0.0, 0.5), "valve_t": (0.0, 0.2),
    "drag_cd": (0.0, 3.0), "hopper_dx": (-0.02, 0.02)}
SHAPE_FACTORS = ("v_ref", "asperity_len")
BUDGET = dict(emulator_levels=3, emulator_replicates=3, check_replicates=4,
              diagnosis_replicates=3, gain_replicates=4, batch_size=32, draws=999)
TOP_KEYS = {"scenario", "material", "heights", "calibration", "kpis", "end_time", "seed",
            "candidates", "ranges", "base", "refit", "budget", "measured", "synthetic",
            "measurement_sd", "alpha", "alpha_fit"}


class ConfigError(ValueError):
    """A bad loop config; the message names the file, the key and the value."""


@dataclass(frozen=True)
class Synthetic:
    hidden: dict[str, float]
    replicates: int
    seed: int


@dataclass
class LoopConfig:
    path: str
    scenario: Any  # experiments.scenario.Scenario
    material: str
    heights: list[float]
    calibration: list[float]
    kpis: list[str]
    end_time: float | None
    seed: int
    base: dict[str, float]  # the calibrated base parameters given
    refit: list[Param]  # base parameters re-fitted (default: the calibrated value)
    candidates: list[Candidate]
    budget: dict[str, int]
    measured: KPITable | None
    synthetic: Synthetic | None
    measurement_sd: dict[str, float]
    alpha: float = 0.05
    alpha_fit: float = 0.01

    @property
    def conditions(self) -> list[Condition]:
        return [Condition(self.material, h) for h in self.heights]

    def plan(self) -> dict[str, int]:
        """Members each stage runs (before reruns of failed members)."""
        b, nh = self.budget, len(self.heights)
        lv, r = b["emulator_levels"], b["emulator_replicates"]
        nb = len(self.refit)
        out = dict(measured=nh * self.synthetic.replicates if self.synthetic else 0,
                   diagnosis=2 * nh * b["diagnosis_replicates"],
                   emulator_baseline=len(design_points(nb, lv)) * nh * r,
                   checks=(1 + len(self.candidates)) * nh * b["check_replicates"],
                   emulator_candidates=sum(len(design_points(nb + len(c.params), lv)) * nh * r
                                           for c in self.candidates),
                   gain=2 * nh * b["gain_replicates"])
        out["total"] = sum(out.values())
        return out


def _err(path: str, key: str, value: Any, why: str) -> ConfigError:
    return ConfigError(f"{path}: {key} = {value!r}: {why}")


def _number(path: str, key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _err(path, key, v, "must be a finite number")
    return float(v)


def _int(path: str, key: str, v: Any, low: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise _err(path, key, v, f"must be an integer >= {low}")
    return int(v)


def _table(path: str, key: str, v: Any) -> dict:
    if not isinstance(v, dict):
        raise _err(path, key, v, "must be a table")
    return v


def _pair(path: str, key: str, v: Any) -> tuple[float, float]:
    if not (isinstance(v, list) and len(v) == 2):
        raise _err(path, key, v, "must be [low, high]")
    lo, hi = (_number(path, key, x) for x in v)
    if not lo < hi:
        raise _err(path, key, v, "low must be below high")
    return lo, hi


def _params(path: str, key: str, values: Mapping[str, Any]) -> dict[str, float]:
    """Parameter values checked by name and range (``check_parameters``)."""
    from experiments.scenario import ScenarioError, check_parameters

    try:
        full = check_parameters(dict(values), key)
    except ScenarioError as err:
        raise ConfigError(f"{path}: {err}") from None
    return {k: full[k] for k in values}


def base_from_report(path: Path, material: str, where: str) -> dict[str, float]:
    """The calibrated parameters of a ``jaxdem calibrate`` report.json: per step of
    ``material`` its optimum (``table9.parameters``) and fixed factors, later steps last."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise _err(where, "base", str(path), f"cannot read a calibrate report.json ({err})"
                   ) from None
    steps = [s for s in doc.get("steps", []) if isinstance(s, dict)
             and s.get("material") == material] if isinstance(doc, dict) else []
    if not steps:
        raise _err(where, "base", str(path), f"no calibration step for material {material!r} "
                   "(expected steps[].table9.parameters)")
    out: dict[str, float] = {}
    for s in steps:
        t9 = s.get("table9") or {}
        out.update({k: float(v) for k, v in (t9.get("fixed") or {}).items()})
        out.update({k: float(v) for k, v in (t9.get("parameters") or {}).items()})
    return out


def load_config(path: str | Path) -> LoopConfig:
    """Parse and check a loop config (no simulation). Raises ConfigError naming the key."""
    from experiments.scenario import ScenarioError, check_H, check_parameters, resolve

    p = Path(path)
    where = str(p)
    try:
        doc = tomllib.loads(p.read_text())
    except OSError as err:
        raise ConfigError(f"{where}: cannot read the config ({err})") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{where}: not TOML: {err}") from None
    unknown = sorted(set(doc) - TOP_KEYS)
    if unknown:
        raise _err(where, unknown[0], doc[unknown[0]],
                   f"unknown key (known: {', '.join(sorted(TOP_KEYS))})")

    def rel(v: str) -> str:
        q = Path(v)
        return str(q if q.is_absolute() or not (p.parent / q).exists() else p.parent / q)

    scn_name = doc.get("scenario")
    if not isinstance(scn_name, str):
        raise _err(where, "scenario", scn_name, "give a scenario name or TOML path")
    try:
        scn = resolve(rel(scn_name) if scn_name.endswith(".toml") else scn_name)
    except (ScenarioError, OSError) as err:
        raise _err(where, "scenario", scn_name, str(err)) from None
    material = doc.get("material")
    if material not in MATERIALS:
        raise _err(where, "material", material, f"must be one of {MATERIALS}")
    heights = doc.get("heights")
    if not isinstance(heights, list) or not heights:
        raise _err(where, "heights", heights, "give a list of drop heights [m]")
    hs = [_number(where, f"heights[{i}]", h) for i, h in enumerate(heights)]
    for i, h in enumerate(hs):
        try:
            check_H(h, scn.rig, f"heights[{i}]")
        except ScenarioError as err:
            raise ConfigError(f"{where}: {err}") from None
    if len({hkey(h) for h in hs}) != len(hs):
        raise _err(where, "heights", heights, "a height repeats")
    cal = doc.get("calibration")
    if not isinstance(cal, list) or not cal:
        raise _err(where, "calibration", cal, "give the calibration heights (a list)")
    cal = [_number(where, f"calibration[{i}]", h) for i, h in enumerate(cal)]
    for i, h in enumerate(cal):
        if hkey(h) not in {hkey(x) for x in hs}:
            raise _err(where, f"calibration[{i}]", h, f"not one of heights {hs}")
    kpis = doc.get("kpis", list(DEFAULT_KPIS))
    scalar = [k.name for k in registry.scalar_kpis() if k.reference is None]
    if not isinstance(kpis, list) or not kpis:
        raise _err(where, "kpis", kpis, "give a list of KPI names")
    kpis = [registry.canonical(k) or k if isinstance(k, str) else k for k in kpis]
    for i, k in enumerate(kpis):
        if k not in scalar:
            raise _err(where, f"kpis[{i}]", k, f"not a scalar KPI of a run (known: "
                       f"{', '.join(scalar)})")
    end_time = doc.get("end_time")
    if end_time is not None:
        end_time = _number(where, "end_time", end_time)
        if end_time <= scn.procedure.t_open:
            raise _err(where, "end_time", end_time, f"must exceed the valve opening time "
                       f"t_open = {scn.procedure.t_open:g} s")
    seed = _int(where, "seed", doc.get("seed", 0), 0)
    alpha = _number(where, "alpha", doc.get("alpha", 0.05))
    alpha_fit = _number(where, "alpha_fit", doc.get("alpha_fit", 0.01))
    for k, a in (("alpha", alpha), ("alpha_fit", alpha_fit)):
        if not 0.0 < a < 1.0:
            raise _err(where, k, a, "must lie in (0, 1)")

    # calibrated base and the re-fitted part of it
    base_doc = doc.get("base", {})
    if isinstance(base_doc, str):
        base_doc = base_from_report(Path(rel(base_doc)), material, where)
    base = _params(where, "base", _table(where, "base", base_doc))
    if any(k in ext.factor_params() for k in base):
        k = next(k for k in base if k in ext.factor_params())
        raise _err(where, f"base.{k}", base[k], "an extension factor is not a base "
                   "parameter (the candidates switch the extensions on)")
    full = check_parameters(base, "base")
    refit = []
    for k, v in _table(where, "refit", doc.get("refit", {})).items():
        lo, hi = _pair(where, f"refit.{k}", v)
        if k in ext.factor_params():
            raise _err(where, f"refit.{k}", v, "an extension factor cannot be re-fitted as a "
                       "base parameter")
        _params(where, "refit", {k: lo})
        _params(where, "refit", {k: hi})
        if not lo <= full[k] <= hi:
            raise _err(where, f"refit.{k}", v, f"must contain the calibrated value "
                       f"{full[k]:g}")
        refit.append(Param(k, lo, hi, float(full[k])))
    if not refit:
        raise _err(where, "refit", doc.get("refit"), "re-fit at least one base parameter "
                   "(the baseline a candidate is compared with)")

    # candidates and their fitted ranges
    table = ext.extensions()
    names = doc.get("candidates", [e.name for e in table.values() if not e.decoy])
    if not isinstance(names, list) or not names:
        raise _err(where, "candidates", names, "give a list of extension names")
    for i, n in enumerate(names):
        if n not in table:
            raise _err(where, f"candidates[{i}]", n, f"unknown extension (known: "
                       f"{', '.join(e for e in table if not table[e].decoy)})")
        if table[n].decoy:
            raise _err(where, f"candidates[{i}]", n, "is a decoy, not a candidate cause")
    if len(set(names)) != len(names):
        raise _err(where, "candidates", names, "a candidate repeats")
    ranges = _table(where, "ranges", doc.get("ranges", {}))
    own = {p.name: e.name for n in names for e in [table[n]] for p in e.params}
    for k, v in ranges.items():
        if k not in own:
            raise _err(where, f"ranges.{k}", v, f"not a factor of the candidates "
                       f"({', '.join(own)})")
    candidates = []
    for n in names:
        e = table[n]
        ps = []
        for q in e.params:
            if q.name not in ranges and (q.name in SHAPE_FACTORS or q.name not in
                                         DEFAULT_RANGES):
                continue
            lo, hi = (_pair(where, f"ranges.{q.name}", ranges[q.name]) if q.name in ranges
                      else DEFAULT_RANGES[q.name])
            for x in (lo, hi):
                try:
                    q.check(x, f"ranges.{q.name}")
                except ValueError as err:
                    raise ConfigError(f"{where}: {err} ({n}'s range {q.low:g} .. {q.high:g})"
                                      ) from None
            if not lo <= q.default <= hi:
                raise _err(where, f"ranges.{q.name}", [lo, hi], f"must contain the neutral "
                           f"value {q.default:g} (the extension switched off)")
            ps.append(Param(q.name, lo, hi, q.default))
        candidates.append(Candidate(n, tuple(ps)))

    budget = dict(BUDGET)
    for k, v in _table(where, "budget", doc.get("budget", {})).items():
        if k not in BUDGET:
            raise _err(where, f"budget.{k}", v, f"unknown key (known: {', '.join(BUDGET)})")
        low = dict(emulator_levels=3, batch_size=1, draws=99).get(k, 2)
        budget[k] = _int(where, f"budget.{k}", v, low)
    msd = {}
    for k, v in _table(where, "measurement_sd", doc.get("measurement_sd", {})).items():
        if k not in kpis:
            raise _err(where, f"measurement_sd.{k}", v, f"not one of kpis {kpis}")
        msd[k] = _number(where, f"measurement_sd.{k}", v)
        if msd[k] < 0:
            raise _err(where, f"measurement_sd.{k}", v, "must be >= 0")

    # the measured data: a CSV, or the simulator with hidden factors
    if ("measured" in doc) == ("synthetic" in doc):
        raise _err(where, "measured", doc.get("measured"), "give exactly one of measured = "
                   "'M.csv' and a [synthetic] table")
    measured = synthetic = None
    if "measured" in doc:
        measured = _measured(where, rel(str(doc["measured"])), material, hs, cal, kpis)
    else:
        s = _table(where, "synthetic", doc["synthetic"])
        bad = sorted(set(s) - {"hidden", "replicates", "seed"})
        if bad:
            raise _err(where, f"synthetic.{bad[0]}", s[bad[0]], "unknown key (known: hidden, "
                       "replicates, seed)")
        hidden = _params(where, "synthetic.hidden", _table(where, "synthetic.hidden",
                                                             s.get("hidden", {})))
        synthetic = Synthetic(hidden, _int(where, "synthetic.replicates",
                                           s.get("replicates", 3), 2),
                              _int(where, "synthetic.seed", s.get("seed", seed + 1), 0))
    return LoopConfig(where, scn, material, hs, cal, kpis, end_time, seed, base, refit,
                      candidates, budget, measured, synthetic, msd, alpha, alpha_fit)


def _measured(where: str, path: str, material: str, heights: list[float], cal: list[float],
              kpis: list[str]) -> KPITable:
    try:
        t = read_kpi_table(path)
    except (OSError, ValueError) as err:
        raise _err(where, "measured", path, str(err)) from None
    hk = {hkey(h) for h in heights}
    keep = [r for r in t.conditions if r.material == material and hkey(r.H) in hk
            and r.kpi in kpis]
    if not any(hkey(r.H) in {hkey(h) for h in cal} for r in keep):
        raise _err(where, "measured", path, f"no {material} row at the calibration heights "
                   f"{cal} for kpis {kpis}")
    small = [r for r in keep if r.n < 2]
    if small:
        raise _err(where, "measured", path, f"{small[0].where}: n = {small[0].n}; the loop "
                   "needs >= 2 repeats per condition (the spread is compared)")
    return KPITable(t.path, t.layout, keep)


# ---------------------------------------------------------------------------- the run


@dataclass
class LoopResult:
    attribution: Attribution
    gain: dict[str, Any] | None
    files: list[Path]
    cost: dict[str, Any]
    failures: list[dict[str, Any]] = field(default_factory=list)


def synthetic_table(values: Mapping[tuple, np.ndarray], seeds: Sequence[int] | None = None
                    ) -> tuple[KPITable, list[tuple]]:
    """Replicate values per (material, H, kpi) as a table and as CSV rows."""
    rows, conds = [], []
    for (mat, H, kpi), v in values.items():
        v = np.asarray(v, float)
        conds.append(KPIRecord(mat, H, kpi, float(v.mean()),
                               float(v.std(ddof=1)) if v.size > 1 else 0.0, int(v.size),
                               f"synthetic:{len(conds) + 1}", values=v))
        rows += [(mat, H, kpi, i + 1, float(x)) for i, x in enumerate(v)]
    return KPITable("synthetic", "replicate", conds), rows


def loop_simulator(cfg: LoopConfig, progress: bool = True) -> RigSimulator:
    """The loop's simulator: ``cfg``'s scenario, material, base, KPIs, end time and heights."""
    return RigSimulator(cfg.scenario, cfg.material, base=cfg.base, kpis=cfg.kpis,
                        end_time=cfg.end_time, heights=cfg.heights,
                        batch_size=cfg.budget["batch_size"], progress=progress)


def run_loop(cfg: LoopConfig, out: str | Path, *, progress: bool = True,
             plots: bool = True, sim: RigSimulator | None = None) -> LoopResult:
    """Run the loop of ``cfg`` and write ``out/report.md``, ``report.json``, ``measured.csv``
    (synthetic data) and, when explained, ``extended_params.toml``. ``sim``: a
    ``loop_simulator`` of a config that differs from ``cfg`` at most in its measured data (its
    runs that do not depend on the data are reused); the cost counts this loop's members."""
    from experiments.measured import write_replicate_table

    from .report import write_report

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    b = cfg.budget
    if sim is None:
        sim = loop_simulator(cfg, progress)
    elif (sim.material, tuple(sim.kpis), sim.end_time, list(sim.heights or [])) != (
            cfg.material, tuple(cfg.kpis), cfg.end_time, cfg.heights) or (
            sim.scenario.name != cfg.scenario.name or dict(sim.base) != cfg.base):
        raise ValueError(f"run_loop: the simulator given is not {cfg.path}'s (material, kpis, "
                         "end_time, heights, scenario and base must agree)")
    start = (sim.members, sim.batches, sim.seconds, sim.compile_seconds, len(sim.failures))
    files = []
    if cfg.synthetic is not None:
        s = cfg.synthetic
        vals = sim.run(dict(s.hidden), cfg.conditions, s.replicates, s.seed)
        measured, rows = synthetic_table(vals)
        files.append(write_replicate_table(out / "measured.csv", rows, [
            f"synthetic: {cfg.scenario.name} {cfg.material} with hidden {s.hidden}, "
            f"seed {s.seed}"]))
    else:
        measured = cfg.measured
    att = attribute(measured, sim, cfg.candidates, cfg.refit, calibration=cfg.calibration,
                    alpha=cfg.alpha, alpha_fit=cfg.alpha_fit,
                    measurement_sd=cfg.measurement_sd, levels=b["emulator_levels"],
                    replicates=b["emulator_replicates"],
                    check_replicates=b["check_replicates"],
                    diagnosis_replicates=b["diagnosis_replicates"], draws=b["draws"],
                    seed=cfg.seed)
    t_att = time.perf_counter() - t0
    gain = None
    if att.verdict["status"] == "explained":
        gain = _extend(cfg, att, sim, measured, out)
        files.append(out / "extended_params.toml")
    failures = sim.failures[start[4]:]
    cost = dict(wall_seconds=time.perf_counter() - t0, attribution_seconds=t_att,
                members=sim.members - start[0], batches=sim.batches - start[1],
                simulated_seconds=sim.seconds - start[2],
                compile_seconds=sim.compile_seconds - start[3], plan=cfg.plan(),
                failed_members=len(failures))
    md, js = write_report(att, out, plots=plots)
    _amend(md, js, cfg, att, gain, cost, failures)
    return LoopResult(att, gain, [md, js, *files], cost, failures)


def extended_parameters(cfg: LoopConfig, att: Attribution) -> dict[str, float]:
    """The base parameters with the re-fitted values, plus the named effect's factors."""
    v = att.verdict
    return {**cfg.base, **{k: float(d["value"]) for k, d in v["base"].items()},
            **{k: float(d["value"]) for k, d in v["params"].items()}}


def write_params_toml(path: Path, params: Mapping[str, float], comment: str) -> Path:
    """A ``[parameters]`` table that ``jaxdem experiment --params`` reads."""
    lines = [f"# {comment}", "[parameters]", *(f"{k} = {float(x)!r}"
                                                for k, x in params.items())]
    path.write_text("\n".join(lines) + "\n")
    return path


def _extend(cfg: LoopConfig, att: Attribution, sim: RigSimulator, measured: KPITable,
            out: Path) -> dict[str, Any]:
    """Fresh replicates of the extended and of the baseline (re-fitted base) model at every
    condition, each against the measured data: per condition bias, SD ratio and z, and the
    RMS of z over the held-out heights."""
    from .attribution import simulated_table
    from .diagnosis import diagnose

    extended = extended_parameters(cfg, att)
    write_params_toml(out / "extended_params.toml", extended,
                      f"base + {att.verdict['cause']} fitted by jaxdem discrepancy "
                      f"{cfg.path}")
    baseline = {**cfg.base, **{k: att.baseline.values[k] for k in (p.name
                                                                  for p in cfg.refit)}}
    r = cfg.budget["gain_replicates"]
    seeds = np.random.SeedSequence([cfg.seed, 4]).generate_state(2).tolist()
    held = {hkey(h) for h in att.heldout_heights}
    doc: dict[str, Any] = dict(att.gain or {}, extended_params=extended,
                               baseline_params=baseline, replicates=r)
    for label, params, s in (("before", baseline, seeds[0]), ("after", extended, seeds[1])):
        vals = sim.run(dict(params), cfg.conditions, r, int(s))
        diag = diagnose(measured, simulated_table(vals, measured.conditions, label))
        rows = [dict(material=d.material, H=d.H, kpi=d.kpi, bias=d.to_dict()["bias"],
                     sd_ratio=d.to_dict()["sd_ratio"], z=d.to_dict()["bias_z"],
                     held_out=hkey(d.H) in held, flagged=d.flagged) for d in diag.rows]
        z = [x["z"] for x in rows if x["held_out"] and math.isfinite(x["z"])]
        doc[label] = dict(rows=rows, flagged=len(diag.flagged),
                          heldout_rms_z=float(np.sqrt(np.mean(np.square(z)))) if z else None)
    return doc


def _amend(md: Path, js: Path, cfg: LoopConfig, att: Attribution, gain: dict | None,
           cost: dict, failures: list[dict]) -> None:
    from .report import finite
    from .table import fmt

    doc = json.loads(js.read_text())
    doc["gain"] = finite(gain)
    doc["loop"] = finite(dict(
        config=cfg.path, scenario=cfg.scenario.name, material=cfg.material,
        heights=cfg.heights, calibration=cfg.calibration, kpis=cfg.kpis,
        end_time=cfg.end_time, seed=cfg.seed, base=cfg.base,
        refit={p.name: [p.low, p.high] for p in cfg.refit},
        candidates={c.name: {p.name: [p.low, p.high] for p in c.params}
                    for c in cfg.candidates},
        budget=cfg.budget, synthetic=None if cfg.synthetic is None else dict(
            hidden=cfg.synthetic.hidden, replicates=cfg.synthetic.replicates,
            seed=cfg.synthetic.seed), cost=cost, failures=failures))
    js.write_text(json.dumps(doc, indent=1, allow_nan=False))
    L = ["", "## The loop", "",
         f"Config `{cfg.path}`: scenario `{cfg.scenario.name}`, {cfg.material}, H = "
         f"{', '.join(f'{h:g}' for h in cfg.heights)} m (calibration "
         f"{', '.join(f'{h:g}' for h in cfg.calibration)}), kpis {', '.join(cfg.kpis)}"
         + (f", measured data synthetic with hidden {cfg.synthetic.hidden}"
            if cfg.synthetic else "") + ".",
         f"Cost: {cost['members']} members in {cost['batches']} batches, "
         f"{cost['wall_seconds']:.0f} s wall ({cost['compile_seconds']:.0f} s compiling); "
         f"{len(failures)} failed member(s)" + (" (rerun with fresh seeds, listed in "
                                                 "report.json loop.failures)" if failures
                                                 else "") + "."]
    for f in failures:
        L.append(f"- failed: H = {f['H']:g}, seed {f['seed']}: {f['status']}: {f['message']}")
    if gain is not None:
        ps = ", ".join(f"{k} = {fmt(v)}" for k, v in gain["extended_params"].items())
        L += ["", "## Gain of the extended model", "",
              f"`extended_params.toml`: {ps}. "
              f"Fresh replicates ({gain['replicates']} per condition) of the baseline "
              "(re-fitted base) and of the extended model against the measured data; z is "
              "the Welch t of the bias.", "",
              "| material | H | kpi | held out | bias before | bias after | sd ratio before | "
              "sd ratio after | z before | z after |", "|---|---|---|---|---|---|---|---|---|---|"]
        for a, c in zip(gain["before"]["rows"], gain["after"]["rows"]):
            L.append(f"| {a['material']} | {a['H']:g} | {a['kpi']} | "
                     f"{'yes' if a['held_out'] else ''} | {fmt(a['bias'])} | {fmt(c['bias'])} | "
                     f"{fmt(a['sd_ratio'])} | {fmt(c['sd_ratio'])} | {fmt(a['z'])} | "
                     f"{fmt(c['z'])} |")
        hb, ha = gain["before"]["heldout_rms_z"], gain["after"]["heldout_rms_z"]
        L += ["", f"Held-out RMS z: {fmt(hb) if hb is not None else '-'} -> "
              f"{fmt(ha) if ha is not None else '-'}; flagged tests "
              f"{gain['before']['flagged']} -> {gain['after']['flagged']}."]
    md.write_text(md.read_text() + "\n".join(L) + "\n")


def plan_text(cfg: LoopConfig) -> str:
    """What the loop will run, in one line (printed before the compute starts)."""
    p = cfg.plan()
    parts = ", ".join(f"{k} {v}" for k, v in p.items() if k != "total" and v)
    return (f"jaxdem discrepancy {cfg.path}: {len(cfg.candidates)} candidate(s) "
            f"({', '.join(c.name for c in cfg.candidates)}), {p['total']} members ({parts}; "
            "the gain runs only when explained)")
