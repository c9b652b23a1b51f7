"""The poured meshed bin of ``benchmarks.traffic`` (case ``bin8k_pour``) for LIGGGHTS: its six
meshes as ASCII STL and its lattice fill as a data file, the same triangles and centres.

usage: python make_bin.py OUTDIR
writes OUTDIR/meshes/{wall_xlo,wall_xhi,wall_ylo,wall_yhi,floor,valve}.stl, OUTDIR/bin.data
"""
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))

from benchmarks.liggghts.make_meshes import write_data, write_stl
from benchmarks.traffic import BIN_POUR, bin_positions, bin_walls


def main(out: str) -> None:
    import trimesh

    mdir = os.path.join(out, "meshes")
    os.makedirs(mdir, exist_ok=True)
    for wall in bin_walls(mdir, BIN_POUR["height"]):
        mesh = trimesh.load(wall.mesh, process=False)
        n = write_stl(os.path.join(mdir, f"{wall.name}.stl"), list(mesh.triangles))
        print(f"meshes/{wall.name}.stl: {n} triangles")
    pos = bin_positions(gap=BIN_POUR["gap"], height=BIN_POUR["height"])
    write_data(os.path.join(out, "bin.data"), np.full(len(pos), 0.008), pos,
               box="-0.10 0.10 xlo xhi\n-0.10 0.10 ylo yhi\n-0.05 0.50 zlo zhi")
    print(f"bin.data: {len(pos)} spheres, top centre z = {pos[:, 2].max():.4f}")


if __name__ == "__main__":
    main(sys.argv[1])
