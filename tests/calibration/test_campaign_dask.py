"""The Dask executor on the real simulator: two worker processes give the local executor's
results, bitwise, and compile into the driver's compile-cache folder.

The batches are the tiny campaign's first two design runs (2 replicates each, 2 batches),
stopped at 0.25 s: short, but every member has filled the hopper and run past the valve's
opening at 0.2 s, buffer growths included. One driver process (not this
one: its JAX cache is the suite's) enables a fresh cache folder, runs the batches on a
LocalCluster of two single-threaded worker processes, then on the local executor. The Dask run
goes first, so the two workers compile their batches side by side; the local run then loads
every program they wrote, which shows that they wrote into the driver's folder.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
STAND_IN = "calibration.synthetic_lab:analytic_runner"

DRIVER = """
import hashlib, json, os, sys, time
t0 = time.perf_counter()
import jax
from jaxdem.driver import compile_cache
# after importing JAX, as the test suite does: the folder is then in jax.config only, not in
# the environment the worker processes inherit, so only the executor can hand it over
driver_cache = compile_cache.enable(sys.argv[1])
assert "JAX_COMPILATION_CACHE_DIR" not in os.environ
from distributed import get_task_stream
from calibration.campaign import load_campaign, pack, design_members
from calibration.campaign.config import REAL_RUNNER
from calibration.campaign.executors import DaskExecutor, LocalExecutor, ScenarioRef

cfg = load_campaign(sys.argv[2], output=sys.argv[3])
design = [m for m in design_members(cfg, 0, {}, {}) if m.kind == "design"]
batches = pack(design[:4], 2)  # runs 1 and 2, their two replicates together
options = dict(cfg.runner_options, end_time=0.25)

def scenario_of(b):
    return ScenarioRef(cfg.scenario, cfg.scenario_overrides)

def plain(recs):  # everything but the timings and compiles; arrays by their bytes
    out = []
    for r in recs:
        r = {k: v for k, v in r.items() if k != "wall_seconds"}
        # the batch's layout and buffer needs, not what this process compiled or loaded
        r["batch"] = {k: r["batch"][k] for k in ("width", "growths", "grown", "buffers")}
        for k in ("contour_x", "contour_h"):
            r[k] = None if r[k] is None else r[k].tolist()
        r["state"] = {f: [str(a.dtype), a.shape, hashlib.sha256(a.tobytes()).hexdigest()]
                      for f, a in r["state"].items()}
        out.append(r)
    return json.dumps(out, sort_keys=True)

t1 = time.perf_counter()
ex = DaskExecutor(REAL_RUNNER, options, "local", workers=2, store_state=True)
try:
    t2 = time.perf_counter()
    pids = ex.client.run(os.getpid)
    caches = ex.worker_compile_caches()
    with get_task_stream(ex.client) as stream:
        dask = {b.id: plain(recs) for b, recs in ex.run(batches, scenario_of)}
    ran_on = {t["key"]: t["worker"] for t in stream.data}
finally:
    ex.close()
t3 = time.perf_counter()
written = compile_cache.entries(driver_cache)
local = {b.id: plain(recs) for b, recs in LocalExecutor(REAL_RUNNER, options, progress=False,
                                                        store_state=True).run(batches,
                                                                              scenario_of)}
t4 = time.perf_counter()
print(json.dumps(dict(seconds=dict(imports=t1 - t0, cluster=t2 - t1, dask=t3 - t2, local=t4 - t3),
                      driver_pid=os.getpid(), driver_cache=driver_cache, pids=pids,
                      caches=caches, ran_on=ran_on, batches=[b.id for b in batches],
                      written=written, after_local=compile_cache.entries(driver_cache),
                      dask=dask, local=local)))
"""


@pytest.mark.slow
def test_dask_worker_processes_give_the_local_results_and_share_the_compile_cache(tmp_path):
    pytest.importorskip("distributed")
    cache = tmp_path / "xla"
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    env.pop("JAX_COMPILATION_CACHE_DIR", None)  # the driver names its folder itself
    p = subprocess.run([sys.executable, "-c", DRIVER, str(cache),
                        str(ROOT / "calibration" / "data" / "campaign_tiny.toml"),
                        str(tmp_path / "out")],
                       env=env, capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-3000:]
    doc = json.loads(p.stdout.strip().splitlines()[-1])
    print("driver phases [s]:", doc["seconds"])  # shown with -s: where the time went
    # two worker processes, neither of them the driver
    pids = set(doc["pids"].values())
    assert len(doc["pids"]) == 2 and len(pids) == 2 and doc["driver_pid"] not in pids
    # the executor named the driver's folder to every worker
    assert doc["driver_cache"] == str(cache)
    assert set(doc["caches"].values()) == {str(cache)}
    # the two batches ran side by side, one on each worker
    assert sorted(doc["ran_on"]) == sorted(f"batch-{b}" for b in doc["batches"])
    assert set(doc["ran_on"].values()) == set(doc["pids"])
    # the workers' programs are in the driver's folder: the local run compiled none anew
    assert doc["written"] > 0 and doc["after_local"] == doc["written"]
    # same batches on the same machine: the same records, to the last bit (KPIs, contour,
    # status, steps, final particle state)
    assert doc["dask"] == doc["local"] and len(doc["local"]) == 2
    for recs in map(json.loads, doc["local"].values()):
        assert len(recs) == 2 and all(r["steps"] > 0 and r["kpis"] for r in recs)


def test_workers_local_or_remote_take_the_folder_the_executor_names(tmp_path):
    pytest.importorskip("distributed")
    from calibration.campaign import CampaignError, DaskExecutor

    folder = str(tmp_path / "xla")
    ex = DaskExecutor(STAND_IN, {}, "local", workers=2, compile_cache=folder)
    try:
        assert ex.compile_cache == folder
        assert list(ex.worker_compile_caches().values()) == [folder, folder]
    finally:
        ex.close()
    # a scheduler started elsewhere: its workers get the folder through the same plugin
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster:
        ex = DaskExecutor(STAND_IN, {}, cluster.scheduler_address, compile_cache=folder)
        try:
            assert list(ex.worker_compile_caches().values()) == [folder]
        finally:
            ex.close()
    with pytest.raises(CampaignError, match="threads share this process's JAX"):
        DaskExecutor(STAND_IN, {}, "local", processes=False, compile_cache=folder)
