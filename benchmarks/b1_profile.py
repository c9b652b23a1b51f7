"""Where a B1 step spends its time: step cost at a chosen moment, and per source line.

    python -m benchmarks.b1_profile --to 0.9 --steps 400 --repeats 5 [--lines 25] --json

runs B1 (seed 1) to ``--to`` seconds, then times ``--repeats`` windows of ``--steps`` steps
from that same state (min and median wall ms per step, CPU ms, rebuilds in the window) and
prints one JSON line. ``--lines N`` also traces 50 steps with the JAX profiler and joins the
trace with the optimised HLO's stack frames (XLA dumps them with each instruction), printing
the N source lines (file:line of the innermost jaxdem frame) that cost most CPU per step.
The per-line figures are sums over both cores of the ops' own durations: they rank the
stages, they do not add up to the wall clock.
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import os
import re
import sys
import tempfile
import time


def _frames(hlo: str) -> dict:
    """Instruction name -> innermost jaxdem 'file:line' from an optimised HLO text dump."""
    head = hlo.split("\nFileNames\n", 1)[1]
    files = dict(re.findall(r'^(\d+) "(.*)"$', head.split("\nFunctionNames\n")[0], re.M))
    locs_txt = head.split("\nFileLocations\n")[1].split("\nStackFrames\n")[0]
    locs = {m[1]: (files[m[2]].rsplit("/", 1)[-1], int(m[3])) for m in re.finditer(
        r"^(\d+) \{file_name_id=(\d+) function_name_id=\d+ line=(\d+)", locs_txt, re.M)}
    parent = {m[1]: (m[2], m[3]) for m in re.finditer(
        r"^(\d+) \{file_location_id=(\d+) parent_frame_id=(\d+)", head, re.M)}
    jaxdem_files = {os.path.basename(f) for f in glob.glob(
        os.path.join(os.path.dirname(__file__), "..", "jaxdem", "**", "*.py"), recursive=True)}

    def innermost(fid):
        seen = set()
        while fid in parent and fid not in seen:
            seen.add(fid)
            loc, fid_up = parent[fid]
            if locs[loc][0] in jaxdem_files:
                return "{}:{}".format(*locs[loc])
            fid = fid_up
        return "other"

    return {m[1]: innermost(m[2]) for m in re.finditer(
        r"^\s+(?:ROOT )?%([\w.\-]+) = .*?stack_frame_id=(\d+)", hlo, re.M)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--to", type=float, default=0.9, help="simulated time to profile at [s]")
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--lines", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    dump = tempfile.mkdtemp(prefix="b1prof_")
    if args.lines:  # must be set before JAX initialises its backend
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" --xla_dump_to={dump}"
                                   " --xla_dump_hlo_as_text --xla_dump_hlo_module_re=.*chunk.*")
    from jaxdem.driver import xla_flags

    xla_flags.apply()  # the measured CPU setting (RESULTS.md); JAXDEM_KEEP_XLA_FLAGS=1 skips it
    import jax
    import numpy as np

    from benchmarks.b1 import SCENARIO
    from jaxdem.driver.run import Simulation
    from jaxdem.setup.build import build
    from jaxdem.setup.scenario import load_scenario

    scn = load_scenario(SCENARIO, overrides={"seed": 1})
    members, seeds = scn.members(1)
    model, body, info = build(scn.materials, scn.interactions, scn.walls, members, scn.config,
                              seeds=seeds)
    sim = Simulation(model, body, info)
    sim.run(args.to, progress=False)
    sim.advance(args.steps)  # buffers sized for the window
    start = sim.state
    walls, cpus = [], []
    for _ in range(args.repeats):
        sim.state = start
        c0, w0 = time.process_time(), time.perf_counter()
        sim.advance(args.steps)
        jax.block_until_ready(sim.state.pos)
        walls.append((time.perf_counter() - w0) / args.steps * 1e3)
        cpus.append((time.process_time() - c0) / args.steps * 1e3)
    n = info.n_spheres[0]
    s = sim.state
    caps = sim.model.capacities
    out = dict(case="B1", seed=1, t=float(np.asarray(start.t)[0]), steps=args.steps,
               wall_ms_min=min(walls), wall_ms_median=float(np.median(walls)),
               cpu_ms_min=min(cpus), particle_steps_per_s=n / min(walls) * 1e3,
               rebuilds=int(np.asarray(s.n_rebuilds - start.n_rebuilds)[0]),
               pairs=caps.pairs, contacts=caps.evaluated(), wall_rows=caps.wall_rows,
               wall_slots=caps.wall_slots, device=str(jax.devices()[0]),
               dtype=str(s.pos.dtype), xla_flags=os.environ.get("XLA_FLAGS", ""))
    print(json.dumps(out) if args.json else out)
    if args.lines:
        trace = tempfile.mkdtemp(prefix="b1trace_")
        sim.state = start
        jax.profiler.start_trace(trace)
        sim.advance(50)
        jax.block_until_ready(sim.state.pos)
        jax.profiler.stop_trace()
        hlo = max(glob.glob(f"{dump}/*chunk.cpu_after_optimizations.txt"), key=os.path.getmtime)
        where = _frames(open(hlo).read())
        events = json.load(gzip.open(glob.glob(f"{trace}/plugins/profile/*/*.trace.json.gz")[-1]))
        cost = collections.Counter()
        for e in events["traceEvents"]:
            if e.get("ph") == "X" and e["name"] in where:
                cost[where[e["name"]]] += e["dur"] / 50
        print(f"CPU us per step by source line (total {sum(cost.values()):.0f}):")
        for line, us in cost.most_common(args.lines):
            print(f"{us:9.1f}  {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
