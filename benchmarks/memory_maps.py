"""Memory maps held by compiled programs: a process's count against vm.max_map_count.

Runs tiny batches of growing width (each width its own compiled step programs) and prints the
process's memory maps after each, then after ``jaxdem.driver.run.relieve_maps`` drops the
programs. Past the kernel's limit (65530 by default) XLA:CPU's next compile fails ("LLVM
compilation error: Cannot allocate memory") and the process dies.

``python -m benchmarks.memory_maps --widths 1 2 3 --json``: one JSON line per stage.
"""

from __future__ import annotations

import argparse
import json
import time


def main(argv=None) -> None:
    from experiments.api import run_replicates
    from jaxdem.driver import run

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--widths", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--end-time", type=float, default=0.3)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)

    def report(stage: str, **kw) -> None:
        used, limit = run.memory_maps() or (None, None)
        row = dict(stage=stage, maps=used, limit=limit, programs=len(run._PROGRAMS), **kw)
        print(json.dumps(row) if a.json else row, flush=True)

    report("start")
    for w in a.widths:
        t = time.perf_counter()
        run_replicates("tiny", "pellet", 0.15, None, list(range(1, w + 1)), progress=False,
                       end_time=a.end_time)
        report(f"width {w}", seconds=time.perf_counter() - t)
    limit = (run.memory_maps() or (0, 1))[1]
    run.relieve_maps((limit, limit))  # as if at the limit: drop everything
    report("programs dropped")


if __name__ == "__main__":
    main()
