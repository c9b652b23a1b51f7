"""The campaign's HDF5 results store: one group per (run, replicate), committed batch by batch.

Layout of ``campaign.h5``::

    /                   attrs: format, fingerprint (JSON of the plan), fingerprint_hash,
                        code_version, created
    /members/<id>       one finished member; attrs: key, step, kind, run, replicate, H,
                        material, seed, input_hash, scenario_hash, code_version, status,
                        attempts, reasons (JSON), remedy (JSON), final, batch, wall_seconds,
                        n_particles, steps, kpis (JSON), params (JSON: physical), digest;
                        datasets: coded (k,), contour_x (N,), contour_h (N,);
                        group state/ (only with store_final_state): positions (n, 3),
                        velocities (n, 3), sphere_centres (m, 3), sphere_radii (m,),
                        sphere_body (m,) of the member's final particles
    /batches/<id>       attrs: members (JSON list of ids), committed_at, wall_seconds

Atomic commits (copy-on-write): a batch is written into a copy of the file, flushed and
fsynced, then renamed over the store (``os.replace`` is atomic on POSIX) and the directory
fsynced. A SIGKILL at any moment leaves either the old file or the new one, never a torn one;
a leftover ``.tmp`` is discarded on the next open. Each member also carries a digest of its
record, checked when the store is read, so a damaged record is an error, not a number.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from experiments.kpis import registry
from jaxdem.driver.status import Status

FORMAT = "jaxdem-campaign-1"


class StoreError(ValueError):
    """The store cannot be used: another design/scenario, or a damaged record."""


def code_version() -> str:
    """jaxdem's version plus the git commit (and '+dirty') where the source is a checkout."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        v = version("jaxdem")
    except PackageNotFoundError:
        v = "unknown"
    root = Path(__file__).resolve().parents[1]
    try:
        sha = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--",
                                "jaxdem", "experiments"], capture_output=True, text=True,
                               timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return v
    return f"{v}+g{sha}{'.dirty' if dirty else ''}" if sha else v


@dataclass
class Record:
    """One finished (run, replicate): inputs, outcome, KPIs [units of experiments.kpis]."""

    key: str
    step: str
    kind: str
    run: int
    replicate: int
    H: float
    material: str
    seed: int
    coded: np.ndarray  # (k,)
    params: dict[str, float]
    input_hash: str
    scenario_hash: str
    status: Status
    kpis: dict[str, float]
    contour_x: np.ndarray | None  # (N,) m
    contour_h: np.ndarray | None  # (N,) m
    attempts: int = 1
    reasons: list[str] = field(default_factory=list)  # failure reason of each failed attempt
    remedy: dict[str, float] = field(default_factory=dict)
    final: bool = True  # False: failed on its first attempt, retry still to run
    batch: str = ""
    wall_seconds: float = float("nan")
    n_particles: int = 0
    steps: int = 0
    code_version: str = ""
    state: dict[str, np.ndarray] | None = None  # final particle state (store_final_state)
    message: str = ""  # the status in words, with where and why (default: its label)

    @property
    def usable(self) -> bool:
        """Enters the fits: finished, and not a failure ('ok' or 'flagged: ...')."""
        return self.final and not self.status.failed

    @property
    def text(self) -> str:
        """The status as stored (the text form files have always held)."""
        return self.message or self.status.label

    def digest(self) -> str:
        h = hashlib.sha256()
        h.update(json.dumps(self._attrs(), sort_keys=True, default=float).encode())
        for a in (self.coded, self.contour_x, self.contour_h):
            h.update(b"-" if a is None else np.ascontiguousarray(a, np.float64).tobytes())
        for k, a in sorted((self.state or {}).items()):  # absent for records without a state
            h.update(k.encode() + np.ascontiguousarray(a).tobytes())
        return h.hexdigest()

    def _attrs(self) -> dict[str, Any]:
        return dict(key=self.key, step=self.step, kind=self.kind, run=int(self.run),
                    replicate=int(self.replicate), H=float(self.H), material=self.material,
                    seed=int(self.seed), params=json.dumps(self.params, sort_keys=True),
                    input_hash=self.input_hash, scenario_hash=self.scenario_hash,
                    status=self.text, kpis=json.dumps(_nan_str(self.kpis), sort_keys=True),
                    attempts=int(self.attempts), reasons=json.dumps(self.reasons),
                    remedy=json.dumps(self.remedy, sort_keys=True), final=bool(self.final),
                    batch=self.batch, wall_seconds=float(self.wall_seconds),
                    n_particles=int(self.n_particles), steps=int(self.steps),
                    code_version=self.code_version)


def _nan_str(d: dict[str, float]) -> dict[str, Any]:
    return {k: (v if np.isfinite(v) else repr(float(v))) for k, v in d.items()}


def _str_nan(d: dict[str, Any]) -> dict[str, float]:
    return {k: float(v) for k, v in d.items()}  # "nan" / "inf" strings parse too


def _member_id(key: str) -> str:
    return key.replace("/", "|")


class Store:
    """An HDF5 results store at ``path``; all writes go through :meth:`commit`."""

    def __init__(self, path: str | Path, fingerprint: dict, *, on_mismatch: str = "refuse"):
        """Open or create. ``on_mismatch``: 'refuse' (a store of another plan is an error),
        'mix' (keep it: members whose inputs are identical are reused, others rerun),
        'restart' (move it aside to ``<name>.<time>.bak`` and start empty)."""
        import h5py

        self._h5py = h5py
        self.path = Path(path)
        self.fingerprint = json.loads(json.dumps(fingerprint, sort_keys=True, default=float))
        self.fp_hash = hashlib.sha256(json.dumps(self.fingerprint, sort_keys=True)
                                      .encode()).hexdigest()[:16]
        self.version = code_version()
        self.records: dict[str, Record] = {}
        self.batches: dict[str, dict[str, Any]] = {}
        tmp = self._tmp()
        if tmp.exists():  # a commit interrupted before its rename: the old file is intact
            tmp.unlink()
        if self.path.exists():
            self._open_existing(on_mismatch)
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._create()

    def _tmp(self) -> Path:
        return self.path.with_name(self.path.name + ".tmp")

    def _create(self) -> None:
        tmp = self._tmp()
        with self._h5py.File(tmp, "w") as f:
            f.attrs.update(format=FORMAT, fingerprint=json.dumps(self.fingerprint, sort_keys=True),
                           fingerprint_hash=self.fp_hash, code_version=self.version,
                           created=time.strftime("%Y-%m-%dT%H:%M:%S"))
            f.create_group("members")
            f.create_group("batches")
        self._publish(tmp)

    def _open_existing(self, on_mismatch: str) -> None:
        try:
            f = self._h5py.File(self.path, "r")
        except OSError as err:
            raise StoreError(f"{self.path}: not a readable HDF5 store ({err})") from None
        with f:
            if f.attrs.get("format") != FORMAT:
                raise StoreError(f"{self.path}: not a campaign store (format "
                                 f"{f.attrs.get('format')!r}, expected {FORMAT!r})")
            old = json.loads(f.attrs["fingerprint"])
            if old != self.fingerprint:
                if on_mismatch == "restart":
                    f.close()
                    stamp = time.strftime("%Y%m%d-%H%M%S")
                    bak = self.path.with_name(f"{self.path.name}.{stamp}.bak")
                    os.replace(self.path, bak)
                    self._create()
                    return
                if on_mismatch != "mix":
                    raise StoreError(
                        f"{self.path} was made by another campaign plan "
                        f"({describe_diff(old, self.fingerprint)}); "
                        "refusing to mix results. Use another output directory, --restart "
                        "(moves the old store aside) or --mix (reuses only members whose "
                        "inputs are identical)")
            self._load(f)
        if old != self.fingerprint:  # mix: adopt the new plan, keep the records
            self._rewrite_fingerprint()

    def _load(self, f) -> None:
        for mid, g in f["members"].items():
            a = dict(g.attrs)
            rec = Record(
                key=str(a["key"]), step=str(a["step"]), kind=str(a["kind"]), run=int(a["run"]),
                replicate=int(a["replicate"]), H=float(a["H"]), material=str(a["material"]),
                seed=int(a["seed"]), coded=np.asarray(g["coded"][()], np.float64),
                params=json.loads(a["params"]), input_hash=str(a["input_hash"]),
                scenario_hash=str(a["scenario_hash"]), message=str(a["status"]),
                status=(Status(int(a["status_code"])) if "status_code" in a
                        else Status.parse(str(a["status"]))),
                kpis=_str_nan(json.loads(a["kpis"])),
                contour_x=np.asarray(g["contour_x"][()], np.float64) if "contour_x" in g else None,
                contour_h=np.asarray(g["contour_h"][()], np.float64) if "contour_h" in g else None,
                attempts=int(a["attempts"]), reasons=json.loads(a["reasons"]),
                remedy=json.loads(a["remedy"]), final=bool(a["final"]), batch=str(a["batch"]),
                wall_seconds=float(a["wall_seconds"]), n_particles=int(a["n_particles"]),
                steps=int(a["steps"]), code_version=str(a["code_version"]),
                state={k: np.asarray(v[()]) for k, v in g["state"].items()}
                if "state" in g else None)
            if rec.digest() != a.get("digest"):
                raise StoreError(f"{self.path}: member {rec.key!r} is damaged (its digest does "
                                 "not match its contents)")
            # read after the digest check: files written before the KPI registry spell the
            # contour MSE 'mse'
            rec.kpis = {registry.canonical(k) or k: v for k, v in rec.kpis.items()}
            if _member_id(rec.key) != mid:
                raise StoreError(f"{self.path}: member group {mid!r} holds key {rec.key!r}")
            self.records[rec.key] = rec
        for bid, g in f["batches"].items():
            self.batches[bid] = dict(members=json.loads(g.attrs["members"]),
                                     wall_seconds=float(g.attrs["wall_seconds"]),
                                     label=str(g.attrs.get("label", "")))

    def _rewrite_fingerprint(self) -> None:
        tmp = self._tmp()
        shutil.copyfile(self.path, tmp)
        with self._h5py.File(tmp, "a") as f:
            f.attrs.update(fingerprint=json.dumps(self.fingerprint, sort_keys=True),
                           fingerprint_hash=self.fp_hash)
        self._publish(tmp)

    def _publish(self, tmp: Path) -> None:
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, self.path)
        dfd = os.open(self.path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)

    # ---- queries -------------------------------------------------------------------
    def done(self, key: str, input_hash: str) -> Record | None:
        """The finished record of this member if its inputs match (else None: redo it)."""
        r = self.records.get(key)
        return r if r is not None and r.final and r.input_hash == input_hash else None

    def get(self, key: str) -> Record | None:
        return self.records.get(key)

    def select(self, step: str | None = None, kind: str | None = None) -> list[Record]:
        return sorted((r for r in self.records.values()
                       if (step is None or r.step == step) and (kind is None or r.kind == kind)),
                      key=lambda r: r.key)

    # ---- writes --------------------------------------------------------------------
    def commit(self, batch_id: str, records: Sequence[Record], wall_seconds: float,
               label: str = "", stats: dict | None = None) -> None:
        """Add one finished batch atomically (replacing earlier records of the same keys).

        stats: the runner's facts about the batch (padded width, buffer growths, compiles),
        kept as JSON in the batch's ``stats`` attribute."""
        tmp = self._tmp()
        shutil.copyfile(self.path, tmp)
        with self._h5py.File(tmp, "a") as f:
            mem = f["members"]
            for r in records:
                r.code_version = r.code_version or self.version
                mid = _member_id(r.key)
                if mid in mem:
                    del mem[mid]
                g = mem.create_group(mid)
                g.attrs.update(r._attrs())
                g.attrs["status_code"] = int(r.status)
                g.attrs["digest"] = r.digest()
                g.create_dataset("coded", data=np.asarray(r.coded, np.float64))
                if r.contour_x is not None:
                    g.create_dataset("contour_x", data=r.contour_x)
                    g.create_dataset("contour_h", data=r.contour_h)
                if r.state is not None:
                    sg = g.create_group("state")
                    for k, a in r.state.items():
                        sg.create_dataset(k, data=a, compression="gzip")
            bg = f["batches"]
            if batch_id in bg:
                del bg[batch_id]
            g = bg.create_group(batch_id)
            g.attrs.update(members=json.dumps([_member_id(r.key) for r in records]),
                           wall_seconds=float(wall_seconds), label=label,
                           committed_at=time.strftime("%Y-%m-%dT%H:%M:%S"),
                           stats=json.dumps(stats or {}))
            f.flush()
        self._publish(tmp)
        for r in records:
            self.records[r.key] = r
        self.batches[batch_id] = dict(members=[_member_id(r.key) for r in records],
                                      wall_seconds=float(wall_seconds), label=label)


def describe_diff(old: dict, new: dict) -> str:
    """Which part of the plan differs, in words."""
    parts = []
    if old.get("scenario_hash") != new.get("scenario_hash"):
        parts.append(f"scenario hash {old.get('scenario_hash')} vs {new.get('scenario_hash')}")
    os_, ns = old.get("steps", []), new.get("steps", [])
    if [s.get("name") for s in os_] != [s.get("name") for s in ns]:
        parts.append(f"steps {[s.get('name') for s in os_]} vs {[s.get('name') for s in ns]}")
    else:
        for a, b in zip(os_, ns, strict=True):
            for k in ("levels", "design", "H", "heights", "fixed", "lab", "material",
                      "verify_replicates"):
                if a.get(k) != b.get(k):
                    parts.append(f"step {a.get('name')!r}: {k} differs")
    for k in ("replicates", "seed", "runner", "runner_options"):
        if old.get(k) != new.get(k):
            parts.append(f"{k} {old.get(k)!r} vs {new.get(k)!r}")
    return "; ".join(parts) or "plan differs"


def iter_usable(records: Iterable[Record]) -> list[Record]:
    return [r for r in records if r.usable]
