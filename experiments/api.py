"""The experiment's entry point for the campaign: replicates (and parameter sets) as one batch.

    results = run_replicates("tiny", "pellet", H=0.3, params={"mu_s_PP": 0.5}, seeds=[1, 2])
    results[0].kpis.m_h, results[0].status

Each result holds the KPIs of one member (``experiments.kpis.HeapKPIs``), its status ('ok' or
the failure reason, in which case ``kpis`` is None), and the data the outputs are drawn from.

``sharding``: a ``jax.sharding.NamedSharding`` over a 1-D device mesh whose axis partitions
the batch (member) axis, e.g. ``NamedSharding(Mesh(jax.local_devices(), ("batch",)),
PartitionSpec("batch"))``. The batch then runs as one SPMD program over the mesh: every state
leaf and every per-member model leaf (the walls' motion included) is split along the member
axis, the shared walls are replicated. A batch whose size is not a multiple of the device
count is padded with copies of its last member (their results are dropped): a copy changes
none of the batch-wide decisions (rebuild, buffer growth, early stop) that the real members
see.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from experiments.kpis import DischargeSeries, HeapSnapshot, KPISetup, compute_heap_kpis
from experiments.procedure import Layout, RunSpec, early_stop, observer, prepare_batch
from experiments.replicate import ReplicateResult
from experiments.scenario import (
    MATERIALS,
    Scenario,
    ScenarioError,
    check_parameters,
    resolve,
)
from jaxdem.driver.compile_cache import compile_counts, counts_since
from jaxdem.driver.status import Status

if TYPE_CHECKING:
    from jax.sharding import NamedSharding

DEFAULT_CAPACITY_MULTIPLIER = 1.5  # jaxdem.driver.run.Simulation's default


def kpi_setup(scn: Scenario, H: float) -> KPISetup:
    return KPISetup(scale=scn.rig.bench_scale(), outlet_height=H, t_open=scn.procedure.t_open,
                    **scn.kpi)


def _member_snapshot(sim, b: int, offset: float) -> HeapSnapshot:
    """Member b's final bodies and spheres (padding removed, rig offset undone)."""
    p = sim.model.particles
    valid = np.asarray(p.body_valid[b])
    svalid = np.asarray(p.sphere_valid[b])
    rho = np.asarray(sim.model.params.density[b], np.float64)[np.asarray(p.body_material[b])]
    shift = np.array([offset, 0.0, 0.0])
    pos = np.asarray(sim.state.pos[b], np.float64)[valid] - shift
    return HeapSnapshot(
        positions=pos, velocities=np.asarray(sim.state.vel[b], np.float64)[valid],
        masses=(rho * np.asarray(p.volume[b], np.float64))[valid], densities=rho[valid],
        sphere_centres=np.asarray(sim.state.sphere_pos[b], np.float64)[svalid] - shift,
        sphere_radii=np.asarray(p.radius[b], np.float64)[svalid],
        sphere_body=np.asarray(p.sphere_body[b])[svalid].astype(np.intp))


def _on_plate(scn: Scenario, snap: HeapSnapshot) -> float:
    b = scn.rig.bench
    x, y, z = snap.positions.T
    y0, y1 = b.plate_y
    on = (z > 0) & (x >= b.plate_x[0]) & (x <= b.plate_x[1]) & (y >= y0) & (y <= y1)
    return float(snap.masses[on].sum())


def capacity_multiplier(scn: Scenario) -> float:
    """``simulation.capacity_multiplier``: head room of the jax-md neighbour list over the
    occupancy at allocation (the engine grows it on overflow; more room, fewer regrowths)."""
    v = scn.simulation.get("capacity_multiplier", DEFAULT_CAPACITY_MULTIPLIER)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 1:
        raise ScenarioError(f"simulation.capacity_multiplier = {v!r}: must be a finite number "
                            ">= 1")
    return float(v)


def check_sharding(sharding: Any) -> int:
    """The device count of a batch-axis ``NamedSharding`` (a clear error for anything else)."""
    from jax.sharding import NamedSharding

    if not isinstance(sharding, NamedSharding):
        raise ValueError(f"sharding = {sharding!r}: give a jax.sharding.NamedSharding over a "
                         "1-D device mesh")
    names = sharding.mesh.axis_names
    spec = tuple(sharding.spec)
    while spec and spec[-1] is None:
        spec = spec[:-1]
    if len(names) != 1 or spec != (names[0],):
        raise ValueError(f"sharding = {sharding!r}: needs a 1-D mesh and PartitionSpec(axis) "
                         "with the batch (member) axis partitioned over it")
    return int(sharding.mesh.size)


def shard_simulation(sim, sharding: NamedSharding) -> None:
    """Place ``sim``'s model and state on the mesh of ``sharding`` (see the module doc).

    Which model leaves are per member follows ``jaxdem.stepping.step.model_axes`` (axis 0: split,
    None: shared, replicated); every state leaf has the member axis first."""
    import jax
    from jax.sharding import NamedSharding, PartitionSpec

    from jaxdem.stepping.step import model_axes

    mesh = sharding.mesh
    split = NamedSharding(mesh, PartitionSpec(mesh.axis_names[0]))
    shared = NamedSharding(mesh, PartitionSpec())
    spec = jax.tree.map(lambda a: shared if a is None else split, model_axes(sim.model),
                        is_leaf=lambda a: a is None)
    sim.model = jax.device_put(sim.model, spec)
    sim.state = jax.device_put(sim.state, split)


def run_batch(scenario: str | Path | Scenario, runs: Sequence[RunSpec], progress: bool = True,
              end_time: float | None = None, sharding: NamedSharding | None = None,
              width: int | None = None, heights: Sequence[float] | None = None
              ) -> list[ReplicateResult]:
    """Run every ``RunSpec`` as one member of one batch; KPIs per member.

    sharding: optional batch-axis ``NamedSharding`` (module doc); the batch is padded to a
    multiple of its device count. width: pad the batch to this many members (copies of the
    last run, whose results are dropped), so that batches of every size share one compiled
    program; heights: the rig copies to build (``prepare_batch``)."""
    from jaxdem.driver.run import STEP_PROGRAMS, Simulation
    from jaxdem.setup.build import build

    scn = resolve(scenario)
    runs = list(runs)
    capacity = capacity_multiplier(scn)
    n = len(runs)
    if width is not None and (isinstance(width, bool) or not isinstance(width, int)
                              or width < 1):
        raise ScenarioError(f"width = {width!r}: must be an integer >= 1 (members per batch)")
    members = runs + runs[-1:] * max(0, (width or 0) - n)
    if sharding is not None:
        members = members + runs[-1:] * (-len(members) % check_sharding(sharding))
    counts = compile_counts()
    t_prep = time.perf_counter()
    kwargs, layout = prepare_batch(scn, members, heights)
    fill_seconds = time.perf_counter() - t_prep
    model, state, info = build(**kwargs)
    sim = Simulation(model, state, info, capacity_multiplier=capacity)
    if sharding is not None:
        shard_simulation(sim, sharding)
    t_end = scn.procedure.end_time if end_time is None else float(end_time)
    p = sim.model.particles
    masses = np.asarray(sim.model.params.density)[np.arange(len(members))[:, None],
                                                  np.asarray(p.body_material)] * np.asarray(
                                                      p.volume)
    observe = observer(scn, layout, masses, np.asarray(p.body_valid))
    res = sim.run(t_end, record_every=scn.procedure.record_every, progress=progress,
                  stop_when=early_stop(scn),
                  batch_observer=lambda state: observe(state.pos, state.vel))
    wall = res.wall_seconds
    failed = {r.member: r for r in sim.reports()}
    out = [_result(scn, sim, res, layout, b, run, failed.get(b), wall)
           for b, run in enumerate(runs)]
    batch = dict(width=len(members), growths=sim.growths, grown=sim.grown,
                 buffers=sim.buffers(), rebuilds=int(np.asarray(sim.state.n_rebuilds).max()),
                 fill_seconds=fill_seconds,
                 **counts_since(counts, STEP_PROGRAMS))
    for r in out:
        r.batch = batch
    return out


def _result(scn, sim, res, layout: Layout, b: int, run: RunSpec, report, wall: float
            ) -> ReplicateResult:
    k = layout.member_rig[b]
    snap = _member_snapshot(sim, b, layout.offsets[k])
    series = {"t": res.times, "max_z": res.series["max_z"][:, b],
              "hopper_mass": res.series["hopper_mass"][:, b, k], "ke": res.series["ke"][:, b]}
    common = dict(seed=run.seed, params=run.params, wall_seconds=wall,
                  n_particles=snap.positions.shape[0], steps=res.steps, material=run.material,
                  H=run.H, n_spheres=snap.sphere_radii.shape[0], series=series, snapshot=snap,
                  fill=layout.fills[b], m_on_plate=_on_plate(scn, snap))
    if report is not None:
        return ReplicateResult(kpis=None, status=report.status,
                               message=f"{report.reason} at t = {report.time:.4g} s "
                               f"(body {report.particle})", **common)
    try:
        kpis = compute_heap_kpis(snap, DischargeSeries(series["t"], series["max_z"],
                                                       series["hopper_mass"]),
                                 kpi_setup(scn, run.H))
    except ValueError as err:
        return ReplicateResult(kpis=None, status=Status.KPI_ERROR,
                               message=f"{Status.KPI_ERROR.label}: {err}", **common)
    if kpis.flags:
        return ReplicateResult(kpis=kpis, status=Status.FLAGGED, message=(
            f"{Status.FLAGGED.label}: " + ", ".join(kpis.flags)), **common)
    return ReplicateResult(kpis=kpis, status=Status.OK, message=Status.OK.label, **common)


def expand_runs(scn: Scenario, material: str, H: float | Sequence[float],
                params: dict | Sequence[dict] | None, seeds: Sequence[int]) -> list[RunSpec]:
    """RunSpecs for replicates: ``H`` and ``params`` are one value or one per seed."""
    if material not in MATERIALS:
        raise ScenarioError(f"material must be one of {MATERIALS}, got {material!r}")
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ScenarioError("seeds: give at least one seed (one per replicate)")
    n = len(seeds)

    def per_run(value, name):
        if isinstance(value, list | tuple):
            if len(value) != n:
                raise ScenarioError(f"{name}: {len(value)} values for {n} seeds")
            return list(value)
        return [value] * n

    hs = per_run(scn.H if H is None else H, "H")
    ps = per_run(params or {}, "params")
    return [RunSpec(material, float(h), check_parameters(scn.parameters | dict(p), "params"), s)
            for h, p, s in zip(hs, ps, seeds)]


def run_replicates(scenario: str | Path | Scenario, material: str,
                   H: float | Sequence[float] | None, params: dict | Sequence[dict] | None,
                   seeds: Sequence[int], progress: bool = True, out: str | Path | None = None,
                   end_time: float | None = None, sharding: NamedSharding | None = None,
                   width: int | None = None, heights: Sequence[float] | None = None
                   ) -> list[ReplicateResult]:
    """Replicates of one material as ONE batch, one member per seed.

    scenario: a path, a shipped name ('full', 'mini', 'tiny') or a parsed ``Scenario``.
    H: drop height [m] (None: the scenario's), or one per seed. params: factor name -> value
    (names of ``calibration/data/*.toml``: e_PP, mu_s_PW, ...; missing ones keep the
    scenario's values, by default the paper's Table 9), or a list of dicts, one per seed.
    out: optional HDF5 path for the results (``experiments.output.write_hdf5``).
    sharding: optional batch-axis ``NamedSharding`` (module doc). width, heights: the batch's
    padded width and rig copies (``run_batch``), for batches that share one program.
    """
    scn = resolve(scenario)
    results = run_batch(scn, expand_runs(scn, material, H, params, seeds), progress, end_time,
                        sharding, width, heights)
    if out is not None:
        from experiments.output import write_hdf5

        write_hdf5(out, scn, results)
    return results
