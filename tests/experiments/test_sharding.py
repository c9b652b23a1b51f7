"""A batch sharded over devices (``run_batch(..., sharding=)``) against its unsharded twin,
and the neighbour-capacity knob of the scenario's [simulation] table.

The sharded twin runs in a subprocess with two forced host devices
(``XLA_FLAGS=--xla_force_host_platform_device_count=2`` must be set before jax is imported).

The twin: members [m0, m1] unsharded against [m0, m1, m0, m1] sharded over 2 devices, so that
each device runs a slice as wide as the unsharded batch. Tolerance: 8 float32 ulps of the
largest |value| of each float state leaf, ints exact (we measure bitwise equality). Why the
equal widths: XLA compiles a slice of 1 member differently from a batch of 2 and may round a
reduction 1 ulp differently. Granular flow is chaotic, and the contact network amplifies that
ulp about 10x every 10 steps. A 2-member batch sharded 1 + 1 (measured) leaves its unsharded
twin after ~300 steps and ends a full tiny run with heaps that differ by replicate scatter.
At equal widths it stayed bitwise equal over the 864 steps we ran. The run here is 0.1 s
(~720 steps, past that point). It covers ~20 batch-wide rebuild decisions (the one
cross-device all-reduce) and a growth of the jax-md buffer (its estimate cut to a third).
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from experiments.scenario import ScenarioError, resolve

ROOT = Path(__file__).resolve().parents[2]

TWIN = r"""
import dataclasses, json, re
import jax, numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P
import experiments.api as api
import jaxdem.driver.run
from experiments.scenario import resolve

END = 0.1
scn = resolve("tiny")
# the scenario's buffer estimate, with the jax-md list cut to a third and no head room, so
# that the jax-md list, and nothing else, grows (one growth, one recompile of the chunk)
scn = dataclasses.replace(scn, simulation={**scn.simulation, "capacity_multiplier": 1.0,
                                           "buffers": "estimate"})
import jaxdem.setup.build as setup_build
build0 = setup_build.build


def build_short_list(*a, **k):
    model, state, info = build0(*a, **k)
    occupancy, cells = info.list_sizes
    return model, state, dataclasses.replace(info, list_sizes=(occupancy // 3, cells))


setup_build.build = build_short_list
runs = api.expand_runs(scn, "pellet", 0.3, [{"mu_s_PP": 0.4}, {"mu_s_PP": 0.7}], [1, 2])
mesh = Mesh(np.array(jax.devices()), ("batch",))
sharding = NamedSharding(mesh, P("batch"))
run0, sims, chunks = jaxdem.driver.run.Simulation.run, [], []


def lists(sim):  # the jax-md neighbour buffers' shapes: they change when a buffer grows
    return str([x.shape for x in jax.tree.leaves(sim.state.nbrs)])


def spy(sim, *a, **k):  # record the placement after every chunk, keep the final state
    advance = sim.advance

    def checked(n):
        out = advance(n)
        leaves = jax.tree.leaves(sim.state)
        chunks.append(dict(
            width=lists(sim),
            specs=sorted({str(getattr(x.sharding, "spec", "single")) for x in leaves}),
            devices=sorted({len(x.sharding.device_set) for x in leaves}),
            shard_rows=sorted({s.data.shape[0] for x in leaves for s in x.addressable_shards})))
        return out

    sim.advance = checked
    sims.append((sim, lists(sim)))
    return run0(sim, *a, **k)


jaxdem.driver.run.Simulation.run = spy
out = {}
for name, sh, batch in (("sharded", sharding, runs + runs), ("plain", None, runs)):
    chunks.clear()
    res = api.run_batch(scn, batch, progress=False, end_time=END, sharding=sh)
    sim, width0 = sims[-1]
    m = sim.model
    out[name] = dict(
        n=len(res), status=[r.status for r in res], steps=res[0].steps,
        n_bodies=max(r.n_particles for r in res),
        series={k: [r.series[k].tolist() for r in res] for k in ("max_z", "ke", "hopper_mass")},
        state=[np.asarray(x).tolist() for x in jax.tree.leaves(sim.state)],
        width0=width0, chunks=list(chunks),
        model=dict(dt=str(getattr(m.dt.sharding, "spec", "")),
                   radius=str(getattr(m.particles.radius.sharding, "spec", "")),
                   walls=all(getattr(m.walls, k).sharding.is_fully_replicated
                             for k in ("tri", "tri_group", "grid_table")),
                   motion=str(getattr(m.walls.velocity.sharding, "spec", ""))))
    if sh is not None:
        hlo = sim._chunk.lower(sim.model, sim.state, 10).compile().as_text()
        out[name]["collectives"] = {op: len(re.findall(rf"\b{op}(-start)?\(", hlo))
                                    for op in ("all-gather", "all-reduce", "all-to-all")}
jaxdem.driver.run.Simulation.run = run0


class Stop(Exception):
    pass


def batch_size(model, state, info, capacity_multiplier):  # stands in for Simulation
    raise Stop(model.particles.radius.shape[0])


jaxdem.driver.run.Simulation = batch_size
try:  # 3 members on 2 devices: padded to 4 before anything is compiled
    api.run_batch(scn, runs + runs[:1], progress=False, sharding=sharding)
except Stop as stop:
    out["padded"] = stop.args[0]
print(json.dumps(out))
"""


def _mismatch(a, b, ulps: float) -> str | None:
    """None if the nested lists agree: floats within ``ulps`` float32 ulps of the largest
    |value|, everything else exactly; else the largest difference, in words."""
    import numpy as np

    x, y = np.asarray(a), np.asarray(b)
    if x.shape != y.shape:
        return f"shapes {x.shape} vs {y.shape}"
    if x.dtype.kind != "f":
        return None if np.array_equal(x, y) else f"{int((x != y).sum())} entries differ"
    scale = max(float(np.nanmax(np.abs(y), initial=0.0)), float(np.finfo(np.float32).tiny))
    tol = ulps * float(np.spacing(np.float32(scale)))
    err = float(np.nanmax(np.abs(x - y), initial=0.0))
    same_nan = np.array_equal(np.isnan(x), np.isnan(y))
    return None if err <= tol and same_nan else f"max |diff| {err:.3g} > {tol:.3g}"


@pytest.mark.slow
def test_sharded_batch_equals_its_unsharded_twin_and_stays_sharded(tmp_path):
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    p = subprocess.run([sys.executable, "-c", TWIN], env=env, capture_output=True, text=True,
                       timeout=600, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    sh, plain = out["sharded"], out["plain"]
    assert sh["n"] == 4 and plain["n"] == 2 and sh["steps"] == plain["steps"] > 0
    assert out["padded"] == 4
    assert sh["status"] == plain["status"] * 2
    # the state: 8 ulps (see the module doc). The series are observer outputs: max_z is a
    # max (exact for an equal state); ke and hopper_mass are float32 sums over ~110 bodies,
    # which each device's program may add up in another order: |diff| <= n ulps of the sum
    n = sh["n_bodies"]
    bad = {}
    for half, rows in (("device 0", slice(0, 2)), ("device 1", slice(2, 4))):
        for i, (a, b) in enumerate(zip(sh["state"], plain["state"], strict=True)):
            if (m := _mismatch(a[rows], b, 8)) is not None:
                bad[f"{half}: state leaf {i}"] = m
        for k, tol in (("max_z", 8), ("ke", n), ("hopper_mass", n)):
            if (m := _mismatch(sh["series"][k][rows], plain["series"][k], tol)) is not None:
                bad[f"{half}: {k}"] = m
    assert not bad, bad
    from jax.sharding import PartitionSpec

    split = str(PartitionSpec("batch"))
    # every state leaf split along the member axis over both devices (2 rows each), after
    # every chunk, including those after the jax-md buffer grew
    assert {c["width"] for c in sh["chunks"]} != {sh["width0"]}, "no buffer growth happened"
    for c in sh["chunks"]:
        assert c["specs"] == [split] and c["devices"] == [2], c
        assert c["shard_rows"] == [2], c
    assert sh["model"] == dict(dt=split, radius=split, walls=True, motion=split)
    # one SPMD program: the batch-wide rebuild decision is its only collective
    assert sh["collectives"]["all-gather"] == 0 and sh["collectives"]["all-to-all"] == 0
    assert sh["collectives"]["all-reduce"] >= 1
    assert all(c["specs"] == ["single"] for c in plain["chunks"])


@pytest.mark.parametrize("value", [0.5, "big", float("nan"), True])
def test_bad_capacity_multiplier_is_refused_before_any_compute(value):
    from experiments.api import expand_runs, run_batch

    scn = resolve("tiny")
    scn = dataclasses.replace(scn, simulation={**scn.simulation, "capacity_multiplier": value})
    with pytest.raises(ScenarioError, match=rf"simulation\.capacity_multiplier = {value!r}"):
        run_batch(scn, expand_runs(scn, "pellet", 0.3, None, [1]), progress=False)


def test_bad_sharding_is_refused_before_any_compute():
    import jax
    import numpy as np
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    from experiments.api import expand_runs, run_batch

    scn = resolve("tiny")
    runs = expand_runs(scn, "pellet", 0.3, None, [1])
    with pytest.raises(ValueError, match=r"sharding = 'cpu': give a jax\.sharding\.NamedSharding"):
        run_batch(scn, runs, progress=False, sharding="cpu")
    mesh = Mesh(np.array(jax.devices()[:1]), ("batch",))
    with pytest.raises(ValueError, match=r"needs a 1-D mesh and PartitionSpec\(axis\)"):
        run_batch(scn, runs, progress=False, sharding=NamedSharding(mesh, PartitionSpec()))


def test_capacity_remedy_reaches_the_engine(monkeypatch):
    """The campaign's capacity remedy (ScenarioRef.load) arrives at Simulation."""
    import jaxdem.driver.run
    from calibration.campaign.executors import ScenarioRef, run_batch_task
    from calibration.campaign.plan import Batch, Member
    from experiments.api import DEFAULT_CAPACITY_MULTIPLIER

    seen = []

    class Stop(Exception):
        pass

    def fake(model, state, info, capacity_multiplier):
        seen.append(capacity_multiplier)
        raise Stop

    monkeypatch.setattr(jaxdem.driver.run, "Simulation", fake)
    batch = Batch((Member("s", "design", 1, 1, 0.3, "pellet", 1, (0.0,), {}),), (), "t")
    for rem, want in (({}, DEFAULT_CAPACITY_MULTIPLIER),
                      ({"capacity_scale": 2.0}, 2 * DEFAULT_CAPACITY_MULTIPLIER)):
        ref = ScenarioRef("tiny", {"remedy": rem} if rem else {})
        rec = run_batch_task("experiments.api:run_replicates", ref, batch, {}, False,
                             ref.load())
        assert rec[0]["message"].startswith("runner error: Stop")
        assert seen[-1] == want
