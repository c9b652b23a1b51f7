"""JAX's persistent compilation cache, on for jaxdem's commands and benchmarks.

A run compiles its chunk of steps once, and again at every buffer growth. JAX can keep
compiled programs on disk, keyed by the program, its shapes and the XLA flags (not by the
parameter values, which are arguments), and load them in a later process. A run that meets
the shapes and buffer sizes of an earlier one loads its programs: the same case run again, a
campaign resumed after a crash, the demo run twice. The experiment's batches take their
shapes and buffer sizes from the scenario alone (``sizing``), so every seed and batch of a
material meets the same programs; a ``jaxdem run`` scenario sizes its buffers from its own
packing, so another seed compiles its own.

``enable`` is called by the ``jaxdem`` console script, the benchmarks and the test suite, not by
``import jaxdem``: a library should not write to the user's home unasked. Python users call it
themselves. ``JAXDEM_COMPILE_CACHE`` picks the folder, ``off`` turns it off; a cache folder
already set for JAX (``JAX_COMPILATION_CACHE_DIR`` or ``jax.config``) is left as it is. A Dask
worker in another process takes its driver's folder (``current``) through ``use``
(``calibration.campaign.dask_worker``).

The folder is not bounded: JAX's own bound,
``jax_compilation_cache_max_size``, needs the ``filelock`` package and fails on a folder
written without it. Delete the folder to reclaim the space; nothing else lives there.
"""

from __future__ import annotations

import collections
import os
import sys
import threading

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
    return _point(folder, overwrite=False, environ=environ)


def _point(folder: str | None, overwrite: bool, environ=os.environ) -> str | None:
    """Set JAX's cache folder (through its environment before JAX is imported, its config
    after); ``overwrite`` False keeps a folder already set. Returns the folder in use."""
    if "jax" not in sys.modules:
        if folder is not None:
            if overwrite:
                environ["JAX_COMPILATION_CACHE_DIR"] = folder
            environ.setdefault("JAX_COMPILATION_CACHE_DIR", folder)
            environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", str(MIN_COMPILE_S))
        return environ.get("JAX_COMPILATION_CACHE_DIR")
    import jax

    if folder is None or (jax.config.jax_compilation_cache_dir and not overwrite):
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
    return _point(os.path.abspath(os.path.expanduser(folder)), overwrite=True)


def entries(folder: str | None) -> int:
    """How many compiled programs the folder holds (0 if none): a benchmark records it, so
    that a run with a warm cache is not mistaken for a cold one."""
    if not folder or not os.path.isdir(folder):
        return 0
    return sum(1 for name in os.listdir(folder) if name.endswith("-cache"))


# ---- counting compiles -------------------------------------------------------------------
BACKEND_COMPILE = "/jax/core/compile/backend_compile_duration"
CACHE_HIT = "/jax/compilation_cache/cache_hits"


class _Counter:
    """Process-wide tally of XLA compiles by function name, fed by ``jax.monitoring``.

    JAX records one backend-compile duration per program it needs, also when it loads the
    program from the persistent cache; a cache hit is recorded just before that duration (in
    the same thread), so a duration not preceded by a hit is a real compile."""

    def __init__(self) -> None:
        self.compiled: collections.Counter = collections.Counter()  # name -> real compiles
        self.seconds = 0.0  # time in real compiles
        self.loaded = 0  # programs loaded from the persistent cache
        self._local = threading.local()
        self._installed = False

    def install(self) -> None:
        if self._installed:
            return
        import jax

        jax.monitoring.register_event_listener(self._event)
        jax.monitoring.register_event_duration_secs_listener(self._duration)
        self._installed = True

    def _event(self, name: str, **_) -> None:
        if name == CACHE_HIT:
            self._local.hit = True

    def _duration(self, name: str, seconds: float, fun_name: str = "", **_) -> None:
        if name != BACKEND_COMPILE:
            return
        if getattr(self._local, "hit", False):
            self.loaded += 1
        else:
            self.compiled[_bare(fun_name)] += 1
            self.seconds += seconds
        self._local.hit = False

    def snapshot(self) -> dict:
        return dict(compiled=dict(self.compiled), compile_seconds=self.seconds,
                    cache_loads=self.loaded)


def _bare(name: str) -> str:
    """'jit(chunk)' -> 'chunk'."""
    return name[4:-1] if name.startswith("jit(") and name.endswith(")") else name


COUNTER = _Counter()


def compile_counts() -> dict:
    """The process's compiles so far: ``compiled`` (function name -> real compiles),
    ``compile_seconds`` and ``cache_loads`` (programs read from the persistent cache).
    Counting starts at the first call; ``counts_since`` takes differences."""
    COUNTER.install()
    return COUNTER.snapshot()


def counts_since(before: dict, programs: tuple[str, ...] = ()) -> dict:
    """What was compiled since ``before`` (a ``compile_counts``): ``compiles`` of the named
    ``programs`` (the engine's step programs, whatever the host's speed), ``other_compiles``
    (eager operations, observers, KPIs), ``compile_seconds`` of all and ``cache_loads``."""
    now = compile_counts()
    new = {k: n - before["compiled"].get(k, 0) for k, n in now["compiled"].items()}
    ours = sum(n for k, n in new.items() if k in programs)
    return dict(compiles=ours, other_compiles=sum(new.values()) - ours,
                compile_seconds=now["compile_seconds"] - before["compile_seconds"],
                cache_loads=now["cache_loads"] - before["cache_loads"])
