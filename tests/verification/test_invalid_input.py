"""Invalid input fails before any simulation, with a message naming the key and the value."""

from __future__ import annotations

import re

import pytest

from jaxdem.setup.build import SimConfig, build
from jaxdem.setup.materials import Interaction, Material
from jaxdem.setup.particles import pellets
from jaxdem.stepping.timestep import rayleigh_time_step
from jaxdem.walls import primitives as pr
from jaxdem.walls.geometry import Wall

MATS = [Material("glass", 2800.0, 4.8e10, 0.2)]
R = 0.01


def _build(inter=None, walls=(), members=None, **cfg):
    inter = inter or {("glass", "glass"): Interaction(0.5, 0.3)}
    members = members or [pellets([[0, 0, 0], [0.03, 0, 0]], R, "glass")]
    return build(MATS, inter, list(walls), members, SimConfig(**cfg))


@pytest.mark.parametrize("e", [0.0, -0.2, 1.5])
def test_restitution_outside_unit_interval(e):
    with pytest.raises(ValueError, match=r"interactions\['glass', 'glass'\]\.restitution") as err:
        _build({("glass", "glass"): Interaction(e, 0.3)})
    assert repr(e) in str(err.value)


def test_restitution_one_is_allowed():
    _build({("glass", "glass"): Interaction(1.0, 0.3)})


@pytest.mark.parametrize("field,kwargs", [("friction", dict(friction=-0.1)),
                                          ("rolling_friction", dict(rolling_friction=-0.1))])
def test_negative_friction(field, kwargs):
    args = dict(restitution=0.5, friction=0.3) | kwargs
    with pytest.raises(ValueError, match=rf"\.{field} must be >= 0, got -0\.1"):
        _build({("glass", "glass"): Interaction(**args)})


def test_negative_stiffness():
    with pytest.raises(ValueError, match=r"materials\['bad'\]\.youngs_modulus.*-1"):
        build([Material("bad", 2800.0, -1.0, 0.2)], {("bad", "bad"): Interaction(0.5, 0.3)},
              [], [pellets([[0, 0, 0]], R, "bad")], SimConfig())


def test_dt_above_30_percent_of_rayleigh_needs_force_dt():
    ray = float(rayleigh_time_step(R, 2800.0, 4.8e10, 0.2))
    dt = 0.5 * ray
    with pytest.raises(ValueError, match=r"simulation\.dt") as err:
        _build(dt=dt)
    msg = str(err.value)
    assert f"{dt:.3g}" in msg and "force_dt" in msg and "50%" in msg
    _, _, info = _build(dt=dt, force_dt=True)
    assert info.dt == dt
    _, _, info = _build()  # default: 10 % of Rayleigh
    assert info.dt == pytest.approx(0.1 * ray, rel=1e-12)


def test_overlapping_explicit_particles():
    with pytest.raises(ValueError, match=r"particles \(member 0\): bodies 0 and 1 overlap by "
                                         r"0\.001 m"):
        _build(members=[pellets([[0, 0, 0], [2 * R - 1e-3, 0, 0]], R, "glass")])


def test_missing_mesh_file(tmp_path):
    path = str(tmp_path / "nope.stl")
    with pytest.raises(ValueError, match=r"walls\['floor'\]\.mesh: file not found: " +
                       re.escape(repr(path))):
        _build(walls=[Wall("floor", path, "glass")])
    # and a mesh that exists is accepted
    good = tmp_path / "floor.stl"
    pr.plate_z((-1, 1), (-1, 1), -0.5).export(good)
    _build(walls=[Wall("floor", str(good), "glass")])
