"""Triangle-mesh walls: specification, primitives, and preparation for the kernel.

A wall is a triangle mesh (trimesh) of one material that can translate with a prescribed
velocity and can be removed at a given time (a valve). Walls with the same motion form a
group; each group gets its own static triangle grid (``wallgrid``) in its own moving frame.

Preparation computes, per triangle, the global vertex ids (so contacts on a shared edge or
vertex are counted once, see ``wall_contacts``) and a patch id: triangles joined across edges
whose dihedral angle is below ``smooth_angle_deg`` form one smooth patch, and wall contact
history is keyed by patch so a sphere rolling across a tessellated plane keeps its history.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import trimesh
from scipy.sparse.csgraph import connected_components


@dataclass
class Wall:
    """One wall. ``mesh`` is a trimesh mesh or a path to an STL/OBJ/PLY file."""

    name: str
    mesh: trimesh.Trimesh | str
    material: str
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    move_from: float = 0.0
    move_until: float = math.inf
    remove_at: float = math.inf
    source: str = field(default="", repr=False)

    def load(self) -> trimesh.Trimesh:
        if isinstance(self.mesh, trimesh.Trimesh):
            return self.mesh
        path = os.fspath(self.mesh)
        if not os.path.exists(path):
            raise ValueError(f"walls[{self.name!r}].mesh: file not found: {path!r}")
        mesh = trimesh.load(path, force="mesh")
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise ValueError(f"walls[{self.name!r}].mesh: {path!r} holds no triangles")
        return mesh

    def motion_key(self) -> tuple:
        return (tuple(float(v) for v in self.velocity), float(self.move_from),
                float(self.move_until), float(self.remove_at))


@dataclass
class PreparedWalls:
    """Host arrays for all triangles of all walls (T triangles, V vertices, G groups)."""

    triangles: np.ndarray  # [T, 3, 3] vertex positions at t = 0
    tri_verts: np.ndarray  # [T, 3] global vertex ids
    tri_group: np.ndarray  # [T]
    tri_material: np.ndarray  # [T] material index
    tri_patch: np.ndarray  # [T] smooth-patch id (global)
    tri_wall: np.ndarray  # [T] index of the wall it came from
    group_velocity: np.ndarray  # [G, 3]
    group_move_from: np.ndarray  # [G]
    group_move_until: np.ndarray  # [G]
    group_remove_at: np.ndarray  # [G]
    wall_names: list[str]


def smooth_patches(mesh: trimesh.Trimesh, smooth_angle_deg: float) -> np.ndarray:
    """[F] patch label: faces joined across edges bent by less than the angle."""
    n = len(mesh.faces)
    adj = mesh.face_adjacency
    if len(adj) == 0:
        return np.arange(n)
    keep = mesh.face_adjacency_angles < np.radians(smooth_angle_deg)
    a = adj[keep]
    graph = sp.coo_matrix((np.ones(len(a)), (a[:, 0], a[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def check_mesh(mesh: trimesh.Trimesh, key: str) -> None:
    areas = mesh.area_faces
    scale = max(float(mesh.scale), 1e-12)
    bad = np.flatnonzero(~(areas > 1e-12 * scale * scale))
    if len(bad):
        raise ValueError(
            f"{key}: {len(bad)} degenerate triangle(s) (zero area), first index {bad[0]}")
    if not np.all(np.isfinite(mesh.vertices)):
        raise ValueError(f"{key}: non-finite vertex coordinates")


def check_motion(w: Wall, key: str) -> None:
    if not np.all(np.isfinite(w.velocity)) or len(w.velocity) != 3:
        raise ValueError(f"{key}.velocity must be 3 finite numbers, got {w.velocity!r}")
    if not w.remove_at > 0:
        raise ValueError(f"{key}.remove_at must be > 0, got {w.remove_at!r}")


def prepare_walls(walls: list[Wall], material_index: dict[str, int],
                  smooth_angle_deg: float = 5.0) -> PreparedWalls:
    """Validate walls and pack their triangles into host arrays."""
    names = [w.name for w in walls]
    if len(set(names)) != len(names):
        raise ValueError(f"walls: duplicate wall names in {names!r}")
    groups: dict[tuple, int] = {}
    tris, verts, grp, mat, patch, widx = [], [], [], [], [], []
    v_off = p_off = 0
    for k, w in enumerate(walls):
        key = f"walls[{w.name!r}]"
        if w.material not in material_index:
            raise ValueError(f"{key}.material: unknown material {w.material!r}")
        check_motion(w, key)
        mesh = w.load().copy()
        mesh.merge_vertices()
        check_mesh(mesh, f"{key}.mesh")
        g = groups.setdefault(w.motion_key(), len(groups))
        labels = smooth_patches(mesh, smooth_angle_deg)
        tris.append(np.asarray(mesh.triangles, float))
        verts.append(np.asarray(mesh.faces) + v_off)
        grp.append(np.full(len(mesh.faces), g))
        mat.append(np.full(len(mesh.faces), material_index[w.material]))
        patch.append(labels + p_off)
        widx.append(np.full(len(mesh.faces), k))
        v_off += len(mesh.vertices)
        p_off += int(labels.max()) + 1
    motions = sorted(groups, key=groups.get)
    def cat(xs, shape, dt):
        return (np.concatenate(xs) if xs else np.zeros(shape, dt))
    return PreparedWalls(
        triangles=cat(tris, (0, 3, 3), float),
        tri_verts=cat(verts, (0, 3), np.int64).astype(np.int32),
        tri_group=cat(grp, (0,), np.int64).astype(np.int32),
        tri_material=cat(mat, (0,), np.int64).astype(np.int32),
        tri_patch=cat(patch, (0,), np.int64).astype(np.int32),
        tri_wall=cat(widx, (0,), np.int64).astype(np.int32),
        group_velocity=np.array([m[0] for m in motions], float).reshape(-1, 3),
        group_move_from=np.array([m[1] for m in motions], float),
        group_move_until=np.array([m[2] for m in motions], float),
        group_remove_at=np.array([m[3] for m in motions], float),
        wall_names=names,
    )
