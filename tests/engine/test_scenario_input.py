"""Bad scenario input fails before any compute, naming the key and the value."""

from __future__ import annotations

import copy
import os

import pytest

from jaxdem.setup.scenario import ScenarioError, load_scenario, parse_scenario

EXAMPLE = os.path.join(os.path.dirname(__file__), "..", "..", "examples", "b1_mini_hopper.toml")


@pytest.fixture(scope="module")
def base():
    import tomllib

    with open(EXAMPLE, "rb") as f:
        return tomllib.load(f)


def test_example_parses(base):
    scn = parse_scenario(base)
    assert [w.name for w in scn.walls][:2] == ["hopper", "valve"]
    assert scn.walls[1].remove_at == 0.5
    ps = scn.particles(0)
    assert ps.n_bodies == 1500
    assert sorted(set(ps.sphere_radius.round(4))) == [0.004, 0.005, 0.006]
    # fills are reproducible from the seed and differ between seeds
    assert (scn.particles(0).pos == ps.pos).all()
    assert (scn.particles(1).pos != ps.pos).any()


def _bad(base, path, value, match):
    data = copy.deepcopy(base)
    node = data
    for k in path[:-1]:
        node = node[k]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    with pytest.raises(ScenarioError, match=match):
        scn = parse_scenario(data)
        scn.particles(0)


@pytest.mark.parametrize("path,value,match", [
    (("simulation", "bogus"), 1, r"simulation: unknown key 'bogus'"),
    (("interactions", 0, "restitution"), 1.5, r"interactions\[0\].*restitution.*1.5"),
    (("interactions", 0, "restitution"), 0.0, r"restitution must be in \(0, 1\], got 0.0"),
    (("interactions", 1, "friction"), -0.1, r"interactions\[1\].*friction must be >= 0, got -0.1"),
    (("materials", 0, "youngs_modulus"), -1.0, r"youngs_modulus must be > 0, got -1.0"),
    (("walls", 0, "material"), "unobtainium", r"walls\[0\].material: unknown material"),
    (("walls", 2, "primitive"), "sphere", r"walls\[2\].primitive: unknown 'sphere'"),
    (("particles", 0, "fractions"), [0.5, 0.5, 0.5], r"particles\[0\].fractions must sum to 1"),
    (("particles", 0, "count"), 100000, r"particles\[0\].region: 100000 particles do not fit"),
    (("simulation", "end_time"), KeyError, r"simulation.end_time is required"),
    (("simulation", "size_classes"), "maybe", r"simulation.size_classes must be .*'maybe'"),
    (("output", "series"), ["max_z", "entropy"], r"output.series: unknown series 'entropy'"),
])
def test_bad_values_are_named(base, path, value, match):
    _bad(base, path, value, match)


def test_missing_mesh_file(base, tmp_path):
    data = copy.deepcopy(base)
    data["walls"][0] = {"name": "hopper", "material": "steel", "mesh": "nowhere.stl"}
    with pytest.raises(ScenarioError, match=r"walls\[0\].mesh: file not found: .*nowhere.stl"):
        parse_scenario(data, base_dir=str(tmp_path))


def test_scenario_file_not_found():
    with pytest.raises(ScenarioError, match="scenario file not found"):
        load_scenario("/nonexistent/s.toml")


def test_dt_above_30_percent_of_rayleigh_refused(base):
    from jaxdem.setup.build import build

    data = copy.deepcopy(base)
    data["simulation"]["dt"] = 5e-5  # Rayleigh step of the 4 mm sphere is 8.2e-5 s
    scn = parse_scenario(data)
    with pytest.raises(ValueError, match=r"simulation.dt = 5e-05 s is 61% of the Rayleigh"):
        build(scn.materials, scn.interactions, scn.walls, [scn.particles(0)], scn.config)


def test_overlapping_explicit_particles(base):
    from jaxdem.setup.build import build

    data = copy.deepcopy(base)
    data["particles"] = [{"material": "pellet", "positions": [[0, 0, 0.8], [0.005, 0, 0.8]],
                          "radii": 0.004}]
    scn = parse_scenario(data)
    with pytest.raises(ValueError, match=r"bodies 0 and 1 overlap by 0.003 m"):
        build(scn.materials, scn.interactions, scn.walls, [scn.particles(0)], scn.config)
