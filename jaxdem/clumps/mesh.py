"""Loading, validating and probing closed triangle meshes (host side, numpy/trimesh).

The fitter needs three things from a mesh: that it is a valid closed solid, which points of a
regular grid lie inside it, and the distance of points to its surface.  Inside/outside is found
by ray parity along grid lines parallel to x (one ray per (y, z) line, exact crossings with every
triangle), which is far cheaper than a per-point containment query and has no per-point
ambiguity: the grid is offset by an irrational fraction of its spacing so that no line passes
through a mesh edge or vertex of an axis-aligned mesh.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import trimesh

MeshLike = trimesh.Trimesh | str | os.PathLike

# Fractions of the grid spacing by which the x, y, z grids are shifted off "round" coordinates:
# multiples of the golden ratio mod 1, so no sum or difference of two offsets is a multiple of 1/2
# and grid lines miss the edges and face diagonals of axis-aligned meshes.
GRID_OFFSETS = (0.6180339887498949, 0.2360679774997898, 0.8541019662496847)


def load_mesh(mesh_or_path: MeshLike, name: str | None = None) -> tuple[trimesh.Trimesh, str]:
    """Load a mesh (STL/OBJ/PLY path or Trimesh) and check it is a valid closed solid.

    Returns ``(mesh, name)`` where ``name`` is the file name (or ``name``/"<mesh>" for objects).
    Raises ``ValueError`` naming the source for: an unreadable or empty mesh, degenerate
    (zero-area) triangles, an open (non-watertight) surface, inconsistent winding, or a
    non-positive enclosed volume.
    """
    if isinstance(mesh_or_path, trimesh.Trimesh):
        mesh = mesh_or_path.copy()
        label = name or mesh.metadata.get("file_name") or "<mesh>"
    else:
        path = Path(mesh_or_path)
        label = name or path.name
        if not path.is_file():
            raise ValueError(f"mesh file {str(path)!r} does not exist")
        try:
            # process=True merges duplicate STL vertices (needed for watertightness) but does
            # not remove degenerate faces, so those are still reported below.
            mesh = trimesh.load(path, force="mesh", process=True)
        except Exception as exc:  # trimesh raises many types for unreadable files
            raise ValueError(f"mesh file {str(path)!r} could not be read: {exc}") from exc
        if not isinstance(mesh, trimesh.Trimesh):
            raise ValueError(f"mesh file {str(path)!r} holds no triangle mesh")
        label = name or str(path)
    if len(mesh.faces) == 0:
        raise ValueError(f"mesh {label!r} has no triangles")
    scale = float(np.ptp(mesh.vertices, axis=0).max())
    areas = mesh.area_faces
    bad = np.flatnonzero(areas <= (1e-9 * scale) ** 2)
    if scale <= 0.0 or bad.size:
        raise ValueError(
            f"mesh {label!r} has {bad.size} degenerate (zero-area) triangle(s), "
            f"first at face index {int(bad[0]) if bad.size else 0}"
        )
    if not mesh.is_watertight:
        raise ValueError(
            f"mesh {label!r} is not watertight (open surface: "
            f"{len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))} "
            "boundary edges); a clump can only be fitted to a closed solid"
        )
    if not mesh.is_winding_consistent:
        raise ValueError(f"mesh {label!r} has inconsistent triangle winding")
    if mesh.volume < 0.0:
        mesh.invert()  # inside-out but otherwise valid: flip the normals
    if mesh.volume <= 0.0:
        raise ValueError(f"mesh {label!r} encloses no volume ({mesh.volume!r})")
    return mesh, label


def grid_axes(
    lower: np.ndarray, upper: np.ndarray, spacing: float, pad: int = 1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cell-centre coordinates of a regular grid covering the box [lower, upper].

    ``lower``, ``upper``: [3]; returns three 1-D arrays (x, y, z nodes), shifted by
    ``GRID_OFFSETS`` spacings and padded by ``pad`` cells on each side.
    """
    axes = []
    for lo, hi, offset in zip(lower, upper, GRID_OFFSETS):
        count = int(np.ceil((hi - lo) / spacing)) + 2 * pad + 1
        start = lo - pad * spacing + (offset - 1.0) * spacing
        axes.append(start + spacing * (np.arange(count) + 0.5))
    return axes[0], axes[1], axes[2]


def x_crossings(mesh: trimesh.Trimesh, ys: np.ndarray, zs: np.ndarray) -> list[np.ndarray]:
    """Sorted x coordinates where each line (y_j, z_j) parallel to x crosses the mesh surface.

    ``ys``, ``zs``: [m] line coordinates.  Returns a list of m sorted arrays.  A closed surface
    gives an even count per line; consecutive pairs bound the inside intervals.
    """
    tri = mesh.triangles  # [f, 3, 3]
    py, pz, px = tri[:, :, 1], tri[:, :, 2], tri[:, :, 0]
    out: list[np.ndarray] = []
    chunk = max(1, 2_000_000 // max(len(tri), 1))
    for s in range(0, len(ys), chunk):
        qy = ys[s : s + chunk, None, None]
        qz = zs[s : s + chunk, None, None]
        # Edge functions of the triangles projected onto the yz plane.
        ey = np.roll(py, -1, axis=1) - py
        ez = np.roll(pz, -1, axis=1) - pz
        e = ey[None] * (qz - pz[None]) - ez[None] * (qy - py[None])  # [c, f, 3]
        hit = np.all(e > 0.0, axis=2) | np.all(e < 0.0, axis=2)
        tot = e.sum(axis=2)
        # Barycentric weight of vertex k is the edge function of the opposite edge (k+1, k+2).
        w = np.roll(e, -1, axis=2)
        xs = np.divide((w * px[None]).sum(axis=2), tot, out=np.zeros_like(tot), where=hit)
        for row_hit, row_x in zip(hit, xs):
            out.append(np.sort(row_x[row_hit]))
    return out


def inside_grid(
    mesh: trimesh.Trimesh, xs: np.ndarray, ys: np.ndarray, zs: np.ndarray, label: str
) -> np.ndarray:
    """Boolean [nx, ny, nz] mask of grid nodes inside the mesh (ray parity along x)."""
    yy, zz = np.meshgrid(ys, zs, indexing="ij")
    crossings = x_crossings(mesh, yy.ravel(), zz.ravel())
    mask = np.zeros((len(ys) * len(zs), len(xs)), dtype=bool)
    for j, cx in enumerate(crossings):
        if cx.size % 2:
            # The line grazed an edge or vertex exactly: retry it nudged by a tiny irrational shift.
            nudge = 1e-6 * float(np.ptp(mesh.bounds, axis=0).max())
            line_y = yy.ravel()[j : j + 1] + 0.7548776662 * nudge
            line_z = zz.ravel()[j : j + 1] + 0.5698402910 * nudge
            cx = x_crossings(mesh, line_y, line_z)[0]
        if cx.size % 2:
            raise ValueError(
                f"mesh {label!r}: a ray at y={yy.ravel()[j]:.6g}, z={zz.ravel()[j]:.6g} crosses "
                f"the surface {cx.size} times (odd); the surface is self-intersecting or open"
            )
        if cx.size:
            # A node is inside when an odd number of crossings lie to its left.
            mask[j] = np.searchsorted(cx, xs) % 2 == 1
    return mask.reshape(len(ys), len(zs), len(xs)).transpose(2, 0, 1)


def surface_distance(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Unsigned distance [p] from points [p, 3] to the mesh surface (exact, per triangle)."""
    if len(points) == 0:
        return np.zeros(0)
    _, dist, _ = trimesh.proximity.closest_point(mesh, points)
    return np.asarray(dist, dtype=np.float64)


def mesh_hash(mesh: trimesh.Trimesh) -> str:
    """SHA-256 of the mesh geometry (vertices float64, faces int64), hex digest."""
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return digest.hexdigest()
