"""Lab-side KPIs on synthetic photographs and scanned surfaces with known answers."""

from __future__ import annotations

import math

import matplotlib.image
import numpy as np
import pytest
import trimesh

from experiments import kpis, lab

WIDTH, CENTRE = 0.47, 0.25
N_COLS, N_ROWS = 470, 300
PX = WIDTH / N_COLS  # 1 mm per pixel, the paper's width / N scaling
GREEN = np.array([0.15, 0.62, 0.22])
ORE = np.array([0.36, 0.31, 0.29])


def profile(x):
    """A heap-like height [m]: a flattened Gaussian mound, slope <= 1 everywhere."""
    return 0.2 * np.exp(-(((x - 0.26) / 0.12) ** 2)) + 0.01


def draw(h_of_x, rows=N_ROWS, cols=N_COLS, seed=0):
    """RGB photo [rows, cols, 3]: pixel (i, j) is heap when its centre lies under h(x_j)."""
    rng = np.random.default_rng(seed)
    x = CENTRE - WIDTH / 2 + (np.arange(cols) + 0.5) * PX
    z = (rows - np.arange(rows) - 0.5) * PX  # pixel-centre height above the plate
    heap = z[:, None] < h_of_x(x)[None, :]
    img = np.where(heap[..., None], ORE, GREEN) + rng.normal(0.0, 0.02, (rows, cols, 3))
    return np.clip(img, 0.0, 1.0)


def test_photo_contour_recovers_the_drawn_profile_within_a_pixel(tmp_path):
    img = draw(profile)
    img[20:23, 100:103] = ORE  # a dust speck in the air, not connected to the heap
    path = tmp_path / "heap.png"
    matplotlib.image.imsave(path, img)
    cont = lab.contour_from_photo(path)
    np.testing.assert_allclose(cont.x, kpis.contour_grid())
    # Rasterising errs by <= PX/2 at the column centres; the contour's end points lie half a
    # column outside them (held constant, slope <= 1): <= one pixel overall.
    assert np.max(np.abs(cont.height - profile(cont.x))) <= PX
    assert kpis.centre_height(cont) == pytest.approx(profile(0.25), abs=PX)


def test_photo_crop_to_plate_and_frames():
    img = draw(profile)
    # A grey plate below the heap and dark window frames left and right of the analysed part.
    framed = np.concatenate([img, np.tile([0.5, 0.5, 0.5], (40, N_COLS, 1))], axis=0)
    frame = np.tile([0.1, 0.08, 0.05], (N_ROWS + 40, 15, 1))
    framed = np.concatenate([frame, framed, frame], axis=1)
    cropped = lab.contour_from_photo(framed, plate_row=N_ROWS, columns=(15, 15 + N_COLS))
    direct = lab.contour_from_photo(img)
    np.testing.assert_array_equal(cropped.height, direct.height)


def test_photo_accepts_uint8_and_rgba():
    img = draw(profile)
    rgba = np.concatenate([img, np.ones((N_ROWS, N_COLS, 1))], axis=2)
    u8 = np.round(img * 255).astype(np.uint8)
    a = lab.contour_from_photo(rgba)
    b = lab.contour_from_photo(u8)
    assert np.max(np.abs(a.height - profile(a.x))) <= PX
    assert np.max(np.abs(b.height - profile(b.x))) <= PX


def test_photo_without_green_background_is_an_error():
    blue = draw(profile)
    blue[..., [1, 2]] = blue[..., [2, 1]]  # swap green and blue: a blue background
    with pytest.raises(ValueError, match=r"no green background: green pixel fraction 0\.0000"):
        lab.contour_from_photo(blue)


def test_photo_bad_images_are_errors():
    with pytest.raises(ValueError, match=r"image must be RGB or RGBA \[h, w, 3\|4\], got shape"):
        lab.contour_from_photo(np.zeros((10, 10)))
    tall = draw(lambda x: np.where(x < 0.1, 1.0, profile(x)))  # the left part leaves the photo
    with pytest.raises(ValueError, match="reaches the top image row at column 0"):
        lab.contour_from_photo(tall)
    with pytest.raises(ValueError, match="columns=\\(0, 999\\)"):
        lab.contour_from_photo(draw(profile), columns=(0, 999))


# ---- scans -----------------------------------------------------------------------------------


def test_scan_of_a_tent_is_exact():
    # z = h (1 - |x| / a) on x in [-a, a], y in [0, L]: piecewise linear with its crease on a
    # grid line, so the prism sum is exact whatever diagonals Delaunay picks.
    a, h, L = 0.2, 0.15, 0.1
    x, y = np.meshgrid(np.linspace(-a, a, 41), np.linspace(0.0, L, 11))
    z = 0.5 + h * (1 - np.abs(x) / a)  # plate top at z = 0.5
    cloud = np.c_[x.ravel(), y.ravel(), z.ravel()]
    assert lab.scan_volume(cloud, plate_z=0.5) == pytest.approx(a * h * L, rel=1e-12)


def paraboloid_mesh(radius, h, rings=60, spokes=180):
    """Triangulated z = h (1 - rho^2 / R^2) over the disc (apex + polar rings)."""
    rho = np.linspace(radius / rings, radius, rings)
    th = np.linspace(0, 2 * np.pi, spokes, endpoint=False)
    rr, tt = np.meshgrid(rho, th, indexing="ij")
    v = np.c_[
        rr.ravel() * np.cos(tt.ravel()),
        rr.ravel() * np.sin(tt.ravel()),
        h * (1 - rr.ravel() ** 2 / radius**2),
    ]
    v = np.vstack([[0.0, 0.0, h], v])
    faces = [[0, 1 + j, 1 + (j + 1) % spokes] for j in range(spokes)]
    for i in range(rings - 1):
        for j in range(spokes):
            a, b = 1 + i * spokes + j, 1 + i * spokes + (j + 1) % spokes
            faces += [[a, a + spokes, b], [b, a + spokes, b + spokes]]
    return trimesh.Trimesh(vertices=v, faces=np.array(faces), process=False)


def test_scan_mesh_of_a_paraboloid():
    radius, h = 0.25, 0.2
    vol = lab.scan_volume(paraboloid_mesh(radius, h), plate_z=0.0)
    # Exact: pi R^2 h / 2. Linear interpolation of a concave surface errs by about
    # l^2 / (2 R^2) relatively (edge l <= 2 pi R / 180, i.e. 6e-4): 0.5 % is a safe bound.
    assert vol == pytest.approx(math.pi * radius**2 * h / 2, rel=5e-3)
    assert vol < math.pi * radius**2 * h / 2  # the interpolant of a concave cap lies under it


def test_scan_point_cloud_of_a_cone_on_a_plate():
    radius, h, plate = 0.2, 0.15, 0.3
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.25, 0.25, (40000, 2))  # scattered samples, cone plus bare plate
    xy = np.vstack([xy, [[0.0, 0.0]], [[-0.25, -0.25], [-0.25, 0.25], [0.25, -0.25], [0.25, 0.25]]])
    z = plate + np.maximum(h * (1 - np.hypot(xy[:, 0], xy[:, 1]) / radius), 0.0)
    z[::97] = plate - 0.02  # a few returns below the plate (the container floor) count as 0
    vol = lab.scan_volume(np.c_[xy, z], plate_z=plate)
    # Exact pi R^2 h / 3; spacing ~2.5 mm: the kinks at apex and rim cost ~1e-4 relatively,
    # the points pulled below the plate 1/97 of the samples, ~1 % locally: allow 1.5 %.
    assert vol == pytest.approx(math.pi * radius**2 * h / 3, rel=1.5e-2)


def test_scan_plate_bounds_and_porosity():
    x, y = np.meshgrid(np.linspace(-0.3, 0.3, 61), np.linspace(-0.1, 0.1, 21))
    slab = np.c_[x.ravel(), y.ravel(), np.full(x.size, 0.12)]  # 0.12 m high everywhere
    bounds = (-0.25 - 1e-9, 0.25 + 1e-9, -0.05 - 1e-9, 0.05 + 1e-9)  # grid lines on the edges
    vol = lab.scan_volume(slab, plate_z=0.0, plate_bounds=bounds)
    assert vol == pytest.approx(0.5 * 0.1 * 0.12, rel=1e-12)
    res = lab.scan_porosity(slab, 0.0, heap_mass=20.0, particle_density=3449.0, plate_bounds=bounds)
    assert res.rho_b == pytest.approx(20.0 / 0.006)
    assert res.phi_h == pytest.approx(1 - 20.0 / 0.006 / 3449.0)


def test_scan_bad_input_is_an_error():
    with pytest.raises(ValueError, match="needs >= 3 distinct x-y points"):
        lab.scan_volume(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 2.0], [1.0, 0.0, 1.0]]), 0.0)
    with pytest.raises(ValueError, match="collinear"):
        lab.scan_volume(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [2.0, 0.0, 1.0]]), 0.0)
    with pytest.raises(ValueError, match=r"surface must have shape \[n, 3\]"):
        lab.scan_volume(np.zeros((5, 2)), 0.0)
    with pytest.raises(ValueError, match="plate_bounds must be"):
        lab.scan_volume(np.zeros((5, 3)), 0.0, plate_bounds=(1, 0, 0, 1))
