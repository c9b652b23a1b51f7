"""The result of one batch member (``ReplicateResult``): what a runner returns per member, the
real simulator's (``experiments.api``) and the analytic stand-in's alike."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from experiments.kpis import HeapKPIs, HeapSnapshot
from jaxdem.driver.status import Status


@dataclass
class ReplicateResult:
    """One member of a batch. ``wall_seconds`` is the whole batch's run time (shared).
    ``status``: its ``jaxdem.driver.status.Status``; ``message``: the status in words, with
    where and why ('non-finite state at t = 0.12 s (body 3)', 'flagged: empty_heap')."""

    kpis: HeapKPIs | None
    status: Status
    message: str
    seed: int
    params: dict[str, float]
    wall_seconds: float
    n_particles: int
    steps: int
    material: str = ""
    H: float = math.nan
    n_spheres: int = 0
    m_on_plate: float = math.nan  # B1's m_h: centres above the plate inside its x, y bounds
    series: dict[str, np.ndarray] = field(default_factory=dict, repr=False)  # t, max_z, ...
    snapshot: HeapSnapshot | None = field(default=None, repr=False)  # rig frame (offset removed)
    fill: dict[str, Any] = field(default_factory=dict)
    # the batch's: padded width, buffer growths and sizes, compiles of the step programs and
    # of everything else (``compile_cache.counts_since``)
    batch: dict[str, Any] = field(default_factory=dict)
