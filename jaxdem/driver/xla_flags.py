"""An XLA:CPU setting that makes jaxdem's step faster, opt-in, applied before JAX starts.

XLA:CPU (jaxlib 0.10) hands some reductions and elementwise chains to YNNPACK fusions. For a
DEM step, whose arrays are small and whose reductions run over an axis of length 3, those
fusions are slower than XLA's own loops and break the fusion around them (the figures:
``benchmarks/RESULTS.md``). ``apply`` turns them off.

It is not the default: without them a member-sharded campaign batch no longer matched its
unsharded twin bit for bit (a KPI differed by 1e-13 relative,
``tests/calibration/test_campaign.py``), and that equality is a promise of the campaign
executor. ``import jaxdem`` applies it when ``JAXDEM_FAST_CPU=1``; the benchmarks apply it
unless ``JAXDEM_KEEP_XLA_FLAGS=1``. A user's own setting of the flag in ``XLA_FLAGS`` always
wins. Older jaxlib versions do not know the flag (an unknown flag aborts the process), so it is
only added from the version where it was measured. Flags act only if they are in the
environment when the backend starts.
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
    """Add the flag to ``environ['XLA_FLAGS']`` (see the module docstring for when it does not);
    returns whether it is there now."""
    flags = environ.get("XLA_FLAGS", "")
    if "xla_cpu_experimental_ynn_fusion_type" in flags:
        return YNN_FLAG in flags.split()
    if environ.get("JAXDEM_KEEP_XLA_FLAGS") == "1" or _version("jaxlib") < _FROM:
        return False
    environ["XLA_FLAGS"] = f"{flags} {YNN_FLAG}".strip()
    return True


def apply_if_requested(environ=os.environ) -> bool:
    """``apply`` when ``JAXDEM_FAST_CPU=1`` (called by ``import jaxdem``)."""
    return environ.get("JAXDEM_FAST_CPU") == "1" and apply(environ)
