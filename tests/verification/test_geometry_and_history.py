"""Unit tests of the contact geometry and the history bookkeeping (no simulation).

* closest point on a triangle: jaxdem's Ericson routine against trimesh's (an independent
  implementation), on random triangles and points, including the Voronoi region it reports;
* pair-history carry-over: a persisting pair keeps its history when its slot moves;
* no double force on a shared edge / vertex of coplanar triangles (wall-row geometry).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import trimesh

from jaxdem.contact.triangle import FACE, closest_point_triangle
from jaxdem.model import WallArrays
from jaxdem.search.neighbors import carry_pair_history
from jaxdem.setup.build import SimConfig, build
from jaxdem.setup.materials import Interaction, Material
from jaxdem.setup.particles import pellets
from jaxdem.walls import primitives as pr
from jaxdem.walls.contacts import shared_vertices, wall_row_geometry
from jaxdem.walls.geometry import Wall


def test_closest_point_matches_trimesh():
    rng = np.random.default_rng(0)
    n = 4000
    tri = rng.normal(size=(n, 3, 3))
    # points near the triangles and far from them, in every Voronoi region
    pts = tri.mean(axis=1) + rng.normal(scale=2.0, size=(n, 3))
    ours, region = jax.jit(jax.vmap(closest_point_triangle))(
        jnp.asarray(pts), jnp.asarray(tri[:, 0]), jnp.asarray(tri[:, 1]),
        jnp.asarray(tri[:, 2]))
    ours, region = np.asarray(ours), np.asarray(region)
    ref = trimesh.triangles.closest_point(tri, pts)
    scale = np.abs(tri).max(axis=(1, 2))
    assert np.all(np.linalg.norm(ours - ref, axis=1) <= 1e-9 * scale)
    # the reported region is consistent with the point: interior for FACE, else on a feature
    bary = trimesh.triangles.points_to_barycentric(tri, ours)
    face = region == FACE
    assert face.any() and (~face).any()
    assert np.all(bary[face].min(axis=1) > -1e-9)
    assert np.all(bary[~face].min(axis=1) < 1e-9)  # on an edge or vertex (a zero weight)
    vert = np.isin(region, [1, 2, 3])
    assert np.all(np.sort(bary[vert], axis=1)[:, 1] < 1e-9)  # two zero weights


def test_pair_history_follows_pair_when_slot_moves():
    n = 6  # spheres; n = empty index
    old_i = jnp.array([0, 0, 2, 3, n, n])
    old_j = jnp.array([1, 4, 3, 5, n, n])
    hist = jnp.arange(6 * 3, dtype=jnp.float64).reshape(6, 3) + 1.0
    # rebuild: a new pair (0, 2) is inserted before (0, 4); (2, 3) ends; (1, 5) is new
    new_i = jnp.array([0, 0, 0, 1, 3, n])
    new_j = jnp.array([1, 2, 4, 5, 5, n])
    # a pytree of leaves, each with its own initial value (a scalar leaf starting at -1)
    out = carry_pair_history(n, old_i, old_j, new_i, new_j, 4,
                             {"xi": hist, "v": hist[:, 0]}, {"xi": 0.0, "v": -1.0})
    xi, v = np.asarray(out["xi"]), np.asarray(out["v"])
    np.testing.assert_array_equal(xi[0], hist[0])  # (0, 1) kept its slot
    np.testing.assert_array_equal(xi[2], hist[1])  # (0, 4) moved from slot 1 to slot 2
    np.testing.assert_array_equal(xi[4], hist[3])  # (3, 5) moved from slot 3 to slot 4
    assert np.all(xi[[1, 3, 5]] == 0)  # new pairs and the empty slot start from zero
    np.testing.assert_array_equal(v[[0, 2, 4]], hist[[0, 1, 3], 0])
    assert np.all(v[[1, 3, 5]] == -1.0)  # ... from their leaf's initial value


def _walls(mesh):
    """The kernel's wall arrays for one static mesh, through the public build."""
    mats = [Material("w", 2500.0, 1e8, 0.3)]
    inter = {("w", "w"): Interaction(0.5, 0.5)}
    model, _, _ = build(mats, inter, [Wall("plate", mesh, "w")],
                        [pellets([[0.05, 0.05, 0.5]], 0.01, "w")],
                        SimConfig(dtype="float64", gravity=(0, 0, 0)))
    return model.walls.of_member(0)


def test_shared_edge_and_vertex_feel_one_plane_contact():
    """A sphere exactly above a shared edge (two coplanar triangles) or a shared vertex (six
    triangles) of a tessellated plate gets exactly one contact, with the plane's normal and
    overlap: the rule that removes duplicates across shared features."""
    walls: WallArrays = _walls(pr.plate_z((0.0, 0.4), (0.0, 0.4), 0.0, divisions=4))
    r, d = 0.01, 1e-4
    tris = jnp.arange(walls.n_tri, dtype=jnp.int32)
    share = shared_vertices(walls.tri_verts[tris], tris < walls.n_tri)
    for x in ([0.15, 0.15, r - d],  # on a diagonal edge shared by two triangles
              [0.2, 0.2, r - d],  # on a vertex shared by six triangles
              [0.2, 0.13, r - d],  # on an axis-parallel shared edge
              [0.1 + 1e-17, 0.1, r - d]):  # a rounding off a vertex
        _p, normal, overlap, keep = jax.jit(wall_row_geometry)(
            walls, jnp.asarray(x), jnp.asarray(r), tris, share, jnp.asarray(0.0))
        keep = np.asarray(keep)
        assert keep.sum() == 1, (x, keep.sum())
        k = int(np.flatnonzero(keep)[0])
        np.testing.assert_allclose(np.asarray(normal)[k], [0, 0, -1], atol=1e-12)
        assert abs(float(overlap[k]) - d) < 1e-15
    # centres along a shared diagonal edge (x = y: rounding puts the projection inside one,
    # both or neither triangle) and along shared axis-parallel edges, and through vertices
    t = np.random.default_rng(1).uniform(0.005, 0.395, 300)
    xs = np.concatenate([np.stack([t, t], 1), np.stack([t, np.full_like(t, 0.1)], 1),
                         np.stack([np.full_like(t, 0.3), t], 1)])
    xs = np.concatenate([xs, np.full((len(xs), 1), r - d)], 1)
    geo = jax.jit(jax.vmap(wall_row_geometry, in_axes=(None, 0, None, None, None, None)))
    _, normal, overlap, keep = geo(walls, jnp.asarray(xs), jnp.asarray(r), tris, share,
                                   jnp.asarray(0.0))
    assert np.all(np.asarray(keep).sum(axis=1) == 1)
    fz = np.where(np.asarray(keep), np.asarray(overlap) * -np.asarray(normal)[..., 2], 0)
    assert np.all(np.abs(fz.sum(axis=1) - d) < 1e-15)


def _dominated_reference(tris, region, dist, point, tri_verts, valid, tol, tol_point):
    """The dedupe rule written out with global vertex ids, slot by slot (numpy)."""
    n = len(tris)
    feats = {0: (), 1: (0,), 2: (1,), 3: (2,), 4: (0, 1), 5: (1, 2), 6: (2, 0)}
    cls = [0 if r == 0 else (2 if r <= 3 else 1) for r in region]
    out = np.zeros(n, bool)
    for j in range(n):
        feature = {int(tri_verts[tris[j]][b]) for b in feats[int(region[j])]}
        for k in range(n):
            if k == j or not valid[k]:
                continue
            verts_k = {int(v) for v in tri_verts[tris[k]]}
            before = (cls[k], tris[k]) < (cls[j], tris[j])
            wins = dist[k] < dist[j] - tol or (abs(dist[k] - dist[j]) <= tol and before)
            if feature and feature <= verts_k and wins:
                out[j] = True
            adjacent = bool(verts_k & {int(v) for v in tri_verts[tris[j]]})
            if adjacent and np.sum((point[j] - point[k]) ** 2) <= tol_point**2 and before:
                out[j] = True
    return out


def test_wall_dedupe_equals_the_rule_written_with_vertex_ids(x64):
    """Brute-force twin of the per-row dedupe: the vertex-sharing masks made at rebuild time
    (``shared_vertices``) give exactly the contacts that the rule stated with global vertex ids
    gives, on rows of a tessellated hopper and plate (faces, edges, vertices, rims)."""
    from jaxdem.walls.contacts import closest

    mesh = trimesh.util.concatenate([pr.hopper(0.1, 0.03, 0.3, 0.45, 0.6, divisions=3),
                                     pr.plate_z((-0.2, 0.2), (-0.2, 0.2), 0.0, divisions=4)])
    walls: WallArrays = _walls(mesh)
    rng = np.random.default_rng(7)
    r, kw = 0.01, 6
    # centres scattered (sd r/2) about random surface points, vertices and mid-edges
    pts, _ = trimesh.sample.sample_surface(mesh, 300, seed=3)
    edges = mesh.vertices[mesh.edges_unique].mean(axis=1)
    base = np.concatenate([pts, mesh.vertices, edges])
    xs = base + rng.normal(size=base.shape) * 0.5 * r
    # and exactly above points of the plate's edges, where rounding can put the projection in
    # both faces (the same-point rule)
    flat = mesh.edges_unique[np.all(mesh.vertices[mesh.edges_unique][..., 2] == 0.0, axis=1)]
    u = rng.uniform(size=(200, 1))
    e = flat[rng.integers(len(flat), size=200)]
    on_edge = mesh.vertices[e[:, 0]] + u * (mesh.vertices[e[:, 1]] - mesh.vertices[e[:, 0]])
    xs = np.concatenate([xs, on_edge + np.array([0.0, 0.0, 0.5 * r])])
    tri_all = np.arange(walls.n_tri)
    close = jax.jit(jax.vmap(jax.vmap(lambda x, c: closest(walls, x, c, 0.0), (None, 0)),
                             (0, None)))
    _, _, d_all = close(jnp.asarray(xs), jnp.asarray(tri_all))
    order = np.argsort(np.asarray(d_all), axis=1)[:, :kw]
    near = np.take_along_axis(np.asarray(d_all), order, 1) < r
    tris = np.where(near, order, walls.n_tri).astype(np.int32)
    tv = np.asarray(walls.tri_verts)
    share = jax.vmap(shared_vertices)(jnp.asarray(tv[tris]), jnp.asarray(tris < walls.n_tri))
    geo = jax.jit(jax.vmap(wall_row_geometry, in_axes=(None, 0, None, 0, 0, None)))
    _, _, overlap, keep = geo(walls, jnp.asarray(xs), jnp.asarray(r), jnp.asarray(tris), share,
                              jnp.asarray(0.0))
    # the reference decides on the row's own closest points, computed the way the kernel does
    # (computed over all triangles at once, XLA can round them an ulp apart, which flips ties)
    p, region, dist = jax.jit(jax.vmap(lambda x, t: jax.vmap(
        lambda c: closest(walls, x, c, 0.0))(t)))(jnp.asarray(xs), jnp.asarray(tris))
    eps = np.finfo(np.asarray(p).dtype).eps  # the kernel's own tie tolerances
    n_multi = 0
    for row in range(len(xs)):
        t = tris[row]
        valid = t < walls.n_tri
        n_multi += valid.sum() > 1
        scale = np.abs(xs[row]).max() + r
        ref = _dominated_reference(t, np.asarray(region)[row], np.asarray(dist)[row],
                                   np.asarray(p)[row], tv, valid, 4 * eps * scale,
                                   64 * eps * scale)
        expect = valid & (np.asarray(overlap)[row] > 0) & ~ref
        np.testing.assert_array_equal(np.asarray(keep)[row], expect, err_msg=str(xs[row]))
    assert n_multi > 200  # most rows test the rule, not a lone candidate
