"""What a Dask worker process needs before its first task: the driver's compile-cache folder.

A worker plugin rather than an environment variable, so that a worker of a remote cluster
(dask-jobqueue, ``dask worker``) gets the folder too, and so does a worker that joins later or
that the nanny restarts. Imported only by ``DaskExecutor`` (it needs ``distributed``).
"""

from __future__ import annotations

from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

from jaxdem.driver import compile_cache


class CompileCache(WorkerPlugin):
    """Every worker's JAX caches compiled programs in ``folder`` (for a remote cluster, a path
    on a filesystem that the driver and all workers share)."""

    name = "jaxdem-compile-cache"
    idempotent = False  # a second executor on the same cluster may name another folder

    def __init__(self, folder: str):
        self.folder = folder

    def setup(self, worker: Any) -> None:
        compile_cache.use(self.folder)
