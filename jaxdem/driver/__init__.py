"""The driver: ``Simulation`` (chunks, buffer growth, per-member status; ``run``), scenario runs
(``runner``), observers, the status codes (``status``), the persistent compile cache
(``compile_cache``) and XLA flags (``xla_flags``).

Its names are resolved on first use (``jaxdem.lazy``).
"""

from __future__ import annotations

from jaxdem.lazy import exports

MODULES = ("run", "runner", "observers", "status", "compile_cache", "xla_flags")
_WHERE = {
    "Bodies": "observers",
    "BufferOverflowError": "status",
    "MemberReport": "run",
    "Programs": "run",
    "RunResult": "run",
    "Simulation": "run",
    "Status": "status",
    "apply": "xla_flags",
    "apply_if_requested": "xla_flags",
    "bodies": "observers",
    "cache_dir": "compile_cache",
    "compile_counts": "compile_cache",
    "counts_since": "compile_cache",
    "current": "compile_cache",
    "enable": "compile_cache",
    "entries": "compile_cache",
    "kinetic_energy": "observers",
    "max_z": "observers",
    "mean_z": "observers",
    "n_contacts": "observers",
    "n_lost": "observers",
    "overflow_names": "status",
    "potential_energy": "observers",
    "programs": "run",
    "run_scenario": "runner",
    "use": "compile_cache",
}

__getattr__, __all__ = exports(__name__, MODULES, _WHERE)
