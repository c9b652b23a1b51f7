"""Smooth KPI estimators (experiments.kpis.smooth) against their hard twins on hand-built
cases, with the bounds their construction gives, and their gradients against central finite
differences (float64)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments import kpis
from experiments.kpis import smooth

R = 0.01
W = 1e-4  # [m] length softness of the cases: 1 % of a radius


@pytest.fixture(scope="module", autouse=True)
def _x64():
    with jax.enable_x64(True):
        yield


SCALE = kpis.BenchScale.plate_with_ledges((0.0, 0.5), (0.0, 0.1), 0.0, 0.2, ledge_width=0.05,
                                          ledge_z=0.02)


def _bodies(rng, n=60):
    """Bodies inside the catch boxes, outside them and moving, each at least 20 W from every
    face, and one on the seam between the plate and a ledge; [n, 3] positions and velocities."""
    pos = np.column_stack([rng.uniform(-0.1, 0.6, n), rng.uniform(-0.05, 0.15, n),
                           rng.uniform(0.0, 0.25, n)])
    faces = [v for b in SCALE.boxes for v in zip(b.lo, b.hi, strict=True)]
    for axis in range(3):  # push every coordinate away from every face on its axis
        for lo, hi in {f for f in faces[axis::3]}:
            for v in (lo, hi):
                near = np.abs(pos[:, axis] - v) < 20 * W
                pos[near, axis] = v + 20 * W * np.sign(pos[near, axis] - v + 1e-12)
    vel = np.zeros((n, 3))
    vel[: n // 4, 0] = 0.5  # a quarter still moving (rest speed 0.05 m/s)
    seam = np.array([[0.0, 0.05, 0.1]])  # x = 0: the plate's and the left ledge's shared face
    return np.vstack([pos, seam]), np.vstack([vel, np.zeros((1, 3))])


def test_soft_heap_mass_equals_the_hard_heap_mass_away_from_the_faces():
    rng = np.random.default_rng(3)
    pos, vel = _bodies(rng)
    m = rng.uniform(1e-3, 2e-3, len(pos))
    soft = smooth.Softness(length=W, speed=1e-3, mass=1e-3)
    hard = kpis.select_heap(pos, vel, m, SCALE, rest_speed=0.05)
    assert 10 < hard.n_heap < len(pos) - 10 and hard.mask[-1]  # the seam body is on the scale
    got = float(smooth.soft_heap_mass(pos, vel, m, SCALE, 0.05, soft))
    # each of at most 6 gates per box is within exp(-20) of its indicator
    assert got == pytest.approx(hard.mass, rel=6 * 3 * math.exp(-20) * len(pos))
    w = np.asarray(smooth.heap_weights(pos, vel, SCALE, 0.05, soft))
    assert w[-1] == pytest.approx(1.0, abs=1e-12)  # the seam counts once
    # the outlet plane at a box top: no body within 20 W of it
    assert float(smooth.soft_mass_above(pos, m, 0.2, W)) == pytest.approx(
        kpis.mass_above(pos, m, 0.2), rel=math.exp(-20) * len(pos))


def test_soft_discharge_time_tends_to_the_mass_discharge_time():
    """A hopper draining linearly over 2 s after the opening at 3 s, sampled every 0.01 s,
    then empty for 2 s: the hard t_d_mass is 0.99 x 2 s. The soft one is within half a sample
    of it plus the gate's tail over the empty hopper, 2 s x sigmoid(-0.01 / width); the
    continuous limit of the rest is exact for a linear series (a symmetric gate)."""
    t = np.arange(0, 701) / 100.0
    mass = 5.0 * np.clip(1.0 - (t - 3.0) / 2.0, 0.0, 1.0)
    hard = kpis.mass_discharge_time(t, mass, 3.0, 0.99).t_d
    assert hard == pytest.approx(1.98, abs=1e-9)
    for width in (3e-3, 1e-3, 3e-4):
        soft = smooth.Softness(length=W, speed=1e-3, mass=width)
        got = float(smooth.soft_discharge_time(t, jnp.asarray(mass), 3.0, 0.99, soft))
        tail = 2.0 / (1.0 + math.exp(0.01 / width))
        assert abs(got - hard - tail) <= 0.005 + 1e-9, (width, got, tail)
    fine = np.arange(0, 70001) / 10000.0  # 1e-4 s sampling: the trapezoid error vanishes
    m_fine = 5.0 * np.clip(1.0 - (fine - 3.0) / 2.0, 0.0, 1.0)
    got = float(smooth.soft_discharge_time(fine, jnp.asarray(m_fine), 3.0, 0.99,
                                           smooth.Softness(W, 1e-3, 1e-3)))
    assert got == pytest.approx(1.98 + 2.0 / (1.0 + math.exp(10.0)), abs=1e-4)


def _pile(rows=6):
    """A 2-D triangular pile of touching discs of radius R on the plate z = 0 (y = 0.05):
    [m, 3] centres."""
    out = []
    for k in range(rows):
        n = rows - k
        x0 = 0.25 - (n - 1) * R
        z = R + k * R * math.sqrt(3.0)
        out += [(x0 + 2 * R * i, 0.05, z) for i in range(n)]
    return np.asarray(out)


def _away_from_edges(x, c, width):
    """[N] mask: x farther than 20 width from every disc edge (where the silhouette of a
    pile jumps: a disc's side is vertical there; the soft contour passes over ~10 width)."""
    edges = np.concatenate([c[:, 0] - R, c[:, 0] + R])
    return np.min(np.abs(x[:, None] - edges[None, :]), axis=1) > 20 * width


@pytest.mark.parametrize("width", [W, W / 100])
def test_soft_envelope_stays_within_its_bounds_of_the_silhouette(width):
    """Bounds away from the disc edges: below, the log-sum-exp is at least its largest term,
    and a disc's coverage is 1 - 5e-5 or more over it; above, the log-sum-exp exceeds its
    largest term by at most width x ln(m + 1) and the softened rim exceeds the true one by at
    most sqrt(R x width x ln 2) (near a disc's edge, where the square root is steepest)."""
    c = _pile()
    r = np.full(len(c), R)
    x = np.linspace(0.15, 0.35, 2001)
    hard = kpis.silhouette(c, r, x, 0.0)
    soft = np.asarray(smooth.soft_envelope(c, r, np.ones(len(c)), x, 0.0, width))
    keep = _away_from_edges(x, c, width)
    assert keep.mean() > 0.5
    d = (soft - hard)[keep]
    assert d.min() >= -5e-5 * hard.max()
    assert d.max() <= math.sqrt(R * width * math.log(2)) + width * math.log(len(c) + 1)
    # over the top disc's middle the envelope is within the log-sum-exp's width
    top = np.abs(x - 0.25) < 0.5 * R
    assert np.abs((soft - hard)[top]).max() <= width * math.log(len(c) + 1)
    # bare plate beyond the pile: about 0, as the hard contour is exactly
    bare = np.abs(x - 0.25) > 6 * R + 20 * width
    assert np.abs(soft[bare]).max() <= width * math.log(len(c) + 1) + 1e-12
    hc = float(smooth.soft_centre_height(c, r, np.ones(len(c)), 0.0, 0.25, width))
    assert abs(hc - float(kpis.silhouette(c, r, [0.25], 0.0)[0])) <= width * math.log(len(c) + 1)


def test_soft_envelope_ignores_spheres_not_in_the_heap():
    c = _pile()
    r = np.full(len(c), R)
    x = np.linspace(0.15, 0.35, 1001)
    w = np.ones(len(c))
    w[-1] = 1e-9  # the top sphere rolled off: weight ~0
    soft = np.asarray(smooth.soft_envelope(c, r, w, x, 0.0, W))
    hard = kpis.silhouette(c[:-1], r[:-1], x, 0.0)
    keep = _away_from_edges(x, c, W)
    d = (soft - hard)[keep]
    assert d.min() >= -5e-5 * hard.max()
    assert d.max() <= math.sqrt(R * W * math.log(2)) + W * math.log(len(c) + 1)


def test_soft_porosity_of_a_simple_cubic_block_matches_its_front_view_volume():
    """A simple-cubic block filling the plate box in x and y: the front-view volume is the
    depth times the area under the top row's rims, (2 n_z - 1) R L + n_x pi R^2 / 2 per unit
    depth, so phi = 1 - (n pi / 6 (2R)^3) / (D ((2 n_z - 1) R L + n_x pi R^2 / 2)); the hard
    KPI's alpha shape sees the full block (1 - pi / 6) instead."""
    nx, ny, nz = 10, 3, 4
    g = lambda n: (np.arange(n) + 0.5) * 2 * R  # noqa: E731
    c = np.stack(np.meshgrid(g(nx), g(ny), g(nz), indexing="ij"), -1).reshape(-1, 3)
    scale = kpis.BenchScale.plate_with_ledges((0.0, nx * 2 * R), (0.0, ny * 2 * R), 0.0, 0.3)
    rho = 3000.0
    m = rho * 4.0 / 3.0 * math.pi * R ** 3 * len(c)
    area = (2 * nz - 1) * R * nx * 2 * R + nx * math.pi * R ** 2 / 2
    want = 1.0 - m / (rho * ny * 2 * R * area)
    got = float(smooth.soft_porosity(m, c, np.full(len(c), R), np.ones(len(c)), scale, rho,
                                     W, n_points=2001))
    # the rim bias (sqrt(R W ln 2) over a ~W-wide strip at each of 2 nx disc edges) and the
    # log-sum-exp's (W ln(m + 1) everywhere) bound the volume error
    dv = (2 * nx * math.sqrt(R * W * math.log(2)) * 4 * W
          + W * math.log(len(c) + 1) * nx * 2 * R) * ny * 2 * R
    v = ny * 2 * R * area
    assert abs(got - want) <= (1 - want) * dv / v + 1e-6
    assert got < 1.0 - math.pi / 6  # the scalloped top: less volume than the block


def _central(f, x, h):
    x = np.asarray(x, float)
    g = np.zeros_like(x)
    for i in np.ndindex(x.shape):
        e = np.zeros_like(x)
        e[i] = h
        g[i] = (f(x + e) - f(x - e)) / (2 * h)
    return g


def test_gradients_of_the_soft_kpis_match_central_differences():
    """Where the hard KPIs have zero gradient (inside gates, at a disc's edge, a body at
    rest), the soft ones have a finite, correct one."""
    c = _pile(3)
    r = np.full(len(c), R)
    x = np.linspace(0.2, 0.3, 21)
    x[10] = c[-1, 0] + R * (1 - 1e-9)  # a grid point at the top disc's edge
    env = lambda cc: smooth.soft_envelope(cc, r, jnp.ones(len(c)), x, 0.0, W).sum()  # noqa: E731
    g = np.asarray(jax.grad(env)(jnp.asarray(c)))
    assert np.all(np.isfinite(g))
    np.testing.assert_allclose(g, _central(lambda cc: float(env(jnp.asarray(cc))), c, 1e-7),
                               rtol=1e-4, atol=1e-6 * np.abs(g).max())
    pos = np.array([[0.3, W, 0.1], [0.3, 0.05, 0.1]])  # the first 1 W inside the back face
    vel = np.array([[0.0, 0.0, 0.0], [0.049, 0.0, 0.0]])  # at rest; just under the rest speed
    soft = smooth.Softness(length=W, speed=1e-3, mass=1e-3)
    mass = lambda p, v: smooth.soft_heap_mass(p, v, jnp.ones(2), SCALE, 0.05, soft)  # noqa: E731
    gp, gv = jax.grad(mass, argnums=(0, 1))(jnp.asarray(pos), jnp.asarray(vel))
    assert np.all(np.isfinite(gp)) and np.all(np.isfinite(gv))
    np.testing.assert_allclose(gp, _central(lambda p: float(mass(p, vel)), pos, 1e-7),
                               rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(gv, _central(lambda v: float(mass(pos, v)), vel, 1e-7),
                               rtol=1e-5, atol=1e-8)
    assert gp[0, 1] > 0 and gv[1, 0] < 0  # further in: more mass; faster: less


def test_bad_softness_is_refused():
    with pytest.raises(ValueError, match=r"Softness\.length = 0\.0"):
        smooth.Softness(length=0.0, speed=1e-3, mass=1e-3)
    with pytest.raises(ValueError, match=r"Softness\.mass = nan"):
        smooth.Softness(length=W, speed=1e-3, mass=float("nan"))
