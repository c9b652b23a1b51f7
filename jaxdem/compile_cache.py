"""JAX's persistent compilation cache, on for jaxdem's commands and benchmarks.

A run compiles its chunk of steps once, and again at every buffer growth: B1 grows 7-9 times,
~9 s each on a 2-core CPU, 60-80 s of a ~500 s run (``benchmarks/RESULTS.md``). JAX can keep
compiled programs on disk, keyed by the program, its shapes and the XLA flags (not by the
parameter values, which are arguments), and load them in a later process. A run that meets
the buffer sizes of an earlier one loads its programs: the same case run again (B1 on one
core: 491 -> 396 s), a campaign resumed after a crash, the demo run twice. Buffer sizes follow
the packing, so a run with another seed compiles its own (B1 seed 2 after seed 1: no gain).

``enable`` is called by the ``jaxdem`` console script, the benchmarks and the test suite, not by
``import jaxdem``: a library should not write to the user's home unasked. Python users call it
themselves. ``JAXDEM_COMPILE_CACHE`` picks the folder, ``off`` turns it off; a cache folder
already set for JAX (``JAX_COMPILATION_CACHE_DIR`` or ``jax.config``) is left as it is. A Dask
worker in another process takes its driver's folder (``current``) through ``use``
(``calibration.campaign.dask_worker``).

The folder is not bounded (a B1 run adds ~4 MB): JAX's own bound,
``jax_compilation_cache_max_size``, needs the ``filelock`` package and fails on a folder
written without it. Delete the folder to reclaim the space; nothing else lives there.
"""

from __future__ import annotations

import os
import sys

ENV = "JAXDEM_COMPILE_CACHE"
DEFAULT = os.path.join("~", ".cache", "jaxdem", "xla")
OFF = ("off", "0", "none", "false")
MIN_COMPILE_S = 0.5  # programs that compile faster are not worth a file


def cache_dir(environ=os.environ) -> str | None:
    """The folder ``enable`` would use: ``$JAXDEM_COMPILE_CACHE``, or ~/.cache/jaxdem/xla;
    None when the variable says off."""
    value = environ.get(ENV, DEFAULT).strip()
    if value.lower() in OFF or not value:
        return None
    return os.path.abspath(os.path.expanduser(value))


def enable(path: str | None = None, environ=os.environ) -> str | None:
    """Turn JAX's persistent compilation cache on; returns its folder (None: off).

    path: the folder (default ``cache_dir(environ)``). A folder JAX already has is kept.
    Before JAX is imported this only sets JAX's own environment variables, so a command that
    never simulates does not pay for importing it."""
    folder = path if path is not None else cache_dir(environ)
    if "jax" not in sys.modules:
        if folder is not None:
            environ.setdefault("JAX_COMPILATION_CACHE_DIR", folder)
            environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", str(MIN_COMPILE_S))
        return environ.get("JAX_COMPILATION_CACHE_DIR")
    import jax

    if jax.config.jax_compilation_cache_dir or folder is None:
        return jax.config.jax_compilation_cache_dir or None
    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
    return folder


def current() -> str | None:
    """The folder JAX's persistent cache uses in this process (None: none); does not import
    JAX."""
    if "jax" in sys.modules:
        import jax

        return jax.config.jax_compilation_cache_dir or None
    return os.environ.get("JAX_COMPILATION_CACHE_DIR") or None


def use(folder: str) -> str:
    """Point JAX's persistent cache at ``folder``, replacing a folder set before (``enable``
    keeps it): a Dask worker takes the folder its driver names. Call it before the process
    compiles anything: JAX opens its cache at the first compile."""
    folder = os.path.abspath(os.path.expanduser(folder))
    if "jax" not in sys.modules:
        os.environ["JAX_COMPILATION_CACHE_DIR"] = folder
        os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", str(MIN_COMPILE_S))
        return folder
    import jax

    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
    return folder


def entries(folder: str | None) -> int:
    """How many compiled programs the folder holds (0 if none): a benchmark records it, so
    that a run with a warm cache is not mistaken for a cold one."""
    if not folder or not os.path.isdir(folder):
        return 0
    return sum(1 for name in os.listdir(folder) if name.endswith("-cache"))
