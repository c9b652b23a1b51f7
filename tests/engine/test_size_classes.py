"""Fine/coarse neighbour lists (jaxdem/setup/size_classes.py) against references.

* the class pair set equals the brute-force set (all pairs of valid spheres of different
  bodies within r_i + r_j + skin), in a padded two-member mixture, at several configurations;
* a mixture run with class lists equals the same run with the single list (round-off);
* class lists that start too small grow and the chunk is redone, ending where ample lists end.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest
from mixture_scene import build_mixture

from jaxdem.driver import status as st
from jaxdem.driver.run import Simulation
from jaxdem.pytree import replace
from jaxdem.setup.size_classes import ClassLists, choose_threshold


@pytest.fixture(scope="module", autouse=True)
def _x64():
    with jax.enable_x64(True):
        yield


@pytest.fixture(scope="module")
def sims():
    return {mode: Simulation(*build_mixture(mode)) for mode in ("off", "on")}


def _pair_set(pair_i, pair_j, n):
    fill = pair_j < n
    return {(min(a, b), max(a, b)) for a, b in zip(pair_i[fill], pair_j[fill], strict=True)}


def _brute_force(pos, radius, body, valid, skin):
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    ok = ((d < radius[:, None] + radius[None] + skin) & (body[:, None] != body[None])
          & valid[:, None] & valid[None])
    i, j = np.nonzero(np.triu(ok, 1))
    return set(zip(i.tolist(), j.tolist(), strict=True))


def test_threshold_rule():
    rng = np.random.default_rng(0)
    narrow = rng.uniform(0.005, 0.009, 500)  # ratio < 2: one list
    mixture = np.concatenate([rng.uniform(0.001, 0.0015, 2000), rng.uniform(0.006, 0.008, 50)])
    assert choose_threshold(narrow, 0.001) is None
    t = choose_threshold(mixture, 0.0004)
    assert 0.0015 < t < 0.006
    assert choose_threshold(mixture, 0.0004, "off") is None
    assert choose_threshold(narrow, 0.001, "on") is not None


def test_threshold_rule_measures_crowding():
    """The same radii split when the fine spheres are spread out, and stay in one list when
    they crowd in clusters (small clumps): the measured candidate work decides."""
    rng = np.random.default_rng(1)
    r = np.concatenate([rng.uniform(0.001, 0.0015, 2000), rng.uniform(0.006, 0.008, 50)])
    coarse = rng.uniform(0.0, 0.1, (50, 3))
    spread = np.concatenate([rng.uniform(0.0, 0.1, (2000, 3)), coarse])
    # 2000 fine spheres in 45 clusters of 3 mm (small clumps of 44 spheres), each inside about
    # one fine cell (2 r_fine + skin = 3.4 mm): the fine list is then as crowded as the single
    # one (measured gain 1.8 < MIN_GAIN, against 3.4 for the spread case)
    centres = rng.uniform(0.0, 0.1, (45, 3))
    clusters = centres[np.arange(2000) % 45] + rng.uniform(-0.0015, 0.0015, (2000, 3))
    crowded = np.concatenate([clusters, coarse])
    skin = 0.0004
    assert choose_threshold(r, skin, members=[(spread, r)]) is not None
    assert choose_threshold(r, skin, members=[(crowded, r)]) is None
    assert choose_threshold(r, skin, "on", members=[(crowded, r)]) is not None


def test_class_pairs_equal_brute_force(sims):
    sim = sims["on"]
    assert isinstance(sim.state.nbrs, ClassLists)
    p, skin = sim.model.particles, sim.model.skin
    n = p.radius.shape[1]
    rebuild = sim._rebuild_fn()
    rng = np.random.default_rng(5)
    body_of = np.asarray(p.sphere_body)
    fine = np.asarray(p.radius) <= sim.info.classes.threshold
    kinds = np.zeros(3, int)  # pairs found: fine-fine, fine-coarse, coarse-coarse
    for squeeze in (1.0, 0.97, 0.94):
        # squeeze the bodies together (spheres of a body move together): new near-contacts
        com = np.asarray(sim.state.pos)
        mid = com.mean(axis=1, keepdims=True)
        shift = (mid + squeeze * (com - mid) - com
                 + rng.uniform(-5e-4, 5e-4, com.shape) * (squeeze < 1))
        pos = np.asarray(sim.state.sphere_pos) + np.take_along_axis(
            shift, body_of[..., None], axis=1)
        out = rebuild(sim.model, replace(sim.state, sphere_pos=pos))
        assert not np.any(np.asarray(out.overflow))
        for b in range(pos.shape[0]):
            pi, pj = np.asarray(out.pair_i[b]), np.asarray(out.pair_j[b])
            ref = _brute_force(pos[b], np.asarray(p.radius[b]), body_of[b],
                               np.asarray(p.sphere_valid[b]), skin)
            got = _pair_set(pi, pj, n)
            assert got == ref
            assert np.sum(pj < n) == len(ref)  # each pair once
            filled = pi[pj < n]
            assert np.all(np.diff(filled) >= 0)  # sorted by owner (history carry-over)
            assert np.all(pj[len(filled):] == n)
            for i, j in ref:
                kinds[2 - int(fine[b, i]) - int(fine[b, j])] += 1
    assert np.all(kinds > 10), kinds


@pytest.fixture(scope="module")
def runs(sims):
    """Both searches advanced 400 steps (the states at the end)."""
    for sim in sims.values():
        sim.advance(400)
    return {mode: sim.state for mode, sim in sims.items()}


def test_class_lists_run_equals_single_list_run(runs):
    single, split = runs["off"], runs["on"]
    n = split.sphere_pos.shape[1]
    assert np.all(np.asarray(single.status) == 0) and np.all(np.asarray(split.status) == 0)
    assert int(np.min(split.n_rebuilds)) > 3
    # frictional contacts live across rebuilds, so their history was carried over
    touching = (np.asarray(split.pair_hist["tangential"]["xi"] != 0).any(-1)
                & np.asarray(split.pair_j < n))
    assert touching.sum() > 5
    for name in ("pos", "vel", "angmom", "quat"):
        a, b = np.asarray(getattr(single, name)), np.asarray(getattr(split, name))
        scale = np.max(np.abs(a))
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-10 * scale, err_msg=name)


def _shrink(lists: ClassLists) -> ClassLists:
    """The same lists with every capacity halved (jax-md lists cut to fewer columns)."""
    def half(nl):
        k = max(1, nl.max_occupancy // 2)
        return dataclasses.replace(nl, idx=nl.idx[..., :k], max_occupancy=k,
                                   cell_list_capacity=max(1, nl.cell_list_capacity // 2))
    return ClassLists(half(lists.fine), half(lists.coarse), max(1, lists.cross_cells // 2),
                      max(1, lists.cross_width // 2))


def test_class_lists_grow_and_redo(runs):
    small = Simulation(*build_mixture("on"))
    small.state = replace(small.state, nbrs=_shrink(small.state.nbrs))
    first = small._rebuild_fn()(small.model, small.state)
    flags = int(np.bitwise_or.reduce(np.asarray(first.overflow)))
    assert flags & st.OVERFLOW_CELLS and flags & st.OVERFLOW_COARSE and flags & st.OVERFLOW_CROSS
    small.advance(400)
    assert not np.any(np.asarray(small.state.overflow) & st.OVERFLOW_LISTS)
    np.testing.assert_allclose(np.asarray(small.state.pos), np.asarray(runs["on"].pos),
                               rtol=0, atol=1e-12)
