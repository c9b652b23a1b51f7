"""``benchmarks/gpu_check.sh``, the one script for the day a GPU is lent, end to end on the CPU
at its tiny size: every part runs and writes its JSON line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_gpu_check_runs_end_to_end_at_the_tiny_size(tmp_path):
    env = dict(os.environ, JAXDEM_GPU_CHECK_SIZE="tiny", OUT=str(tmp_path),
               PYTHON=sys.executable, JAX_PLATFORMS="cpu")
    p = subprocess.run(["bash", str(ROOT / "benchmarks" / "gpu_check.sh")], env=env,
                       capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert p.returncode == 0, (p.stdout[-2000:], p.stderr[-3000:])
    rows = [json.loads(line) for line in (tmp_path / "gpu_check.jsonl").read_text().splitlines()
            if line.startswith("{")]
    cases = {r.get("case") for r in rows}
    assert {"settling_bed", "B1", "tiny_pellet_projection", "tiny"} <= cases, cases
    beds = [r for r in rows if r.get("case") == "settling_bed"]
    assert {(r["n_per_member"], r["batch"]) for r in beds} == {(400, 1), (200, 2)}
    assert all(r["particle_steps_per_s"] > 0 for r in beds)
    full = next(r for r in rows if r.get("case") == "tiny_pellet_projection")
    assert full["replicates"] == 3 and full["steps"] == 40 and full["sphere_steps_per_s"] > 0
    assert full["projected_campaign_hours"] > 0 and "memory" in full
    traffic = next(r for r in rows if r.get("case") == "tiny")
    assert traffic["bytes_per_sphere_step"] > 0
