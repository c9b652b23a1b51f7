"""Scenario files (TOML) -> the Python API, validated before any compute.

Every table and key is checked against a schema; an unknown key, a wrong type or a bad value
raises ``ScenarioError`` naming the key (``walls[2].remove_at``) and the value. See
``docs/scenario.md`` for the format and ``examples/`` for files.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from jaxdem.contact import registry
from jaxdem.driver.observers import SERIES
from jaxdem.setup.build import SimConfig
from jaxdem.setup.fill import lattice_fill, sample_sizes
from jaxdem.setup.materials import Interaction, Material
from jaxdem.setup.particles import ParticleSet, pellets
from jaxdem.walls import primitives as pr
from jaxdem.walls.geometry import Wall


class ScenarioError(ValueError):
    """Invalid scenario input; the message names the key and the value."""


_SIM_KEYS = {"end_time", "dt", "force_dt", "integrator", "rolling_model", "gravity", "dtype",
             "skin", "max_overlap", "seed", "size_classes", "domain", "sink"}
_MAT_KEYS = {"name", "density", "youngs_modulus", "poisson_ratio"}
_INT_KEYS = {"materials", "restitution", "friction", "rolling_friction", "rolling_damping"}
_PART_KEYS = {"material", "positions", "radii", "velocities", "angular_velocities", "region",
              "count", "mass", "diameters", "fractions", "basis", "gap"}
_WALL_KEYS = {"name", "material", "mesh", "primitive", "params", "velocity", "move_from",
              "move_until", "remove_at"}
_OUT_KEYS = {"record_every", "snapshot_every", "series"}
_CONTACT_KEYS = {"tangential", "effects"}
PRIMITIVES = {"plate_z": pr.plate_z, "plate_y": pr.plate_y, "plate_x": pr.plate_x,
              "quad": pr.quad, "box": pr.box, "square_frustum": pr.square_frustum,
              "hopper": pr.hopper}


@dataclass
class Output:
    record_every: float = 0.01
    snapshot_every: float | None = None
    series: tuple[str, ...] = ("max_z", "kinetic_energy")


@dataclass
class Scenario:
    """A parsed scenario: everything ``build`` needs, plus a particle factory per seed."""

    materials: list[Material]
    interactions: dict[tuple[str, str], Interaction]
    walls: list[Wall]
    particle_specs: list[dict]
    config: SimConfig
    end_time: float
    seed: int
    output: Output
    source: dict = field(default_factory=dict)
    base_dir: str = "."

    def particles(self, seed: int) -> ParticleSet:
        """One member's particles; fills use ``seed`` (explicit lists ignore it)."""
        rng = np.random.default_rng(seed)
        sets = [_make_particles(spec, rng, self.materials) for spec in self.particle_specs]
        out = sets[0]
        for s in sets[1:]:
            out = out + s
        return out

    def members(self, replicates: int) -> tuple[list[ParticleSet], list[int]]:
        seeds = [self.seed + b for b in range(replicates)]
        return [self.particles(s) for s in seeds], seeds


def _check_keys(table: dict, allowed: set, where: str) -> None:
    if not isinstance(table, dict):
        raise ScenarioError(f"{where} must be a table, got {table!r}")
    for k in table:
        if k not in allowed:
            raise ScenarioError(f"{where}: unknown key {k!r} (allowed: {sorted(allowed)})")


def _num(table, key, where, default=None, positive=False, required=False):
    if key not in table:
        if required:
            raise ScenarioError(f"{where}.{key} is required")
        return default
    v = table[key]
    if isinstance(v, str) and v.lower() in ("inf", "infinity"):
        v = math.inf
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(f"{where}.{key} must be a number, got {v!r}")
    if positive and not v > 0:
        raise ScenarioError(f"{where}.{key} must be > 0, got {v!r}")
    return float(v)


def _vec(table, key, where, n=3, default=None):
    if key not in table:
        return default
    v = table[key]
    try:
        a = np.asarray(v, float)
    except (TypeError, ValueError):
        raise ScenarioError(f"{where}.{key} must be numbers, got {v!r}") from None
    if a.shape[-1:] != (n,) or not np.all(np.isfinite(a)):
        raise ScenarioError(f"{where}.{key} must be finite {n}-vectors, got {v!r}")
    return a


def _box(box, where: str) -> tuple:
    """A ``{lo, hi}`` table as ((lo), (hi)); lo < hi is checked by ``SimConfig.validate``."""
    _check_keys(box, {"lo", "hi"}, where)
    lo, hi = _vec(box, "lo", where), _vec(box, "hi", where)
    if lo is None or hi is None or lo.ndim != 1 or hi.ndim != 1:
        raise ScenarioError(f"{where} needs lo = [x, y, z] and hi = [x, y, z], got {box!r}")
    return tuple(lo.tolist()), tuple(hi.tolist())


def _sinks(sim: dict) -> tuple:
    """``simulation.sink``: one ``{lo, hi}`` table or a list of them."""
    raw = sim.get("sink", [])
    boxes = [raw] if isinstance(raw, dict) else raw
    if not isinstance(boxes, list):
        raise ScenarioError(f"simulation.sink must be a {{lo, hi}} table or a list of them, "
                            f"got {raw!r}")
    return tuple(_box(b, f"simulation.sink[{k}]") for k, b in enumerate(boxes))


def _enable_x64(sim: dict) -> None:
    """JAX x64 on, before any array is built, when the scenario asks for float64."""
    if sim.get("dtype") == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)


def load_scenario(path: str, overrides: dict | None = None, enable_x64: bool = False) -> Scenario:
    """Parse a scenario file; ``enable_x64`` as in ``parse_scenario``."""
    if not os.path.exists(path):
        raise ScenarioError(f"scenario file not found: {path!r}")
    with open(path, "rb") as f:
        try:
            data = tomllib.load(f)
        except tomllib.TOMLDecodeError as err:
            raise ScenarioError(f"{path}: not valid TOML: {err}") from None
    return parse_scenario(data, base_dir=os.path.dirname(os.path.abspath(path)),
                          overrides=overrides, enable_x64=enable_x64)


def parse_scenario(data: dict, base_dir: str = ".", overrides: dict | None = None,
                   enable_x64: bool = False) -> Scenario:
    """The validated scenario. enable_x64: turn JAX x64 on for the whole process when
    ``simulation.dtype = "float64"`` (the ``jaxdem`` command does; a library caller may want
    float32 elsewhere in its process, so it is off by default)."""
    _check_keys(data, {"simulation", "materials", "interactions", "particles", "walls",
                       "output", "contact"}, "scenario")
    tangential, effects = _contact(data.get("contact", {}))
    sim = dict(data.get("simulation", {}))
    sim.update(overrides or {})
    _check_keys(sim, _SIM_KEYS, "simulation")
    if enable_x64:
        _enable_x64(sim)
    end_time = _num(sim, "end_time", "simulation", positive=True, required=True)
    dt = sim.get("dt", "auto")
    if dt != "auto":
        dt = _num(sim, "dt", "simulation", positive=True)

    materials = []
    for k, m in enumerate(data.get("materials", [])):
        w = f"materials[{k}]"
        _check_keys(m, _MAT_KEYS, w)
        if "name" not in m:
            raise ScenarioError(f"{w}.name is required")
        mat = Material(str(m["name"]), _num(m, "density", w, required=True),
                       _num(m, "youngs_modulus", w, required=True),
                       _num(m, "poisson_ratio", w, required=True))
        try:
            mat.validate()
        except ValueError as err:
            raise ScenarioError(str(err)) from None
        materials.append(mat)
    if not materials:
        raise ScenarioError("materials: at least one material is required")
    names = {m.name for m in materials}

    interactions = {}
    for k, it in enumerate(data.get("interactions", [])):
        w = f"interactions[{k}]"
        _check_keys(it, _INT_KEYS | set(registry.entries("effect")), w)
        pair = it.get("materials")
        if not (isinstance(pair, list) and len(pair) == 2 and all(p in names for p in pair)):
            raise ScenarioError(f"{w}.materials must name two known materials, got {pair!r}")
        inter = Interaction(_num(it, "restitution", w, required=True),
                            _num(it, "friction", w, required=True),
                            _num(it, "rolling_friction", w, default=0.0),
                            _num(it, "rolling_damping", w, default=0.3),
                            effects={e: it[e] for e in registry.entries("effect") if e in it})
        for e in inter.effects:
            if e not in [c.name for c in effects]:
                raise ScenarioError(f"{w}.{e}: effect not selected in [contact] effects "
                                    f"(selected: {[c.name for c in effects]})")
        try:
            inter.validate(w)
        except ValueError as err:
            raise ScenarioError(str(err)) from None
        interactions[(pair[0], pair[1])] = inter

    specs = []
    for k, p in enumerate(data.get("particles", [])):
        w = f"particles[{k}]"
        _check_keys(p, _PART_KEYS, w)
        if p.get("material") not in names:
            raise ScenarioError(f"{w}.material: unknown material {p.get('material')!r}")
        specs.append(_validate_particles(p, w))
    if not specs:
        raise ScenarioError("particles: at least one [[particles]] table is required")

    walls = [_parse_wall(wd, f"walls[{k}]", names, base_dir)
             for k, wd in enumerate(data.get("walls", []))]

    out = data.get("output", {})
    _check_keys(out, _OUT_KEYS, "output")
    series = tuple(out.get("series", Output.series))
    for s in series:
        if s not in SERIES:
            raise ScenarioError(f"output.series: unknown series {s!r} (known: {tuple(SERIES)})")
    output = Output(_num(out, "record_every", "output", 0.01, positive=True),
                    _num(out, "snapshot_every", "output", None, positive=True), series)

    integrator = sim.get("integrator", "verlet")
    config = SimConfig(
        dt=dt, force_dt=bool(sim.get("force_dt", False)), integrator=integrator,
        rolling_model=sim.get("rolling_model", "C"),
        gravity=tuple(_vec(sim, "gravity", "simulation", default=np.array([0, 0, -9.81]))),
        skin=_num(sim, "skin", "simulation", None, positive=True),
        max_overlap=_num(sim, "max_overlap", "simulation", 0.1, positive=True),
        dtype=sim.get("dtype", "float32"), size_classes=sim.get("size_classes", "auto"),
        tangential=tangential, effects=effects,
        domain=_box(sim["domain"], "simulation.domain") if "domain" in sim else None,
        sinks=_sinks(sim))
    try:
        config.validate()
    except ValueError as err:
        raise ScenarioError(str(err)) from None
    return Scenario(materials, interactions, walls, specs, config, end_time,
                    int(sim.get("seed", 0)), output, source=data, base_dir=base_dir)


def _contact(table: dict) -> tuple[str, tuple]:
    """[contact]: the tangential law and the effects (``contact.registry``), checked."""
    _check_keys(table, _CONTACT_KEYS, "contact")
    try:
        tangential = registry.lookup("tangential", table.get("tangential", "liggghts"),
                                     "contact.tangential").name
        effects = table.get("effects", [])
        if not isinstance(effects, list):
            raise ValueError(f"contact.effects must be a list, got {effects!r}")
        chosen = tuple(registry.choose_effect(e, f"contact.effects[{k}]")
                       for k, e in enumerate(effects))
    except ValueError as err:
        raise ScenarioError(str(err)) from None
    return tangential, chosen


def _validate_particles(p: dict, where: str) -> dict:
    explicit = "positions" in p
    fill = "region" in p
    if explicit == fill:
        raise ScenarioError(f"{where}: give either positions (+ radii) or a region to fill")
    if explicit:
        pos = _vec(p, "positions", where)
        if pos.ndim != 2:
            raise ScenarioError(f"{where}.positions must be a list of [x, y, z]")
        radii = np.broadcast_to(np.asarray(p.get("radii", np.nan), float), (len(pos),))
        if np.any(~(radii > 0)):
            raise ScenarioError(f"{where}.radii must be > 0, got {p.get('radii')!r}")
        return dict(p, kind="explicit")
    region = p["region"]
    _check_keys(region, {"lo", "hi"}, f"{where}.region")
    lo, hi = _vec(region, "lo", f"{where}.region"), _vec(region, "hi", f"{where}.region")
    if lo is None or hi is None or np.any(hi <= lo):
        raise ScenarioError(f"{where}.region needs lo < hi, got {region!r}")
    if ("count" in p) == ("mass" in p):
        raise ScenarioError(f"{where}: give exactly one of count or mass")
    d, f = p.get("diameters"), p.get("fractions")
    if d is None or f is None:
        raise ScenarioError(f"{where}: a fill needs diameters and fractions")
    if abs(sum(f) - 1.0) > 1e-6:
        raise ScenarioError(f"{where}.fractions must sum to 1, got {sum(f)!r}")
    if p.get("basis", "count") not in ("count", "mass"):
        raise ScenarioError(f"{where}.basis must be 'count' or 'mass', got {p.get('basis')!r}")
    return dict(p, kind="fill", where=where)


def _make_particles(spec: dict, rng, materials) -> ParticleSet:
    if spec["kind"] == "explicit":
        return pellets(spec["positions"], spec["radii"], spec["material"],
                       spec.get("velocities"), spec.get("angular_velocities"))
    density = next(m.density for m in materials if m.name == spec["material"])
    d = sample_sizes(spec["diameters"], spec["fractions"], rng, count=spec.get("count"),
                     mass=spec.get("mass"), density=density, basis=spec.get("basis", "count"))
    try:
        x = lattice_fill(spec["region"]["lo"], spec["region"]["hi"], d, rng,
                         gap=spec.get("gap", 0.05), key=f"{spec['where']}.region")
    except ValueError as err:
        raise ScenarioError(str(err)) from None
    return pellets(x, 0.5 * d, spec["material"])


def _parse_wall(wd: dict, where: str, names: set, base_dir: str) -> Wall:
    _check_keys(wd, _WALL_KEYS, where)
    name = wd.get("name", where)
    if wd.get("material") not in names:
        raise ScenarioError(f"{where}.material: unknown material {wd.get('material')!r}")
    if ("mesh" in wd) == ("primitive" in wd):
        raise ScenarioError(f"{where}: give either mesh (a file) or primitive")
    if "mesh" in wd:
        path = wd["mesh"] if os.path.isabs(wd["mesh"]) else os.path.join(base_dir, wd["mesh"])
        if not os.path.exists(path):
            raise ScenarioError(f"{where}.mesh: file not found: {path!r}")
        mesh: Any = path
    else:
        kind = wd["primitive"]
        if kind not in PRIMITIVES:
            raise ScenarioError(
                f"{where}.primitive: unknown {kind!r} (known: {sorted(PRIMITIVES)})")
        try:
            mesh = PRIMITIVES[kind](**wd.get("params", {}))
        except (TypeError, ValueError) as err:
            raise ScenarioError(f"{where}.params: {err}") from None
    vel = _vec(wd, "velocity", where, default=np.zeros(3))
    return Wall(str(name), mesh, wd["material"], tuple(float(v) for v in vel),
                _num(wd, "move_from", where, 0.0), _num(wd, "move_until", where, math.inf),
                _num(wd, "remove_at", where, math.inf, positive=True))
