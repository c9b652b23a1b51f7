"""The campaign machinery on the analytic stand-in runner: packing, seeds, failures and
their remedies, the Dask and sharded executors against the local one."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_campaign_config import write

from calibration.campaign import load_campaign, pack, run_campaign
from calibration.campaign.plan import Member, design_members

QUIET = dict(log=lambda m: None)


def _m(run, rep, material="pellet"):
    return Member("s", "design", run, rep, 0.3, material, rep, (0.0,), {})


def test_pack_is_balanced_deterministic_and_keeps_replicates_together():
    ms = [_m(r, k) for r in range(1, 16) for k in (1, 2)]  # 15 runs x 2 replicates
    b = pack(ms, 12)
    assert [len(x) for x in b] == [10, 10, 10]  # not 12 + 12 + 6: no small tail batch
    assert [m.key for x in b for m in x.members] == [m.key for m in ms]
    assert all(x.members[0].run == x.members[1].run for x in b)  # a run's replicates share it
    assert [x.id for x in pack(ms, 12)] == [x.id for x in b]
    assert [len(x) for x in pack(ms, 30)] == [30]
    mixed = pack([_m(1, 1), _m(1, 1, "sinter"), _m(2, 1)], 8)
    assert sorted(len(x) for x in mixed) == [1, 2] and all(len({m.material for m in x.members})
                                                           == 1 for x in mixed)


def test_seeds_common_across_runs_distinct_for_replicates_and_lab(tmp_path):
    cfg = load_campaign(write(tmp_path))
    ms = design_members(cfg, 0, {}, {})
    design = [m for m in ms if m.kind == "design"]
    lab = [m for m in ms if m.kind == "lab"]
    assert len(design) == 30 and len(lab) == 3 * 2  # 3 lab replicates at 2 heights
    # CRN: one seed per replicate for all design points but the repeated centre points
    # (test_seeds.py checks those get their own)
    by_rep = {k: {m.seed for m in design if m.replicate == k and any(m.coded)} for k in (1, 2)}
    assert all(len(s) == 1 for s in by_rep.values()) and by_rep[1] != by_rep[2]
    assert not {m.seed for m in lab} & {m.seed for m in design}
    assert len({m.seed for m in lab}) == 6
    # the lab simulates at the hidden parameters, the design at its coded points
    assert {m.params["mu_s_PP"] for m in lab} == {0.6}
    assert design[0].params["mu_r_PP"] == pytest.approx(0.0)  # run 1: x1 = -1 -> low level
    assert [m.seed for m in design_members(cfg, 0, {}, {})] == [m.seed for m in ms]


def test_failed_members_are_retried_with_the_remedy_and_persistent_ones_excluded(tmp_path):
    fail = 'fail = { param = "mu_s_PP", above = 0.85, reason = "non-finite state" }'
    res = run_campaign(load_campaign(write(tmp_path, options=fail), output=tmp_path / "a"),
                       **QUIET)
    o = res.steps[0]
    failed = o.failures
    # mu_s_PP (x2) at its high level: 4 of the 15 runs of the 3-factor BBD, x 2 replicates
    assert len(failed) == 8
    assert all(f["reasons"] == ["non-finite state"] and f["remedy"] == {"dt_scale": 0.5}
               and f["attempts"] == 2 and f["status"] == "ok" and not f["excluded"]
               for f in failed)
    assert o.models["m_h"].y.size == 30  # all usable after the retry
    persistent = fail.replace("}", ", persistent = true }")
    res = run_campaign(load_campaign(write(tmp_path, "p.toml", options=persistent),
                                     output=tmp_path / "b"), **QUIET)
    o = res.steps[0]
    assert len(o.failures) == 8 and all(f["excluded"] and f["status"] == "non-finite state"
                                        and f["reasons"] == ["non-finite state"] * 2
                                        for f in o.failures)
    assert o.models["m_h"].y.size == 22 and len(o.excluded["m_h"]) == 8
    assert not np.isclose(o.models["m_h"].x[:, 1], 1.0).any()  # the failed runs are left out


def _kpis(store):
    return {k: (r.status, json.dumps(r.kpis, sort_keys=True), r.seed, r.input_hash)
            for k, r in store.records.items()}


def test_dask_local_cluster_gives_the_local_results(tmp_path):
    pytest.importorskip("distributed")
    local = run_campaign(load_campaign(write(tmp_path), output=tmp_path / "l"), **QUIET)
    dask = run_campaign(load_campaign(write(tmp_path, "d.toml", executor="dask"),
                                      output=tmp_path / "d"), **QUIET)
    assert dask.executor == "dask" and local.executor == "local"
    assert _kpis(dask.store) == _kpis(local.store) and len(local.store.records) == 40
    assert np.allclose(dask.steps[0].optimum.best_physical, local.steps[0].optimum.best_physical)


SHARDED = """
import os, sys, json
from calibration.campaign import load_campaign, run_campaign
cfg = load_campaign(sys.argv[1], output=sys.argv[2])
res = run_campaign(cfg, executor=sys.argv[3], log=lambda m: None)
print(json.dumps({k: r.kpis for k, r in sorted(res.store.records.items())}))
"""


def test_sharded_executor_gives_each_batch_one_sharding_over_two_devices(tmp_path):
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    out = {}
    for ex in ("sharded", "local"):
        log = tmp_path / f"{ex}.log"
        cfg = write(tmp_path, f"{ex}.toml", options=f'log = "{log}"')
        p = subprocess.run([sys.executable, "-c", "import jax\n" + SHARDED, str(cfg),
                            str(tmp_path / ex), ex], env=env, capture_output=True, text=True,
                           timeout=240, cwd=Path(__file__).resolve().parents[2])
        assert p.returncode == 0, p.stderr[-2000:]
        out[ex] = (json.loads(p.stdout.strip().splitlines()[-1]), log.read_text().splitlines())
    (sharded, slog), (local, llog) = out["sharded"], out["local"]
    assert sharded == local
    # one call per batch, with a sharding over both devices (the runner logs its devices)
    assert len(slog) == len(llog)
    assert {ln.split()[0] for ln in slog} == {"cpu:0,cpu:1"}
    assert {ln.split()[0] for ln in llog} == {"cpu:0"}


def test_sharded_executor_refuses_a_runner_without_sharding(tmp_path, monkeypatch):
    import calibration.synthetic_lab as lab
    from calibration.campaign import CampaignError

    monkeypatch.setattr(lab, "plain_runner", lambda scenario, material, H, params, seeds,
                        progress=True: [], raising=False)
    cfg = _swap_runner(write(tmp_path, executor="sharded"),
                       "calibration.synthetic_lab:plain_runner")
    with pytest.raises(CampaignError, match=r"executor = 'sharded': runner = "
                                            r"'calibration.synthetic_lab:plain_runner' takes no"):
        run_campaign(load_campaign(cfg, output=tmp_path / "o"), **QUIET)
    assert not (tmp_path / "o" / "campaign.h5").exists()


def _swap_runner(p: Path, runner: str) -> Path:
    p.write_text(p.read_text().replace("calibration.synthetic_lab:analytic_runner", runner))
    return p


OVERFLOW = "runner error: RuntimeError: neighbour buffers could not be grown enough"


@pytest.mark.parametrize("reason,cure,remedy", [
    ("non-finite state", "dt", {"dt_scale": 0.5}),
    ("overlap beyond limit", "dt", {"dt_scale": 0.5}),
    ("neighbour-list overflow", "capacity", {"capacity_scale": 2.0}),
    (OVERFLOW, "capacity", {"capacity_scale": 2.0}),
])
def test_the_retry_runs_with_the_remedy_that_fits_the_failure(tmp_path, reason, cure, remedy):
    """Each engine failure gets its remedy, and the retried members really run with it:
    the runner sees the scenario the remedy changed (dt_fraction halved or the capacity
    multiplier doubled), and only that cures them."""
    from experiments.api import DEFAULT_CAPACITY_MULTIPLIER
    from experiments.scenario import resolve

    log = tmp_path / "calls.log"
    fail = f'fail = {{ param = "mu_s_PP", above = 0.85, reason = "{reason}", cure = "{cure}" }}'
    res = run_campaign(load_campaign(write(tmp_path, options=f'{fail}\nlog = "{log}"'),
                                     output=tmp_path / "out"), **QUIET)
    failed = res.steps[0].failures
    assert len(failed) == 8  # mu_s_PP high: 4 of the 15 runs x 2 replicates
    assert all(f["reasons"] == [reason] and f["remedy"] == remedy and f["status"] == "ok"
               and f["attempts"] == 2 for f in failed)
    members: dict[tuple, int] = {}  # (dt_fraction, capacity_multiplier) -> members run so
    for c in (ln.split() for ln in log.read_text().splitlines()):
        members[float(c[1]), c[2]] = members.get((float(c[1]), c[2]), 0) + len(c) - 3
    dt0 = resolve("tiny").simulation["dt_fraction"]
    want = ((0.5 * dt0, "default") if cure == "dt"
            else (dt0, str(2.0 * DEFAULT_CAPACITY_MULTIPLIER)))
    assert members == {(dt0, "default"): len(res.store.records), want: len(failed)}


def test_final_states_are_stored_only_when_asked(tmp_path):
    from calibration.store import Store
    from calibration.synthetic_lab import AnalyticSnapshot

    on = write(tmp_path, "on.toml")
    on.write_text(on.read_text().replace("seed = 5\n", "seed = 5\nstore_final_state = true\n"))
    res = run_campaign(load_campaign(on, output=tmp_path / "on"), **QUIET)
    off = run_campaign(load_campaign(write(tmp_path), output=tmp_path / "off"), **QUIET)
    assert all(r.state is None for r in off.store.records.values())
    assert _kpis(off.store) == _kpis(res.store)  # the option changes nothing else
    again = Store(res.store.path, res.store.fingerprint)  # from disk, digests checked
    assert len(again.records) == 40
    for r in again.records.values():
        ref = AnalyticSnapshot.seeded(r.seed)  # what the runner returned for this member
        for k, v in r.state.items():
            np.testing.assert_array_equal(v, getattr(ref, k))
