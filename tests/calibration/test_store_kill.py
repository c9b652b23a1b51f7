"""SIGKILL at a random moment, then resume: no lost, duplicated or corrupted members, and the
same results as a campaign that was never interrupted (analytic runner, in a subprocess)."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
from test_campaign_config import write

ROOT = Path(__file__).resolve().parents[2]
RUN = """
import sys, json
from calibration.campaign import load_campaign, run_campaign
from calibration.report import to_json, _finite
res = run_campaign(load_campaign(sys.argv[1], output=sys.argv[2]), log=lambda m: None)
doc = to_json(res)
steps = doc["steps"]
print(json.dumps(_finite([s["table9"] for s in steps] + [s["table10"] for s in steps])))
"""


def _start(cfg: Path, out: Path, capture: bool = True) -> subprocess.Popen:
    pipe = subprocess.PIPE if capture else subprocess.DEVNULL
    return subprocess.Popen([sys.executable, "-c", RUN, str(cfg), str(out)], cwd=ROOT,
                            stdout=pipe, stderr=pipe, text=True)


def _committed(path: Path) -> int:
    try:
        with h5py.File(path, "r") as f:
            return len(f["batches"])
    except (OSError, KeyError):
        return 0


def _contents(path: Path) -> dict:
    with h5py.File(path, "r") as f:
        members = {k: {a: (v.tolist() if hasattr(v, "tolist") else v)
                       for a, v in g.attrs.items() if a not in ("wall_seconds", "batch",
                                                                "digest")}
                   for k, g in f["members"].items()}
        for k, g in f["members"].items():
            members[k]["contour_h"] = g["contour_h"][()].tolist()
        seen = [m for g in f["batches"].values() for m in json.loads(g.attrs["members"])]
    return dict(members=members, seen=seen)


def test_sigkill_then_resume_matches_an_uninterrupted_campaign(tmp_path):
    # A delay per batch call and small batches: 40 members in ~20 batches, ~0.25 s each.
    cfg = write(tmp_path, batch_size=2, options="delay = 0.25\n"
                'fail = { param = "mu_s_PP", above = 0.85, reason = "overlap beyond limit" }')
    ref = _start(cfg, tmp_path / "ref")
    out_ref, err = ref.communicate(timeout=300)
    assert ref.returncode == 0, err[-2000:]
    store = tmp_path / "run" / "campaign.h5"
    total = _committed(tmp_path / "ref" / "campaign.h5")
    kills = 0
    rng = random.Random(os.getpid())
    for _ in range(2):  # killed twice, at random points after some progress
        p = _start(cfg, tmp_path / "run", capture=False)
        start = _committed(store)
        while _committed(store) <= start and p.poll() is None:
            time.sleep(0.05)
        time.sleep(rng.uniform(0.0, 1.0))
        if p.poll() is None:
            p.send_signal(signal.SIGKILL)
            p.wait()
            kills += 1
    assert kills == 2 and 0 < _committed(store) < total  # really cut short, twice
    p = _start(cfg, tmp_path / "run")
    out_run, err = p.communicate(timeout=300)
    assert p.returncode == 0, err[-2000:]
    a, b = _contents(tmp_path / "ref" / "campaign.h5"), _contents(store)
    assert a["members"] == b["members"] and len(b["members"]) == 40
    # each member in exactly one committed first-attempt batch (+ a retry batch if it failed)
    retried = {k for k, m in b["members"].items() if m["attempts"] == 2}
    assert len(retried) == 8
    assert sorted(b["seen"]) == sorted(list(b["members"]) + sorted(retried))
    assert json.loads(out_run.splitlines()[-1]) == json.loads(out_ref.splitlines()[-1])
