"""Buffers that start too small grow and the chunk is redone: no contact is dropped.

A run that starts with tiny capacities (pairs, near-wall rows, wall slots, the touching pairs
and wall slots the law evaluates, and a jax-md list that must be re-allocated) must end
exactly where a run with ample capacities (the law on every slot) ends.
"""

from __future__ import annotations

import functools
import os

import jax
import numpy as np
import pytest

from jaxdem.driver.run import Simulation
from jaxdem.model import Capacities
from jaxdem.setup.build import SimConfig, build
from jaxdem.setup.scenario import load_scenario

TINY = os.path.join(os.path.dirname(__file__), "data", "tiny_box.toml")


@pytest.fixture(scope="module", autouse=True)
def _x64():
    with jax.enable_x64(True):
        yield


# room for everything the tiny box needs (the law on every slot)
AMPLE = Capacities(pairs=2000, wall_rows=64, wall_slots=8)


def _simulation(caps) -> Simulation:
    scn = load_scenario(TINY)
    cfg = SimConfig(**{**scn.config.__dict__, "dtype": "float64", "capacities": caps})
    return Simulation(*build(scn.materials, scn.interactions, scn.walls, [scn.particles(3)],
                             cfg))


@functools.cache  # the ample run serves several tests
def _run(caps):
    sim = _simulation(caps)
    sim.run(0.03, record_every=0.01, progress=False)
    return sim


def test_growth_from_tiny_buffers_matches_ample_buffers():
    small = _run(Capacities(pairs=4, wall_rows=2, wall_slots=1, contacts=2, wall_contacts=4,
                            wall_candidates=1))
    big = _run(AMPLE)
    caps = small.model.capacities
    assert caps.pairs > 4 and caps.wall_rows > 2 and caps.wall_slots > 1
    assert caps.contacts > 2 and caps.wall_contacts > 4 and caps.wall_candidates > 1
    touching = int(np.asarray(small.state.wall_key >= 0).sum())
    assert touching > 10  # the spheres are on the floor: wall contacts exist
    np.testing.assert_allclose(np.asarray(small.state.pos), np.asarray(big.state.pos),
                               rtol=0, atol=1e-10)
    np.testing.assert_allclose(np.asarray(small.state.vel), np.asarray(big.state.vel),
                               rtol=0, atol=1e-7)


def test_resize_mid_run_to_the_need_continues_the_run_unchanged():
    """Buffers resized mid-run to just what the state needs (the pair buffer below it, so
    that it must grow back) continue the run as the ample buffers do: histories carried."""
    from jaxdem.model import USAGE

    big = _run(AMPLE)
    sim = _simulation(AMPLE)
    sim.run(0.02, progress=False)
    need = dict(zip(USAGE, np.asarray(sim.state.usage).max(axis=0).tolist(), strict=True))
    # spheres on the floor and on each other: wall and pair histories to carry
    assert int(np.asarray(sim.state.wall_key >= 0).sum()) > 10 and need["contacts"] > 0
    fit = {k: int(u) + 1 if k == "wall_slots" else int(1.1 * u) + 8 for k, u in need.items()}
    sim.resize(Capacities(**{**fit, "pairs": 4}))
    caps = sim.model.capacities
    assert caps.pairs > 4 and caps.contacts == fit["contacts"] < AMPLE.pairs  # ample: all slots
    sim.run(0.03, record_every=0.01, progress=False)
    np.testing.assert_allclose(np.asarray(sim.state.pos), np.asarray(big.state.pos),
                               rtol=0, atol=1e-10)
    np.testing.assert_allclose(np.asarray(sim.state.vel), np.asarray(big.state.vel),
                               rtol=0, atol=1e-7)


def test_growth_sizes_from_need_and_takes_nearly_full_buffers_along():
    """An overflow grows its buffer to 1.5 x what was needed when that is more than its size
    (not just 1.5 x its size), and every other buffer past 95 % of its size with it (one
    recompile instead of several), except the wall slots; a buffer with room, and every
    buffer when nothing overflowed, stay as they are."""
    from jaxdem.driver import status as st

    caps = Capacities(pairs=100, wall_rows=50, wall_slots=3, contacts=40, wall_contacts=20,
                      wall_candidates=60)
    # pairs, wall rows, wall slots, contacts, wall contacts, wall candidates
    usage = np.array([90, 120, 3, 10, 20, 58])  # wall slots full: a sphere in a corner
    out = caps.grown(st.OVERFLOW_WALL_ROWS, usage, n_spheres=1000)
    assert out == Capacities(pairs=100, wall_rows=int(120 * 1.5) + 2,
                             wall_slots=3, contacts=40, wall_contacts=int(20 * 1.5) + 2,
                             wall_candidates=int(60 * 1.5) + 2)
    assert caps.grown(0, usage) == caps  # no overflow: no recompile
    # at most one wall row per sphere
    assert caps.grown(st.OVERFLOW_WALL_ROWS, usage, n_spheres=130).wall_rows == 130


def test_a_chunk_stops_at_the_step_where_a_healthy_member_overflows():
    """The driver sizes grown buffers from the chunk's end state: it must be the state of the
    step that overflowed, not one stepped on with contacts missing. A member that had already
    failed does not stop the chunk (its buffers do not matter)."""
    import dataclasses

    from jaxdem.driver import status as st
    from jaxdem.driver.run import programs
    from jaxdem.pytree import replace

    sim = _run(AMPLE)
    model = dataclasses.replace(sim.model, capacities=dataclasses.replace(
        sim.model.capacities, contacts=2))  # the spheres on the floor touch in more pairs
    chunk = programs(model, sim.nl_fns).chunk
    state = sim.state
    out = chunk(model, state, 20)
    assert int(np.asarray(out.step)[0]) == int(np.asarray(state.step)[0]) + 1
    assert int(np.asarray(out.overflow)[0]) & st.OVERFLOW_CONTACTS
    failed = replace(state, status=jax.numpy.full_like(state.status, st.Status.OVERLAP))
    out = chunk(model, failed, 20)
    assert int(np.asarray(out.step)[0]) == int(np.asarray(state.step)[0]) + 20
    ok = programs(sim.model, sim.nl_fns).chunk(sim.model, state, 20)  # room: all 20 steps
    assert int(np.asarray(ok.step)[0]) == int(np.asarray(state.step)[0]) + 20
    assert int(np.asarray(ok.overflow)[0]) == 0


def test_start_builds_the_lists_and_loads_the_configuration_without_moving():
    """The driver starts a batch with one step of the chunk program on a state marked unbuilt
    (one compiled program per layout): it must equal what a start is, the rebuild followed by
    Verlet's loads of that configuration, with time, step and kinematics untouched. Taken at
    the end of a run, where spheres rest on the floor and on each other."""
    from jaxdem.driver.run import programs
    from jaxdem.pytree import replace
    from jaxdem.setup.initial import contact_lists
    from jaxdem.stepping.rollout import prime_forces
    from jaxdem.stepping.step import model_axes, rebuild

    sim = _run(AMPLE)
    model, state = sim.model, sim.state
    started = programs(model, sim.nl_fns).start(model, state)
    empty = replace(state, **contact_lists(model, state.pos.dtype))
    v_rebuild = jax.vmap(lambda m, s: rebuild(m, s, sim.nl_fns), in_axes=(model_axes(model), 0))
    want = jax.jit(lambda m, s: prime_forces(m, v_rebuild(m, s)))(model, empty)
    assert int(np.asarray(want.pair_i < model.particles.n_spheres).sum()) > 30
    assert int(np.asarray(want.wall_key >= 0).sum()) > 10
    for k in ("t", "step", "pos", "quat", "vel", "angmom", "sphere_pos"):
        assert np.array_equal(np.asarray(getattr(started, k)), np.asarray(getattr(state, k))), k
    assert int(np.asarray(started.n_rebuilds)[0]) == 1
    for k in ("pair_i", "pair_j", "wall_sphere", "wall_tri", "wall_key", "wall_flat"):
        assert np.array_equal(np.asarray(getattr(started, k)), np.asarray(getattr(want, k))), k
    # the same loads, up to the order XLA sums them in within each program
    for k in ("force", "torque"):
        a, b = np.asarray(getattr(started, k)), np.asarray(getattr(want, k))
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max())
    for a, b in zip(jax.tree.leaves(started.pair_hist), jax.tree.leaves(want.pair_hist),
                    strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-15)


def test_compiled_programs_are_dropped_near_the_memory_map_limit():
    """A process that compiles many programs (about a thousand memory maps each on XLA:CPU)
    drops them all past half of vm.max_map_count, before the kernel refuses the next compile;
    a program made again gives what it gave."""
    from jaxdem.driver import run

    sim = _run(AMPLE)
    model, state = sim.model, sim.state
    before = run.programs(model, sim.nl_fns).start(model, state)
    maps = run.memory_maps()  # None where the kernel has no /proc (not Linux)
    assert maps is None or 0 < maps[0] < maps[1]
    limit = 65530
    assert not run.relieve_maps((int(run.MAP_SHARE * limit), limit)) and run._PROGRAMS
    assert run.relieve_maps((int(run.MAP_SHARE * limit) + 1, limit)) and not run._PROGRAMS
    again = run.programs(model, sim.nl_fns).start(model, state)
    for a, b in zip(jax.tree.leaves(before), jax.tree.leaves(again)):
        assert np.array_equal(np.asarray(a), np.asarray(b))
