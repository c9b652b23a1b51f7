"""Walls: ``Wall`` and its preparation (``geometry``), the shipped primitives (``primitives``)
and the sphere-wall candidate rows and contacts (``contacts``).

Its names are resolved on first use (``jaxdem.lazy``).
"""

from __future__ import annotations

from jaxdem.lazy import exports

MODULES = ("geometry", "primitives", "contacts")
_WHERE = {
    "PreparedWalls": "geometry",
    "Wall": "geometry",
    "box": "primitives",
    "candidates_closest": "contacts",
    "check_mesh": "geometry",
    "closest": "contacts",
    "dominated": "contacts",
    "hopper": "primitives",
    "lookup_candidates": "contacts",
    "match_history": "contacts",
    "plate_x": "primitives",
    "plate_y": "primitives",
    "plate_z": "primitives",
    "prepare_walls": "geometry",
    "quad": "primitives",
    "rebuild_walls": "contacts",
    "shared_vertices": "contacts",
    "smooth_patches": "geometry",
    "square_frustum": "primitives",
    "tie_tolerances": "contacts",
    "wall_row_geometry": "contacts",
}

__getattr__, __all__ = exports(__name__, MODULES, _WHERE)
