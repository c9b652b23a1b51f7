"""KPI 5 bulk volume: an alpha shape over points on the particle surfaces.

The paper exports the heap as an STL (each particle a triangulated surface) and builds MATLAB's
``alphaShape`` on its vertices. Here the same is done on ``scipy.spatial.Delaunay``: the alpha
complex keeps every Delaunay tetrahedron whose circumradius is below the alpha radius, the
bulk volume V_h is the sum of the kept tetrahedra, and the boundary (faces of kept tetrahedra
whose neighbour across the face is not kept) is the heap surface, returned as a trimesh mesh.

Choosing alpha (measured in ``experiments/KPIS.md``): the points of one sphere are co-spherical,
so the tetrahedra filling a particle's interior have circumradius equal to its radius r; alpha
must exceed r or the particles themselves are hollow. The voids between touching spheres are
smaller (0.73 r for a simple-cubic cell, 0.41 r and 0.22 r for the FCC holes), so any alpha a
little above r fills the pore space; a larger alpha bridges the dimples between the outermost
particles and tends to the convex hull.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Delaunay, QhullError
from scipy.spatial.transform import Rotation

from ._checks import as_array, count, same_length

if TYPE_CHECKING:
    import trimesh

# Face f of a tetrahedron is opposite its vertex f (scipy's ``neighbors`` convention).
_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])


@dataclass(frozen=True)
class AlphaShape:
    """An alpha shape: ``volume`` [m^3], its boundary ``mesh``, and bookkeeping.

    ``n_tetrahedra`` kept of ``n_delaunay``; ``n_regions`` connected groups of kept tetrahedra
    (face-adjacent); ``alpha`` [m] the radius used.
    """

    volume: float
    mesh: trimesh.Trimesh
    alpha: float
    n_tetrahedra: int
    n_delaunay: int
    n_regions: int

    def export_stl(self, path: str) -> None:
        """Write the boundary mesh as a binary STL (the paper's heap STL counterpart)."""
        self.mesh.export(path, file_type="stl")


def fibonacci_sphere(n: int) -> NDArray[np.float64]:
    """[n, 3] nearly uniform unit vectors (golden-angle spiral)."""
    n = count("points_per_sphere", n, minimum=4)
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    rho = np.sqrt(1.0 - z * z)
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


def sphere_surface_points(
    centres: ArrayLike, radii: ArrayLike, points_per_sphere: int = 48, seed: int = 0
) -> NDArray[np.float64]:
    """[m * k, 3] points on the surfaces of ``m`` spheres, ``k = points_per_sphere`` each.

    Each sphere's point set is rotated at random (seeded): identical, identically oriented point
    sets on a lattice make the Delaunay triangulation massively degenerate.

    Args:
        centres: [m, 3] sphere centres [m].
        radii: [m] radii [m], > 0.
        points_per_sphere: k, >= 4 (an STL export of a sphere has a few dozen vertices).
        seed: seed of the random orientations.
    """
    c = as_array("centres", centres, ndim=2, width=3)
    r = as_array("radii", radii, ndim=1)
    same_length(centres=c, radii=r)
    if np.any(r <= 0.0):
        raise ValueError(f"radii must be > 0, got min {r.min()}")
    unit = fibonacci_sphere(points_per_sphere)
    rot = Rotation.random(c.shape[0], random_state=np.random.default_rng(seed)).as_matrix()
    return (c[:, None, :] + r[:, None, None] * np.einsum("mij,kj->mki", rot, unit)).reshape(-1, 3)


def circumradii(tets: NDArray[np.float64]) -> NDArray[np.float64]:
    """[T] circumradii of tetrahedra ``tets`` [T, 4, 3]; inf for flat (zero-volume) ones."""
    a = tets[:, 0]
    u, v, w = tets[:, 1] - a, tets[:, 2] - a, tets[:, 3] - a
    vxw, wxu, uxv = np.cross(v, w), np.cross(w, u), np.cross(u, v)
    det = np.einsum("ij,ij->i", u, vxw)  # 6 x signed volume
    num = (
        np.einsum("ij,ij->i", u, u)[:, None] * vxw
        + np.einsum("ij,ij->i", v, v)[:, None] * wxu
        + np.einsum("ij,ij->i", w, w)[:, None] * uxv
    )
    # Relative flatness test: |det| against the product of edge lengths.
    scale = np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1) * np.linalg.norm(w, axis=1)
    flat = np.abs(det) <= 1e-12 * scale
    out = np.full(det.shape, np.inf)
    np.divide(np.linalg.norm(num, axis=1), 2.0 * np.abs(det), out=out, where=~flat)
    return out


def alpha_shape(points: ArrayLike, alpha: float) -> AlphaShape:
    """Alpha shape of ``points`` [k, 3] with alpha radius ``alpha`` [m] (``math.inf`` = hull).

    Raises:
        ValueError: fewer than 4 points, points that span no volume, or an alpha that keeps
            no tetrahedron (smaller than the particles: the volume would be a silent 0).
    """
    p = as_array("points", points, ndim=2, width=3)
    alpha = float(alpha)
    if not alpha > 0.0:
        raise ValueError(f"alpha must be > 0 (math.inf for the convex hull), got {alpha!r}")
    if p.shape[0] < 4:
        raise ValueError(f"alpha_shape needs >= 4 points, got {p.shape[0]}")
    try:
        tri = Delaunay(p)
    except QhullError as err:
        raise ValueError(f"points span no volume (all {p.shape[0]} coplanar?): {err}") from err
    simp = tri.simplices
    radius = circumradii(p[simp])
    keep = radius < alpha
    if not keep.any():
        raise ValueError(
            f"alpha={alpha} keeps none of {simp.shape[0]} tetrahedra (smallest circumradius "
            f"{radius.min():.6g}); alpha must exceed the particle radius"
        )
    kept = np.flatnonzero(keep)
    t = p[simp[kept]]
    volume = float(
        np.abs(
            np.einsum("ij,ij->i", t[:, 1] - t[:, 0], np.cross(t[:, 2] - t[:, 0], t[:, 3] - t[:, 0]))
        ).sum()
        / 6.0
    )
    nb = tri.neighbors[kept]  # [K, 4], -1 on the hull
    outside = (nb < 0) | ~keep[np.where(nb < 0, 0, nb)]
    mesh = _boundary_mesh(p, simp[kept], outside)
    # Regions: kept tetrahedra joined across shared faces.
    rows = np.repeat(kept, 4)[~outside.reshape(-1)]
    cols = nb.reshape(-1)[~outside.reshape(-1)]
    graph = coo_matrix((np.ones(rows.size), (rows, cols)), shape=(simp.shape[0],) * 2)
    _, labels = connected_components(graph, directed=False)
    return AlphaShape(
        volume=volume,
        mesh=mesh,
        alpha=alpha,
        n_tetrahedra=int(kept.size),
        n_delaunay=int(simp.shape[0]),
        n_regions=int(np.unique(labels[kept]).size),
    )


def _boundary_mesh(
    p: NDArray[np.float64], simp: NDArray[np.intp], outside: NDArray[np.bool_]
) -> trimesh.Trimesh:
    """Boundary faces (``outside`` [K, 4]) of tetrahedra ``simp`` [K, 4], normals outward."""
    t_idx, f_idx = np.nonzero(outside)
    faces = simp[t_idx[:, None], _FACES[f_idx]]  # [F, 3]
    apex = p[simp[t_idx, f_idx]]
    a, b, c = p[faces[:, 0]], p[faces[:, 1]], p[faces[:, 2]]
    inward = np.einsum("ij,ij->i", np.cross(b - a, c - a), apex - a) > 0.0
    faces[inward] = faces[inward][:, ::-1]
    used, remap = np.unique(faces, return_inverse=True)
    import trimesh  # here, not at import: reading KPI names or data files needs no meshes

    return trimesh.Trimesh(vertices=p[used], faces=remap.reshape(faces.shape), process=False)


def equivalent_radius(masses: ArrayLike, densities: ArrayLike | float) -> NDArray[np.float64]:
    """[n] volume-equivalent radii [m] of bodies: ``masses`` [n] kg, ``densities`` [n] or scalar."""
    m = as_array("masses", masses, ndim=1)
    rho = np.broadcast_to(np.asarray(densities, dtype=np.float64), m.shape)
    if np.any(m <= 0.0) or np.any(~(rho > 0.0)):
        raise ValueError("equivalent_radius needs masses > 0 and densities > 0")
    return np.cbrt(3.0 * m / (4.0 * math.pi * rho))


def heap_alpha_shape(
    centres: ArrayLike, radii: ArrayLike, alpha: float, points_per_sphere: int = 48, seed: int = 0
) -> AlphaShape:
    """Alpha shape over ``points_per_sphere`` surface points of each heap sphere (``alpha`` [m])."""
    return alpha_shape(sphere_surface_points(centres, radii, points_per_sphere, seed), alpha)
