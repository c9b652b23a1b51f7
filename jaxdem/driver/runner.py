"""Run a scenario end to end: parse, build the batch, step, write HDF5 + XDMF."""

from __future__ import annotations

import dataclasses
import json

import jax
import numpy as np

from jaxdem.driver.observers import SERIES
from jaxdem.driver.run import RunResult, Simulation
from jaxdem.output.io import RunWriter, check_writable
from jaxdem.setup.build import build
from jaxdem.setup.scenario import Scenario


def run_scenario(scn: Scenario, replicates: int = 1, out: str | None = None,
                 progress: bool = True, end_time: float | None = None) -> RunResult:
    """Run ``replicates`` members (seeds seed, seed + 1, ...) as one batch."""
    if replicates < 1:
        raise ValueError(f"--replicates must be >= 1, got {replicates!r}")
    if out:
        check_writable(out)
    members, seeds = scn.members(replicates)
    model, body, info = build(scn.materials, scn.interactions, scn.walls, members, scn.config,
                              seeds=seeds)
    sim = Simulation(model, body, info)
    writer = None
    if out:
        meta = {"scenario": json.dumps(scn.source, default=str), "dt": info.dt,
                "rayleigh_dt": info.rayleigh_dt, "dtype": scn.config.dtype,
                "device": str(jax.devices()[0]), "jax_version": jax.__version__,
                "replicates": replicates, "seeds": json.dumps(seeds)}
        p = sim.model.particles
        writer = RunWriter(out, meta, p.radius, p.sphere_valid, p.sphere_body)
        writer.snapshot(sim.snapshot())
    observers = {k: SERIES[k] for k in scn.output.series}
    res = sim.run(end_time or scn.end_time, observers=observers,
                  record_every=scn.output.record_every,
                  snapshot_every=scn.output.snapshot_every, progress=progress,
                  on_snapshot=writer.snapshot if writer else None)
    if writer:
        writer.finish(res.times, res.series, np.asarray(sim.state.status), res.reports)
    res.stats.update(dataclasses.asdict(info))
    return res
