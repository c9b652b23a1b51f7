"""Where batches run: in this process (default), sharded over local devices, or on Dask.

A runner is any callable with ``experiments.api.run_replicates``' signature, named
'module:function' so that a Dask worker can import it. Results travel as plain records
(``member_record``): KPIs, contour, status, timings, and (``store_state``) the final particle
state as numpy arrays; never the engine's arrays.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import json
import math
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from jaxdem.driver.status import BufferOverflowError, Status

from .config import CampaignError
from .plan import Batch


@dataclass(frozen=True)
class ScenarioRef:
    """A scenario by path, plus overrides {table: {key: value}} (remedies, config overrides)."""

    path: str
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)

    def load(self):
        """The parsed ``experiments.scenario.Scenario`` with the overrides applied."""
        from experiments.scenario import resolve

        scn = resolve(self.path)
        sim = dict(scn.simulation)
        ov = self.overrides
        rem = ov.get("remedy", {})
        if "dt_scale" in rem:
            from jaxdem.stepping.timestep import DEFAULT_FRACTION

            f = rem["dt_scale"]
            if isinstance(sim.get("dt"), int | float):
                sim["dt"] = float(sim["dt"]) * f
            else:
                sim["dt_fraction"] = float(sim.get("dt_fraction", DEFAULT_FRACTION)) * f
        if "capacity_scale" in rem:  # read by experiments.api.run_batch -> Simulation
            from experiments.api import DEFAULT_CAPACITY_MULTIPLIER

            sim["capacity_multiplier"] = float(sim.get(
                "capacity_multiplier", DEFAULT_CAPACITY_MULTIPLIER)) * rem["capacity_scale"]
        sim.update(ov.get("simulation", {}))
        proc = scn.procedure
        if ov.get("procedure"):
            proc = dataclasses.replace(proc, **ov["procedure"])
        return dataclasses.replace(scn, simulation=sim, procedure=proc)


def resolve_runner(name: str) -> Callable:
    mod, _, fn = name.partition(":")
    try:
        return getattr(importlib.import_module(mod), fn)
    except (ImportError, AttributeError) as err:
        raise CampaignError(f"runner = {name!r}: cannot import ({err})") from None


STATE_FIELDS = ("positions", "velocities", "sphere_centres", "sphere_radii", "sphere_body")


def member_record(res: Any, store_state: bool = False) -> dict[str, Any]:
    """The storable part of one ``ReplicateResult``: status, KPIs, contour [N] x/height, and
    with ``store_state`` its final particle state (``HeapSnapshot`` fields: bodies [n, 3]
    positions [m] and velocities [m/s], spheres [m, 3] centres, [m] radii [m], owning body)."""
    k = res.kpis
    status, message = member_status(res)
    rec: dict[str, Any] = dict(status=status, message=message,
                               wall_seconds=float(res.wall_seconds),
                               n_particles=int(res.n_particles), steps=int(res.steps),
                               kpis={}, contour_x=None, contour_h=None, flags=[], state=None,
                               batch=_jsonable(getattr(res, "batch", {})))
    if k is not None:
        from experiments.kpis.registry import scalar_values

        rec["kpis"] = scalar_values(k)
        rec["flags"] = list(getattr(k, "flags", []))
        c = getattr(k, "contour", None)
        if c is not None:
            rec["contour_x"] = np.asarray(c.x, np.float64)
            rec["contour_h"] = np.asarray(c.height, np.float64)
    snap = getattr(res, "snapshot", None)
    if store_state and snap is not None:
        rec["state"] = {f: np.asarray(getattr(snap, f)) for f in STATE_FIELDS}
    return rec


def member_status(res: Any) -> tuple[Status, str]:
    """A result's ``Status`` and message; a runner that reports its status as text (a
    ``Status`` label first) is read by ``Status.parse``."""
    if isinstance(res.status, Status):
        return res.status, str(getattr(res, "message", res.status.label))
    text = str(res.status)
    return Status.parse(text), text


def _jsonable(d: dict) -> dict:
    """The runner's batch facts (width, growths, compiles, buffer sizes) as plain values."""
    return json.loads(json.dumps(d, default=lambda v: v.tolist() if hasattr(v, "tolist")
                                 else str(v)))


def run_batch_task(runner: str, scenario: ScenarioRef, batch: Batch, options: dict,
                   progress: bool = False, scenario_object: Any = None,
                   store_state: bool = False) -> list[dict]:
    """Run one batch and return one record per member (also on a Dask worker).

    An exception of the runner fails every member of the batch with its message, so that
    the campaign can list it and retry, rather than stopping.
    """
    fn = resolve_runner(runner)
    scn = scenario_object if scenario_object is not None else (
        scenario.load() if runner.startswith("experiments.") else scenario)
    ms = batch.members
    accepted = inspect.signature(fn).parameters
    shape = {k: v for k, v in (("width", batch.width or None),
                               ("heights", list(batch.heights) or None))
             if v is not None and k in accepted}
    t0 = time.perf_counter()
    try:
        results = fn(scn, ms[0].material, [m.H for m in ms], [dict(m.params) for m in ms],
                     [m.seed for m in ms], progress=progress, **shape, **options)
    except Exception as err:
        wall = time.perf_counter() - t0
        code = (Status.NEIGHBOR_OVERFLOW if isinstance(err, BufferOverflowError)
                else Status.RUNNER_ERROR)
        message = f"{Status.RUNNER_ERROR.label}: {type(err).__name__}: {err}"
        return [dict(status=code, message=message, wall_seconds=wall,
                     n_particles=0, steps=0, kpis={}, contour_x=None, contour_h=None, flags=[],
                     state=None)
                for _ in ms]
    if len(results) != len(ms):
        raise CampaignError(f"runner {runner!r} returned {len(results)} results for "
                            f"{len(ms)} members")
    return [member_record(r, store_state) for r in results]


# ---- executors ---------------------------------------------------------------------------
class LocalExecutor:
    """Batches one after another in this process (the default; no cluster needed)."""

    name = "local"

    def __init__(self, runner: str, options: dict, progress: bool = True,
                 store_state: bool = False):
        self.runner, self.options, self.progress = runner, options, progress
        self.store_state = store_state

    def run(self, batches: Sequence[Batch], scenario_of: Callable[[Batch], Any]
            ) -> Iterator[tuple[Batch, list[dict]]]:
        for b in batches:
            ref = scenario_of(b)
            obj = ref.load() if self.runner.startswith("experiments.") else None
            yield b, run_batch_task(self.runner, ref, b, self.options, self.progress, obj,
                                    self.store_state)

    def close(self) -> None:
        pass


class ShardedExecutor(LocalExecutor):
    """Each batch as one SPMD program over all local devices, its member axis partitioned.

    The runner gets ``sharding=NamedSharding(Mesh(devices, ('batch',)), PartitionSpec('batch'))``
    (``experiments.api.run_replicates`` pads the batch to a multiple of the device count).
    """

    name = "sharded"

    def __init__(self, runner: str, options: dict, progress: bool = True,
                 store_state: bool = False, devices: Sequence[Any] | None = None):
        import jax
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        if "sharding" not in inspect.signature(resolve_runner(runner)).parameters:
            raise CampaignError(f"executor = 'sharded': runner = {runner!r} takes no "
                                "'sharding' argument")
        self.devices = list(devices or jax.local_devices())
        mesh = Mesh(np.array(self.devices), ("batch",))
        super().__init__(runner, dict(options, sharding=NamedSharding(
            mesh, PartitionSpec("batch"))), progress, store_state)


class DaskExecutor:
    """Every batch of a phase submitted at once to a Dask cluster; results as they finish.

    ``address``: a scheduler address ('tcp://host:8786'), or 'local' for a LocalCluster of
    ``workers`` single-threaded workers. ``processes`` (default): one process each, as a
    remote cluster runs them: tasks are pickled and a worker imports the runner by name, and a
    crashed worker leaves the driver alive. ``processes=False`` runs them as threads of this
    process, sharing its JAX (no spawn, programs compiled once in memory).

    ``compile_cache``: the folder of JAX's persistent compile cache for the worker processes.
    True (default): this process's folder (``jaxdem.driver.compile_cache.current``), so that a
    program one process compiled is loaded by the others; a path: that folder (on a filesystem
    all workers share); False: the workers keep their own setting. A worker plugin sets it on
    every worker, present or joining later, before its first task. A LocalCluster's workers
    also get this process's ``JAX_PLATFORMS``; a remote worker keeps its own (its devices are
    not this machine's).
    """

    name = "dask"

    def __init__(self, runner: str, options: dict, address: str | None = "local",
                 workers: int = 2, processes: bool = True, timeout: float = 5.0,
                 store_state: bool = False, compile_cache: str | bool = True):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise CampaignError("executor = 'dask' needs dask[distributed]: pip install "
                                "'dask[distributed]'") from None
        from jaxdem.driver import compile_cache as cc

        self.runner, self.options, self.cluster = runner, options, None
        self.store_state = store_state
        local = address in (None, "", "local")
        folder = (cc.current() if compile_cache is True else None if compile_cache is False
                  else os.path.abspath(os.path.expanduser(compile_cache)))
        if local and not processes:
            if not isinstance(compile_cache, bool):
                raise CampaignError("compile_cache: threads share this process's JAX; name "
                                    "its folder with jaxdem.driver.compile_cache.enable")
            folder = None  # the threads use this process's folder already
        self.compile_cache = folder  # the folder named to the workers (None: none named)
        if local:
            env = {k: os.environ[k] for k in ("JAX_PLATFORMS",) if k in os.environ}
            self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                        processes=processes, dashboard_address=None,
                                        **({"env": env} if processes else {}))
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(address, timeout=timeout)
            except (OSError, TimeoutError) as err:
                raise CampaignError(f"cluster = {address!r}: no Dask scheduler answered within "
                                    f"{timeout:g} s ({type(err).__name__}: {err})") from None
        if folder is not None:
            from .dask_worker import CompileCache

            self.client.register_plugin(CompileCache(folder))

    def worker_compile_caches(self) -> dict[str, str | None]:
        """Each worker's compile-cache folder, by worker address."""
        from jaxdem.driver.compile_cache import current

        return self.client.run(current)

    def run(self, batches, scenario_of):
        from distributed import as_completed

        futs = {}
        for b in batches:
            f = self.client.submit(run_batch_task, self.runner, scenario_of(b), b, self.options,
                                   False, None, self.store_state, pure=False,
                                   key=f"batch-{b.id}")
            futs[f] = b
        for f in as_completed(futs):
            yield futs[f], f.result()

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def make_executor(kind: str, runner: str, options: dict, *, cluster: str | None = None,
                  workers: int = 2, progress: bool = True, store_state: bool = False,
                  processes: bool = True, compile_cache: str | bool = True):
    """``auto``: Dask if a cluster is named, sharded if several local devices, else local.
    ``processes``, ``compile_cache``: ``DaskExecutor``'s."""
    if kind == "auto":
        if cluster:
            kind = "dask"
        else:
            import jax

            kind = "sharded" if jax.local_device_count() > 1 else "local"
    if kind == "dask":
        return DaskExecutor(runner, options, cluster or "local", workers, processes,
                            store_state=store_state, compile_cache=compile_cache)
    if kind == "sharded":
        return ShardedExecutor(runner, options, progress, store_state)
    return LocalExecutor(runner, options, progress, store_state)


def finite(v: float) -> bool:
    return v is not None and math.isfinite(v)
