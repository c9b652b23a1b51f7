"""XLA:CPU settings jaxdem applies when it is imported, before JAX starts its backend.

XLA:CPU (jaxlib 0.10) hands some reductions and elementwise chains to YNNPACK fusions. For a
DEM step, whose arrays are small and whose reductions run over an axis of length 3, those
fusions are slower than XLA's own loops and break the fusion around them: the B1 step at
t = 0.9 s took 1.58 ms with them and 1.23 ms without (``benchmarks/RESULTS.md``). So jaxdem
turns them off, unless the user has set the flag in ``XLA_FLAGS`` already, or sets
``JAXDEM_KEEP_XLA_FLAGS=1``. Older jaxlib versions do not know the flag (an unknown flag aborts
the process), so it is only added from the version where it was measured. Flags only act if
they are in the environment when the backend starts: import jaxdem before running any JAX
computation.
"""

from __future__ import annotations

import importlib.metadata
import os

YNN_FLAG = "--xla_cpu_experimental_ynn_fusion_type="
_FROM = (0, 10)  # the jaxlib version this was measured with


def _version(package: str) -> tuple[int, ...]:
    try:
        text = importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return ()
    return tuple(int(p) for p in text.split(".")[:2] if p.isdigit())


def apply(environ=os.environ) -> bool:
    """Add the flag to ``environ['XLA_FLAGS']``; returns whether it is there now."""
    flags = environ.get("XLA_FLAGS", "")
    if "xla_cpu_experimental_ynn_fusion_type" in flags:
        return YNN_FLAG in flags.split()
    if environ.get("JAXDEM_KEEP_XLA_FLAGS") == "1" or _version("jaxlib") < _FROM:
        return False
    environ["XLA_FLAGS"] = f"{flags} {YNN_FLAG}".strip()
    return True
