"""The hopper fill (jaxdem.setup.packing.layered_fill via make_particles), checked against
references:
brute-force sphere distances, the hopper's wall mesh, the requested mass, a bounding-sphere
lattice."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from experiments.procedure import make_particles, templates
from experiments.scenario import resolve
from jaxdem.setup.packing import (
    BodyShapes,
    PackingError,
    layered_fill,
    random_quaternions,
    size_classes,
)
from jaxdem.walls import primitives as pr


@pytest.fixture(scope="module")
def mini():
    return resolve("mini")


def brute_force_min_gap(x: np.ndarray, r: np.ndarray, body: np.ndarray) -> float:
    """Smallest surface gap [m] between spheres of different bodies, every pair (chunked)."""
    best = np.inf
    for a in range(0, len(x), 512):
        d = np.linalg.norm(x[a:a + 512, None] - x[None], axis=2) - r[a:a + 512, None] - r[None]
        d[body[a:a + 512, None] == body[None]] = np.inf
        best = min(best, float(d.min()))
    return best


def wall_clearance(scn, H: float, x: np.ndarray, r: np.ndarray) -> np.ndarray:
    """[m] distance from each sphere's surface to the hopper's wall mesh (< 0: it cuts it)."""
    h, rig = scn.rig.hopper, scn.rig
    mesh = pr.hopper(h.half_bin, h.half_outlet, H, H + h.cone_height, rig.top_z(H),
                     centre=(rig.axis_x, 0.0), divisions=8)
    _, dist, _ = trimesh.proximity.closest_point(trimesh.Trimesh(mesh.vertices, mesh.faces), x)
    return dist - r


@pytest.mark.parametrize("material", ["sinter", "mixture"])
def test_clump_fill_has_no_overlap_sits_inside_the_walls_and_has_the_mass(mini, material):
    H = mini.H
    ps, fill = make_particles(mini, material, H, seed=4)
    x, r, body = ps.sphere_centres(), ps.sphere_radius, ps.sphere_body
    assert ps.n_spheres > ps.n_bodies  # clumps
    assert brute_force_min_gap(x, r, body) >= 0.0
    assert mini.rig.inside_hopper(H)(x, 0.0).all()  # centres inside ...
    assert wall_clearance(mini, H, x, r).min() >= 0.0  # ... and no sphere cuts a wall
    assert (x[:, 2] - r).min() >= H  # above the closed valve
    # the mass is what the particles weigh, within one particle of the request
    rho = np.where(ps.material == "pellet", 3602.0, 3449.0)
    m = rho * ps.volume
    assert fill["mass"] == pytest.approx(m.sum(), rel=1e-12)
    target = mini.mixture_mass if material == "mixture" else mini.particles[material].mass
    assert abs(fill["mass"] - target) <= m.max()
    assert fill["loose_top_z"] == pytest.approx(float(np.max(x[:, 2] + r)))
    assert fill["loose_top_z"] <= fill["bin_top_z"]


def test_clump_fill_repeats_for_a_seed(mini):
    a, _ = make_particles(mini, "sinter", mini.H, seed=7)
    b, _ = make_particles(mini, "sinter", mini.H, seed=7)
    c, _ = make_particles(mini, "sinter", mini.H, seed=8)
    assert np.array_equal(a.pos, b.pos) and np.array_equal(a.quat, b.quat)
    assert not np.array_equal(a.pos[:10], c.pos[:10])


def _full_sinter_bodies(n: int, seed: int = 0):
    """n full-scale sinter clumps (44-sphere templates, the shipped size table)."""
    scn = resolve("full")
    rng = np.random.default_rng(seed)
    d = scn.particles["sinter"].sizes.table.sample_count(n, rng)
    base = templates(44)
    ids = rng.integers(len(base), size=n)
    scaled = [base[k].scaled(float(di)) for k, di in zip(ids, d)]
    shapes = BodyShapes.from_lists([t.centres for t in scaled], [t.radii for t in scaled])
    return scn, d, shapes, random_quaternions(n, rng)


def _pack(scn, shapes, slot, quat, seed=1):
    h, H = scn.rig.hopper, 1.0
    pos, q = layered_fill(shapes, slot, quat, scn.rig.inside_hopper(H), scn.rig.axis_x,
                          h.half_bin, H, scn.rig.top_z(H), np.random.default_rng(seed))
    x, r, owner = shapes.world(np.arange(len(slot)), pos, q)
    return x, r, owner, float(np.max(x[:, 2] + r))


def test_clump_slots_pack_denser_than_bounding_spheres_without_overlap():
    """The reference is the old placement: slots = bounding spheres (never in conflict)."""
    scn, d, shapes, quat = _full_sinter_bodies(600)
    x, r, owner, top = _pack(scn, shapes, np.minimum(1.1 * d, shapes.bound_diameter), quat)
    _, _, _, top_ref = _pack(scn, shapes, shapes.bound_diameter, quat)
    pairs = cKDTree(x).query_pairs(2 * r.max(), output_type="ndarray")  # exact, all pairs
    i, j = pairs[owner[pairs[:, 0]] != owner[pairs[:, 1]]].T
    assert np.all(np.linalg.norm(x[i] - x[j], axis=1) >= r[i] + r[j])
    assert wall_clearance(scn, 1.0, x, r).min() >= 0.0
    solid = np.pi / 6 * np.sum(d**3)
    h = scn.rig.hopper
    phi, phi_ref = (solid / h.volume_below(t - 1.0) for t in (top, top_ref))
    assert phi > 1.5 * phi_ref  # the point of slots below the bounding sphere


def test_size_classes_span_at_most_the_ratio():
    d = np.random.default_rng(0).uniform(5.6, 31.5, 5000)
    cls = size_classes(d, 4, 1.25)
    for c in np.unique(cls):
        assert d[cls == c].max() / d[cls == c].min() <= 1.25 + 1e-12
    # classes are ordered by size
    assert np.all(np.diff([d[cls == c].max() for c in np.unique(cls)]) > 0)


def test_bodies_that_do_not_fit_raise_naming_the_key():
    scn, d, shapes, quat = _full_sinter_bodies(200)
    h = scn.rig.hopper
    with pytest.raises(PackingError, match=r"^fill\.x: 200 bodies do not fit: \d+ left"):
        layered_fill(shapes, d, quat, scn.rig.inside_hopper(1.0), scn.rig.axis_x, h.half_bin,
                     1.0, 1.05, np.random.default_rng(0), key="fill.x")


@pytest.mark.slow
@pytest.mark.parametrize("material", ["sinter", "mixture"])
def test_full_scale_sinter_and_mixture_fit_the_bin(material):
    """The paper's 150 kg sinter and 160.4 kg mixture fit the full rig's bin."""
    scn = resolve("full")
    ps, fill = make_particles(scn, material, scn.H, seed=1)
    target = scn.mixture_mass if material == "mixture" else scn.particles["sinter"].mass
    assert fill["mass"] == pytest.approx(target, rel=1e-3)
    assert fill["settled_level_z"] < fill["loose_top_z"] <= fill["bin_top_z"]
    assert scn.rig.inside_hopper(scn.H)(ps.pos, 0.0).all()


def test_fill_slot_is_a_checked_scenario_value(mini):
    from experiments.scenario import ScenarioError, parse_scenario

    raw = copy.deepcopy(mini.raw)
    raw["procedure"]["fill_slot"] = 0.0
    with pytest.raises(ScenarioError, match=r"procedure\.fill_slot must be > 0, got 0\.0"):
        parse_scenario(raw, mini.path)
