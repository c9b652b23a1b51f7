"""Run output: HDF5 (h5py) with an XDMF sidecar so ParaView opens the spheres over time.

Layout of ``out.h5``::

    /                attrs: scenario (JSON), code_version, jax_version, device, dtype, dt
    /spheres/radius  [B, S]        /spheres/valid [B, S]   /spheres/body [B, S]
    /snapshots/t     [n]           /snapshots/sphere_pos [n, B, S, 3]   (appended)
    /snapshots/sphere_vel [n, B, S, 3]     /snapshots/sphere_angvel [n, B, S, 3]
                     world frame: the velocity of each sphere's centre, its body's angular
                     velocity (rad/s)
    /series/<name>   [m, B]        /series/t [m]
    /status          [B] codes, with attrs per failed member

The file is written as ``out.h5.partial`` and flushed after every snapshot, so a crash leaves
every snapshot so far readable; it is renamed to ``out.h5`` when the run ends.
"""

from __future__ import annotations

import json
import os
import tempfile

import h5py
import numpy as np

from jaxdem import __version__

SNAPSHOT_VECTORS = ("sphere_pos", "sphere_vel", "sphere_angvel")  # [B, S, 3] per snapshot
XDMF_VECTORS = {"sphere_vel": "velocity", "sphere_angvel": "angular_velocity"}


def check_writable(path: str, key: str = "output", parents: bool = False) -> None:
    """Raise ValueError now, before any compute, if the file ``path`` cannot be written (rather
    than after the run, in h5py). parents: missing folders will be created, so the nearest
    existing one must be writable."""
    full = os.path.abspath(path)
    if os.path.isdir(full):
        raise ValueError(f"{key} {path!r} is a folder, not a file")
    folder = os.path.dirname(full)
    while parents and not os.path.exists(folder):
        folder = os.path.dirname(folder)
    if not os.path.isdir(folder):
        raise ValueError(f"{key} {path!r}: folder {folder!r} does not exist")
    try:  # a real file, not os.access: read-only mounts and ACLs answer only to a write
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as err:
        raise ValueError(f"{key} {path!r}: cannot write in {folder!r} ({err.strerror})") from None
    if os.path.exists(full) and not os.access(full, os.W_OK):
        raise ValueError(f"{key} {path!r}: the file exists and is not writable")


class RunWriter:
    def __init__(self, path: str, meta: dict, radius, valid, body):
        self.path = path
        self.partial = path + ".partial"
        self.f = h5py.File(self.partial, "w")
        for k, v in meta.items():
            self.f.attrs[k] = v if isinstance(v, (int, float, str)) else json.dumps(v)
        self.f.attrs["code_version"] = __version__
        g = self.f.create_group("spheres")
        g["radius"], g["valid"], g["body"] = np.asarray(radius), np.asarray(valid), np.asarray(body)
        self.shape = np.asarray(radius).shape  # (B, S)
        s = self.f.create_group("snapshots")
        s.create_dataset("t", (0,), maxshape=(None,), dtype="f8")
        for name in SNAPSHOT_VECTORS:
            s.create_dataset(name, (0, *self.shape, 3), maxshape=(None, *self.shape, 3),
                             dtype="f4", chunks=(1, *self.shape, 3))

    def snapshot(self, snap: dict) -> None:
        s = self.f["snapshots"]
        n = s["t"].shape[0]
        s["t"].resize((n + 1,))
        s["t"][n] = snap["t"]
        for name in SNAPSHOT_VECTORS:
            s[name].resize((n + 1, *self.shape, 3))
            s[name][n] = snap[name]
        self.f.flush()

    def finish(self, times, series: dict, status, reports) -> str:
        g = self.f.create_group("series")
        g["t"] = np.asarray(times)
        for k, v in series.items():
            g[k] = np.asarray(v)
        self.f["status"] = np.asarray(status)
        for r in reports:
            self.f["status"].attrs[f"member_{r.member}"] = json.dumps(
                {"reason": r.reason, "step": r.step, "time": r.time, "particle": r.particle})
        self.f.close()
        os.replace(self.partial, self.path)
        write_xdmf(self.path)
        return self.path


def write_xdmf(h5_path: str) -> str:
    """XDMF sidecar: one Polyvertex grid per member and snapshot, with radius, velocity and
    angular velocity attributes (in ParaView: apply Glyph, sphere, scale by radius)."""
    with h5py.File(h5_path, "r") as f:
        times = f["snapshots/t"][:]
        n_mem, n_sph = f["spheres/radius"].shape
        vectors = [k for k in XDMF_VECTORS if k in f["snapshots"]]
    name = os.path.basename(h5_path)
    whole = f"{len(times)} {n_mem} {n_sph} 3"
    members = []
    for b in range(n_mem):
        steps = []
        for k, t in enumerate(times):
            slab = f"{k} {b} 0 0  1 1 1 1  1 1 {n_sph} 3"
            radius = _slab(f"{n_sph}", f"{b} 0  1 1  1 {n_sph}", "3 2",
                           _hdf(f"{n_mem} {n_sph}", 8, f"{name}:/spheres/radius"))
            attrs = [("radius", "Scalar", radius)] + [
                (XDMF_VECTORS[v], "Vector", _slab(f"{n_sph} 3", slab, "3 4",
                                                  _hdf(whole, 4, f"{name}:/snapshots/{v}")))
                for v in vectors]
            steps.append(points_grid(f"m{b}_t{k}", n_sph, _slab(
                f"{n_sph} 3", slab, "3 4", _hdf(whole, 4, f"{name}:/snapshots/sphere_pos")),
                attrs, time=float(t)))
        members.append(f'<Grid Name="member_{b}" GridType="Collection" '
                       f'CollectionType="Temporal">\n' + "\n".join(steps) + "\n</Grid>")
    return write_document(os.path.splitext(h5_path)[0] + ".xdmf", members)


def write_points_xdmf(path: str, h5_path: str, grids: list[tuple[str, int, str, str]]) -> str:
    """XDMF file of one point grid per (name, n, centres dataset [n, 3], radii dataset [n]) of
    the HDF5 file ``h5_path`` (float64), side by side (a spatial collection)."""
    h5 = os.path.basename(h5_path)
    body = [points_grid(name, n, _hdf(f"{n} 3", 8, f"{h5}:{centres}"),
                        [("radius", "Scalar", _hdf(f"{n}", 8, f"{h5}:{radii}"))])
            for name, n, centres, radii in grids]
    return write_document(str(path), ['<Grid Name="members" GridType="Collection" '
                                      'CollectionType="Spatial">', *body, "</Grid>"])


def _hdf(dims: str, precision: int, ref: str) -> str:
    return (f'<DataItem Dimensions="{dims}" NumberType="Float" Precision="{precision}" '
            f'Format="HDF">{ref}</DataItem>')


def _slab(dims: str, start_stride_count: str, shape: str, source: str) -> str:
    return (f'<DataItem ItemType="HyperSlab" Dimensions="{dims}" Type="HyperSlab">'
            f'<DataItem Dimensions="{shape}" Format="XML">{start_stride_count}</DataItem>'
            f"{source}</DataItem>")


def points_grid(name: str, n: int, geometry: str, attributes: list[tuple[str, str, str]],
                time: float | None = None) -> str:
    """One Polyvertex grid: ``geometry`` a DataItem of [n, 3] centres; ``attributes``
    (name, 'Scalar' or 'Vector', DataItem) per node."""
    t = f'<Time Value="{time:.9g}"/>' if time is not None else ""
    attrs = "".join(f'<Attribute Name="{a}" AttributeType="{kind}" Center="Node">{item}'
                    "</Attribute>" for a, kind, item in attributes)
    return (f'<Grid Name="{name}" GridType="Uniform">{t}<Topology TopologyType="Polyvertex" '
            f'NumberOfElements="{n}"/><Geometry GeometryType="XYZ">{geometry}</Geometry>'
            f"{attrs}</Grid>")


def write_document(path: str, grids: list[str]) -> str:
    """An XDMF 3 document holding ``grids`` in one domain, written to ``path``."""
    xml = ('<?xml version="1.0" ?>\n<Xdmf Version="3.0"><Domain>\n' + "\n".join(grids)
           + "\n</Domain></Xdmf>\n")
    with open(path, "w") as f:
        f.write(xml)
    return path
