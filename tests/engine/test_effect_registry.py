"""A contact effect added from outside the package, through the registry alone, run on the
``tiny`` rig; and the registry's refusals of bad input, before any compute."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import experiments.scenario as xs
from experiments.api import expand_runs
from experiments.procedure import prepare_batch
from experiments.scenario import check_parameters, resolve
from jaxdem.contact import registry
from jaxdem.contact.registry import Entry, HistoryLeaf, Param
from jaxdem.driver.run import Simulation
from jaxdem.pytree import replace
from jaxdem.setup.build import build
from jaxdem.setup.scenario import ScenarioError, parse_scenario
from jaxdem.stepping.step import model_axes, rebuild

TOY = "toy_softening"
N_STEPS = 400


def _toy(props, c, history, dt):
    """Scales E* by the pair's ``toy_scale``; history: steps in contact (carried over) and
    the scale it saw at first touch."""
    scale = props.effects[TOY]["toy_scale"]
    seen = history["seen"]
    return (replace(props, e_eff=props.e_eff * scale),
            {"steps": history["steps"] + 1.0,
             "seen": seen + (seen == 0) * scale})


@pytest.fixture(scope="module")
def toy():
    registry.register(Entry(
        TOY, "effect", _toy, params=(Param("toy_scale", "1", 1.0, 0.0, 4.0, low_open=True),),
        history=(HistoryLeaf("steps"), HistoryLeaf("seen")), kinds=("pair",)))
    yield
    registry.unregister("effect", TOY)


def test_toy_effect_runs_on_tiny_through_the_registry(toy):
    """Two tiny pellet members, toy_scale_PP 0.5 and 2 (a factor name built from the registry,
    as e_PP is): each pair's history holds the scale of its own member, and the step count of
    contacts that lasted across many rebuilds."""
    scn = resolve("tiny")
    runs = expand_runs(scn, "pellet", 0.3, [{"toy_scale_PP": 0.5}, {"toy_scale_PP": 2.0}],
                       [1, 2])
    kwargs, _ = prepare_batch(scn, runs)
    assert [e.name for e in kwargs["config"].law().effects] == [TOY]
    model, body, info = build(**kwargs)
    sim = Simulation(model, body, info)
    state = sim.advance(N_STEPS)
    hist = state.pair_hist[TOY]
    steps, seen = np.asarray(hist["steps"]), np.asarray(hist["seen"])
    assert TOY not in state.wall_hist  # the effect applies to pairs only
    for b, scale in enumerate((0.5, 2.0)):
        touching = steps[b] > 0
        assert touching.sum() > 10
        np.testing.assert_array_equal(seen[b][touching], scale)
        assert steps[b].max() <= N_STEPS + 1
    # a rebuild now (nothing has moved, so every pair stays listed, maybe in another slot):
    # each pair keeps its toy history, found by its sphere indices
    again = jax.jit(jax.vmap(lambda m, s: rebuild(m, s, sim.nl_fns),
                             in_axes=(model_axes(sim.model), 0)))(sim.model, state)
    for b in range(2):
        old = _by_pair(state, b)
        new = _by_pair(again, b)
        assert len(old) > 10 and old.keys() <= new.keys()
        assert all(new[k] == v for k, v in old.items())


def _by_pair(state, b):
    """{(i, j): (steps, seen)} of member b's touching pairs."""
    h = state.pair_hist[TOY]
    i, j = np.asarray(state.pair_i[b]), np.asarray(state.pair_j[b])
    steps, seen = np.asarray(h["steps"][b]), np.asarray(h["seen"][b])
    return {(int(i[k]), int(j[k])): (float(steps[k]), float(seen[k]))
            for k in np.flatnonzero(steps > 0)}


def test_effect_bad_input_is_refused_with_key_and_value(toy):
    with pytest.raises(xs.ScenarioError, match=r"params.toy_scale_PP = 9.0 is outside"):
        check_parameters({"toy_scale_PP": 9.0}, "params")
    with pytest.raises(xs.ScenarioError, match=r"params.tay_scale_PP: unknown parameter"):
        check_parameters({"tay_scale_PP": 1.0}, "params")
    base = {"simulation": {"end_time": 0.1},
            "materials": [{"name": "a", "density": 1000.0, "youngs_modulus": 1e7,
                           "poisson_ratio": 0.3}],
            "interactions": [{"materials": ["a", "a"], "restitution": 0.5, "friction": 0.3}],
            "particles": [{"material": "a", "positions": [[0, 0, 0.1]], "radii": 0.01}]}

    def parse(contact=None, **inter):
        d = dict(base, interactions=[dict(base["interactions"][0], **inter)])
        if contact is not None:
            d["contact"] = contact
        return parse_scenario(d)

    with pytest.raises(ScenarioError, match=r"contact.effects\[0\]: unknown effect 'nope'"):
        parse({"effects": ["nope"]})
    with pytest.raises(ScenarioError, match=r"does not apply to 'wall' contacts"):
        parse({"effects": [{"name": TOY, "on": ["wall"]}]})
    with pytest.raises(ScenarioError, match=r"contact.tangential: unknown tangential 'soft'"):
        parse({"tangential": "soft"})
    with pytest.raises(ScenarioError, match=r"velocity_restitution: effect not selected"):
        parse(velocity_restitution={"k_e": 0.1})
    with pytest.raises(ScenarioError, match=r"velocity_restitution.k_e = -0.1 is outside"):
        parse({"effects": ["velocity_restitution"]}, velocity_restitution={"k_e": -0.1})
    with pytest.raises(ScenarioError, match=r"unknown parameter 'k' of effect"):
        parse({"effects": ["velocity_restitution"]}, velocity_restitution={"k": 0.1})
    scn = parse({"effects": ["velocity_restitution"], "tangential": "strict"},
                velocity_restitution={"k_e": 0.2, "v_ref": 2.0})
    law = scn.config.law()
    assert law.tangential == "strict" and law.effects_on("wall") == ("velocity_restitution",)
    assert scn.interactions["a", "a"].effects == {"velocity_restitution":
                                                 {"k_e": 0.2, "v_ref": 2.0}}
