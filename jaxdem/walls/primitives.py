"""Wall meshes built in code: plates, boxes, square bins and frusta (trimesh meshes).

Quads are split into two triangles; ``divisions`` subdivides each quad into a regular grid so
that tessellation effects can be tested and large walls keep short triangles.
"""

from __future__ import annotations

import numpy as np
import trimesh


def _quad_grid(p0, p1, p2, p3, divisions: int = 1):
    """Vertices and faces of the quad p0-p1-p2-p3 (in order) as a divisions x divisions grid."""
    p0, p1, p2, p3 = (np.asarray(p, float) for p in (p0, p1, p2, p3))
    n = int(divisions)
    if n < 1:
        raise ValueError(f"divisions must be >= 1, got {divisions!r}")
    s, t = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1), indexing="ij")
    s, t = s[..., None], t[..., None]
    # bilinear map: (0,0)->p0, (1,0)->p1, (1,1)->p2, (0,1)->p3
    pts = (1 - s) * (1 - t) * p0 + s * (1 - t) * p1 + s * t * p2 + (1 - s) * t * p3
    verts = pts.reshape(-1, 3)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return verts, faces


def _join(parts) -> trimesh.Trimesh:
    verts, faces, off = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + off)
        off += len(v)
    mesh = trimesh.Trimesh(np.concatenate(verts), np.concatenate(faces), process=False)
    mesh.merge_vertices()
    return mesh


def quad(p0, p1, p2, p3, divisions: int = 1) -> trimesh.Trimesh:
    """A planar (or bilinear) quadrilateral wall through four corners in order."""
    return _join([_quad_grid(p0, p1, p2, p3, divisions)])


def plate_z(x_range, y_range, z: float, divisions: int = 1) -> trimesh.Trimesh:
    """A horizontal rectangle at height z."""
    (x0, x1), (y0, y1) = x_range, y_range
    return quad((x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z), divisions)


def plate_y(x_range, z_range, y: float, divisions: int = 1) -> trimesh.Trimesh:
    """A vertical rectangle in the plane of constant y (a window)."""
    (x0, x1), (z0, z1) = x_range, z_range
    return quad((x0, y, z0), (x1, y, z0), (x1, y, z1), (x0, y, z1), divisions)


def plate_x(y_range, z_range, x: float, divisions: int = 1) -> trimesh.Trimesh:
    """A vertical rectangle in the plane of constant x."""
    (y0, y1), (z0, z1) = y_range, z_range
    return quad((x, y0, z0), (x, y1, z0), (x, y1, z1), (x, y0, z1), divisions)


def square_frustum(half_bottom: float, half_top: float, z_bottom: float, z_top: float,
                   centre=(0.0, 0.0), divisions: int = 1) -> trimesh.Trimesh:
    """The four side walls of a square frustum (open at both ends); a tube if halves equal."""
    cx, cy = centre
    hb, ht = half_bottom, half_top
    corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    parts = []
    for k in range(4):
        (ax, ay), (bx, by) = corners[k], corners[(k + 1) % 4]
        parts.append(_quad_grid(
            (cx + ax * hb, cy + ay * hb, z_bottom), (cx + bx * hb, cy + by * hb, z_bottom),
            (cx + bx * ht, cy + by * ht, z_top), (cx + ax * ht, cy + ay * ht, z_top), divisions))
    return _join(parts)


def box(lo, hi, open_top: bool = True, divisions: int = 1) -> trimesh.Trimesh:
    """An axis-aligned box container (floor and four sides; lid unless open_top)."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    if not (x1 > x0 and y1 > y0 and z1 > z0):
        raise ValueError(f"box: hi {hi!r} must exceed lo {lo!r} in every coordinate")
    parts = [_quad_grid((x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0), divisions)]
    parts += [
        _quad_grid((x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1), divisions),
        _quad_grid((x1, y0, z0), (x1, y1, z0), (x1, y1, z1), (x1, y0, z1), divisions),
        _quad_grid((x1, y1, z0), (x0, y1, z0), (x0, y1, z1), (x1, y1, z1), divisions),
        _quad_grid((x0, y1, z0), (x0, y0, z0), (x0, y0, z1), (x0, y1, z1), divisions),
    ]
    if not open_top:
        parts.append(_quad_grid((x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1), divisions))
    return _join(parts)


def hopper(half_bin: float, half_outlet: float, z_outlet: float, z_transition: float,
           z_top: float, centre=(0.0, 0.0), divisions: int = 1) -> trimesh.Trimesh:
    """A square bin on a pyramidal frustum down to a square outlet, as one welded mesh."""
    cone = square_frustum(half_outlet, half_bin, z_outlet, z_transition, centre, divisions)
    tube = square_frustum(half_bin, half_bin, z_transition, z_top, centre, divisions)
    return _join([(cone.vertices, cone.faces), (tube.vertices, tube.faces)])
