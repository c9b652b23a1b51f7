"""KPI functions against hand-built cases with analytic answers (experiments.kpis)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from experiments import kpis
from experiments.kpis import contour as contour_mod

R = 0.01  # sphere radius [m] of the lattice cases
SC_POROSITY = 1.0 - math.pi / 6.0  # exact for a simple-cubic packing of touching spheres


def sc_block(n: int, r: float = R, origin=(0.0, 0.0, 0.0)) -> np.ndarray:
    """[n^3, 3] centres of a simple-cubic block of touching spheres, lowest centre at origin."""
    g = np.arange(n) * 2.0 * r
    return np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) + np.asarray(origin)


# ---- KPI 1: discharge time -------------------------------------------------------------------


def scripted_height(stuck_at: float | None = None):
    """Samples every 0.01 s over 10 s; the top sinks at 1 m/s from 5 m after t_open = 3 s."""
    k = np.arange(1001)
    t = k / 100.0
    h = 5.0 - np.clip(k - 300, 0, None) / 100.0
    if stuck_at is not None:
        h = np.maximum(h, stuck_at)
    return t, h


def test_discharge_time_of_scripted_trajectory():
    t, h = scripted_height()
    res = kpis.discharge_time(t, h, outlet_height=1.0, t_open=3.0)
    # h < 1 <=> t > 7 s: the first sample is t = 7.01 s, so t_d = 4.01 s.
    assert res.discharged
    assert res.t_d == pytest.approx(4.01, abs=1e-12)
    assert res.t_end == pytest.approx(7.0, abs=1e-12)


def test_discharge_time_flags_a_stuck_particle():
    t, h = scripted_height(stuck_at=1.2)  # a particle stays stuck 0.2 m above the outlet
    res = kpis.discharge_time(t, h, outlet_height=1.0, t_open=3.0)
    assert not res.discharged
    assert math.isnan(res.t_d)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(outlet_height=6.0, t_open=3.0), "already below outlet_height=6.0"),
        (dict(outlet_height=1.0, t_open=12.0), "t_open=12.0"),
    ],
)
def test_discharge_time_bad_input(kwargs, match):
    t, h = scripted_height()
    with pytest.raises(ValueError, match=match):
        kpis.discharge_time(t, h, **kwargs)


def test_discharge_time_rejects_unsorted_times():
    with pytest.raises(ValueError, match="strictly increasing"):
        kpis.discharge_time([0.0, 0.02, 0.01], [2.0, 2.0, 0.0], outlet_height=1.0, t_open=0.0)


def test_mass_discharge_time_and_stuck_mass():
    t = np.arange(1001) / 100.0
    # 100 kg until t_open = 3 s, then 25 kg/s out, 2 kg stay stuck.
    m = np.maximum(100.0 - 25.0 * np.clip(t - 3.0, 0.0, None), 2.0)
    res = kpis.mass_discharge_time(t, m, t_open=3.0, fraction=0.9)
    # 90 kg gone <=> 100 - 25 (t - 3) = 10 <=> t - 3 = 3.6 s (linear: interpolation exact).
    assert res.discharged
    assert res.t_d == pytest.approx(3.6, abs=1e-9)
    assert res.filled_mass == 100.0
    assert res.stuck_mass == pytest.approx(2.0)
    never = kpis.mass_discharge_time(t, m, t_open=3.0, fraction=0.99)  # needs <= 1 kg left
    assert not never.discharged and math.isnan(never.t_d)
    assert never.stuck_mass == pytest.approx(2.0)


def test_mass_discharge_bad_fraction_names_it():
    t = np.arange(10) / 100.0
    with pytest.raises(ValueError, match="fraction must lie in"):
        kpis.mass_discharge_time(t, np.ones(10), t_open=0.0, fraction=1.0)


def test_mass_above():
    p = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 0.5], [0.0, 0.0, 1.0]])
    assert kpis.mass_above(p, [1.0, 2.0, 4.0], outlet_height=1.0) == 5.0


# ---- KPI 2: heap mass ------------------------------------------------------------------------


def test_select_heap_plate_ledges_speed():
    scale = kpis.BenchScale.plate_with_ledges(
        x_range=(0.0, 0.5),
        y_range=(-0.05, 0.05),
        plate_z=1.0,
        height=0.5,
        ledge_width=0.05,
        ledge_z=1.02,
    )
    p = np.array(
        [
            [0.25, 0.0, 1.01],  # on the plate, resting
            [0.52, 0.0, 1.03],  # on a ledge, resting
            [0.30, 0.0, 1.01],  # on the plate, still rolling
            [0.52, 0.0, 1.01],  # under the ledge top: not on the ledge
            [0.25, 0.0, 0.50],  # in the container below the plate
            [0.70, 0.0, 1.01],  # beside the scale
        ]
    )
    v = np.zeros_like(p)
    v[2] = [0.3, 0.0, 0.0]
    m = np.array([1.0, 2.0, 4.0, 8.0, 16.0, 32.0])
    sel = kpis.select_heap(p, v, m, scale, rest_speed=0.05)
    assert sel.mask.tolist() == [True, True, False, False, False, False]
    assert sel.mass == 3.0
    assert sel.n_moving_on_scale == 1


def test_select_heap_names_bad_arrays():
    scale = kpis.BenchScale.plate_with_ledges((0, 1), (0, 1), 0.0, 1.0)
    with pytest.raises(ValueError, match=r"velocities must have shape \[n, 3\]"):
        kpis.select_heap(np.zeros((2, 3)), np.zeros((2, 2)), np.ones(2), scale, 0.1)
    with pytest.raises(ValueError, match="masses must be > 0"):
        kpis.select_heap(np.zeros((2, 3)), np.zeros((2, 3)), [1.0, 0.0], scale, 0.1)
    with pytest.raises(ValueError, match="lo < hi"):
        kpis.Box((0.0, 0.0, 1.0), (1.0, 1.0, 0.0))


# ---- KPIs 3 and 4: contour, MSE, H_c ---------------------------------------------------------


def pyramid(r: float = 0.04):
    """A 3-2-1 stack of equal touching discs on the plate z = 0, centred on x = 0.25."""
    rise = math.sqrt((2 * r) ** 2 - r**2)  # each row sits in the dimples of the row below
    rows = [(-2, 0), (0, 0), (2, 0), (-1, 1), (1, 1), (0, 2)]
    c = np.array([[0.25 + i * r, 0.0, r + j * rise] for i, j in rows])
    return c, np.full(len(c), r), r, rise


def test_silhouette_of_a_stack_matches_disc_geometry(monkeypatch):
    c, rad, r, rise = pyramid()
    c[:, 1] = [0.0, 0.1, -0.1, 0.2, 0.0, 0.05]  # depth (y) must not matter in a front view
    monkeypatch.setattr(contour_mod, "_BLOCK", 2)  # exercise the blocked evaluation
    x = np.array([0.25, 0.25 + 0.5 * r, 0.25 + 1.5 * r, 0.25 + 2.5 * r, 0.25 + 3.1 * r, 0.1])
    h = kpis.silhouette(c, rad, x, plate_z=0.0)
    z_top = r + 2 * rise
    expected = [
        z_top + r,  # apex of the top disc
        # x = 0.25 + r/2: the top disc gives z_top + sqrt(0.75) r and beats the row-2 disc
        # centred on 0.25 + r (r + rise + sqrt(0.75) r, one rise lower).
        z_top + math.sqrt(0.75) * r,
        r + rise + math.sqrt(0.75) * r,  # x = 0.25 + 1.5 r: past the top disc, row 2 shows
        r + math.sqrt(0.75) * r,  # x = 0.25 + 2.5 r: only the bottom-right disc (0.25 + 2 r)
        0.0,  # just past every disc: bare plate
        0.0,
    ]
    np.testing.assert_allclose(h, expected, rtol=0, atol=1e-12)


def test_heap_contour_grid_and_centre_height():
    c, rad, r, rise = pyramid()
    cont = kpis.heap_contour(c, rad, plate_z=0.0)
    assert cont.x.shape == (100,)
    assert cont.x[0] == pytest.approx(0.015) and cont.x[-1] == pytest.approx(0.485)
    # x = 0.25 falls midway between grid points 49 and 50, both on the top disc at
    # |dx| = 0.47 / 99 / 2: H_c is their common height (linear interpolation).
    dx = 0.47 / 99 / 2
    assert kpis.centre_height(cont) == pytest.approx(
        r + 2 * rise + math.sqrt(r**2 - dx**2), abs=1e-12
    )
    assert np.all(cont.height[np.abs(cont.x - 0.25) > 3 * r] == 0.0)


def test_silhouette_measures_from_the_plate_and_clips_below():
    h = kpis.silhouette([[0.0, 0.0, 1.0]], [0.1], [0.0, 0.1], plate_z=1.05)
    np.testing.assert_allclose(h, [0.05, 0.0], atol=1e-15)


def test_centre_height_interpolates_linearly():
    cont = kpis.Contour(x=np.array([0.2, 0.3]), height=np.array([0.1, 0.3]))
    assert kpis.centre_height(cont, 0.25) == pytest.approx(0.2)
    assert kpis.centre_height(cont, 0.275) == pytest.approx(0.25)
    with pytest.raises(ValueError, match=r"x_centre=0\.5"):
        kpis.centre_height(cont, 0.5)


def test_contour_mse_is_equation_3():
    x = kpis.contour_grid()
    y = 0.1 + 0.2 * np.sin(x)
    d = np.where(np.arange(100) % 2 == 0, 0.01, -0.03)  # mean of d^2 = (1e-4 + 9e-4) / 2
    mse = kpis.contour_mse(kpis.Contour(x, y + d), kpis.Contour(x, y))
    assert mse == pytest.approx(5e-4, rel=1e-12)
    other = kpis.Contour(kpis.contour_grid(width=0.4), y)
    with pytest.raises(ValueError, match="share their x_i"):
        kpis.contour_mse(other, kpis.Contour(x, y))


def test_contour_rejects_bad_grid_and_radii():
    with pytest.raises(ValueError, match="n_points must be an integer >= 2"):
        kpis.contour_grid(n_points=1)
    with pytest.raises(ValueError, match="radii must be > 0"):
        kpis.silhouette([[0.0, 0.0, 0.0]], [-1.0], [0.0], plate_z=0.0)


# ---- KPI 5: alpha shape and porosity ---------------------------------------------------------


def test_circumradii_of_known_tetrahedra():
    regular = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)
    corner = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    flat = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=float)
    got = kpis.circumradii(np.stack([regular, corner, flat]))
    # Regular tetrahedron of edge a = 2 sqrt 2: R = a sqrt(3/8) = sqrt 3; right corner: sqrt(3)/2.
    np.testing.assert_allclose(got[:2], [math.sqrt(3), math.sqrt(3) / 2], rtol=1e-12)
    assert got[2] == math.inf


def covering_angle(points_per_sphere: int) -> float:
    """Largest angle [rad] from a direction to its nearest sample direction (dense estimate)."""
    probe = kpis.sphere_surface_points([[0.0, 0.0, 0.0]], [1.0], 20000, seed=1)
    unit = kpis.sphere_surface_points([[0.0, 0.0, 0.0]], [1.0], points_per_sphere, seed=2)
    return float(np.arccos(np.clip((probe @ unit.T).max(axis=1), -1, 1)).max())


def hull_of_sphere_box(a: float, r: float) -> float:
    """Volume of the convex hull of spheres r centred on a cube's corners-to-corners grid of
    side a: the cube (+) ball Minkowski sum, a^3 + 6 a^2 r + 3 pi a r^2 + 4/3 pi r^3."""
    return a**3 + 6 * a**2 * r + 3 * math.pi * a * r**2 + 4 / 3 * math.pi * r**3


def test_alpha_infinity_is_the_convex_hull_of_the_spheres():
    n, k = 4, 48
    shape = kpis.heap_alpha_shape(sc_block(n), np.full(n**3, R), math.inf, k)
    # Each sphere's point polytope contains the ball of radius r cos(psi) (psi: covering angle),
    # so the hull volume lies between the Minkowski volumes with r cos(psi) and r.
    psi = 1.05 * covering_angle(k)  # 5 % margin on the sampled estimate of psi
    a = (n - 1) * 2 * R
    assert hull_of_sphere_box(a, R * math.cos(psi)) <= shape.volume <= hull_of_sphere_box(a, R)
    assert shape.n_regions == 1


def test_simple_cubic_block_porosity_within_2_percent():
    # A block is convex, so its bulk volume is its hull: alpha = inf is the justified radius.
    # What remains is edge rounding (-1.0 % of the porosity for n = 8) and facetting (-0.3 %).
    n = 8
    c, rad = sc_block(n), np.full(n**3, R)
    shape = kpis.heap_alpha_shape(c, rad, math.inf)
    rho_p = 3602.0
    m_h = rho_p * n**3 * 4 / 3 * math.pi * R**3
    rho_b, phi = kpis.bulk_density_porosity(m_h, shape.volume, rho_p)
    assert phi == pytest.approx(SC_POROSITY, rel=0.02)
    assert rho_b == pytest.approx(m_h / shape.volume)
    # A finite alpha leaves the dimples between the outer spheres outside the shape: the bulk
    # volume can only shrink as alpha shrinks (nested alpha complexes).
    v = [kpis.heap_alpha_shape(c, rad, f * R).volume for f in (1.2, 3.0)]
    assert v[0] < v[1] < shape.volume


def test_alpha_shape_mesh_is_closed_and_exports_stl(tmp_path):
    n = 3
    shape = kpis.heap_alpha_shape(sc_block(n), np.full(n**3, R), 2.0 * R)
    assert shape.mesh.is_watertight
    # Divergence-theorem volume of the boundary mesh = sum of the kept tetrahedra.
    assert shape.mesh.volume == pytest.approx(shape.volume, rel=1e-9)
    path = tmp_path / "heap.stl"
    shape.export_stl(str(path))
    assert trimesh.load(path).volume == pytest.approx(shape.volume, rel=1e-6)


def test_alpha_below_the_particle_radius_is_an_error():
    n = 2
    pts = kpis.sphere_surface_points(sc_block(n), np.full(n**3, R), 48)
    # Interior tetrahedra of a sphere have circumradius R: below it the shape is hollow.
    shape = kpis.alpha_shape(pts, 0.9 * R)
    solid = n**3 * 4 / 3 * math.pi * R**3
    with pytest.raises(ValueError, match="exceeds particle_density"):
        kpis.bulk_density_porosity(3000.0 * solid, shape.volume, 3000.0)
    with pytest.raises(ValueError, match=r"alpha=1e-05 keeps none"):
        kpis.alpha_shape(pts, 1e-5)
    with pytest.raises(ValueError, match="needs >= 4 points"):
        kpis.alpha_shape(pts[:3], 1.0)
    with pytest.raises(ValueError, match="span no volume"):
        kpis.alpha_shape(np.c_[pts[:, :2], np.zeros(len(pts))], 1.0)


def test_bulk_density_porosity_equations_and_errors():
    rho_b, phi = kpis.bulk_density_porosity(40.0, 0.02, 3600.0)
    assert rho_b == pytest.approx(2000.0) and phi == pytest.approx(1 - 2000 / 3600)
    with pytest.raises(ValueError, match=r"heap_mass must be finite and > 0, got 0\.0"):
        kpis.bulk_density_porosity(0.0, 0.02, 3600.0)
    assert kpis.effective_density([1.0, 1.0], [2000.0, 3000.0]) == pytest.approx(2400.0)


# ---- all five at once ------------------------------------------------------------------------


def scene(spill_all: bool = False):
    """A resting 6^3 simple-cubic heap on the plate z = 0.1 centred on x = 0.25, one sphere
    still rolling on the plate, two spilled into the container; scripted time series."""
    n, rho = 6, 3602.0
    block = sc_block(n, origin=(0.25 - 5 * R, -5 * R, 0.1 + R))  # x: a sphere on x = 0.25 +- R
    block[:, 0] += R  # now a column of spheres is centred exactly on x = 0.25
    extra = np.array([[0.45, 0.0, 0.1 + R], [0.25, 0.0, -0.5], [0.6, 0.0, -0.5]])
    p = np.vstack([block, extra])
    if spill_all:
        p[:, 2] -= 1.0
    v = np.zeros_like(p)
    v[n**3] = [0.5, 0.0, 0.0]
    m = np.full(len(p), rho * 4 / 3 * math.pi * R**3)
    snap = kpis.HeapSnapshot.of_spheres(p, v, np.full(len(p), R), m, rho)
    t = np.arange(1001) / 100.0
    series = kpis.DischargeSeries(
        t=t,
        max_height=np.where(t <= 7.5, 2.0, 0.3),
        hopper_mass=np.maximum(10.0 - 5.0 * np.clip(t - 3.0, 0, None), 0.0),
    )
    scale = kpis.BenchScale.plate_with_ledges((0.0, 0.5), (-0.1, 0.1), 0.1, 0.5)
    setup = kpis.KPISetup(scale=scale, outlet_height=1.0, alpha_factor=1e3)
    return snap, series, setup, n, m[0]


def test_compute_heap_kpis_on_a_lattice_heap():
    snap, series, setup, n, m1 = scene()
    ref = kpis.Contour(kpis.contour_grid(), np.zeros(100))
    k = kpis.compute_heap_kpis(snap, series, setup, reference_contour=ref)
    assert k.flags == []
    assert k.t_d == pytest.approx(4.51, abs=1e-9)  # first sample after 7.5 s, minus 3 s
    assert k.t_d_mass == pytest.approx(0.99 * 10 / 5, abs=1e-9)
    assert k.stuck_mass == 0.0
    assert k.n_heap == n**3 and k.n_moving_on_scale == 1
    assert k.m_h == pytest.approx(n**3 * m1)
    dx = 0.47 / 99 / 2  # H_c: the top sphere of the centre column, |dx| off its apex
    assert k.H_c == pytest.approx((2 * n - 1) * R + math.sqrt(R**2 - dx**2), abs=1e-12)
    assert k.MSE == pytest.approx(np.mean(k.contour.height**2))
    # alpha = 1000 r on a convex block: V_h is its hull, bracketed as in the hull test above.
    psi = 1.05 * covering_angle(48)
    a = (n - 1) * 2 * R
    assert hull_of_sphere_box(a, R * math.cos(psi)) <= k.V_h <= hull_of_sphere_box(a, R)
    assert k.rho_b == pytest.approx(k.m_h / k.V_h) and k.phi_h == pytest.approx(1 - k.rho_b / 3602)
    assert k.alpha == pytest.approx(1e3 * R)
    assert k.scalars()["m_h"] == k.m_h


def test_compute_heap_kpis_flags_an_empty_heap():
    snap, series, setup, _, _ = scene(spill_all=True)
    k = kpis.compute_heap_kpis(snap, series, setup)
    assert k.empty_heap and k.n_heap == 0 and k.m_h == 0.0
    assert all(math.isnan(getattr(k, f)) for f in ("H_c", "V_h", "rho_b", "phi_h", "MSE"))
    assert np.all(k.contour.height == 0.0)
    with pytest.raises(ValueError, match="flagged: empty_heap"):
        k.require_valid()


def test_snapshot_rejects_bad_sphere_owner():
    with pytest.raises(ValueError, match="sphere_body must index the 1 bodies"):
        kpis.HeapSnapshot(
            positions=np.zeros((1, 3)),
            velocities=np.zeros((1, 3)),
            masses=np.ones(1),
            densities=np.ones(1),
            sphere_centres=np.zeros((1, 3)),
            sphere_radii=np.ones(1),
            sphere_body=np.array([3]),
        )
