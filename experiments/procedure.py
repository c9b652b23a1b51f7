"""The virtual experiment's factory and batch: fill the hopper by mass, build one batch.

Particles (paper, section 2.3.2): pellets are spheres; sinter bodies are the shipped clump
templates scaled to sizes drawn from the size table; the mixture is two factories each giving
its share of the mass (50/50 by default). They are placed without overlap inside the hopper
(``jaxdem.setup.packing.layered_fill``: lattice layers, clumps in slots smaller than their bounding
spheres with a sphere-by-sphere check) at rest and settle onto the closed valve under gravity
until ``t_open``.

A batch holds any runs (material, H, parameters, seed). Walls are shared by a batch, so each
distinct H gets its own copy of the rig, translated along x by ``Rig.spacing()``; a member's
particles are placed in its own copy and never meet the others.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from experiments import extensions
from experiments.scenario import (
    MATERIALS,
    ParticleSpec,
    Scenario,
    ScenarioError,
    check_H,
    effect_factors,
    selected_effects,
)
from jaxdem.clumps import ClumpTemplate, load_shipped_templates, sample_diameters
from jaxdem.setup.build import SimConfig
from jaxdem.setup.fill import sample_sizes
from jaxdem.setup.materials import ContactParams, Interaction, build_contact_params
from jaxdem.setup.packing import BodyShapes, PackingError, layered_fill, random_quaternions
from jaxdem.setup.particles import ParticleSet, clumps, pellets
from jaxdem.setup.sizing import SizeHint, union
from jaxdem.stepping.timestep import members_rayleigh_step


@dataclass(frozen=True)
class RunSpec:
    """One batch member: material, drop height H [m], full parameter set, seed."""

    material: str
    H: float
    params: dict[str, float]
    seed: int


@dataclass
class Layout:
    """Where each member lives: its rig copy (index into ``heights``) and that copy's x offset."""

    heights: list[float]  # distinct H, one rig copy each
    offsets: list[float]  # x offset of each copy [m]
    member_rig: list[int]  # [B]
    fills: list[dict] = field(default_factory=list)  # per member: counts and fill levels


# ---- sizes and shapes --------------------------------------------------------------------
def sample_kind(spec: ParticleSpec, density: float, rng: np.random.Generator,
                mass: float | None = None) -> np.ndarray:
    """[n] volume-equivalent diameters [m]: ``mass`` [kg] overrides the spec's amount."""
    mass = spec.mass if mass is None and spec.count is None else mass
    if spec.sizes.table is not None:
        amount, basis = (mass, "mass") if mass is not None else (spec.count, "count")
        return sample_diameters(spec.sizes.table, amount, density, rng, basis)
    d, f, basis = spec.sizes.classes
    kw = {"mass": mass} if mass is not None else {"count": spec.count}
    return sample_sizes(d, f, rng, density=density, basis=basis, **kw)


@functools.lru_cache(maxsize=8)
def templates(n_spheres: int) -> tuple[ClumpTemplate, ...]:
    return tuple(load_shipped_templates(n_spheres))


def _kinds(scn: Scenario, material: str) -> list[tuple[str, float | None]]:
    """(kind, mass [kg] or None for the spec's amount) of each factory a member draws from."""
    if material != "mixture":
        return [(material, None)]
    if scn.mixture_mass is None:
        raise ScenarioError("particles.mixture.mass: missing (needed for material = 'mixture')")
    fp = scn.mixture_pellet_fraction
    return [("pellet", fp * scn.mixture_mass), ("sinter", (1 - fp) * scn.mixture_mass)]


def draw_bodies(scn: Scenario, material: str, rng: np.random.Generator,
                size_shift: float = 0.0):
    """One member's bodies before placement: (parts [(kind, diameters)], bodies [(kind,
    diameters, scaled templates or None, quaternions or None)], per body its sphere centres
    [k, 3] and radii [k] (body frame), the lattice slot diameters per part).

    size_shift: every diameter times (1 + size_shift) at the same mass (the ``psd_shift``
    decoy of ``experiments.extensions``); 0 draws exactly as without it."""
    mats, spec = scn.materials, scn.particles
    parts = []  # (kind, diameters)
    for kind, mass in _kinds(scn, material):
        if size_shift:
            scale = 1.0 + size_shift
            m = mass if mass is not None else spec[kind].mass
            d = scale * sample_kind(spec[kind], mats[kind].density, rng,
                                    None if m is None else m / scale**3)
        else:
            d = sample_kind(spec[kind], mats[kind].density, rng, mass)
        if len(d) == 0:
            raise ScenarioError(f"particles.{kind}: the amount gives no particles")
        parts.append((kind, d))
    bodies, centres, radii, slot = [], [], [], []
    for kind, d in parts:
        if kind == "pellet":
            bodies.append(("pellet", d, None, None))
            centres += [np.zeros((1, 3))] * len(d)
            radii += list(0.5 * d[:, None])
            slot.append(d)
        else:
            base = templates(spec["sinter"].n_spheres)
            ids = rng.integers(len(base), size=len(d))
            scaled = [base[k].scaled(float(di)) for k, di in zip(ids, d)]
            bodies.append(("sinter", d, scaled, random_quaternions(len(d), rng)))
            centres += [t.centres for t in scaled]
            radii += [t.radii for t in scaled]
            # a clump's lattice slot: fill_slot d_eq, never above its bounding sphere
            slot.append(scn.procedure.fill_slot * d)
    return parts, bodies, centres, radii, slot


HINT_DRAWS = 32  # size draws the count bounds are taken over (fixed seeds, not the members')
HINT_SEED = 880_301


_HINTS: dict = {}  # (id of the scenario, material) -> (scenario, hint)


def _member_hint(scn: Scenario, material: str) -> SizeHint:
    kinds = _kinds(scn, material)
    # sphere radii per unit d_eq of each shipped template (clumps), looked up once
    unit = {kind: [t.scaled(1.0).radii for t in templates(scn.particles[kind].n_spheres)]
            for kind, _ in kinds if kind != "pellet"}
    counts, radii, volume = [], [], 0.0
    for k in range(HINT_DRAWS):
        rng = np.random.default_rng([HINT_SEED, k])
        n_b = n_s = 0
        for kind, mass in kinds:
            d = sample_kind(scn.particles[kind], scn.materials[kind].density, rng, mass)
            n_b += len(d)
            volume += float(np.sum(np.pi / 6 * d**3))
            if kind == "pellet":
                n_s += len(d)
                radii.append(0.5 * d)
                continue
            u = unit[kind]
            ids = rng.integers(len(u), size=len(d))
            n_s += int(np.sum(np.array([len(x) for x in u])[ids]))
            radii += [(u[t][None, :] * d[ids == t][:, None]).ravel() for t in range(len(u))]
        counts.append((n_b, n_s))
    radii = np.concatenate(radii)
    n_b, n_s = np.max(counts, axis=0)
    # extreme radii from the size table itself (a draw may miss the tails)
    r_lo, r_hi = [], []
    for kind, _ in kinds:
        sizes = scn.particles[kind].sizes
        lo, hi = ((0.5, 0.5) if kind == "pellet" else
                  (min(float(x.min()) for x in unit[kind]),
                   max(float(x.max()) for x in unit[kind])))
        r_lo.append(lo * sizes.d_min)
        r_hi.append(hi * sizes.d_max)
    hist, edges = np.histogram(radii, bins=16)
    keep = hist > 0
    return SizeHint(n_bodies=_round_up(n_b), n_spheres=_round_up(n_s),
                    r_min=min([*r_lo, float(radii.min())]),
                    r_max=max([*r_hi, float(radii.max())]),
                    radii=tuple(float(v) for v in (0.5 * (edges[:-1] + edges[1:]))[keep]),
                    weights=tuple(float(v) for v in hist[keep] / hist.sum()),
                    spheres_per_solid=len(radii) / volume,
                    spheres_per_body=float(n_s / n_b))


def _round_up(n: int, slack: float = 0.03, step: int = 8) -> int:
    """A count bound above every draw: ``slack`` more, to a multiple of ``step``."""
    return int(math.ceil(n * (1.0 + slack) / step) * step)


def member_hint(scn: Scenario, material: str) -> SizeHint:
    """The scenario's size facts for one material (``jaxdem.setup.sizing.SizeHint``), from fixed
    draws of the size distribution: the same for every member, seed and batch, so that all
    batches of a material share one padded shape and one set of buffer sizes."""
    if material not in MATERIALS:
        raise ScenarioError(f"material must be one of {MATERIALS}, got {material!r}")
    hit = _HINTS.get((id(scn), material))
    if hit is None or hit[0] is not scn:
        if len(_HINTS) > 32:
            _HINTS.clear()
        hit = _HINTS[id(scn), material] = (scn, _member_hint(scn, material))
    return hit[1]


def make_particles(scn: Scenario, material: str, H: float, seed: int, offset: float = 0.0,
                   size_shift: float = 0.0) -> tuple[ParticleSet, dict]:
    """One member's bodies in the hopper of the rig copy at ``offset`` (and fill facts);
    ``size_shift``: see ``draw_bodies``."""
    if material not in MATERIALS:
        raise ScenarioError(f"material must be one of {MATERIALS}, got {material!r}")
    rng = np.random.default_rng(seed)
    mats, spec = scn.materials, scn.particles
    parts, bodies, centres, radii, slot = draw_bodies(scn, material, rng, size_shift)
    shapes = BodyShapes.from_lists(centres, radii)
    slot_d = np.minimum(np.concatenate(slot), shapes.bound_diameter)
    quat0 = np.concatenate([np.tile([1.0, 0.0, 0.0, 0.0], (len(d), 1)) if q is None else q
                            for _, d, _, q in bodies])
    h = scn.rig.hopper
    t0 = time.perf_counter()
    try:
        pos, quat = layered_fill(shapes, slot_d, quat0, scn.rig.inside_hopper(H, offset),
                                 scn.rig.axis_x + offset, h.half_bin,
                                 H + scn.procedure.fill_bottom, scn.rig.top_z(H), rng,
                                 scn.procedure.fill_gap, retries=scn.procedure.fill_retries,
                                 key=f"particles.{material}")
    except PackingError as err:
        sp = spec.get(material)
        amount = (f"mass = {scn.mixture_mass:g} kg" if sp is None else
                  f"mass = {sp.mass:g} kg" if sp.mass is not None else f"count = {sp.count}")
        raise ScenarioError(
            f"particles.{material}.{amount}: {str(err).split(': ', 1)[1]} (the hopper's top; "
            f"lower the amount or raise rig.hopper.bin_height = {h.bin_height:g} m)") from None
    seconds = time.perf_counter() - t0
    sets, k0 = [], 0
    for kind, d, scaled, _ in bodies:
        p, q = pos[k0:k0 + len(d)], quat[k0:k0 + len(d)]
        k0 += len(d)
        if kind == "pellet":
            sets.append(pellets(p, 0.5 * d, "pellet"))
        else:
            sets.append(clumps(p, q, scaled, np.arange(len(d)), "sinter"))
    ps = functools.reduce(lambda a, b: a + b, sets)
    solid = float(sum(np.pi / 6 * np.sum(d**3) for _, d in parts))
    mass = float(sum(mats[k].density * np.pi / 6 * np.sum(d**3) for k, d in parts))
    level = h.level_of(solid / (1.0 - scn.procedure.fill_porosity[material]))
    top = float(np.max(ps.sphere_centres()[:, 2] + ps.sphere_radius))
    fill = {"n_bodies": ps.n_bodies, "n_spheres": ps.n_spheres, "mass": mass,
            "loose_top_z": top, "settled_level_z": H + level, "bin_top_z": scn.rig.top_z(H),
            # solid fraction of the hopper below the loose top, and the placement's cost
            "loose_packing": solid / h.volume_below(top - H), "fill_seconds": seconds}
    return ps, fill


# ---- contact parameters ------------------------------------------------------------------
def interactions(params: dict[str, float], wall_materials: list[str]
                 ) -> dict[tuple[str, str], Interaction]:
    """The five interactions of the paper (Fig. 2) from factor names; every wall material
    takes the particle-wall values (the paper calibrated one P-W and one S-W set)."""
    p = params
    factors = effect_factors()

    def pair(code: str) -> Interaction:
        effects: dict[str, dict[str, float]] = {}
        for k, (effect, name, c) in factors.items():
            if c == code and k in p:
                effects.setdefault(effect, {})[name] = p[k]
        return Interaction(p[f"e_{code}"], p[f"mu_s_{code}"], p[f"mu_r_{code}"],
                           effects=effects)

    out = {("pellet", "pellet"): pair("PP"), ("sinter", "sinter"): pair("SS"),
           ("pellet", "sinter"): pair("PS")}
    for w in wall_materials:
        out[("pellet", w)] = pair("PW")
        out[("sinter", w)] = pair("SW")
        for w2 in wall_materials:  # walls never touch walls; entries keep the table complete
            out.setdefault((w, w2), Interaction(0.5, 0.5))
    return out


def material_list(scn: Scenario) -> tuple[list, list[str]]:
    walls = sorted(set(scn.rig.materials.values()))
    return [scn.materials["pellet"], scn.materials["sinter"]] + [
        scn.materials[w] for w in walls], walls


def contact_params(scn: Scenario, params: dict[str, float],
                   effects: list[str] | None = None) -> ContactParams:
    """The member's arrays; ``effects``: the batch's selected effects (default: the
    scenario's and those that ``params`` names)."""
    mats, walls = material_list(scn)
    effects = batch_effects(scn, [params]) if effects is None else effects
    return build_contact_params(mats, interactions(params, walls), dtype=np.float64,
                                effects=effects)


def batch_effects(scn: Scenario, param_sets: list[dict[str, float]]) -> list[str]:
    """The effects of a batch: those the scenario selects (``simulation.effects``) and those
    any member's parameters name; one compiled law serves every member."""
    names = [e if isinstance(e, str) else e["name"] for e in scn.simulation.get("effects", [])]
    for p in param_sets:
        names += [e for e in selected_effects(p) if e not in names]
    return list(dict.fromkeys(names))


def sim_config(scn: Scenario, members: list[ParticleSet],
               effects: list[str] | None = None, sizes: SizeHint | None = None) -> SimConfig:
    """The engine settings; ``simulation.dt_fraction`` picks dt as a share of Rayleigh's;
    ``effects``: the batch's (``batch_effects``; default the scenario's); ``sizes``: the
    material's ``member_hint`` (padding and buffer sizes from the scenario)."""
    s = scn.simulation
    dt = s.get("dt", "auto")
    if "dt_fraction" in s:
        dt = float(s["dt_fraction"]) * members_rayleigh_step(members, scn.materials)
    # an extension's effect (the hopper asperities) keeps its own selection unless the
    # scenario selects it
    chosen = dict(extensions.effect_choices())
    chosen |= {e if isinstance(e, str) else e["name"]: e for e in s.get("effects", [])}
    names = batch_effects(scn, []) if effects is None else effects
    return SimConfig(dt=dt, integrator=s.get("integrator", "verlet"),
                     rolling_model=s.get("rolling_model", "C"),
                     tangential=s.get("tangential", "liggghts"),
                     effects=tuple(chosen.get(n, n) for n in names),
                     max_overlap=float(s.get("max_overlap", 0.1)),
                     skin=float(s["skin"]) if "skin" in s else None,
                     dtype=s.get("dtype", "float32"), sizes=sizes)


def prepare_batch(scn: Scenario, runs: list[RunSpec], heights: Sequence[float] | None = None):
    """Host side of a batch: walls of every rig copy, members, per-member parameters.

    heights: the rig copies to build, in order (default: the runs' heights as they come); a
    campaign names all of a step's heights, so that every batch has the same walls. A batch is
    padded to its material's ``member_hint`` and gets its buffer sizes (a batch mixing
    materials: to the ``sizing.union`` of theirs)."""
    if not runs:
        raise ScenarioError("no runs given (replicates must be >= 1)")
    heights = [float(h) for h in heights or []]
    for h in heights:
        check_H(h, scn.rig, "heights")
    for r in runs:
        check_H(r.H, scn.rig, "H")
        if r.H not in heights:
            heights.append(float(r.H))
    scn = batch_scenario(scn, runs)
    step = scn.rig.spacing()
    offsets = [k * step for k in range(len(heights))]
    walls = []
    for k, (H, off) in enumerate(zip(heights, offsets)):
        walls += scn.rig.walls(H, scn.procedure.t_open, off, tag=f"@{k}" if k else "")
    motion = valve_motions(scn, runs, len(heights))
    layout = Layout(heights, offsets, [heights.index(r.H) for r in runs])
    mats, wall_mats = material_list(scn)
    inter = interactions(runs[0].params, wall_mats)
    effects = batch_effects(scn, [r.params for r in runs])
    sizes = (union(member_hint(scn, m) for m in dict.fromkeys(r.material for r in runs))
             if scn.simulation.get("buffers", "estimate") == "estimate" else None)
    members = []
    for r, k in zip(runs, layout.member_rig):
        ps, fill = make_particles(scn, r.material, r.H, r.seed, offsets[k],
                                  r.params.get("psd_shift", 0.0))
        members.append(ps)
        layout.fills.append(fill)
    drag = (None if not any("drag_cd" in r.params for r in runs) else
            [r.params.get("drag_cd", 0.0) for r in runs])
    return dict(materials=mats, interactions=inter, walls=walls, members=members,
                config=sim_config(scn, members, effects, sizes),
                member_params=[contact_params(scn, member_factors(r, effects), effects)
                               for r in runs],
                seeds=[r.seed for r in runs], member_drag=drag, wall_motion=motion), layout


def batch_scenario(scn: Scenario, runs: list[RunSpec]) -> Scenario:
    """The scenario with the rig of this batch: the misalignment, which moves the shared walls,
    takes the one value all members give (a ScenarioError if they differ; the neutral value
    gives the scenario's own rig)."""
    try:
        dx = extensions.batch_value("hopper_dx", [r.params for r in runs])
    except ValueError as err:
        raise ScenarioError(str(err)) from None
    if dx == 0.0:
        return scn
    return dataclasses.replace(scn, rig=dataclasses.replace(scn.rig, hopper_dx=dx))


def valve_motions(scn: Scenario, runs: list[RunSpec], n_copies: int) -> list[dict] | None:
    """Per member, the valve motion of its ``valve_t`` for every rig copy's valve (``build``'s
    ``wall_motion``); None where every member keeps the scenario's valve."""
    times = [float(r.params.get("valve_t", scn.rig.valve_time)) for r in runs]
    if all(t == scn.rig.valve_time for t in times):
        return None
    t_open = scn.procedure.t_open
    return [dict.fromkeys([f"valve@{k}" if k else "valve" for k in range(n_copies)],
                          dataclasses.replace(scn.rig, valve_time=t).valve_motion(t_open))
            for t in times]


def member_factors(run: RunSpec, effects: list[str]) -> dict[str, float]:
    """The run's factors, with the asperity field's seed drawn from the member's seed where
    neither ``asperity_seed`` nor a per-pair seed is given (replicates get their own welds)."""
    from jaxdem.contact import asperity

    p = dict(run.params)
    if asperity.NAME in effects:
        for k in extensions.expand({"asperity_seed": 0.0}):
            p.setdefault(k, float(run.seed % (asperity.SEED_MAX + 1)))
    return p


# ---- observers ---------------------------------------------------------------------------
def observer(scn: Scenario, layout: Layout, masses: np.ndarray, valid: np.ndarray):
    """f(pos [B, Nb, 3], vel [B, Nb, 3]) -> dict of per-member series values.

    max_z [B]: highest body centre; hopper_mass [B, n_H]: mass above each rig copy's outlet;
    ke, live_mass [B]: kinetic energy and mass of the bodies not lost below the container floor
    (for the early stop). ``masses``, ``valid``: [B, Nb] (padding False / 0). The batch's
    arrays are arguments of one jitted function, so batches of one shape share its program."""
    heights = jnp.asarray(layout.heights)
    w = jnp.asarray(np.where(valid, masses, 0.0))
    ok = jnp.asarray(valid)
    floor = jnp.asarray(scn.rig.bench.floor_z - 0.05)
    return lambda pos, vel: _observe(pos, vel, w, ok, heights, floor)


@jax.jit
def _observe(pos, vel, w, ok, heights, floor):
    z = pos[..., 2]
    live = jnp.where(ok & (z > floor), w, 0.0)
    return {"max_z": jnp.max(jnp.where(ok, z, -jnp.inf), axis=1),
            "hopper_mass": jnp.sum(w[:, None, :] * (z[:, None, :] >= heights[None, :, None]),
                                   axis=2),
            "ke": 0.5 * jnp.sum(live * jnp.sum(vel**2, axis=-1), axis=1),
            "live_mass": jnp.sum(live, axis=1)}


def early_stop(scn: Scenario):
    """stop(times [n], series) -> bool, all of it after the valve opened (None when disabled):
    every member's KE per kg below the threshold for ``stop_hold`` seconds, or, with
    ``stop_when_empty``, every hopper of every member empty at the last two samples."""
    p = scn.procedure
    if not (p.stop_ke_per_kg > 0 or p.stop_when_empty):
        return None

    def at_rest(t: np.ndarray, series: dict) -> bool:
        if t[-1] < p.t_open + p.stop_hold + 0.1:
            return False
        window = t >= t[-1] - p.stop_hold
        ke = np.asarray(series["ke"])[window]
        mass = np.maximum(np.asarray(series["live_mass"])[window], 1e-30)
        return bool(np.all(ke / mass < p.stop_ke_per_kg))

    def empty(t: np.ndarray, series: dict) -> bool:
        last = np.asarray(series["hopper_mass"])[-2:]
        return bool(t.size >= 2 and t[-2] > p.t_open and np.all(last <= 0))

    def stop(times: np.ndarray, series: dict) -> bool:
        t = np.asarray(times)
        return (p.stop_ke_per_kg > 0 and at_rest(t, series)) or (p.stop_when_empty
                                                                  and empty(t, series))
    return stop
