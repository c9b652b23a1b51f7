"""The real simulator as the attribution's ``Simulator``: members through
``experiments.api.run_batch``.

    sim = RigSimulator("tiny", "pellet", base={"mu_s_PP": 0.5}, end_time=0.9, heights=[0.15, 0.3])
    out = sim.run_batch(points, conditions, replicates=3, seed=1)  # one map per point

Every (point, condition, replicate) of one call is one member; members that share the values of
the per-batch extension factors (``Extension.per_member`` False: the hopper offset moves walls a
batch shares) run in one batch, up to ``batch_size`` members, padded to a width of 2^k or
3 2^(k-1), so that batches of every size share a few compiled programs.
The replicate seeds are distinct over every member of a call and follow from ``seed``.

A call repeated with the same points, conditions, replicates and seed returns the first call's
values (the same members; nothing runs): analyses of several measured data sets with one
simulator share the runs that do not depend on the data (the emulator designs, the diagnosis
at the calibrated base).

A member whose status is not 'ok' (or whose KPIs are not finite) is excluded: it is recorded in
``failures`` (status, message, point, H, seed) and replaced by one rerun with a fresh seed; a
member that fails twice stops the call with a ``SimulationFailed`` listing the failures.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from experiments import extensions as ext
from experiments.measured import hkey

from .attribution import Condition
from .emulator import Key

DEFAULT_KPIS = ("t_d", "m_h", "H_c", "phi_h")
# member seeds below 2^24: the asperity field is seeded by the member seed modulo 2^24
SEED_SPACE = 2**24 - 1


class SimulationFailed(RuntimeError):
    """Members failed twice (their rerun too); ``failures`` lists every failed member."""

    def __init__(self, message: str, failures: list[dict[str, Any]]) -> None:
        super().__init__(message)
        self.failures = failures


@dataclass(frozen=True, eq=False)  # hashed by identity: a member is a key of its results
class _Member:
    point: int
    condition: Condition
    replicate: int
    params: dict[str, float]
    seed: int


def per_batch_factors() -> tuple[str, ...]:
    """The extension factors that every member of one batch must share."""
    return tuple(p.name for e in ext.extensions().values() if not e.per_member
                 for p in e.params)


def member_seeds(seed: int, n: int, taken: set[int] | None = None) -> list[int]:
    """``n`` distinct seeds in [1, SEED_SPACE) from ``seed``, none of ``taken`` (to which they
    are added)."""
    taken = set() if taken is None else taken  # updated in place: the caller's record
    out: list[int] = []
    ss = np.random.SeedSequence(int(seed))
    while len(out) < n:
        for s in ss.generate_state(n - len(out) + 8, np.uint64).tolist():
            s = 1 + int(s) % (SEED_SPACE - 1)
            if s not in taken:
                taken.add(s)
                out.append(s)
                if len(out) == n:
                    break
        ss = ss.spawn(1)[0]
    return out


def _width(n: int, batch_size: int) -> int:
    """The padded width of a batch of n members: the next of 2^k and 3 2^(k-1) (a padding
    member costs as much as a real one, a new width one compile), at most batch_size."""
    w = 1
    while w < n:
        w = w * 3 // 2 if w & (w - 1) == 0 and w >= 2 else (w * 4 // 3 if w > 2 else 2)
    return min(batch_size, w)


@dataclass
class RigSimulator:
    """``scenario``'s rig for one ``material``; ``base``: the calibrated parameters every
    member starts from (a point's values override them); ``kpis``: the outputs returned;
    ``heights``: the rig copies every batch builds (all conditions' heights, so that every
    batch has the same walls). ``members``/``batches`` count what ran, ``seconds`` the wall
    time of the batches."""

    scenario: Any
    material: str
    base: Mapping[str, float] = field(default_factory=dict)
    kpis: Sequence[str] = DEFAULT_KPIS
    end_time: float | None = None
    heights: Sequence[float] | None = None
    batch_size: int = 32
    progress: bool = True
    failures: list[dict[str, Any]] = field(default_factory=list)
    members: int = 0
    batches: int = 0
    seconds: float = 0.0
    compile_seconds: float = 0.0

    def __post_init__(self) -> None:
        from experiments.scenario import resolve

        self.scenario = resolve(self.scenario)
        if self.batch_size < 1:
            raise ValueError(f"batch_size = {self.batch_size!r}: must be >= 1")
        self.kpis = tuple(self.kpis)
        self._seen: set[int] = set()
        self._done: dict[tuple, list[dict[Key, np.ndarray]]] = {}

    # ------------------------------------------------------------------ the Simulator API
    def run(self, params: dict[str, float], conditions: list[Condition], replicates: int,
            seed: int) -> dict[Key, np.ndarray]:
        return self.run_batch([params], conditions, replicates, seed)[0]

    def run_batch(self, points: list[dict[str, float]], conditions: list[Condition],
                  replicates: int, seed: int) -> list[dict[Key, np.ndarray]]:
        """Per point, (material, hkey(H), kpi) -> the replicate values (replicates,)."""
        if replicates < 1:
            raise ValueError(f"replicates = {replicates!r}: must be >= 1")
        for c in conditions:
            if c.material != self.material:
                raise ValueError(f"condition material={c.material!r}: this simulator runs "
                                 f"{self.material!r}")
        call = (tuple(tuple(sorted((k, float(v)) for k, v in p.items())) for p in points),
                tuple((c.material, hkey(c.H)) for c in conditions), int(replicates), int(seed))
        if call in self._done:
            return [{k: v.copy() for k, v in o.items()} for o in self._done[call]]
        n = len(points) * len(conditions) * replicates
        seeds = iter(member_seeds(seed, n, self._seen))
        members = [_Member(i, c, r, {**self.base, **p}, next(seeds))
                   for i, p in enumerate(points) for c in conditions for r in range(replicates)]
        values = self._run(members, seed)
        out: list[dict[Key, np.ndarray]] = [{} for _ in points]
        for m in members:
            for kpi, v in values[m].items():
                out[m.point].setdefault((m.condition.material, hkey(m.condition.H), kpi),
                                        []).append(v)
        self._done[call] = [{k: np.asarray(v, float) for k, v in o.items()} for o in out]
        return [{k: v.copy() for k, v in o.items()} for o in self._done[call]]

    # ------------------------------------------------------------------ batches
    def _run(self, members: list[_Member], seed: int) -> dict[_Member, dict[str, float]]:
        done, failed = self._batches(members)
        if failed:
            # one rerun per failed member with a fresh seed; the failure stays on record
            fresh = iter(member_seeds(seed + 1, len(failed), self._seen))
            retry = {m: _Member(m.point, m.condition, m.replicate, m.params, next(fresh))
                     for m in failed}
            again, lost = self._batches(list(retry.values()))
            if lost:
                raise SimulationFailed(
                    f"{len(lost)} member(s) failed twice: " + "; ".join(
                        f"H={f['H']:g} seed={f['seed']}: {f['message']}"
                        for f in self.failures[-len(lost):]), self.failures)
            done.update({m: again[r] for m, r in retry.items()})
        return done

    def _batches(self, members: list[_Member]
                 ) -> tuple[dict[_Member, dict[str, float]], list[_Member]]:
        from experiments.api import expand_runs, run_batch
        from jaxdem.driver.status import Status

        shared = per_batch_factors()
        groups: dict[tuple, list[_Member]] = {}
        for m in members:
            groups.setdefault(tuple(float(m.params.get(f, ext.factor_params()[f][1].default))
                                    for f in shared), []).append(m)
        chunks = [g[i:i + self.batch_size] for g in groups.values()
                  for i in range(0, len(g), self.batch_size)]
        heights = (sorted({m.condition.H for m in members}) if self.heights is None
                   else list(self.heights))
        done: dict[_Member, dict[str, float]] = {}
        failed: list[_Member] = []
        bar = _bar(len(members), self.progress)
        for chunk in chunks:
            runs = [expand_runs(self.scenario, self.material, m.condition.H, m.params,
                                [m.seed])[0] for m in chunk]
            res = run_batch(self.scenario, runs, progress=False, end_time=self.end_time,
                            width=_width(len(chunk), self.batch_size), heights=heights)
            self.batches += 1
            self.members += len(chunk)
            self.seconds += res[0].wall_seconds if res else 0.0
            self.compile_seconds += float(res[0].batch.get("compile_seconds", 0.0))
            for m, r in zip(chunk, res):
                vals = _values(r, self.kpis)
                bad = [k for k, v in vals.items() if not math.isfinite(v)]
                if r.status == Status.OK and not bad:
                    done[m] = vals
                    continue
                failed.append(m)
                msg = r.message if r.status != Status.OK else f"non-finite {', '.join(bad)}"
                self.failures.append(dict(H=m.condition.H, seed=m.seed, point=m.point,
                                          params=dict(m.params), status=r.status.label,
                                          message=msg))
            bar.update(len(chunk))
        bar.close()
        return done, failed


def _values(r, kpis: Sequence[str]) -> dict[str, float]:
    from experiments.kpis.registry import scalar_values

    have = scalar_values(r.kpis) if r.kpis is not None else {}
    return {k: float(have.get(k, math.nan)) for k in kpis}


def _bar(total: int, on: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="members", unit="run", disable=not on, leave=False)
