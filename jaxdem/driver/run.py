"""The driver: jitted chunks of steps, host checks between chunks, growth on overflow.

    sim = Simulation(model_b, body_state, info)
    result = sim.run(end_time, observers={...}, record_every=0.01, snapshot_every=0.1)

Between chunks the host reads the members' status and overflow flags, records time series
and snapshots, and advances the progress bar. A chunk stops at the step where a healthy
member overflows a buffer; the buffer is grown to what that step needed and the chunk is
redone from its start, so no contact is ever silently dropped.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jaxdem.driver import status as st
from jaxdem.driver.observers import bodies
from jaxdem.model import USAGE, Capacities, Model
from jaxdem.pytree import replace
from jaxdem.search.neighbors import grown, neighbor_fns, placeholder_nbrs
from jaxdem.setup.build import BuildInfo
from jaxdem.setup.initial import contact_lists
from jaxdem.setup.size_classes import ClassSearch
from jaxdem.state import State
from jaxdem.stepping.integrate import sphere_positions
from jaxdem.stepping.step import make_batched_step, model_axes, rebuild

MAX_GROWTHS = 12


@dataclass
class MemberReport:
    member: int
    status: st.Status
    step: int
    time: float
    particle: int

    @property
    def reason(self) -> str:
        return self.status.label


@dataclass
class RunResult:
    times: np.ndarray  # [n_records]
    series: dict[str, np.ndarray]  # name -> [n_records, B, ...]
    snapshots: list[dict]  # each {"t": float, "pos": [B,Nb,3], ...}
    reports: list[MemberReport]
    steps: int
    wall_seconds: float
    rebuilds: np.ndarray  # [B]
    info: BuildInfo
    stats: dict = field(default_factory=dict)


def _positions(model, pos, quat):
    """[B, S, 3] sphere centres from batched body poses."""
    return jax.vmap(sphere_positions, in_axes=(model_axes(model), 0, 0))(model, pos, quat)


class Simulation:
    """A batch of B simulations stepped together."""

    def __init__(self, model: Model, body_state: dict, info: BuildInfo,
                 capacity_multiplier: float = 1.5):
        self.info = info
        self.model = model
        # the pair search: one jax-md list, or fine/coarse class lists (see classes.py)
        self.nl_fns = (ClassSearch(info.classes, model.cell_origin, capacity_multiplier)
                       if info.classes is not None else
                       neighbor_fns(model.cell_box, info.cutoff, capacity_multiplier))
        self.growths = 0  # buffer growths so far (each one recompiles the chunk)
        self.grown: list[list[str]] = []  # per growth, the buffers that overflowed
        sphere_pos = _positions(model, body_state["pos"], body_state["quat"])
        nbrs = self._allocate(sphere_pos)
        state = State(**body_state, sphere_pos=sphere_pos, nbrs=nbrs, ref_pos=sphere_pos)
        self.state = self._fit_capacities(state, state)
        self._compile()

    # ---- capacities -------------------------------------------------------------------
    def _allocate(self, sphere_pos, old=None, flags: int = 0):
        """Batched neighbour lists for sphere_pos [B, S, 3]: sized from those positions, at
        least as large as ``old``, with the lists named in ``flags`` grown."""
        if isinstance(self.nl_fns, ClassSearch):
            return self.nl_fns.allocate(self.model.particles, sphere_pos, self.model.skin,
                                        old, flags)
        sized = None
        if old is None and self.info.list_sizes is not None:
            sized = (self.model.cell_box, self.info.cutoff, *self.info.list_sizes)
        minimum = None
        if old is not None and flags & st.OVERFLOW_CELLS:
            o = jax.tree.map(lambda x: x[0], old)
            minimum = (grown(o.max_occupancy), grown(o.cell_list_capacity or 0))
        return placeholder_nbrs(self.nl_fns, sphere_pos, self.model.cell_origin, minimum=minimum,
                                sized=sized)

    def _rebuild_fn(self):
        return programs(self.model, self.nl_fns).rebuild

    def _fit_capacities(self, state: State, probe: State) -> State:
        """Rebuild ``state`` with buffers grown until nothing overflows (host loop).

        probe: a state whose positions show the crowding to plan for (e.g. the end of a chunk
        that overflowed). At step 0 the start program also evaluates Verlet's first loads;
        later (a growth mid-run) the rebuild alone, so a growth recompiles no force law."""
        first = int(np.asarray(state.step).max()) == 0
        for _ in range(MAX_GROWTHS):
            state = replace(state, overflow=jnp.zeros_like(state.overflow))
            p = programs(self.model, self.nl_fns)
            out = (p.start if first else p.rebuild)(self.model, state)
            flags = _flags(out)
            if not flags:
                return out
            state = self._grow(replace(state, usage=out.usage), flags, probe)
        raise st.BufferOverflowError("neighbour buffers could not be grown enough")

    def _grow(self, state: State, flags: int, probe: State) -> State:
        """Grow the buffers named by ``flags`` (and those nearly full, see
        ``Capacities.grown``) to what ``state`` and ``probe`` needed; returns ``state`` with new
        neighbour lists if a jax-md list (or a class list) was the one that overflowed."""
        usage = np.maximum(np.asarray(state.usage), np.asarray(probe.usage)).max(axis=0)
        caps = self.model.capacities.grown(flags, usage, self.model.particles.n_spheres)
        self.model = dataclasses.replace(self.model, capacities=caps)
        self.growths += 1
        self.grown.append(st.overflow_names(flags))
        if flags & st.OVERFLOW_LISTS:
            state = replace(state, nbrs=self._allocate(probe.sphere_pos, state.nbrs, flags))
        return state

    def _compile(self):
        p = programs(self.model, self.nl_fns)
        self._chunk = p.chunk

    def resize(self, capacities: Capacities, probe: State | None = None) -> State:
        """Set the contact buffers to ``capacities``, smaller or larger, and rebuild the state
        in them (pair and wall histories carried); a buffer still too small for the state, or
        for ``probe``'s crowding, grows as on an overflow. Recompiles the chunk."""
        self.model = dataclasses.replace(self.model, capacities=capacities)
        self.state = self._fit_capacities(self.state, self.state if probe is None else probe)
        self._compile()
        return self.state

    # ---- running ----------------------------------------------------------------------
    def advance(self, n_steps: int) -> State:
        """Advance every member n_steps (growing buffers and redoing on overflow)."""
        start = self.state
        for _ in range(MAX_GROWTHS + 1):
            out = self._chunk(self.model, start, n_steps)
            flags = _flags(out, start)
            if not flags:
                self.state = out
                return out
            start = self._fit_capacities(self._grow(start, flags, out), out)
            self._compile()
        raise st.BufferOverflowError("neighbour buffers could not be grown enough")

    def run(self, end_time: float, observers: dict[str, Callable] | None = None,
            record_every: float | None = None, snapshot_every: float | None = None,
            progress: bool = True, on_snapshot: Callable | None = None,
            stop_when: Callable | None = None,
            batch_observer: Callable[[State], dict] | None = None) -> RunResult:
        """Run to ``end_time``, recording observers every ``record_every`` seconds.

        observers: name -> f(model_member, state_member) -> array (vmapped and jitted here).
        batch_observer: f(batched state) -> {name: [B, ...] array}, called as given (for
        observers that take the whole batch's arrays, jitted by their owner).
        stop_when: optional f(times, series) -> bool checked between chunks (early stop).
        """
        dt = self.info.dt
        record_every = record_every or max(dt, end_time / 100)
        chunk = max(1, round(record_every / dt))
        obs = {k: _batched(f) for k, f in (observers or {}).items()}
        t0 = float(np.asarray(self.state.t).max())
        total = max(0, math.ceil((end_time - t0) / dt - 1e-9))
        snap_every = (max(1, round(snapshot_every / dt)) if snapshot_every else None)
        times, series, snaps = [], {k: [] for k in obs}, []
        if batch_observer is not None:
            obs[None] = lambda model, state: batch_observer(state)
        bar = _progress(progress, end_time, t0)
        wall0 = time.perf_counter()
        done = 0
        self._record(times, series, obs)
        while done < total:
            n = min(chunk, total - done)
            self.advance(n)
            done += n
            self._record(times, series, obs)
            if snap_every and (done % snap_every < n or done == total):
                snap = self.snapshot()
                snaps.append(snap)
                if on_snapshot:
                    on_snapshot(snap)
            if bar is not None:
                el = time.perf_counter() - wall0
                bar.update(n * dt)
                bar.set_postfix(steps_per_s=f"{done / max(el, 1e-9):.0f}")
            if stop_when is not None and stop_when(np.asarray(times), series):
                break
        jax.block_until_ready(self.state.pos)
        wall = time.perf_counter() - wall0
        if bar is not None:
            bar.close()
        return RunResult(
            times=np.asarray(times), series={k: np.asarray(v) for k, v in series.items()},
            snapshots=snaps, reports=self.reports(), steps=done, wall_seconds=wall,
            rebuilds=np.asarray(self.state.n_rebuilds), info=self.info,
            stats=dict(growths=self.growths, grown=self.grown, buffers=self.buffers()))

    def buffers(self) -> dict:
        """Per contact buffer: [the most any member has needed, its capacity now]."""
        peak = np.asarray(self.state.usage).max(axis=0)
        caps = self.model.capacities
        return {name: [int(peak[k]), getattr(caps, name)] for k, name in enumerate(USAGE)}

    def _record(self, times, series, obs):
        times.append(float(np.asarray(self.state.t)[0]))
        for k, f in obs.items():
            v = f(self.model, self.state)
            for name, a in (v.items() if k is None else ((k, v),)):  # None: the batch observer
                series.setdefault(name, []).append(np.asarray(a))

    def snapshot(self) -> dict:
        """Bodies [B, Nb, ...] and spheres [B, S, 3] now, world frame: per sphere the velocity
        of its centre and its body's angular velocity (what ParaView shows per point)."""
        s = self.state
        b = jax.vmap(bodies, in_axes=(model_axes(self.model), 0))(self.model, s)
        body = np.asarray(self.model.particles.sphere_body)[..., None]
        at_sphere = lambda a: np.take_along_axis(np.asarray(a), body, axis=1)  # noqa: E731
        w = at_sphere(b.angvel)
        sphere_pos = np.asarray(s.sphere_pos)
        return {"t": float(np.asarray(s.t)[0]), "pos": np.asarray(s.pos),
                "quat": np.asarray(s.quat), "vel": np.asarray(s.vel),
                "angvel": np.asarray(b.angvel), "sphere_pos": sphere_pos,
                "sphere_vel": at_sphere(s.vel) + np.cross(w, sphere_pos - at_sphere(s.pos)),
                "sphere_angvel": w, "status": np.asarray(s.status)}

    def reports(self) -> list[MemberReport]:
        s = self.state
        out = []
        for b, code in enumerate(np.asarray(s.status)):
            if code != st.OK:
                step = int(np.asarray(s.status_step)[b])
                out.append(MemberReport(b, st.Status(int(code)), step, step * self.info.dt,
                                        int(np.asarray(s.status_particle)[b])))
        return out


@dataclass(frozen=True)
class Programs:
    """The jitted functions of one model layout: ``chunk`` (model, state, n) -> the state n
    steps on; ``start``: the rebuild after the allocation, with Verlet's first loads, run by
    the chunk program (so a layout compiles one step program, not two); ``rebuild`` alone
    (after a growth mid-run)."""

    chunk: Callable
    start: Callable
    rebuild: Callable


# the names of those functions, for ``compile_cache.counts_since``
STEP_PROGRAMS = ("chunk", "rebuild_all")
_PROGRAMS: dict = {}  # (search id, model treedef) -> (search, Programs)
_KEEP = 16
# share of the kernel's limit on memory maps (vm.max_map_count) above which every compiled
# program is dropped: an XLA:CPU step program holds about a thousand maps, and a process that
# compiles many (a discrepancy loop, a campaign's growths) fails to allocate at the next one
MAP_SHARE = 0.5


def memory_maps() -> tuple[int, int] | None:
    """(maps in use by this process, the kernel's limit), or None where /proc has neither."""
    try:
        with open("/proc/sys/vm/max_map_count") as f:
            limit = int(f.read())
        with open("/proc/self/maps", "rb") as f:
            return sum(1 for _ in f), limit
    except (OSError, ValueError):
        return None


def relieve_maps(maps: tuple[int, int] | None = None) -> bool:
    """Drop the compiled programs (ours and jax's caches) when the process holds more than
    ``MAP_SHARE`` of its memory-map limit; they are compiled again, or read from the persistent
    compile cache, when next used. Returns whether it dropped them."""
    used_limit = memory_maps() if maps is None else maps
    if used_limit is None or used_limit[0] <= MAP_SHARE * used_limit[1]:
        return False
    _PROGRAMS.clear()
    _batched.cache_clear()
    jax.clear_caches()
    return True


def programs(model: Model, nl_fns) -> Programs:
    """The jitted programs for ``model``'s layout (its static fields: capacities, law, cell
    box, ...) and pair search, made once per process. A later batch of the same layout (the
    next batch of a campaign, padded to the same width and buffer sizes) reuses the traced and
    compiled programs instead of compiling its own."""
    relieve_maps()
    key = (id(nl_fns), jax.tree.structure(model))
    hit = _PROGRAMS.get(key)
    if hit is not None and hit[0] is nl_fns:
        return hit[1]
    step = make_batched_step(model, nl_fns)
    axes = model_axes(model)

    def chunk(model, state, n):
        """n steps, or fewer: it stops after the step where a member healthy at its start
        overflows a buffer, so that the state the driver sizes the grown buffers from is that
        step's, not one stepped on with contacts missing (which crowds spheres together)."""
        ok = state.status == st.OK

        def going(c):
            return (c[0] < n) & ~jnp.any((c[1].overflow != 0) & ok)

        return jax.lax.while_loop(going, lambda c: (c[0] + 1, step(model, c[1])), (0, state))[1]

    v_rebuild = jax.vmap(lambda m, s: rebuild(m, s, nl_fns), in_axes=(axes, 0))

    def rebuild_all(model, state):
        return v_rebuild(model, state)

    chunk = jax.jit(chunk)

    def start(model, state):
        """At step 0: the rebuild and Verlet's loads of the first configuration (again after
        a growth at step 0: with too few contact slots they missed contacts, and flagged it),
        as one step of the chunk program on the state with empty lists as large as the
        model's capacities, marked unbuilt (see ``stepping.step``)."""
        return chunk(model, replace(state, **contact_lists(model, state.pos.dtype),
                                    n_rebuilds=jnp.zeros_like(state.n_rebuilds)), 1)

    out = Programs(chunk, start, jax.jit(rebuild_all))
    if len(_PROGRAMS) >= _KEEP:
        _PROGRAMS.pop(next(iter(_PROGRAMS)))
    _PROGRAMS[key] = (nl_fns, out)
    return out


@functools.lru_cache(maxsize=64)
def _batched(f: Callable):
    """jit(vmap(f)) over members; the axes follow the model passed (capacities may grow)."""
    return jax.jit(lambda model, state: jax.vmap(f, in_axes=(model_axes(model), 0))(model,
                                                                                  state))


def _flags(state: State, start: State | None = None) -> int:
    """Overflow bits of the healthy members (a failed member's buffers do not matter).

    start: the state the chunk began from; a member healthy there counts even if it failed
    during the chunk, since contacts missed by an overflowed list can be what failed it."""
    ok = np.asarray((start if start is not None else state).status) == st.OK
    return int(np.bitwise_or.reduce(np.where(ok, np.asarray(state.overflow), 0)))


def _progress(enabled: bool, end: float, start: float):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=end, initial=start, unit="s(sim)", bar_format=(
        "{l_bar}{bar}| {n:.3f}/{total:.3f} s sim [{elapsed}<{remaining}{postfix}]"))
