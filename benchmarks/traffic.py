"""Memory traffic and flops per sphere-step of the compiled step, by stage (XLA cost analysis).

    python -m benchmarks.traffic --json [--cases b1 bed16k ...] [--steps 200] [--buffers fitted]
    python -m benchmarks.traffic --json --phases 0 0.3 0.9 2 4 [--buffers fitted]

For each case the state is made (B1 after 2000 steps and at t = 0.9 s, run there or built
from its stored bodies, ``b1_dense``, which ``--save-b1-dense`` writes; the settling bed of
``benchmarks.throughput``, a meshed bin on a lattice that has just closed its gaps and one
poured into it, ``bin8k_pour``, whose warm-up times the pour with its growths; a batch of 3,
the ``full`` pellet scenario), then each stage of the step is compiled on its own as a
jitted, batch-vmapped function of (model, state), the state donated (as the run's loop
carries it, so buffers a stage passes through are not counted as copies), and its
``compiled.cost_analysis()`` read ('bytes accessed', 'flops'):

    pairs        sphere-sphere contacts (``forces.pair_forces``: test, compaction, law, scatter)
    walls        sphere-wall contacts (``forces.wall_forces``)
    forces       the whole forces stage (``step.compute_forces``: the two above, kinematics,
                 type tables, body loads, gravity, usage and overlap checks)
    integration  the kicks and the drift (Verlet or symplectic Euler), lost bodies, sphere
                 positions
    bookkeeping  the rebuild decision (displacements), the finite check, the step counter
    rebuild      one rebuild of the pair list and the wall rows (``step.rebuild``), and its two
                 parts: rebuild_pairs (jax-md's list, the half list, pair history carried) and
                 rebuild_walls (candidates from the triangle grid, rows, shared vertices)
    step         one whole step without a rebuild (the decision taken, its result kept)
    step_rebuild one whole step with the rebuild taken

The stage sum (integration + forces + bookkeeping) is checked against ``step`` (the
``stage_sum_ratio`` field). The figures per sphere-step divide by the real spheres of the batch
(padding excluded). ``bytes_per_sphere_step`` is the amortised step: ``step`` plus the measured
rebuild fraction times what a rebuild adds (``step_rebuild - step``). Where a case is run (not
only compiled), ``--steps`` steps are timed after a warm-up on this process's cores
(``taskset -c 0`` for one core) and the stages are timed one by one (min of repeats): CPU time
per stage against bytes per stage. ``--buffers fitted`` first sizes every contact buffer to
1.1 x what ``--steps`` steps from the state need (the run's buffers are sized for its most
crowded moment). One JSON line per case. ``--phases`` samples B1 along its run instead
(``b1_phases``): the amortised step per interval and the run's time-weighted mean.

XLA:CPU's figures are what the CPU program moves between its fusions (each fusion's operands
and result), not what a GPU program would: the GPU's fusions differ (RESULTS.md, "Memory
traffic per sphere-step").
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
import tempfile
import time

CASES = ("b1", "bed16k", "bed256k", "bin8k", "b1_batch3", "full_pellet", "b1_discharge",
         "b1_dense", "bin8k_pour")
STAGES = ("pairs", "walls", "forces", "integration", "bookkeeping", "rebuild", "rebuild_pairs",
          "rebuild_walls", "step", "step_rebuild")


# ---- cases: (model, state, info, nl_fns, notes) after the state is made --------------------
def _simulation(model, body, info):
    from jaxdem.driver.run import Simulation

    return Simulation(model, body, info)


def _warm(sim, steps: int) -> dict:
    """Advance ``steps`` (the warm-up that makes the state); its rebuild fraction and growths."""
    import numpy as np

    r0 = np.asarray(sim.state.n_rebuilds).max()
    t0 = time.perf_counter()
    if steps:
        sim.advance(steps)
    wall = time.perf_counter() - t0
    n_sph = int(np.asarray(sim.model.particles.sphere_valid).sum())
    return dict(warmup_steps=steps, warmup_seconds=wall,
                warmup_particle_steps_per_s=n_sph * steps / wall if steps else None,
                warmup_rebuild_fraction=float(np.asarray(sim.state.n_rebuilds).max() - r0)
                / max(steps, 1), warmup_growths=sim.growths)


def b1_build(replicates: int = 1):
    """(model, body state, info) of B1 (seed 1, and 2, 3 for a batch) as built."""
    from benchmarks.b1 import SCENARIO
    from jaxdem.setup.build import build
    from jaxdem.setup.scenario import load_scenario

    scn = load_scenario(SCENARIO, overrides={"seed": 1})
    members, seeds = scn.members(replicates)
    return build(scn.materials, scn.interactions, scn.walls, members, scn.config, seeds=seeds)


def b1_sim(replicates: int = 1, steps: int = 2000):
    """B1 after ``steps`` steps."""
    sim = _simulation(*b1_build(replicates))
    return sim, _warm(sim, steps)


B1_DENSE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "b1_seed1_t0.9.npz")
BODY_FIELDS = ("pos", "quat", "vel", "angmom", "force", "torque")


def save_b1_dense(path: str = B1_DENSE, steps: int = 90000) -> str:
    """Run B1 (seed 1) ``steps`` steps (0.9 s: discharging, the contact buffer full) and store
    its bodies' kinematics and loads, time and step: the ``b1_dense`` case's state."""
    import numpy as np

    sim, _ = b1_sim(1, steps=steps)
    np.savez_compressed(path, **{k: np.asarray(getattr(sim.state, k))
                                 for k in (*BODY_FIELDS, "t", "step")})
    return path


def b1_dense_build():
    """(model, body state, info) of B1 with the bodies of ``save_b1_dense``'s stored state."""
    import numpy as np

    model, body, info = b1_build(1)
    with np.load(B1_DENSE) as stored:
        for k in (*BODY_FIELDS, "t", "step"):
            if np.shape(stored[k]) != np.shape(body[k]):
                raise ValueError(f"{B1_DENSE}: {k} has shape {np.shape(stored[k])}, B1 builds "
                                 f"{np.shape(body[k])}; run save_b1_dense again")
            body[k] = np.asarray(stored[k], np.asarray(body[k]).dtype)
    return model, body, info


def b1_dense_sim():
    """B1 at the stored state of ``save_b1_dense``, built from its bodies (no run to get there,
    so a GPU check can afford it): the pair and wall histories start empty (they move the same
    bytes), the buffers are B1's estimates grown to what the state and 50 steps from it need
    (the loads evaluate touching pairs and wall contacts only after the first step)."""
    model, body, info = b1_dense_build()
    sim = _simulation(model, body, info)
    return sim, dict(_warm(sim, 50), state=f"stored B1 state at t = {float(body['t'][0]):.3f} s")


def bed_sim(n: int, settle: int = 500):
    """The settling bed of ``benchmarks.throughput`` (a loose lattice falling into a box)."""
    from benchmarks.throughput import bed_case

    sim = _simulation(*bed_case(n, 1))
    return sim, _warm(sim, settle)


BIN_SIDE = 0.15  # [m] inner width of the square bin
BIN_HEIGHT = 0.30


def _grid_mesh(p0, u, v, nu: int, nv: int, skip=()):
    """A planar mesh: the parallelogram p0 + s u + t v as nu x nv quads (2 triangles each),
    without the cells (i, j) in ``skip``."""
    import numpy as np
    import trimesh

    p0, u, v = (np.asarray(a, float) for a in (p0, u, v))
    verts = np.array([p0 + u * i / nu + v * j / nv for i in range(nu + 1)
                      for j in range(nv + 1)])
    idx = lambda i, j: i * (nv + 1) + j  # noqa: E731
    faces = []
    for i in range(nu):
        for j in range(nv):
            if (i, j) in skip:
                continue
            a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            faces += [(a, b, c), (a, c, d)]
    mesh = trimesh.Trimesh(verts, np.asarray(faces), process=False)
    mesh.remove_unreferenced_vertices()
    return mesh


def bin_walls(folder: str, height: float = BIN_HEIGHT):
    """The square bin as STL files: four walls of 4 x 6 quads (192 triangles), a floor of
    7 x 7 quads with the middle 3 x 3 cut out (a square orifice, 80 triangles), and the
    orifice closed by a 2-triangle valve plate in the floor's plane (274 triangles)."""
    from jaxdem.walls.geometry import Wall

    h, s, z1 = BIN_SIDE / 2, BIN_SIDE, height
    meshes = {
        "wall_xlo": _grid_mesh((-h, -h, 0), (0, s, 0), (0, 0, z1), 4, 6),
        "wall_xhi": _grid_mesh((h, -h, 0), (0, s, 0), (0, 0, z1), 4, 6),
        "wall_ylo": _grid_mesh((-h, -h, 0), (s, 0, 0), (0, 0, z1), 4, 6),
        "wall_yhi": _grid_mesh((-h, h, 0), (s, 0, 0), (0, 0, z1), 4, 6),
        "floor": _grid_mesh((-h, -h, 0), (s, 0, 0), (0, s, 0), 7, 7,
                            skip={(i, j) for i in (2, 3, 4) for j in (2, 3, 4)}),
        "valve": _grid_mesh((-3 * s / 14, -3 * s / 14, 0), (3 * s / 7, 0, 0),
                            (0, 3 * s / 7, 0), 1, 1),
    }
    walls = []
    for name, mesh in meshes.items():
        path = os.path.join(folder, f"{name}.stl")
        mesh.export(path)
        walls.append(Wall(name, path, "steel"))
    return walls


BIN_MATERIALS = dict(pellet=(3602.0, 2.5e8, 0.25), steel=(7800.0, 5.2e11, 0.3))  # rho, E, nu
# (restitution, sliding, rolling friction) pellet-pellet and pellet-steel, as B1's
BIN_INTERACTIONS = {("pellet", "pellet"): (0.1, 0.57, 0.08),
                    ("pellet", "steel"): (0.64, 0.86, 0.15)}


def bin_positions(n: int = 8000, d: float = 0.008, seed: int = 0, gap: float = 0.05,
                  height: float = BIN_HEIGHT):
    """Centres [n, 3] of n spheres of diameter d on a jittered lattice (``gap`` of d between
    neighbours) from the floor of the bin up to ``height`` (0.15 m square: 8000 spheres of 8 mm
    stand ~0.19 m deep once in contact). Past a gap of 5 % the lattice keeps half a gap off the
    walls and floor, so that the jitter does not push a sphere into them."""
    import numpy as np

    from jaxdem.setup.fill import lattice_fill

    h = BIN_SIDE / 2
    m = max(gap - 0.05, 0.0) * d / 2
    return lattice_fill((-h + m, -h + m, m), (h - m, h - m, height), np.full(n, d),
                        np.random.default_rng(seed), gap=gap)


def bin_case(n: int = 8000, d: float = 0.008, seed: int = 0, gap: float = 0.05,
             height: float = BIN_HEIGHT):
    """The meshed bin (``bin_walls``, walls ``height`` tall) filled as ``bin_positions``."""
    import numpy as np

    from jaxdem.setup.build import SimConfig, build
    from jaxdem.setup.materials import Interaction, Material
    from jaxdem.setup.particles import pellets

    mats = [Material(k, *v) for k, v in BIN_MATERIALS.items()]
    inter = {k: Interaction(*v) for k, v in BIN_INTERACTIONS.items()}
    walls = bin_walls(tempfile.mkdtemp(prefix="bin8k_"), height)
    x = bin_positions(n, d, seed, gap, height)
    return build(mats, inter, walls, [pellets(x, np.full(n, d / 2), "pellet")],
                 SimConfig(dt=1e-5, dtype="float32"), seeds=[seed])


# poured: a loose lattice 0.36 m tall falls into the bin and settles ~0.19 m deep in 0.3 s
BIN_POUR = dict(settle=30000, gap=0.25, height=0.45)


def bin_sim(n: int = 8000, settle: int = 3000, **case):
    import numpy as np

    sim = _simulation(*bin_case(n, **case))
    notes = _warm(sim, settle)
    z = np.asarray(sim.state.pos)[0, :, 2]  # the bed, to set beside a peer code's
    return sim, dict(notes, top_z=float(z.max()), mean_z=float(z.mean()))


FULL_H = 4.665  # [m] the full scenario's drop height (experiments/scenarios/full.toml)


def full_pellet_sim():
    """One replicate of the ``full`` scenario's pellets at its first height, as built (buffers
    estimated from the scenario, ``experiments.procedure.member_hint``); not stepped."""
    from experiments.api import expand_runs
    from experiments.procedure import prepare_batch
    from experiments.scenario import resolve
    from jaxdem.setup.build import build

    scn = resolve("full")
    runs = expand_runs(scn, "pellet", FULL_H, None, [1])
    kwargs, _ = prepare_batch(scn, runs)
    sim = _simulation(*build(**kwargs))
    return sim, dict(warmup_steps=0, H=FULL_H, state="as filled (loose fill, not settled)")


def make_case(name: str, small: int | None = None):
    """(Simulation, notes) of a named case; ``small``: a tiny bed of that many spheres."""
    if name == "tiny":
        return bed_sim(small or 300, settle=50)
    if name == "b1":
        return b1_sim(1)
    if name == "b1_batch3":
        return b1_sim(3)
    if name == "b1_discharge":  # t = 0.9 s: the hopper discharging, the contact buffer full
        return b1_sim(1, steps=90000)
    if name == "b1_dense":  # b1_discharge's state, stored: no 90 000 steps to get there
        return b1_dense_sim()
    if name == "bed16k":
        return bed_sim(16000)
    if name == "bed256k":
        return bed_sim(256000, settle=20)
    if name == "bin8k":
        return bin_sim()
    if name == "bin8k_pour":
        return bin_sim(**BIN_POUR)
    if name == "full_pellet":
        return full_pellet_sim()
    raise ValueError(f"unknown case {name!r}; one of {CASES}")


# ---- the stages ---------------------------------------------------------------------------
def stage_functions(model, nl_fns) -> dict:
    """Name -> f(model_b, state_b), each vmapped over the batch as in ``make_batched_step``."""
    import jax

    from jaxdem.contact.law import history_inits
    from jaxdem.driver import status as st
    from jaxdem.pytree import replace
    from jaxdem.search.neighbors import batch_needs_rebuild, rebuild_pairs
    from jaxdem.stepping.forces import pair_forces, sphere_kinematics, type_tables, wall_forces
    from jaxdem.stepping.integrate import drift, kick
    from jaxdem.stepping.step import (
        _displacements,
        check_finite,
        compute_forces,
        live,
        lose,
        model_axes,
        place_spheres,
        rebuild,
    )
    from jaxdem.walls.contacts import rebuild_walls

    axes = model_axes(model)
    vm = lambda f: jax.vmap(lambda m, s: f(live(m, s), s), in_axes=(axes, 0))  # noqa: E731

    def pairs(m, s):
        m = live(m, s)
        return pair_forces(m, s, sphere_kinematics(m, s), type_tables(m.params))

    def walls(m, s):
        m = live(m, s)
        return wall_forces(m, s, sphere_kinematics(m, s), type_tables(m.params))

    # velocity Verlet (kick dt/2, drift, forces, kick dt/2) or symplectic Euler (forces, kick
    # dt, drift), as ``step.make_batched_step``
    verlet = model.integrator == "verlet"
    first_kick = 0.5 if verlet else 1.0

    def integration(m, s):
        s = place_spheres(m, lose(m, drift(m, kick(m, s, first_kick))))
        return kick(m, s, 0.5) if verlet else s

    v_rebuild = vm(lambda m, s: rebuild(m, s, nl_fns))

    def rebuild_pair_list(m, s):
        return rebuild_pairs(nl_fns, s, m.particles, m.cell_origin, m.skin, m.capacities.pairs,
                             history_inits(m.law, "pair"))

    def rebuild_wall_rows(m, s):
        c = m.capacities
        return rebuild_walls(m.walls, s, m.particles, m.skin, c.wall_rows, c.wall_slots,
                             c.wall_listed(), history_inits(m.law, "wall"))

    v_disp = vm(_displacements)

    def decide(model_b, state_b):
        d_s, d_w = v_disp(model_b, state_b)
        return batch_needs_rebuild(d_s, d_w, state_b.status == st.OK, model.skin)

    def bookkeeping(model_b, state_b):
        need = decide(model_b, state_b)
        out = vm(check_finite)(model_b, state_b)
        return replace(out, step=out.step + 1), need

    def step(model_b, state_b, with_rebuild: bool):
        if not verlet:
            state_b = vm(compute_forces)(model_b, state_b)
        state_b = vm(lambda m, s: lose(m, drift(m, kick(m, s, first_kick))))(model_b, state_b)
        state_b = vm(place_spheres)(model_b, state_b)
        need = decide(model_b, state_b)
        if with_rebuild:
            state_b = v_rebuild(model_b, state_b)
        if verlet:
            state_b = vm(lambda m, s: kick(m, s, 0.5))(model_b,
                                                       vm(compute_forces)(model_b, state_b))
        out = vm(check_finite)(model_b, state_b)
        return replace(out, step=out.step + 1), need

    return {
        "pairs": jax.vmap(pairs, in_axes=(axes, 0)),
        "walls": jax.vmap(walls, in_axes=(axes, 0)),
        "forces": vm(compute_forces),
        "integration": vm(integration),
        "bookkeeping": bookkeeping,
        "rebuild": v_rebuild,
        "rebuild_pairs": vm(rebuild_pair_list),
        "rebuild_walls": vm(rebuild_wall_rows),
        "step": lambda m, s: step(m, s, False),
        "step_rebuild": lambda m, s: step(m, s, True),
    }


def _cost(compiled) -> dict:
    ca = compiled.cost_analysis()
    if isinstance(ca, (list, tuple)):
        ca = ca[0] if ca else {}
    return {"bytes": float(ca.get("bytes accessed", 0.0)), "flops": float(ca.get("flops", 0.0))}


def _time(compiled, model, state, repeats: int, inner: int) -> float:
    """Min over ``repeats`` of the mean wall seconds of ``inner`` calls (each on its own copy
    of ``state``, made before the clock starts: the program consumes its donated state)."""
    import jax
    import jax.numpy as jnp

    fresh = lambda: jax.block_until_ready(jax.tree.map(jnp.copy, state))  # noqa: E731
    jax.block_until_ready(compiled(model, fresh()))
    best = float("inf")
    for _ in range(repeats):
        copies = [fresh() for _ in range(inner)]
        t0 = time.perf_counter()
        for c in copies:
            out = compiled(model, c)
        jax.block_until_ready(out)
        best = min(best, (time.perf_counter() - t0) / inner)
    return best


def fit_buffers(sim, steps: int) -> dict:
    """Size every contact buffer to 1.1 x what ``steps`` steps from the state need, plus 8
    (wall slots: the need + 1), and rebuild the state in them; returns the need."""
    import jax.numpy as jnp
    import numpy as np

    from jaxdem.model import USAGE, Capacities
    from jaxdem.pytree import replace

    # the state's usage is the most each buffer has held since the start: counted afresh here
    start = sim.state = replace(sim.state, usage=jnp.zeros_like(sim.state.usage))
    sim.advance(steps)
    need = np.asarray(sim.state.usage).max(axis=0)
    probe, sim.state = sim.state, start
    sim.resize(Capacities(**{k: int(u) + 1 if k == "wall_slots" else int(1.1 * u) + 8
                             for k, u in zip(USAGE, need)}), probe)
    return dict(zip(USAGE, need.tolist()))


def buffers(sim) -> dict:
    """Per buffer [need, size]: the contact buffers (``Simulation.buffers``) and jax-md's
    neighbour table (rows x width, cell capacity)."""
    import numpy as np

    out = sim.buffers()
    nb = sim.state.nbrs
    idx = getattr(nb, "idx", None)
    if idx is not None:
        out["jaxmd_idx_shape"] = list(np.shape(idx))
        out["jaxmd_max_occupancy"] = int(np.asarray(nb.max_occupancy).reshape(-1)[0])
        cap = getattr(nb, "cell_list_capacity", None)
        out["jaxmd_cell_capacity"] = (None if cap is None
                                      else int(np.asarray(cap).reshape(-1)[0]))
    return out


def measure(sim, steps: int, repeats: int = 3, inner: int = 5, run: bool = True,
            time_stages: bool = True, notes: dict | None = None, only=None,
            chunk: bool = True) -> dict:
    """Cost analysis of every stage of ``sim``'s step (``only``: those named); with ``run``,
    ``steps`` timed steps (particle-steps/s, rebuild fraction) and each stage's CPU time;
    with ``chunk``, the driver's chunk program too (``chunk_program``)."""
    import jax
    import numpy as np

    from jaxdem.driver.run import programs

    model, state = sim.model, sim.state
    n_sph = int(np.asarray(model.particles.sphere_valid).sum())
    fns = stage_functions(model, sim.nl_fns)
    stages, compiled = {}, {}
    for name, f in fns.items():
        if only is not None and name not in only:
            continue
        t0 = time.perf_counter()
        # the state donated, as the run's loop carries it: a stage that returns buffers it
        # did not change then aliases them instead of copying them
        compiled[name] = jax.jit(f, donate_argnums=(1,)).lower(model, state).compile()
        c = _cost(compiled[name])
        stages[name] = dict(bytes_per_sphere=c["bytes"] / n_sph,
                            flops_per_sphere=c["flops"] / n_sph,
                            compile_seconds=time.perf_counter() - t0)
    out = dict(n_spheres=n_sph, batch=int(np.shape(state.pos)[0]), stages=stages,
               buffers=buffers(sim), capacities=str(model.capacities), **(notes or {}))
    if chunk:  # XLA counts a while loop's body and a conditional's branches once each
        whole = _cost(programs(model, sim.nl_fns).chunk.lower(model, state, 1).compile())
        out["chunk_program"] = dict(bytes_per_sphere=whole["bytes"] / n_sph,
                                    flops_per_sphere=whole["flops"] / n_sph)
    if run and steps:
        sim.advance(1)  # compiled; any growth happens here
        jax.block_until_ready(sim.state.pos)
        r0, g0 = np.asarray(sim.state.n_rebuilds).copy(), sim.growths
        t0 = time.perf_counter()
        sim.advance(steps)
        jax.block_until_ready(sim.state.pos)
        wall = time.perf_counter() - t0
        out.update(steps=steps, particle_steps_per_s=n_sph * steps / wall,
                   ms_per_step=wall / steps * 1e3,
                   rebuild_fraction=float((np.asarray(sim.state.n_rebuilds) - r0).max() / steps),
                   growths_in_window=sim.growths - g0)
        if sim.growths != g0:  # the stages above are for the old buffers: the timing is not
            out["note_growth"] = "buffers grew in the timed window"
    if time_stages:
        for name, c in compiled.items():
            stages[name]["ms"] = _time(c, model, state, repeats, inner) * 1e3
    return out


def summarise(out: dict, rebuild_fraction: float | None = None) -> dict:
    """The headline figures from the stages: per sphere-step without and with the rebuild
    amortised; the stage sum against the whole step."""
    nan = dict(bytes_per_sphere=float("nan"), flops_per_sphere=float("nan"))
    s = {k: out["stages"].get(k, nan) for k in STAGES}
    f = out.get("rebuild_fraction") if rebuild_fraction is None else rebuild_fraction
    with_rb = s["step_rebuild"] if "step_rebuild" in out["stages"] else None
    if with_rb is not None:  # what the rebuild adds to the step
        add = with_rb["bytes_per_sphere"] - s["step"]["bytes_per_sphere"]
        add_fl = with_rb["flops_per_sphere"] - s["step"]["flops_per_sphere"]
    else:  # not compiled: the rebuild alone stands in
        add, add_fl = s["rebuild"]["bytes_per_sphere"], s["rebuild"]["flops_per_sphere"]
    parts = ("integration", "forces", "bookkeeping")
    total = sum(s[k]["bytes_per_sphere"] for k in parts)
    res = dict(
        forces_bytes_per_sphere_step=s["forces"]["bytes_per_sphere"],
        pairs_bytes_per_sphere_step=s["pairs"]["bytes_per_sphere"],
        walls_bytes_per_sphere_step=s["walls"]["bytes_per_sphere"],
        integration_bytes_per_sphere_step=s["integration"]["bytes_per_sphere"],
        bookkeeping_bytes_per_sphere_step=s["bookkeeping"]["bytes_per_sphere"],
        step_bytes_per_sphere_step=s["step"]["bytes_per_sphere"],
        rebuild_bytes_per_sphere=s["rebuild"]["bytes_per_sphere"],
        rebuild_pairs_bytes_per_sphere=s["rebuild_pairs"]["bytes_per_sphere"],
        rebuild_walls_bytes_per_sphere=s["rebuild_walls"]["bytes_per_sphere"],
        rebuild_added_bytes_per_sphere=add,
        stage_sum_bytes_per_sphere_step=total,
        stage_sum_ratio=total / s["step"]["bytes_per_sphere"],
        rebuild_fraction=f,
        bytes_per_sphere_step=s["step"]["bytes_per_sphere"] + (f or 0.0) * add,
        flops_per_sphere_step=s["step"]["flops_per_sphere"] + (f or 0.0) * add_fl,
        forces_flops_per_sphere_step=s["forces"]["flops_per_sphere"],
        rebuild_flops_per_sphere=s["rebuild"]["flops_per_sphere"],
    )
    res["h100_bound_sphere_steps_per_s"] = 3.35e12 / res["bytes_per_sphere_step"]
    return res


def commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, cwd=os.path.dirname(os.path.abspath(__file__)),
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


# what a case does: (run the timed window, time the stages, rebuild fraction if not run)
PLAN = {
    "b1": (True, True, None),
    "bed16k": (True, True, None),
    "bed256k": (True, False, None),
    "bin8k": (True, True, None),
    "bin8k_pour": (True, True, None),
    "b1_batch3": (True, False, None),
    "b1_discharge": (True, True, None),
    "b1_dense": (True, True, None),
    # not stepped: a loose fill would rebuild every few steps while it falls; B1's whole-run
    # figure (0.029, benchmarks/RESULTS.md) stands in
    "full_pellet": (False, False, 0.029),
}


def run_case(name: str, steps: int, small: int | None = None, fitted: bool = False) -> dict:
    import jax

    plan = PLAN.get(name, (True, True, None))
    t0 = time.perf_counter()
    try:
        sim, notes = make_case(name, small)
    except MemoryError as err:
        return dict(case=name, skipped=f"memory: {err}")
    notes["setup_seconds"] = time.perf_counter() - t0
    if fitted:
        notes["buffers_fitted_to"] = fit_buffers(sim, steps)
    out = measure(sim, steps, run=plan[0], time_stages=plan[1], notes=notes)
    if plan[2] is not None:
        out["rebuild_fraction_assumed"] = plan[2]
    out = dict(case=name, **{**out, **summarise(out, plan[2])})
    out.update(device=str(jax.devices()[0]).replace(" ", ""), platform=jax.default_backend(),
               dtype=str(sim.state.pos.dtype), commit=commit(), cpu_count=os.cpu_count(),
               affinity=len(os.sched_getaffinity(0)), growths=sim.growths,
               xla_flags=os.environ.get("XLA_FLAGS", ""), failed=_failed(sim))
    return out


def _failed(sim) -> list[dict]:
    """The members that failed (their figures are a dead member's: not the step's)."""
    return [dict(member=r.member, status=r.reason, step=r.step, particle=r.particle)
            for r in sim.reports()]


def b1_phases(times, steps: int, fitted: bool):
    """B1 (seed 1) sampled along its run, from t = ``times[0]`` to ``times[-1]``.

    At each time but the last, the step and the step with a rebuild are compiled with the
    buffers of that moment (the run's; with ``fitted``, first resized to what the next
    ``steps`` steps need, 1.1 x + 8, and grown by the run as it goes on) and amortised by the
    rebuild fraction of the interval up to the next time. One line per interval, then one
    with the run's time-weighted mean (a generator: each line as soon as it is measured)."""
    import jax
    import numpy as np

    sim, _ = b1_sim(1, steps=0)
    dt = float(np.asarray(sim.model.dt).reshape(-1)[0])
    marks = [round(t / dt) for t in times]  # step counts
    rows, now = [], 0
    for (t0, t1), (k0, k1) in zip(itertools.pairwise(times), itertools.pairwise(marks),
                                  strict=True):
        if k0 > now:
            sim.advance(k0 - now)
        now = k0
        row = dict(case="b1_phase", t_start=t0, t_end=t1)
        if fitted:
            row["buffers_fitted_to"] = fit_buffers(sim, steps)
        m = measure(sim, 0, run=False, time_stages=False, only=("step", "step_rebuild"),
                    chunk=False)
        r0, g0, w0 = np.asarray(sim.state.n_rebuilds).max(), sim.growths, time.perf_counter()
        sim.advance(k1 - now)
        jax.block_until_ready(sim.state.pos)
        f = float(np.asarray(sim.state.n_rebuilds).max() - r0) / (k1 - now)
        row.update(seconds=time.perf_counter() - w0, growths_in_interval=sim.growths - g0,
                   buffers=m["buffers"], **summarise(m, f))
        now = k1
        rows.append({k: row[k] for k in ("case", "t_start", "t_end", "rebuild_fraction",
                                         "step_bytes_per_sphere_step",
                                         "rebuild_added_bytes_per_sphere",
                                         "bytes_per_sphere_step", "growths_in_interval",
                                         "seconds", "buffers", *(("buffers_fitted_to",)
                                                                 if fitted else ()))})
        yield rows[-1]
    w = np.diff(times)
    mean = float(np.dot(w, [r["bytes_per_sphere_step"] for r in rows]) / w.sum())
    yield dict(case="b1_run", t_start=times[0], t_end=times[-1],
               buffers="fitted" if fitted else "run", bytes_per_sphere_step=mean,
               h100_bound_sphere_steps_per_s=3.35e12 / mean, growths=sim.growths,
               failed=_failed(sim), platform=jax.default_backend(),
               dtype=str(sim.state.pos.dtype), commit=commit())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", nargs="+", default=list(CASES))
    ap.add_argument("--steps", type=int, default=200, help="timed steps per case")
    ap.add_argument("--buffers", choices=("run", "fitted"), default="run",
                    help="fitted: every contact buffer sized to what --steps steps need")
    ap.add_argument("--phases", nargs="+", type=float, metavar="T",
                    help="instead of --cases: B1 sampled at these times [s] (b1_phases)")
    ap.add_argument("--save-b1-dense", action="store_true",
                    help=f"run B1 to 0.9 s and store the b1_dense case's state ({B1_DENSE})")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from jaxdem.driver import xla_flags

    xla_flags.apply()  # the measured CPU setting (RESULTS.md); JAXDEM_KEEP_XLA_FLAGS=1 skips it
    if args.save_b1_dense:
        os.makedirs(os.path.dirname(B1_DENSE), exist_ok=True)
        print(save_b1_dense())
        return 0
    if args.phases:
        if len(args.phases) < 2 or any(b <= a for a, b in itertools.pairwise(args.phases)):
            ap.error(f"--phases: at least two increasing times, got {args.phases}")
        for row in b1_phases(args.phases, args.steps, args.buffers == "fitted"):
            print(json.dumps(row) if args.json else row, flush=True)
        return 0
    for name in args.cases:
        try:
            out = run_case(name, args.steps, fitted=args.buffers == "fitted")
        except Exception as err:  # one case failing must not hide the others
            out = dict(case=name, skipped=f"{type(err).__name__}: {err}"[:500])
        print(json.dumps(out) if args.json else out, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
