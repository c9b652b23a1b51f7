"""The rig's geometry: walls, valve, bench scale, hopper volume, Beverloo outlet (host only)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments.rig import BenchGeometry, HopperGeometry, Rig, beverloo_outlet
from experiments.scenario import resolve


@pytest.fixture(scope="module")
def tiny():
    return resolve("tiny")


def test_walls_have_the_lab_materials_and_a_valve_removed_at_t_open(tiny):
    walls = {w.name: w for w in tiny.rig.walls(0.3, 0.2)}
    assert walls["valve"].remove_at == 0.2
    assert all(w.remove_at == math.inf for n, w in walls.items() if n != "valve")
    assert walls["pane_front"].material == "acrylic"
    assert walls["frame_front0"].material == "wood"
    assert walls["hopper"].material == "steel"
    assert {"ledge0", "ledge1", "plate", "container"} <= set(walls)
    # windows are planes of constant y at +-gap/2
    gap = tiny.rig.bench.window_gap
    ys = {n: np.unique(w.mesh.vertices[:, 1]) for n, w in walls.items() if "pane" in n}
    assert np.allclose(sorted(float(v[0]) for v in ys.values()), [-gap / 2, gap / 2])


def test_outlet_is_H_above_the_plate_and_copies_are_offset(tiny):
    w0 = {w.name: w for w in tiny.rig.walls(0.45, 0.2)}
    w1 = {w.name: w for w in tiny.rig.walls(0.45, 0.2, offset=2.0, tag="@1")}
    v = w0["valve"].mesh.vertices
    assert np.allclose(v[:, 2], 0.45)
    assert np.allclose(w1["valve@1"].mesh.vertices[:, 0] - 2.0, v[:, 0])
    assert w0["hopper"].mesh.vertices[:, 2].min() == pytest.approx(0.45)
    # a copy is far enough that no wall of one reaches into the next
    hi = max(w.mesh.vertices[:, 0].max() for w in w0.values())
    lo = min(w.mesh.vertices[:, 0].min() for w in w1.values())
    assert lo - hi > 0.5


def test_hopper_volume_and_fill_level():
    h = HopperGeometry(half_bin=0.25, half_outlet=0.075, cone_height=0.303, bin_height=1.0)
    assert h.wall_angle_deg == pytest.approx(60.0, abs=0.1)
    cone = 0.303 / 3 * (0.15**2 + 0.5**2 + 0.15 * 0.5)
    assert h.volume_below(0.303) == pytest.approx(cone)
    assert h.level_of(cone + 0.25 * 0.1) == pytest.approx(0.403, abs=1e-6)
    assert h.level_of(10.0) == math.inf


def test_inside_hopper_respects_the_sloped_walls(tiny):
    rig = tiny.rig
    inside = rig.inside_hopper(0.3)
    h = rig.hopper
    z = 0.3 + 0.5 * h.cone_height
    half = float(h.half_width(0.5 * h.cone_height))
    pts = np.array([[0.0, 0.0, z], [half * 0.99, 0.0, z], [0.0, 0.0, 0.29]])
    assert inside(pts, 0.0).tolist() == [True, True, False]
    assert not inside(pts[1:2], 0.005)[0]  # a sphere of 5 mm there would cut the wall


def test_bench_scale_weighs_plate_and_ledges_not_the_floor(tiny):
    scale = tiny.rig.bench_scale()
    b = tiny.rig.bench
    pts = np.array([[0.0, 0.0, 0.01], [b.plate_x[1] + 0.5 * b.ledge_width, 0.0, -0.004],
                    [0.0, 0.0, b.floor_z + 0.01], [0.0, b.window_gap, 0.01]])
    assert scale.contains(pts).tolist() == [True, True, False, False]


def test_beverloo_sizes_the_full_outlet_from_the_pellet_discharge_time():
    side = beverloo_outlet(176.4 / 5.24, bulk_density=3602 * 0.62, d_particle=0.0125)
    assert side == pytest.approx(0.147, abs=0.002)
    assert resolve("full").rig.hopper.half_outlet * 2 == pytest.approx(side, abs=0.005)


def test_mini_is_exactly_b1():
    r = resolve("mini")
    assert (r.rig.hopper.half_bin, r.rig.hopper.half_outlet) == (0.10, 0.03)
    assert r.rig.top_z(r.H) == pytest.approx(0.90)
    assert r.H + r.rig.hopper.cone_height == pytest.approx(0.70)
    assert r.rig.bench == BenchGeometry((-0.125, 0.125), 0.10, (-0.2, 0.2), 0.25,
                                        floor_z=-0.2, floor_half=(0.5, 0.5))
    assert set(r.rig.materials.values()) == {"steel"}
    assert r.procedure.t_open == 0.5 and r.procedure.end_time == 4.0
    assert r.simulation["dt"] == 1.0e-5
    assert isinstance(r.rig, Rig)
