"""Run output: HDF5 with an XDMF sidecar for ParaView (``io``).

Its names are resolved on first use (``jaxdem.lazy``).
"""

from __future__ import annotations

from jaxdem.lazy import exports

MODULES = ("io",)
_WHERE = {
    "RunWriter": "io",
    "check_writable": "io",
    "points_grid": "io",
    "write_document": "io",
    "write_points_xdmf": "io",
    "write_xdmf": "io",
}

__getattr__, __all__ = exports(__name__, MODULES, _WHERE)
