"""Build a batched Model and initial State from host descriptions (materials, walls, particles).

Members may differ in particle count: arrays are padded to the largest member and masked;
padded bodies are parked on a lattice above the domain so they never meet anything.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jaxdem.contact.law import ContactLaw
from jaxdem.contact.registry import choose_effect
from jaxdem.model import INTEGRATORS, MOTION, Capacities, Model, Particles, WallArrays
from jaxdem.search.neighbors import cell_box
from jaxdem.search.wallgrid import build_grids
from jaxdem.setup.initial import initial_state
from jaxdem.setup.materials import (
    ContactParams,
    Interaction,
    Material,
    build_contact_params,
    missing_pairs,
)
from jaxdem.setup.particles import ParticleSet
from jaxdem.setup.size_classes import SizeClasses, choose_threshold, plan_classes
from jaxdem.setup.sizing import SizeHint, default_skin, estimate
from jaxdem.stepping.timestep import choose_time_step, members_rayleigh_step
from jaxdem.walls.geometry import Wall, check_motion, prepare_walls


@dataclass(frozen=True)
class SimConfig:
    """Run settings (see docs/scenario.md for the TOML form)."""

    dt: float | str | None = "auto"
    force_dt: bool = False
    integrator: str = "verlet"
    rolling_model: str = "C"
    tangential: str = "liggghts"  # contact.registry role "tangential"
    # effects (contact.registry): names or EffectChoice (name and the contact kinds)
    effects: tuple = ()
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    skin: float | None = None  # default 0.4 x smallest radius
    max_overlap: float = 0.1
    dtype: str = "float32"
    capacities: Capacities | None = None
    smooth_angle_deg: float = 5.0
    # ((xlo, ylo, zlo), (xhi, yhi, zhi)): a body past a side that gravity points towards is
    # lost (``step.live``); enlarged by two cutoffs it sizes the cell list. Default: the walls'
    # and particles' bounding box, two cutoffs deep
    domain: tuple | None = None
    # removal boxes ((lo, hi), ...): a body whose centre enters one is lost (a sink below an
    # orifice)
    sinks: tuple = ()
    size_classes: str = "auto"  # "auto" | "on" | "off": fine/coarse neighbour lists (classes.py)
    # what the scenario says about its members before any fill (sizing.SizeHint): arrays are
    # padded to its counts, the cutoff follows its largest radius and the buffers come from
    # ``sizing.estimate``, the same for every member and batch; None: sized from the members
    sizes: SizeHint | None = None
    air_density: float = 1.2  # [kg/m^3], for the air drag (``build``'s member_drag)

    def law(self) -> ContactLaw:
        """The static contact law these settings select (checked against the registry)."""
        return ContactLaw(self.rolling_model, self.tangential,
                          tuple(choose_effect(e, f"contact.effects[{k}]")
                                for k, e in enumerate(self.effects)))

    def validate(self) -> None:
        self.law()
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"simulation.integrator must be one of {INTEGRATORS}, "
                             f"got {self.integrator!r}")
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"simulation.dtype must be 'float32' or 'float64', got {self.dtype!r}")
        if self.dtype == "float64" and not jax.config.jax_enable_x64:
            raise ValueError("simulation.dtype = 'float64' needs JAX x64: call "
                             "jax.config.update('jax_enable_x64', True) first")
        if self.size_classes not in ("auto", "on", "off"):
            raise ValueError("simulation.size_classes must be 'auto', 'on' or 'off', "
                             f"got {self.size_classes!r}")
        if self.skin is not None and not self.skin > 0:
            raise ValueError(f"simulation.skin must be > 0, got {self.skin!r}")
        if not (math.isfinite(self.air_density) and self.air_density > 0):
            raise ValueError(f"simulation.air_density must be > 0, got {self.air_density!r}")
        if not self.max_overlap > 0:
            raise ValueError(f"simulation.max_overlap must be > 0, got {self.max_overlap!r}")
        if len(self.gravity) != 3 or not np.all(np.isfinite(self.gravity)):
            raise ValueError(f"simulation.gravity must be 3 finite numbers, got {self.gravity!r}")
        if self.domain is not None:
            _check_box(self.domain, "simulation.domain")
        for k, box in enumerate(self.sinks):
            _check_box(box, f"simulation.sink[{k}]")


def _check_box(box, key: str) -> None:
    """(lo, hi): two finite 3-vectors with lo < hi on every axis."""
    try:
        lo, hi = (np.asarray(c, float) for c in box)
    except (TypeError, ValueError):
        raise ValueError(f"{key} must be (lo, hi), got {box!r}") from None
    if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite([lo, hi])):
        raise ValueError(f"{key} needs finite 3-vectors lo and hi, got {box!r}")
    if np.any(hi <= lo):
        raise ValueError(f"{key} needs lo < hi on every axis, got lo = {lo.tolist()}, "
                         f"hi = {hi.tolist()}")


@dataclass
class BuildInfo:
    dt: float
    rayleigh_dt: float
    skin: float
    cutoff: float
    n_members: int
    n_spheres: list[int]
    n_bodies: list[int]
    material_names: list[str]
    wall_names: list[str]
    n_triangles: int
    classes: SizeClasses | None = None  # fine/coarse neighbour lists; None: one list
    # jax-md's neighbours per row and cell capacity from ``sizing.estimate``, taken unless the
    # positions need more (None: from the positions at allocation, times the multiplier)
    list_sizes: tuple[int, int] | None = None
    extra: dict = field(default_factory=dict)


def _pad(a, n, fill):
    a = np.asarray(a)
    out = np.full((n, *a.shape[1:]), fill, dtype=a.dtype if a.dtype != object else float)
    out[: len(a)] = a
    return out


def _check_overlaps(ps: ParticleSet, member: int) -> None:
    """Explicit particles may not start overlapping (spheres of different bodies)."""
    from scipy.spatial import cKDTree

    x = ps.sphere_centres()
    r = ps.sphere_radius
    if len(x) < 2:
        return
    pairs = cKDTree(x).query_pairs(2.0 * r.max(), output_type="ndarray")
    if len(pairs) == 0:
        return
    i, j = pairs[:, 0], pairs[:, 1]
    other = ps.sphere_body[i] != ps.sphere_body[j]
    gap = np.linalg.norm(x[i] - x[j], axis=1) - r[i] - r[j]
    bad = other & (gap < -1e-9 * r.max())
    if np.any(bad):
        k = np.flatnonzero(bad)[0]
        raise ValueError(
            f"particles (member {member}): bodies {ps.sphere_body[i[k]]} and "
            f"{ps.sphere_body[j[k]]} overlap by {-gap[k]:.3g} m at the start")


def build(materials: Sequence[Material], interactions: Mapping[tuple[str, str], Interaction],
          walls: Sequence[Wall], members: Sequence[ParticleSet], config: SimConfig = SimConfig(),
          member_params: Sequence[ContactParams] | None = None, seeds: Sequence[int] | None = None,
          member_drag: Sequence[float] | None = None,
          wall_motion: Sequence[Mapping[str, Mapping]] | None = None):
    """Validate everything; return (model_b, initial body state, info), batched over members.

    The body state is a dict of stacked arrays; ``run.Simulation`` adds the sphere positions
    and neighbour lists.

    member_params: optional per-member contact parameters (same materials); default: the
    interactions given, for every member. member_drag: optional per-member drag coefficient
    C_d of every body (quadratic air drag at ``config.air_density``); None compiles no drag
    stage, so a run without it is today's program. wall_motion: optional per-member motions,
    {wall name: Wall motion fields (velocity, move_from, move_until, remove_at)} overriding
    that wall's motion in ``walls`` for the member (walls that move together in ``walls`` must
    be given the same motion: a group's triangle grid is shared).
    """
    config.validate()
    dtype = jnp.float64 if config.dtype == "float64" else jnp.float32
    if not members:
        raise ValueError("particles: no batch members given")
    names = [m.name for m in materials]
    index = {n: i for i, n in enumerate(names)}
    law = config.law()
    effect_names = [e.name for e in law.effects]
    base = build_contact_params(materials, interactions, dtype=np.float64, effects=effect_names)
    if member_params is None:
        member_params = [base] * len(members)
    if len(member_params) != len(members):
        raise ValueError(f"member_params: {len(member_params)} sets for {len(members)} members")
    for b, p in enumerate(member_params):
        if sorted(p.effects) != sorted(effect_names):
            raise ValueError(f"member_params[{b}]: effect parameters for {sorted(p.effects)}, "
                             f"but the selected effects are {effect_names}")
    if member_drag is not None:
        member_drag = [float(v) for v in member_drag]
        if len(member_drag) != len(members):
            raise ValueError(f"member_drag: {len(member_drag)} values for {len(members)} "
                             "members")
        for b, v in enumerate(member_drag):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"member_drag[{b}] (C_d) must be >= 0, got {v!r}")
    prepared = prepare_walls(list(walls), index, config.smooth_angle_deg)
    tags = _wall_tags(law, prepared)
    motion = member_motions(list(walls), prepared, wall_motion, len(members))

    used, rad_min, rad_max = set(), math.inf, 0.0
    for b, ps in enumerate(members):
        if ps.n_bodies == 0:
            raise ValueError(f"particles (member {b}): no particles")
        for m in set(ps.material):
            if m not in index:
                raise ValueError(f"particles (member {b}).material: unknown material {m!r}")
        _check_overlaps(ps, b)
        mats = {index[m] for m in set(ps.material)}
        used |= {(min(a, c), max(a, c)) for a in mats for c in mats}
        used |= {(min(a, int(c)), max(a, int(c))) for a in mats
                 for c in set(prepared.tri_material.tolist())}
        rad_min = min(rad_min, float(ps.sphere_radius.min()))
        rad_max = max(rad_max, float(ps.sphere_radius.max()))
    hint = config.sizes
    if hint is not None:
        rad_min, rad_max = min(rad_min, hint.r_min), max(rad_max, hint.r_max)
    for p in member_params:
        missing_pairs(p, used, names)

    # time step from the smallest sphere of each material in use
    ray = members_rayleigh_step(members, {m: materials[i] for m, i in index.items()})
    dt = choose_time_step(config.dt, ray, config.force_dt)
    skin = float(config.skin) if config.skin is not None else default_skin(rad_min)
    cutoff = 2.0 * rad_max + skin

    # domain of the jax-md cell list: walls over their whole motion, and all particles
    pts = [ps.sphere_centres() for ps in members]
    if len(prepared.triangles):
        tri = prepared.triangles.reshape(-1, 3)
        pts.append(tri)
        vel, t0, t1, _ = motion
        shifts = {(g, tuple(v * (t1[b, g] - t0[b, g])))  # once per distinct end position
                  for b in range(len(vel)) for g, v in enumerate(vel[b])
                  if np.any(v != 0) and np.isfinite(t1[b, g] - t0[b, g])}
        for g, d in sorted(shifts):
            pts.append(tri[np.repeat(prepared.tri_group, 3) == g] + np.asarray(d))
    allpts = np.concatenate(pts)
    if config.domain is not None:
        lo, hi = (np.asarray(c, float) for c in config.domain)
    else:
        lo, hi = allpts.min(0), allpts.max(0)
    lo, hi = lo - 2 * cutoff, hi + 2 * cutoff

    s_max = max(ps.n_spheres for ps in members)
    nb_max = max(ps.n_bodies for ps in members)
    if hint is not None:
        s_max, nb_max = max(s_max, hint.n_spheres), max(nb_max, hint.n_bodies)
    has_clumps = not all(ps.is_spheres_only for ps in members)
    if not has_clumps:
        s_max = nb_max
    # parking lattice for padded bodies, above the domain
    nside = max(1, int((hi[0] - lo[0]) / (1.5 * cutoff)))
    k = np.arange(nb_max)
    park = np.stack([lo[0] + cutoff * (1.5 * (k % nside) + 0.5),
                     lo[1] + cutoff * (1.5 * ((k // nside) % nside) + 0.5),
                     hi[2] + cutoff * (1.5 * (k // (nside * nside)) + 0.5)], 1)
    hi = np.maximum(hi, park.max(0) + cutoff)
    box = cell_box(hi - lo, cutoff, target=max(64, 4 * s_max))

    parts, bodies = [], []
    for ps in members:
        nb, ns = ps.n_bodies, ps.n_spheres
        body_pos = park.copy()
        body_pos[:nb] = ps.pos
        sphere_body = np.arange(s_max) if not has_clumps else _pad(ps.sphere_body, s_max, 0)
        if has_clumps:
            # padded spheres belong to padded bodies (or the last body if none is padded)
            sphere_body[ns:] = min(nb, nb_max - 1)
        parts.append(Particles(
            radius=_pad(ps.sphere_radius, s_max, rad_min),
            sphere_material=_pad(np.array([index[m] for m in ps.material[ps.sphere_body]]),
                                 s_max, 0),
            sphere_body=sphere_body.astype(np.int32),
            offset=_pad(ps.sphere_offset, s_max, 0.0),
            sphere_valid=np.arange(s_max) < ns,
            volume=_pad(ps.volume, nb_max, 1.0),
            inertia_unit=_pad(ps.inertia_unit, nb_max, 1.0),
            body_material=_pad(np.array([index[m] for m in ps.material]), nb_max, 0),
            body_valid=np.arange(nb_max) < nb,
            body_kind=_pad(ps.kind, nb_max, 0),
        ))
        bodies.append(dict(pos=body_pos, quat=_pad(ps.quat, nb_max, 0.0),
                           vel=_pad(ps.vel, nb_max, 0.0), angvel=_pad(ps.angvel, nb_max, 0.0)))
        bodies[-1]["quat"][nb:, 0] = 1.0

    grids = build_grids(prepared, rad_max + skin) if len(prepared.triangles) else None
    walls_arr = _wall_arrays(prepared, grids, dtype, tags, motion)
    stack = lambda xs: jax.tree.map(lambda *a: jnp.asarray(np.stack(a)), *xs)  # noqa: E731
    particles_b = jax.tree.map(
        lambda a: a.astype(dtype) if jnp.issubdtype(a.dtype, jnp.floating) else a, stack(parts))
    params_b = jax.tree.map(lambda a: a.astype(dtype), stack(member_params))
    n_mem = len(members)
    # the law runs on touching pairs only (K of the P candidates; 2 per sphere is a mean
    # coordination number of 4, a loose bed; a denser one grows K once or twice), and on
    # touching wall slots only (one per near-wall sphere). 3 candidate triangles per
    # near-wall sphere cover a hopper in discharge (a settling fill may need more for a
    # moment: a growth); the dedupe costs Kw per touching slot, the geometry one closest point
    # per filled slot
    rows = max(32, s_max // 8)
    sized = None
    if hint is not None:
        sized = estimate(dataclasses.replace(hint, n_bodies=nb_max, n_spheres=s_max), skin,
                         np.asarray(box) / np.floor(np.asarray(box) / cutoff),
                         int(grids["table"].shape[1]) if grids is not None else 0)
    caps = config.capacities or (sized.capacities if sized is not None else Capacities(
        pairs=4 * s_max + 64, wall_rows=rows, wall_slots=3, contacts=2 * s_max + 64,
        wall_contacts=rows, wall_candidates=2 * rows))
    model_b = Model(
        params=params_b, particles=particles_b, walls=walls_arr,
        gravity=jnp.tile(jnp.asarray(config.gravity, dtype), (n_mem, 1)),
        dt=jnp.full((n_mem,), dt, dtype),
        drag=jnp.asarray([0.5 * config.air_density * v for v in member_drag or [0.0] * n_mem],
                         dtype),
        has_drag=member_drag is not None, law=law, integrator=config.integrator, skin=skin,
        capacities=caps, has_clumps=has_clumps, max_overlap=float(config.max_overlap),
        cell_origin=tuple(float(v) for v in lo), cell_box=box,
        bounds=(_user_bounds(config, members) if config.domain is not None else
                _bounds(lo, hi, np.concatenate([ps.sphere_centres() for ps in members]), cutoff)),
        sinks=_sinks(config, members),
    )
    valid = np.asarray(particles_b.sphere_valid)
    threshold = choose_threshold(np.asarray(particles_b.radius)[valid], skin, config.size_classes,
                                 [(ps.sphere_centres(), ps.sphere_radius) for ps in members])
    classes = None if threshold is None else plan_classes(
        particles_b.radius, valid, threshold, skin, hi - lo, hi)
    info = BuildInfo(dt=dt, rayleigh_dt=ray, skin=skin, cutoff=cutoff, n_members=n_mem,
                     n_spheres=[ps.n_spheres for ps in members],
                     n_bodies=[ps.n_bodies for ps in members], material_names=names,
                     wall_names=prepared.wall_names, n_triangles=len(prepared.triangles),
                     classes=classes,
                     list_sizes=(None if sized is None else
                                        (sized.neighbors, sized.cell_capacity)))
    seeds = list(seeds) if seeds is not None else list(range(n_mem))
    state_b = initial_state(model_b, bodies, seeds, dtype)
    return model_b, state_b, info


def _wall_tags(law: ContactLaw, prepared) -> np.ndarray:
    """[T] int32: bit k set on the triangles of the walls that the wall-restricted effect k
    acts on (``ContactLaw.wall_bits``); a pattern that names no wall is an error."""
    tags = np.zeros(len(prepared.tri_wall), np.int64)
    for e in law.effects:
        if not e.walls:
            continue
        bit = law.wall_bits()[e.name]
        if bit > 30:
            raise ValueError(f"contact.effects: {e.name!r} is effect {bit}; at most 31 effects "
                             "can be restricted to walls")
        hit = [k for k, n in enumerate(prepared.wall_names) if e.on_wall(n)]
        if not hit:
            raise ValueError(f"contact.effects: {e.name!r} walls = {list(e.walls)!r} match no "
                             f"wall (walls: {', '.join(prepared.wall_names)})")
        tags |= np.isin(prepared.tri_wall, hit).astype(np.int64) << bit
    return tags.astype(np.int32)


def _group_error(key: str) -> ValueError:
    return ValueError(f"{key}: moves with other walls in `walls` (one motion group, one "
                      "triangle grid): give them the same motion")


def member_motions(walls: list[Wall], prepared, wall_motion, n_mem: int) -> tuple:
    """Per member the groups' motion: velocity [M, G, 3], move_from, move_until, remove_at
    [M, G]; ``wall_motion`` (per member {wall name: motion fields}) overrides ``walls``'."""
    if wall_motion is not None and len(wall_motion) != n_mem:
        raise ValueError(f"wall_motion: {len(wall_motion)} sets for {n_mem} members")
    by_name = {w.name: w for w in walls}
    # each wall's group (its first triangle's), found once for every member
    wall_group = {w.name: int(prepared.tri_group[np.flatnonzero(prepared.tri_wall == k)[0]])
                  for k, w in enumerate(walls)}
    own = list(zip(map(tuple, prepared.group_velocity), prepared.group_move_from,
                   prepared.group_move_until, prepared.group_remove_at))
    out = []
    for b in range(n_mem):
        given = {} if wall_motion is None else dict(wall_motion[b])
        groups: dict[int, tuple] = {}
        for name, changes in given.items():
            key = f"wall_motion[{b}][{name!r}]"
            if name not in by_name:
                raise ValueError(f"{key}: no such wall (walls: {', '.join(by_name)})")
            bad = sorted(set(changes) - set(MOTION))
            if bad:
                raise ValueError(f"{key}.{bad[0]}: not a motion field (known: "
                                 f"{', '.join(MOTION)})")
            moved = dataclasses.replace(by_name[name], **changes)
            check_motion(moved, key)
            m = moved.motion_key()
            if groups.setdefault(wall_group[name], m) != m:
                raise _group_error(key)
        for name, g in wall_group.items():  # the walls not given move as their group does
            if name not in given and groups.get(g, own[g]) != by_name[name].motion_key():
                raise _group_error(f"wall_motion[{b}][{name!r}]")
        out.append([groups.get(g, own[g]) for g in range(len(own))])
    return (np.array([[m[0] for m in o] for o in out], float).reshape(n_mem, -1, 3),
            *(np.array([[m[i] for m in o] for o in out], float).reshape(n_mem, -1)
              for i in (1, 2, 3)))


def _wall_arrays(prepared, grids, dtype, tags, motion) -> WallArrays:
    far = 1e6
    tri = np.concatenate([prepared.triangles, np.full((1, 3, 3), far)])
    tri[-1, 1, 0] += 1.0
    tri[-1, 2, 1] += 1.0
    if grids is None:
        grids = {"origin": np.zeros((0, 3)), "inv_cell": np.zeros(0), "dims": (),
                 "offsets": (), "table": np.zeros((1, 1), np.int32)}
    vel, t0, t1, t2 = motion
    if vel.shape[1] == 0:  # no walls: one idle group so the arrays are never empty
        m = len(vel)
        vel, t0, t1, t2 = (np.zeros((m, 1, 3)), np.zeros((m, 1)), np.full((m, 1), np.inf),
                           np.full((m, 1), np.inf))
    pad_int = lambda a, v: np.concatenate([a, [v]]).astype(np.int32)  # noqa: E731
    return WallArrays(
        tri=jnp.asarray(tri, dtype),
        tri_verts=jnp.asarray(np.concatenate([prepared.tri_verts, [[-2, -3, -4]]]), jnp.int32),
        tri_group=jnp.asarray(pad_int(prepared.tri_group, 0)),
        tri_material=jnp.asarray(pad_int(prepared.tri_material, 0)),
        tri_patch=jnp.asarray(pad_int(prepared.tri_patch, -5)),
        tri_tags=jnp.asarray(pad_int(np.zeros(len(prepared.tri_patch), np.int32)
                                     if tags is None else tags, 0)),
        velocity=jnp.asarray(vel, dtype),
        move_from=jnp.asarray(t0, dtype),
        move_until=jnp.asarray(np.minimum(t1, 1e30), dtype),
        remove_at=jnp.asarray(np.minimum(t2, 1e30), dtype),
        grid_origin=jnp.asarray(grids["origin"], dtype),
        grid_inv_cell=jnp.asarray(grids["inv_cell"], dtype),
        grid_table=jnp.asarray(grids["table"], jnp.int32),
        grid_dims=grids["dims"], grid_offsets=grids["offsets"],
    )


def _user_bounds(config: SimConfig, members: Sequence[ParticleSet]) -> tuple:
    """``config.domain`` as the loss domain, exactly; every body must start inside it (one
    outside would be lost at once, or never meet the cell list)."""
    lo, hi = (np.asarray(c, float) for c in config.domain)
    for b, ps in enumerate(members):
        out = np.any((ps.pos < lo) | (ps.pos > hi), axis=1)
        if np.any(out):
            k = int(np.flatnonzero(out)[0])
            raise ValueError(f"particles (member {b}): body {k} at {ps.pos[k].tolist()} starts "
                             f"outside simulation.domain (lo = {lo.tolist()}, hi = {hi.tolist()})")
    return tuple(float(v) for v in lo), tuple(float(v) for v in hi)


def _sinks(config: SimConfig, members: Sequence[ParticleSet]) -> tuple:
    """``config.sinks`` as hashable boxes; no body may start inside one (it would vanish at the
    first step)."""
    boxes = []
    for j, box in enumerate(config.sinks):
        lo, hi = (np.asarray(c, float) for c in box)
        for b, ps in enumerate(members):
            inside = np.all((ps.pos >= lo) & (ps.pos <= hi), axis=1)
            if np.any(inside):
                k = int(np.flatnonzero(inside)[0])
                raise ValueError(f"particles (member {b}): body {k} at {ps.pos[k].tolist()} "
                                 f"starts inside simulation.sink[{j}]")
        boxes.append((tuple(float(v) for v in lo), tuple(float(v) for v in hi)))
    return tuple(boxes)


def _bounds(lo, hi, centres, cutoff: float) -> tuple:
    """The default domain a body is lost outside of: the cell-list domain, grown to hold every
    initial sphere two cutoffs deep."""
    lo = np.minimum(lo, centres.min(0) - 2 * cutoff)
    hi = np.maximum(hi, centres.max(0) + 2 * cutoff)
    return tuple(float(v) for v in lo), tuple(float(v) for v in hi)
