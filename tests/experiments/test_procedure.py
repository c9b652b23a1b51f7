"""The factory and the scenario checks (host only, no simulation)."""

from __future__ import annotations

import copy
import tomllib

import numpy as np
import pytest
from scipy.spatial import cKDTree

from experiments.procedure import (
    RunSpec,
    contact_params,
    early_stop,
    interactions,
    make_particles,
    prepare_batch,
)
from experiments.scenario import (
    PAPER_PARAMETERS,
    SCENARIO_DIR,
    ScenarioError,
    check_parameters,
    parse_scenario,
    resolve,
)


@pytest.fixture(scope="module")
def tiny():
    return resolve("tiny")


@pytest.fixture(scope="module")
def raw():
    return tomllib.loads((SCENARIO_DIR / "tiny.toml").read_text())


def _parse(raw, edit):
    d = copy.deepcopy(raw)
    edit(d)
    return parse_scenario(d, SCENARIO_DIR / "tiny.toml")


def _no_overlap(ps):
    x, r, body = ps.sphere_centres(), ps.sphere_radius, ps.sphere_body
    i, j = cKDTree(x).query_pairs(2 * r.max(), output_type="ndarray").T
    other = body[i] != body[j]
    gap = np.linalg.norm(x[i] - x[j], axis=1) - r[i] - r[j]
    return bool(np.all(gap[other] >= 0))


@pytest.mark.parametrize("material", ["pellet", "sinter", "mixture"])
def test_fill_by_mass_without_overlap_inside_the_hopper(tiny, material):
    ps, fill = make_particles(tiny, material, 0.3, seed=3)
    target = tiny.mixture_mass if material == "mixture" else tiny.particles[material].mass
    assert fill["mass"] == pytest.approx(target, rel=0.06)  # overshoot < one particle
    assert _no_overlap(ps)
    inside = tiny.rig.inside_hopper(0.3)
    assert inside(ps.sphere_centres(), 0.0).all()
    assert fill["loose_top_z"] <= fill["bin_top_z"]
    if material == "mixture":
        rho = np.where(ps.material == "pellet", 3602.0, 3449.0)
        m = rho * ps.volume
        assert m[ps.material == "pellet"].sum() / m.sum() == pytest.approx(0.5, abs=0.06)
    if material != "pellet":
        assert ps.n_spheres > ps.n_bodies  # clumps of the 10-sphere templates


def test_seed_alone_changes_the_fill_and_repeats_exactly(tiny):
    a, _ = make_particles(tiny, "pellet", 0.3, seed=1)
    b, _ = make_particles(tiny, "pellet", 0.3, seed=1)
    c, _ = make_particles(tiny, "pellet", 0.3, seed=2)
    assert np.array_equal(a.pos, b.pos) and np.array_equal(a.sphere_radius, b.sphere_radius)
    assert not np.array_equal(a.pos[: min(a.n_bodies, c.n_bodies)],
                              c.pos[: min(a.n_bodies, c.n_bodies)])


def test_distinct_H_get_their_own_rig_copy(tiny):
    p = dict(PAPER_PARAMETERS)
    runs = [RunSpec("pellet", 0.15, p, 1), RunSpec("pellet", 0.45, p, 1),
            RunSpec("pellet", 0.15, p | {"mu_s_PP": 0.3}, 2)]
    kw, layout = prepare_batch(tiny, runs)
    assert layout.member_rig == [0, 1, 0] and layout.heights == [0.15, 0.45]
    assert sum(w.name.startswith("valve") for w in kw["walls"]) == 2
    x1 = kw["members"][1].pos[:, 0]
    assert np.all(np.abs(x1 - layout.offsets[1]) < tiny.rig.hopper.half_bin)
    f = [np.asarray(c.friction) for c in kw["member_params"]]
    assert f[0][0, 0] == pytest.approx(0.57) and f[2][0, 0] == pytest.approx(0.3)


def test_interactions_follow_the_paper_factor_names(tiny):
    inter = interactions(PAPER_PARAMETERS, ["steel", "acrylic"])
    assert inter[("pellet", "steel")].restitution == 0.64
    assert inter[("sinter", "acrylic")].friction == 0.54
    assert inter[("pellet", "sinter")].rolling_friction == 0.28
    cp = contact_params(tiny, PAPER_PARAMETERS)
    assert np.all(np.isfinite(np.asarray(cp.restitution)))


def test_early_stop_waits_for_low_energy_after_the_valve(tiny):
    stop = early_stop(tiny)
    t = np.arange(0, 0.61, 0.01)
    calm = {"ke": np.full((t.size, 2), 1e-9), "live_mass": np.ones((t.size, 2))}
    assert not stop(t[:30], {k: v[:30] for k, v in calm.items()})  # before t_open + hold
    assert stop(t, calm)
    moving = {"ke": calm["ke"].copy(), "live_mass": calm["live_mass"]}
    moving["ke"][-1, 1] = 1.0  # one member still moves
    assert not stop(t, moving)


@pytest.mark.parametrize("edit, match", [
    (lambda d: d["particles"]["sinter"].update(fractions=[0.3, 0.4, 0.2]),
     r"particles\.sinter\.fractions must be >= 0 and sum to 1.*sum 0\.9"),
    (lambda d: d["procedure"].update(H=0.05),
     r"procedure\.H = 0\.05 m puts the outlet inside the heap rig"),
    (lambda d: d["particles"]["pellet"].update(count=10),
     r"particles\.pellet: give exactly one of 'mass'"),
    (lambda d: d["rig"]["materials"].update(panes="glass"),
     r"rig\.materials\.panes = 'glass' is not a wall material"),
    (lambda d: d["parameters"] if d.update(parameters={"mu_s_XX": 0.1}) else None,
     r"parameters\.mu_s_XX: unknown parameter"),
    (lambda d: d.update(parameters={"e_PP": 0.0}), r"parameters\.e_PP \(restitution\)"),
    (lambda d: d["particles"]["pellet"].update(psd="missing.csv"),
     r"particles\.pellet\.psd: file not found"),
    (lambda d: d["rig"]["hopper"].update(half_outlet=0.08),
     r"rig\.hopper\.half_outlet must be < half_bin"),
    (lambda d: d["procedure"].update(end_time=0.1), r"procedure\.end_time = 0\.1 must exceed"),
    (lambda d: d["kpi"].update(colour="red"), r"kpi\.colour: unknown key"),
])
def test_bad_scenarios_name_key_and_value(raw, edit, match):
    with pytest.raises(ScenarioError, match=match):
        _parse(raw, edit)


def test_particles_that_do_not_fit_the_hopper_are_an_error(raw):
    scn = _parse(raw, lambda d: d["particles"]["pellet"].update(mass=5.0))
    with pytest.raises(ScenarioError, match=r"particles\.pellet\.mass = 5 kg: \d+ bodies do "
                                            r"not fit.*rig\.hopper\.bin_height = 0\.12 m"):
        make_particles(scn, "pellet", 0.3, seed=1)
    scn = _parse(raw, lambda d: d["particles"]["mixture"].update(mass=4.0))
    with pytest.raises(ScenarioError, match=r"particles\.mixture\.mass = 4 kg: \d+ bodies"):
        make_particles(scn, "mixture", 0.3, seed=1)


@pytest.mark.parametrize("H", [0.0, -1.0, 0.05, float("nan")])
def test_a_run_whose_outlet_is_inside_the_plate_rig_is_an_error(tiny, H):
    with pytest.raises(ScenarioError, match=r"^H (= .* m puts the outlet inside the heap rig|"
                                            r"must be a finite number)"):
        prepare_batch(tiny, [RunSpec("pellet", H, dict(PAPER_PARAMETERS), 1)])


def test_a_size_table_that_does_not_reach_1_is_an_error(raw, tmp_path):
    (tmp_path / "psd.csv").write_text("diameter_mm,cumulative\n9,0.0\n12,0.5\n16,0.9\n")
    with pytest.raises(ScenarioError, match=r"particles\.pellet\.psd = .*psd\.csv.*"
                                            r"'cumulative' must run from 0 to 1.*0\.9"):
        _parse(raw, lambda d: d["particles"]["pellet"].update(psd=str(tmp_path / "psd.csv")))


def test_parameters_default_to_table_9_and_reject_unknown_names():
    p = check_parameters({"mu_s_PW": 0.5})
    assert p["mu_s_PW"] == 0.5 and p["e_PP"] == 0.1 and p["e_SW"] == 0.40
    with pytest.raises(ScenarioError, match=r"params\.friction: unknown parameter"):
        check_parameters({"friction": 0.5}, "params")


def test_shipped_scenarios_validate():
    for name in ("full", "mini", "tiny"):
        scn = resolve(name)
        assert scn.name == name
    with pytest.raises(ScenarioError, match="scenario file not found"):
        resolve("nonexistent")


def test_early_stop_when_empty_waits_for_every_hopper(tiny):
    import dataclasses

    scn = dataclasses.replace(tiny, procedure=dataclasses.replace(tiny.procedure,
                                                                  stop_when_empty=True))
    stop = early_stop(scn)
    t = np.arange(0, 0.61, 0.01)
    full = np.ones((t.size, 2, 1))
    series = {"ke": np.ones((t.size, 2)), "live_mass": np.ones((t.size, 2)),
              "hopper_mass": full}
    assert not stop(t, series)
    empty = {**series, "hopper_mass": np.where(t[:, None, None] > 0.4, 0.0, full)}
    assert stop(t, empty)
    zero = {**series, "hopper_mass": 0.0 * full}
    assert not stop(t[:15], {k: v[:15] for k, v in zero.items()})  # before t_open (0.2 s)
    one_left = {**empty, "hopper_mass": empty["hopper_mass"].copy()}
    one_left["hopper_mass"][-1, 1, 0] = 1e-3  # one member's hopper still holds a pellet
    assert not stop(t, one_left)
