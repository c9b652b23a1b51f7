"""Clumps against free spheres, and what one cell size does to a pellet-sinter mixture.

    python -m benchmarks.clump_throughput --spheres 8800 --steps 100 --json
    python -m benchmarks.clump_throughput --cases paper --lists off auto --repeats 3 --json

Cases (each one JSON line per list mode and repeat): a settling bed of 44-sphere sinter clumps;
the same number of free spheres (the clumps' own spheres, released); a 50/50-by-mass mixture of
20 mm pellets and 20 mm clumps; "paper": a 50/50-by-mass mixture like the paper's, pellets of
9-16 mm and clumps of d_eq 5.6-31.5 mm drawn from experiments/data/psd_sinter.csv (smallest
clump sphere ~1 mm). ``--lists`` runs each case with one neighbour list ("off") and with the
automatic size classes ("auto"), alternating, so a loaded machine hits both alike.
Reported: sphere-steps/s, the neighbour structures (jax-md widths, cell capacities, index
memory; for class lists fine, coarse and fine-to-coarse), the pair capacity and the time of one
rebuild of the whole batch.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax
import numpy as np


def _paper_templates(rng, n: int):
    """n 44-sphere templates scaled to d_eq drawn by mass from the sinter PSD (5.6-31.5 mm)."""
    from pathlib import Path

    from jaxdem.clumps import load_shipped_templates

    csv = Path(__file__).resolve().parents[1] / "experiments" / "data" / "psd_sinter.csv"
    rows = [line.split(",") for line in csv.read_text().splitlines() if line[:1].isdigit()]
    d, q = np.array(rows, float).T
    by_mass = np.interp(rng.random(50 * n), q, d) * 1e-3
    w = by_mass ** -3.0  # a by-mass sample resampled by count
    d_eq = rng.choice(by_mass, n, p=w / w.sum())
    tmpl = load_shipped_templates(44)
    return [tmpl[k % len(tmpl)].scaled(float(x)) for k, x in enumerate(d_eq)]


def _scene(kind: str, n_spheres: int, seed: int = 0, size_classes: str = "auto",
           speed: float = 0.0):
    from jaxdem.clumps import load_shipped_templates
    from jaxdem.setup.build import SimConfig, build
    from jaxdem.setup.fill import lattice_fill
    from jaxdem.setup.materials import Interaction, Material
    from jaxdem.setup.particles import clumps, pellets
    from jaxdem.walls import primitives as pr
    from jaxdem.walls.geometry import Wall

    rng = np.random.default_rng(seed)
    mats = [Material("sinter", 3200.0, 2.5e8, 0.25), Material("pellet", 3602.0, 2.5e8, 0.25),
            Material("steel", 7800.0, 5.2e11, 0.3)]
    c = Interaction(0.3, 0.6, 0.1)
    inter = {(a, b): c for a in ("sinter", "pellet", "steel") for b in ("sinter", "pellet")}
    tmpl = [t.scaled(0.02) for t in load_shipped_templates(44)]
    per = tmpl[0].n_spheres
    if kind == "paper":
        # clumps, then 9-16 mm pellets up to the same mass: 50/50 by mass
        n_cl = max(2, n_spheres // (per + 3))
        tmpl = _paper_templates(rng, n_cl)
        d_p = rng.uniform(0.009, 0.016, 20 * n_cl)
        m = np.cumsum(np.pi / 6 * d_p ** 3) * mats[1].density
        m_cl = sum(t.volume for t in tmpl) * mats[0].density
        d_p = d_p[: int(np.searchsorted(m, m_cl)) + 1]
    bound = max(float(np.max(np.linalg.norm(t.centres, axis=1) + t.radii)) for t in tmpl)
    d_slot = 2.0 * bound
    if kind == "clumps":
        n_b = n_spheres // per
    elif kind == "spheres":
        n_b = n_spheres
        d_slot = 2 * max(t.radii.max() for t in tmpl) * 1.05
    elif kind == "paper":
        n_b = n_cl + len(d_p)
    else:
        n_b = n_spheres // (per + 1)
    side = d_slot * np.ceil(np.sqrt(n_b / 6.0)) + 0.02
    per_layer = np.floor((side - 0.001) / (1.05 * d_slot)) ** 2
    height = d_slot * 1.05 * (np.ceil(n_b / per_layer) + 2) + 0.02
    lo, hi = (-side / 2, -side / 2, 0.0), (side / 2, side / 2, height)
    walls = [Wall("box", pr.box(lo, hi), "steel")]
    x = lattice_fill(lo, hi, np.full(n_b, d_slot), rng)
    q = rng.normal(size=(n_b, 4))
    v = rng.normal(0.0, speed / np.sqrt(3.0), (n_b, 3))  # rms speed: a flowing bed
    ids = rng.integers(0, len(tmpl), n_b)
    if kind == "paper":
        ps = clumps(x[:n_cl], q[:n_cl], tmpl, np.arange(n_cl), "sinter", v[:n_cl]) + pellets(
            x[n_cl:], 0.5 * d_p, "pellet", v[n_cl:])
    elif kind == "clumps":
        ps = clumps(x, q, tmpl, ids, "sinter", v)
    elif kind == "spheres":
        radii = np.concatenate([t.radii for t in tmpl])
        ps = pellets(x, rng.choice(radii, n_b), "sinter", v)
    else:  # equal mass: pellets of the clumps' equivalent diameter, half the bodies each
        half = n_b // 2
        ps = clumps(x[:half], q[:half], tmpl, ids[:half], "sinter", v[:half]) + pellets(
            x[half:], 0.5 * tmpl[0].equivalent_diameter, "pellet", v[half:])
    return build(mats, inter, walls, [ps], SimConfig(dt="auto", size_classes=size_classes))


def measure(kind, n_spheres, steps, settle, size_classes="auto", speed=0.0):
    from jaxdem.driver.run import Simulation
    from jaxdem.setup.size_classes import describe

    model, body, info = _scene(kind, n_spheres, size_classes=size_classes, speed=speed)
    sim = Simulation(model, body, info)
    sim.advance(settle)
    jax.block_until_ready(sim.state.pos)
    rebuild = sim._rebuild_fn()
    jax.block_until_ready(rebuild(sim.model, sim.state).pair_i)  # compile
    t0 = time.perf_counter()
    for _ in range(5):
        jax.block_until_ready(rebuild(sim.model, sim.state).pair_i)
    t_rebuild = (time.perf_counter() - t0) / 5
    n0 = int(np.asarray(sim.state.n_rebuilds)[0])
    t0 = time.perf_counter()
    sim.advance(steps)
    jax.block_until_ready(sim.state.pos)
    wall = time.perf_counter() - t0
    s = sum(info.n_spheres)
    cl = info.classes
    return dict(case=kind, lists=size_classes, speed=speed, n_spheres=s,
                n_bodies=sum(info.n_bodies),
                steps=steps, sphere_steps_per_s=s * steps / wall, dt=info.dt,
                rayleigh_dt=info.rayleigh_dt, r_min=float(np.min(model.particles.radius)),
                r_max=float(np.max(model.particles.radius)),
                classes=None if cl is None else dict(threshold=cl.threshold, fine=cl.n_fine,
                                                     coarse=cl.n_coarse, cutoffs=cl.cutoffs),
                **describe(sim.state.nbrs), pair_capacity=sim.model.capacities.pairs,
                cutoff=info.cutoff, rebuild_ms=1e3 * t_rebuild,
                rebuilds=int(np.asarray(sim.state.n_rebuilds)[0]) - n0,
                device=str(jax.devices()[0]).replace(" ", ""), dtype="float32",
                cpu_count=os.cpu_count())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--spheres", type=int, default=4400)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--settle", type=int, default=500)
    ap.add_argument("--cases", nargs="+", default=["spheres", "clumps", "mixture"],
                    choices=["spheres", "clumps", "mixture", "paper"])
    ap.add_argument("--lists", nargs="+", default=["auto"], choices=["auto", "on", "off"],
                    help="neighbour lists: one list (off), size classes (on), or the rule")
    ap.add_argument("--repeats", type=int, default=1, help="alternating repeats of each mode")
    ap.add_argument("--speed", type=float, default=0.0,
                    help="rms initial speed [m/s] (0: a bed settling from rest)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    for _ in range(args.repeats):  # alternate everything, so load drifts hit all alike
        for kind in args.cases:
            for mode in args.lists:
                out = measure(kind, args.spheres, args.steps, args.settle, mode, args.speed)
                print(json.dumps(out) if args.json else out, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
