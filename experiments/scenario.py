"""Scenario files (``experiments/scenarios/{full,mini,tiny}.toml``) -> rig + procedure settings.

Every value is validated here, before anything is built, with an error that names the key and
the value (``ScenarioError``). Paths in a scenario (size tables) are relative to its file.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from experiments.materials import MATERIALS
from experiments.rig import PARTS, BenchGeometry, HopperGeometry, Rig
from jaxdem.clumps import SizeDistribution, load_psd_csv
from jaxdem.setup.materials import Material
from jaxdem.setup.scenario import ScenarioError  # one error for every scenario file

SCENARIO_DIR = Path(__file__).with_name("scenarios")
# simulation.buffers: "estimate" sizes every member's buffers from the scenario alone
# (jaxdem.setup.sizing; one compiled program for all members and batches), "fit" from each batch's
# own packing (smaller buffers, a program per batch, growth as the heap forms)
BUFFERS = ("estimate", "fit")
# Factor names of calibration/data/{pellet,sinter,mixture}.toml plus the two fixed restitutions
# (Table 2); defaults: the paper's calibrated values (Table 9).
PAPER_PARAMETERS = {
    "e_PP": 0.1, "mu_r_PP": 0.08, "mu_s_PP": 0.57, "mu_r_PW": 0.15, "mu_s_PW": 0.86,
    "e_SS": 0.5, "mu_r_SS": 0.06, "mu_s_SS": 0.49, "mu_r_SW": 0.09, "mu_s_SW": 0.54,
    "e_PS": 0.1, "mu_r_PS": 0.28, "mu_s_PS": 0.34, "e_PW": 0.64, "e_SW": 0.40,
}


# The interactions the factors name (Fig. 2): particle pairs and particle-wall (every wall).
PAIR_CODES = ("PP", "SS", "PS", "PW", "SW")


def effect_factors() -> dict[str, tuple[str, str, str]]:
    """{factor name: (effect, parameter, pair code)} for every parameter of every registered
    contact effect (``jaxdem.contact.registry``): ``k_e_PP``, ``v_ref_SW``, ..., the names that
    ``[parameters]``, ``--params`` and campaign levels accept next to ``e_PP`` (an effect on
    wall contacts only has the PW and SW names)."""
    from jaxdem.contact import registry

    return {f"{p.name}_{code}": (e.name, p.name, code)
            for e in registry.entries("effect").values() for p in e.params
            for code in PAIR_CODES if code.endswith("W") or "pair" in e.kinds}


def selected_effects(params: dict[str, float]) -> list[str]:
    """The effects that ``params`` gives a value for (a given factor switches its effect on;
    its other parameters keep their neutral defaults)."""
    factors = effect_factors()
    return sorted({factors[k][0] for k in params if k in factors})


@dataclass(frozen=True)
class SizeSpec:
    """Sizes of one particle kind: a cumulative table or discrete classes (d_eq [m])."""

    table: SizeDistribution | None = None
    classes: tuple[np.ndarray, np.ndarray, str] | None = None  # diameters, fractions, basis

    @property
    def d_min(self) -> float:
        return float(self.table.diameters[0] if self.table else self.classes[0].min())

    @property
    def d_max(self) -> float:
        return float(self.table.diameters[-1] if self.table else self.classes[0].max())


@dataclass(frozen=True)
class ParticleSpec:
    """One particle kind: sizes, amount (mass [kg] or count), clump sphere count."""

    sizes: SizeSpec
    mass: float | None = None
    count: int | None = None
    n_spheres: int = 0  # 0: spheres (pellets); else the shipped template fit


@dataclass(frozen=True)
class Procedure:
    """Times [s] and the early-stop rule."""

    t_open: float
    end_time: float
    record_every: float = 0.01
    stop_ke_per_kg: float = 0.0  # 0: no early stop
    stop_hold: float = 0.2  # KE must stay below for this long
    # stop once every hopper is empty (for t_d only: the heap is not at rest yet)
    stop_when_empty: bool = False
    fill_gap: float = 0.05
    fill_bottom: float = 0.0  # the fill starts this far above the outlet [m]
    fill_slot: float = 1.1  # a clump's lattice slot / d_eq (its bounding sphere is ~1.6 d_eq)
    fill_retries: int = 8  # new orientations tried for a clump in conflict, per layer
    fill_porosity: dict[str, float] = field(default_factory=dict)  # for the level estimate


@dataclass(frozen=True)
class Scenario:
    name: str
    path: Path | None
    rig: Rig
    materials: dict[str, Material]
    particles: dict[str, ParticleSpec]  # pellet, sinter (mixture uses both)
    mixture_mass: float | None
    mixture_pellet_fraction: float
    H: float
    procedure: Procedure
    simulation: dict[str, Any]
    kpi: dict[str, Any]
    parameters: dict[str, float]
    raw: dict[str, Any] = field(repr=False, default_factory=dict)


# ---- helpers ---------------------------------------------------------------------------
def _get(d: dict, key: str, where: str, kind=float, default: Any = ..., check=None) -> Any:
    full = f"{where}.{key}"
    if key not in d:
        if default is ...:
            raise ScenarioError(f"{full}: missing")
        return default
    v = d[key]
    try:
        if kind is float:
            if isinstance(v, bool):
                raise TypeError
            v = float(v)
            if not math.isfinite(v):
                raise ScenarioError(f"{full} must be finite, got {d[key]!r}")
        elif kind is int:
            if isinstance(v, bool) or int(v) != v:
                raise TypeError
            v = int(v)
        elif kind == "pair":
            v = tuple(float(x) for x in v)
            if len(v) != 2 or not v[0] < v[1]:
                raise ScenarioError(f"{full} must be [lo, hi] with lo < hi, got {d[key]!r}")
        elif (kind is str and not isinstance(v, str)) or (kind is bool
                                                          and not isinstance(v, bool)):
            raise TypeError
    except (TypeError, ValueError) as err:
        if isinstance(err, ScenarioError):
            raise
        raise ScenarioError(f"{full} must be a {getattr(kind, '__name__', kind)}, "
                            f"got {d[key]!r}") from None
    if check is not None:
        ok, what = check
        if not ok(v):
            raise ScenarioError(f"{full} must be {what}, got {d[key]!r}")
    return v


POS = (lambda v: v > 0, "> 0")
NONNEG = (lambda v: v >= 0, ">= 0")


def _floor_half(v: Any, key: str) -> tuple[float, float]:
    try:
        out = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        out = ()
    if len(out) != 2 or not all(x > 0 for x in out):
        raise ScenarioError(f"{key} must be [half_x, half_y] > 0, got {v!r}")
    return out


def _table(d: dict, key: str, where: str) -> dict:
    v = d.get(key, {})
    if not isinstance(v, dict):
        raise ScenarioError(f"{where}.{key} must be a table, got {v!r}")
    return v


def _sizes(d: dict, where: str, base: Path) -> SizeSpec:
    if "psd" in d:
        path = (base / _get(d, "psd", where, str)).resolve()
        if not path.is_file():
            raise ScenarioError(f"{where}.psd: file not found: {str(path)!r}")
        try:
            table = load_psd_csv(path, basis=_get(d, "psd_basis", where, str, "mass"),
                                 scale=_get(d, "psd_scale", where, float, 1e-3, POS))
        except ValueError as err:
            raise ScenarioError(f"{where}.psd = {str(path)!r}: {err}") from None
        return SizeSpec(table=table)
    if "diameters" not in d:
        raise ScenarioError(f"{where}: give 'psd' (a table file) or 'diameters' + 'fractions'")
    diam = np.asarray(d["diameters"], float) * _get(d, "diameter_scale", where, float, 1e-3, POS)
    frac = np.asarray(d.get("fractions", []), float)
    if diam.ndim != 1 or diam.shape != frac.shape or diam.size == 0:
        raise ScenarioError(f"{where}.diameters and .fractions must be equal-length lists, got "
                            f"{d.get('diameters')!r} and {d.get('fractions')!r}")
    if np.any(~(diam > 0)):
        raise ScenarioError(f"{where}.diameters must be > 0, got {d['diameters']!r}")
    if np.any(frac < 0) or abs(frac.sum() - 1.0) > 1e-6:
        raise ScenarioError(f"{where}.fractions must be >= 0 and sum to 1, got "
                            f"{d['fractions']!r} (sum {frac.sum():.6g})")
    basis = _get(d, "basis", where, str, "mass")
    if basis not in ("mass", "count"):
        raise ScenarioError(f"{where}.basis must be 'mass' or 'count', got {basis!r}")
    return SizeSpec(classes=(diam, frac, basis))


def _particles(d: dict, where: str, base: Path, clumps: bool) -> ParticleSpec:
    mass = _get(d, "mass", where, float, None, POS)
    count = _get(d, "count", where, int, None, POS)
    if (mass is None) == (count is None):
        raise ScenarioError(f"{where}: give exactly one of 'mass' [kg] or 'count', got "
                            f"mass={d.get('mass')!r}, count={d.get('count')!r}")
    n = _get(d, "n_spheres", where, int, 44 if clumps else 0, POS if clumps else NONNEG)
    return ParticleSpec(_sizes(d, where, base), mass, count, n if clumps else 0)


def _material(name: str, d: dict) -> Material:
    w = f"materials.{name}"
    m = Material(name, _get(d, "density", w), _get(d, "youngs_modulus", w),
                 _get(d, "poisson_ratio", w))
    try:
        m.validate("materials")
    except ValueError as err:
        raise ScenarioError(str(err)) from None
    return m


def check_parameters(params: dict[str, Any], where: str = "parameters") -> dict[str, float]:
    """The full parameter set: paper defaults updated by ``params`` (factor names only).

    Factors of the model extensions (``experiments.extensions``: ``asperity_amp``,
    ``valve_t``, ``drag_cd``, ...) are kept as given; an alias (``k_e``, ``asperity_amp``)
    also sets the per-pair effect factors it names, over any per-pair value."""
    from experiments import extensions

    out = dict(PAPER_PARAMETERS)
    factors = effect_factors()
    ext = extensions.factor_params()
    for k, v in params.items():
        if k in ext:
            try:
                out[k] = extensions.check_factor(k, v, f"{where}.{k}")
            except ValueError as err:
                raise ScenarioError(str(err)) from None
            continue
        if k in factors:
            from jaxdem.contact import registry

            effect, name, _ = factors[k]
            try:
                out[k] = registry.lookup("effect", effect, k).param(name, k).check(
                    v, f"{where}.{k}")
            except ValueError as err:
                raise ScenarioError(str(err)) from None
            continue
        if k not in PAPER_PARAMETERS:
            raise ScenarioError(f"{where}.{k}: unknown parameter (known: "
                                f"{', '.join(PAPER_PARAMETERS)}, the contact effects' "
                                f"{', '.join(sorted(factors))}, and the model extensions' "
                                f"{', '.join(ext)})")
        out[k] = _get(params, k, where, float, check=NONNEG)
        if k.startswith("e_") and not 0.0 < out[k] <= 1.0:
            raise ScenarioError(f"{where}.{k} (restitution) must be in (0, 1], got {v!r}")
    out.update(extensions.expand(out))
    return out


def _check_law(sim: dict) -> None:
    """``simulation.tangential`` and ``simulation.effects`` name registry entries."""
    from jaxdem.contact import registry

    try:
        registry.lookup("tangential", sim.get("tangential", "liggghts"), "simulation.tangential")
        effects = sim.get("effects", [])
        if not isinstance(effects, list):
            raise ValueError(f"simulation.effects must be a list, got {effects!r}")
        for k, e in enumerate(effects):
            registry.choose_effect(e, f"simulation.effects[{k}]")
    except ValueError as err:
        raise ScenarioError(str(err)) from None


def check_H(H: float, rig: Rig, where: str = "procedure.H") -> float:
    """H (outlet above the plate top) must clear the plate, ledges and windows."""
    if not (isinstance(H, int | float) and math.isfinite(H)):
        raise ScenarioError(f"{where} must be a finite number, got {H!r}")
    b = rig.bench
    top = max(b.window_height, 0.0)
    if H <= top:
        raise ScenarioError(f"{where} = {H!r} m puts the outlet inside the heap rig: it must be "
                            f"above the plate and the window top (z = {top:.4g} m)")
    return float(H)


# ---- loading ---------------------------------------------------------------------------
def resolve(scenario: str | Path | Scenario) -> Scenario:
    """A parsed scenario from itself, a path, or a shipped name ('full', 'mini', 'tiny')."""
    if isinstance(scenario, Scenario):
        return scenario
    p = Path(scenario)
    if not p.suffix and not p.exists():
        p = SCENARIO_DIR / f"{scenario}.toml"
    return load_scenario(p)


def load_scenario(path: str | Path) -> Scenario:
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {str(path)!r} (shipped: "
                            f"{', '.join(p.stem for p in sorted(SCENARIO_DIR.glob('*.toml')))})")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{path}: not valid TOML: {err}") from None
    return parse_scenario(raw, path)


def parse_scenario(raw: dict[str, Any], path: Path | None = None) -> Scenario:
    base = path.parent if path else Path.cwd()
    rig_t = _table(raw, "rig", "")
    hop, bench = _table(rig_t, "hopper", "rig"), _table(rig_t, "bench", "rig")
    h = HopperGeometry(*(_get(hop, k, "rig.hopper", check=POS)
                         for k in ("half_bin", "half_outlet", "cone_height", "bin_height")))
    if not h.half_outlet < h.half_bin:
        raise ScenarioError(f"rig.hopper.half_outlet must be < half_bin, got "
                            f"{h.half_outlet!r} >= {h.half_bin!r}")
    w = "rig.bench"
    b = BenchGeometry(
        plate_x=_get(bench, "plate_x", w, "pair"),
        window_gap=_get(bench, "window_gap", w, check=POS),
        window_x=_get(bench, "window_x", w, "pair"),
        window_height=_get(bench, "window_height", w, check=POS),
        frame_width=_get(bench, "frame_width", w, float, 0.0, NONNEG),
        ledge_width=_get(bench, "ledge_width", w, float, 0.0, NONNEG),
        ledge_drop=_get(bench, "ledge_drop", w, float, 0.0, NONNEG),
        floor_z=_get(bench, "floor_z", w, check=(lambda v: v < 0, "< 0 (below the plate)")),
        floor_half=_floor_half(bench.get("floor_half", (0.5, 0.5)), f"{w}.floor_half"),
        container_height=_get(bench, "container_height", w, float, 0.0, NONNEG))
    if 2 * b.frame_width >= b.window_x[1] - b.window_x[0]:
        raise ScenarioError(f"{w}.frame_width = {b.frame_width!r} leaves no window pane")
    mats = {name: _material(name, d) for name, d in _table(raw, "materials", "").items()}
    for need in ("pellet", "sinter"):
        if need not in mats:
            raise ScenarioError(f"materials.{need}: missing")
    parts = dict.fromkeys(PARTS, "steel") | _table(rig_t, "materials", "rig")
    for part, m in parts.items():
        if part not in PARTS:
            raise ScenarioError(f"rig.materials.{part}: unknown part (parts: {', '.join(PARTS)})")
        if m not in mats or m in ("pellet", "sinter"):
            raise ScenarioError(f"rig.materials.{part} = {m!r} is not a wall material in "
                                f"[materials] ({', '.join(k for k in mats if k not in MATERIALS)})")
    rig = Rig(h, b, _get(hop, "axis_x", "rig.hopper", float, 0.0), parts)

    pt = _table(raw, "particles", "")
    particles = {k: _particles(_table(pt, k, "particles"), f"particles.{k}", base,
                               clumps=(k == "sinter")) for k in ("pellet", "sinter")}
    mix = _table(pt, "mixture", "particles")
    mix_mass = _get(mix, "mass", "particles.mixture", float, None, POS)
    frac = _get(mix, "pellet_fraction", "particles.mixture", float, 0.5,
                (lambda v: 0 < v < 1, "in (0, 1)"))
    pr = _table(raw, "procedure", "")
    proc = Procedure(
        t_open=_get(pr, "t_open", "procedure", check=POS),
        end_time=_get(pr, "end_time", "procedure", check=POS),
        record_every=_get(pr, "record_every", "procedure", float, 0.01, POS),
        stop_ke_per_kg=_get(pr, "stop_ke_per_kg", "procedure", float, 0.0, NONNEG),
        stop_hold=_get(pr, "stop_hold", "procedure", float, 0.2, NONNEG),
        stop_when_empty=_get(pr, "stop_when_empty", "procedure", bool, False),
        fill_gap=_get(pr, "fill_gap", "procedure", float, 0.05, NONNEG),
        fill_bottom=_get(pr, "fill_bottom", "procedure", float, 0.0, NONNEG),
        fill_slot=_get(pr, "fill_slot", "procedure", float, 1.1, POS),
        fill_retries=_get(pr, "fill_retries", "procedure", int, 8, NONNEG),
        fill_porosity={k: _get(_table(pr, "fill_porosity", "procedure"), k,
                               "procedure.fill_porosity", float, v,
                               (lambda x: 0 < x < 1, "in (0, 1)"))
                       for k, v in {"pellet": 0.38, "sinter": 0.45, "mixture": 0.40}.items()})
    if not proc.end_time > proc.t_open:
        raise ScenarioError(f"procedure.end_time = {proc.end_time!r} must exceed "
                            f"procedure.t_open = {proc.t_open!r}")
    H = check_H(_get(pr, "H", "procedure", float, 1.0), rig)
    sim = _table(raw, "simulation", "")
    kpi = _table(raw, "kpi", "")
    for k in kpi:
        if k not in ("contour_centre", "contour_width", "n_contour", "rest_speed",
                     "alpha_factor", "points_per_sphere", "mass_fraction"):
            raise ScenarioError(f"kpi.{k}: unknown key")
    for k in sim:
        if k not in ("dt", "dt_fraction", "integrator", "max_overlap", "dtype", "rolling_model",
                     "skin", "capacity_multiplier", "tangential", "effects", "buffers"):
            raise ScenarioError(f"simulation.{k}: unknown key")
    _check_law(sim)
    if sim.get("buffers", "estimate") not in BUFFERS:
        raise ScenarioError(f"simulation.buffers = {sim['buffers']!r}: must be one of "
                            f"{BUFFERS}")
    if "capacity_multiplier" in sim:
        _get(sim, "capacity_multiplier", "simulation", float,
             check=(lambda v: v >= 1, ">= 1"))
    params = check_parameters(_table(raw, "parameters", ""))
    return Scenario(name=str(raw.get("name", path.stem if path else "scenario")), path=path,
                    rig=rig, materials=mats, particles=particles, mixture_mass=mix_mass,
                    mixture_pellet_fraction=frac, H=H, procedure=proc, simulation=sim, kpi=kpi,
                    parameters=params, raw=raw)
