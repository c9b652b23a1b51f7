"""The model extensions' registry and their rig parts (``experiments.extensions``): factor
names and ranges refused before any compute, aliases, the sliding valve and the misaligned
hopper (geometry against the baseline rig), and how a batch carries them (host only: the
engine parts are checked in tests/verification/test_extension_physics.py)."""

from __future__ import annotations

import dataclasses
import math

import jax
import numpy as np
import pytest

from experiments import extensions as ex
from experiments.api import expand_runs
from experiments.procedure import make_particles, prepare_batch
from experiments.scenario import PAPER_PARAMETERS, ScenarioError, check_parameters, resolve
from jaxdem.setup.build import _wall_arrays, build, member_motions
from jaxdem.walls.geometry import prepare_walls

T_OPEN, H = 0.2, 0.3


@pytest.fixture(scope="module")
def tiny():
    return resolve("tiny")


def test_registry_lists_candidates_with_neutral_values_inside_their_ranges():
    names = set(ex.extensions(decoys=False))
    assert {"velocity_restitution", "wall_asperities", "valve_opening", "air_drag",
            "misalignment"} <= names
    assert "psd_shift" in ex.extensions() and "psd_shift" not in names
    assert ex.get("psd_shift").decoy
    assert ex.get("valve_opening").per_member and not ex.get("misalignment").per_member
    assert ex.get("air_drag").per_member and ex.get("wall_asperities").per_member
    for e in ex.extensions().values():
        assert 1 <= len(e.params) <= 2
        for p in e.params:
            assert p.check(p.default, p.name) == p.default
            # every factor is accepted by check_parameters at its neutral value
            assert check_parameters({p.name: p.default}, "params")[p.name] == p.default
    with pytest.raises(ValueError, match="unknown extension 'nope'"):
        ex.get("nope")


@pytest.mark.parametrize("name, bad", [("asperity_amp", 1.5), ("asperity_amp", -0.1),
                                       ("asperity_len", 0.0), ("valve_t", -0.01),
                                       ("drag_cd", 5.0), ("hopper_dx", 0.2), ("k_e", 3.0),
                                       ("psd_shift", 0.5), ("asperity_seed", -1.0)])
def test_out_of_range_factors_are_refused_naming_key_and_value(name, bad):
    with pytest.raises(ScenarioError, match=rf"params\.{name} = {bad!r} is outside"):
        check_parameters({name: bad}, "params")


def test_aliases_set_the_effect_factors_they_name():
    p = check_parameters({"asperity_amp": 0.3, "asperity_len": 0.05, "k_e": 0.2,
                          "asperity_amp_PW": 0.9}, "params")
    assert p["asperity_amp_PW"] == p["asperity_amp_SW"] == 0.3  # the alias wins
    assert p["asperity_len_PW"] == p["asperity_len_SW"] == 0.05
    assert all(p[f"k_e_{c}"] == 0.2 for c in ex.PAIRS)
    assert "asperity_amp_PP" not in p  # a wall-only effect has no pair factors
    with pytest.raises(ScenarioError, match="asperity_amp_PP: unknown parameter"):
        check_parameters({"asperity_amp_PP": 0.1}, "params")
    with pytest.raises(ScenarioError, match=r"params.asperity_seed = 2.5 must be an integer"):
        check_parameters({"asperity_seed": 2.5}, "params")
    # the neutral values add nothing but themselves
    assert check_parameters({}, "params") == PAPER_PARAMETERS


def _walls(rig):
    return {w.name: w for w in rig.walls(H, T_OPEN)}


def test_misalignment_shifts_the_hopper_and_valve_not_the_bench(tiny):
    """hopper_dx = 0 gives the rig's walls exactly (every vertex, every motion); dx = 0.01 m
    moves the hopper and the valve by dx in x (every vertex) and leaves the plate, ledges,
    panes, frames and container where they were; the fill follows the hopper."""
    base = _walls(tiny.rig)
    same = _walls(dataclasses.replace(tiny.rig, hopper_dx=0.0, valve_time=0.0))
    dx = 0.01
    moved = _walls(dataclasses.replace(tiny.rig, hopper_dx=dx))
    assert base.keys() == same.keys() == moved.keys()
    for name, w in base.items():
        v0 = np.asarray(w.load().vertices)
        np.testing.assert_array_equal(np.asarray(same[name].load().vertices), v0)
        assert same[name].motion_key() == w.motion_key()
        v1 = np.asarray(moved[name].load().vertices)
        if name in ("hopper", "valve"):
            np.testing.assert_allclose(v1, v0 + np.array([dx, 0.0, 0.0]), rtol=0, atol=1e-12)
        else:
            np.testing.assert_array_equal(v1, v0)
    ps, _ = make_particles(dataclasses.replace(tiny, rig=dataclasses.replace(
        tiny.rig, hopper_dx=dx)), "pellet", H, 3)
    ps0, _ = make_particles(tiny, "pellet", H, 3)
    np.testing.assert_allclose(ps.pos[:, 0].mean() - ps0.pos[:, 0].mean(), dx, atol=2e-3)


def test_valve_slides_out_over_valve_t_and_the_opening_grows_linearly(tiny):
    """valve_t = 0: the valve is removed at t_open as before. valve_t = 0.1 s: at t_open +
    t_v / 2 the valve has moved half the outlet width, and the opening (the outlet's x extent
    no longer covered by the valve) is w(t) = 2 h_o (t - t_open) / t_v, linear from nothing to
    the full outlet; the valve is gone at t_open + t_v. Two members of one set of walls: the
    first keeps the walls' motion (valve_t = 0), the second is given the sliding valve's."""
    assert _walls(tiny.rig)["valve"].motion_key() == ((0.0, 0.0, 0.0), 0.0, math.inf, T_OPEN)
    t_v = 0.1
    rig = dataclasses.replace(tiny.rig, valve_time=t_v)
    walls = tiny.rig.walls(H, T_OPEN)
    prepared = prepare_walls(walls, {"steel": 0, "acrylic": 1, "wood": 2})
    times = T_OPEN + t_v * np.array([-0.2, 0.0, 0.25, 0.5, 0.75, 1.0, 1.3])
    motion = member_motions(walls, prepared, [{}, {"valve": rig.valve_motion(T_OPEN)}], 2)
    with jax.enable_x64(True):  # the motion in float64: the opening to rounding
        arr = _wall_arrays(prepared, None, np.float64, None, motion)
        disp = np.stack([np.asarray(arr.displacement(t)) for t in times])
        active = np.stack([np.asarray(arr.active(t)) for t in times])
    valve = [w.name for w in walls].index("valve")
    tris = prepared.tri_wall == valve
    group = int(prepared.tri_group[tris][0])
    ho = tiny.rig.hopper.half_outlet
    x_lo = prepared.triangles[tris][..., 0].min()
    assert x_lo == pytest.approx(tiny.rig.axis_x - ho, abs=1e-12)
    opening = disp[:, 1, group, 0]
    np.testing.assert_allclose(opening, 2 * ho * np.clip((times - T_OPEN) / t_v, 0, 1),
                               rtol=0, atol=1e-12)
    assert opening[3] == pytest.approx(ho, abs=1e-12)  # half way at t_open + t_v / 2
    assert active[:, 1, group].tolist() == [True] * 5 + [False] * 2
    assert not np.any(disp[:, 0])  # the first member's valve does not move
    assert active[:, 0, group].tolist() == [True] + [False] * 6  # gone at t_open
    with pytest.raises(ValueError, match=r"wall_motion\[0\]\['lid'\]: no such wall"):
        member_motions(walls, prepared, [{"lid": {}}], 1)
    with pytest.raises(ValueError, match=r"wall_motion\[0\]\['valve'\].speed: not a motion"):
        member_motions(walls, prepared, [{"valve": {"speed": 1.0}}], 1)
    # the other walls do not move
    others = np.unique(prepared.tri_group[~tris])
    assert np.all(disp[:, others] == 0.0)


def test_a_batch_carries_each_extension_to_its_place(tiny):
    """Two members, one with the asperities, the drag and the decoy: the asperity effect acts
    on the hopper walls only, each member's field seed is its own seed, the drag coefficient is
    per member (0 for the other), the decoy scales the sizes at the same mass; members that
    differ in valve_t share the walls and get their own valve motion; a batch whose members
    differ in hopper_dx is refused before any fill."""
    runs = expand_runs(tiny, "pellet", H, [{"asperity_amp": 0.4, "drag_cd": 0.5,
                                            "psd_shift": 0.05}, {}], [5, 9])
    kw, layout = prepare_batch(tiny, runs)
    (choice,) = kw["config"].law().effects
    assert choice.name == "wall_asperities" and choice.walls == ex.HOPPER_WALLS
    assert choice.on_wall("hopper") and choice.on_wall("hopper@2")
    assert not choice.on_wall("valve") and not choice.on_wall("plate")
    assert kw["member_drag"] == [0.5, 0.0]
    mats = [m.name for m in kw["materials"]]
    w, pel = mats.index("steel"), mats.index("pellet")
    asp = [p.effects["wall_asperities"] for p in kw["member_params"]]
    assert asp[0]["asperity_amp"][pel, w] == 0.4 and asp[1]["asperity_amp"][pel, w] == 0.0
    assert [a["asperity_seed"][pel, w] for a in asp] == [5.0, 9.0]
    assert np.all(asp[0]["asperity_amp"][pel, :2] == 0.0)  # particle pairs untouched
    model, _, _ = build(**kw)
    tags = np.asarray(model.walls.tri_tags)[:-1]  # the last triangle is the dummy
    n_hopper = len(next(w for w in kw["walls"] if w.name == "hopper").load().faces)
    assert np.all(tags[:n_hopper] == 1) and np.all(tags[n_hopper:] == 0)  # hopper first
    assert model.has_drag
    np.testing.assert_allclose(np.asarray(model.drag), [0.5 * 1.2 * 0.5, 0.0], rtol=1e-6)
    f0, f1 = layout.fills
    assert f0["mass"] == pytest.approx(f1["mass"], rel=0.05)  # same amount by mass
    r0 = kw["members"][0].sphere_radius.mean()
    assert r0 > kw["members"][1].sphere_radius.mean()
    assert kw["wall_motion"] is None  # every member keeps the scenario's valve
    mixed = expand_runs(tiny, "pellet", H, [{"hopper_dx": 0.01}, {}], [1, 2])
    with pytest.raises(ScenarioError, match=r"params.hopper_dx: the members of one batch give "
                                            r"\[0.0, 0.01\]"):
        prepare_batch(tiny, mixed)
    kw2, _ = prepare_batch(tiny, expand_runs(tiny, "pellet", H, [{"valve_t": 0.1}, {}], [1, 2]))
    valve = next(w for w in kw2["walls"] if w.name == "valve")
    assert valve.remove_at == T_OPEN and valve.velocity == (0.0, 0.0, 0.0)  # the walls' own
    slide, stay = (m["valve"] for m in kw2["wall_motion"])
    assert slide["remove_at"] == pytest.approx(T_OPEN + 0.1) and slide["velocity"][0] > 0
    assert stay == {"velocity": (0.0, 0.0, 0.0), "move_from": 0.0, "move_until": math.inf,
                    "remove_at": T_OPEN}
    model2, _, _ = build(**kw2)
    np.testing.assert_allclose(np.asarray(model2.walls.remove_at)[:, 1],
                               [T_OPEN + 0.1, T_OPEN], rtol=1e-6)  # group 1: the valve
    assert kw2["member_drag"] is None and kw2["config"].effects == ()


def test_campaign_levels_accept_the_extension_factors_within_their_ranges():
    from calibration.campaign.config import CampaignError, check_physical, known_parameters

    known = known_parameters()
    assert {"asperity_amp", "asperity_len", "valve_t", "drag_cd", "hopper_dx", "k_e"} <= set(
        known)
    assert check_physical("hopper_dx", -0.01, "levels") == -0.01
    with pytest.raises(CampaignError, match=r"levels: drag_cd = 4.0 is outside"):
        check_physical("drag_cd", 4.0, "levels")
