"""Write the B1 (mini hopper) wall meshes as ASCII STL files and a random
initial packing as a LIGGGHTS data file.

Geometry follows /work/shared/benchmarks/B1_mini_hopper.md (SI units, z up).

usage:  python make_meshes.py [--seed N] [--outdir DIR]
writes: meshes/{hopper,valve,plate,windows,floor}.stl  and  init_seed<N>.data
"""
from __future__ import annotations

import argparse
import os

import numpy as np
import trimesh


def quad(a, b, c, d):
    """Two triangles for the planar quad a-b-c-d (in order round the rim)."""
    return [(a, b, c), (a, c, d)]


def write_stl(path, tris):
    tris = np.asarray(tris, dtype=float)  # (n, 3, 3)
    verts = tris.reshape(-1, 3)
    faces = np.arange(len(verts)).reshape(-1, 3)
    mesh = trimesh.Trimesh(vertices=verts, faces=faces, process=False)
    text = mesh.export(file_type="stl_ascii")
    name = os.path.splitext(os.path.basename(path))[0]
    lines = text.strip().splitlines()
    lines[0] = f"solid {name}"
    lines[-1] = f"endsolid {name}"
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    return len(faces)


def hopper_tris():
    h = 0.10   # half-width of the bin
    o = 0.03   # half-width of the outlet
    z0, z1, z2 = 0.60, 0.70, 0.90
    tris = []
    # vertical bin walls x = +-h, y = +-h, z in [0.70, 0.90]
    for s in (-1.0, 1.0):
        tris += quad((s * h, -h, z1), (s * h, h, z1), (s * h, h, z2), (s * h, -h, z2))
        tris += quad((-h, s * h, z1), (h, s * h, z1), (h, s * h, z2), (-h, s * h, z2))
    # frustum: 0.20 m square at z=0.70 down to 0.06 m square outlet at z=0.60
    for s in (-1.0, 1.0):
        tris += quad((s * o, -o, z0), (s * o, o, z0), (s * h, h, z1), (s * h, -h, z1))
        tris += quad((-o, s * o, z0), (o, s * o, z0), (h, s * h, z1), (-h, s * h, z1))
    return tris


def valve_tris():
    o = 0.03
    return quad((-o, -o, 0.60), (o, -o, 0.60), (o, o, 0.60), (-o, o, 0.60))


def plate_tris():
    return quad((-0.125, -0.05, 0.0), (0.125, -0.05, 0.0), (0.125, 0.05, 0.0), (-0.125, 0.05, 0.0))


def windows_tris():
    tris = []
    for y in (-0.05, 0.05):
        tris += quad((-0.20, y, 0.0), (0.20, y, 0.0), (0.20, y, 0.25), (-0.20, y, 0.25))
    return tris


def floor_tris():
    return quad((-0.5, -0.5, -0.20), (0.5, -0.5, -0.20), (0.5, 0.5, -0.20), (-0.5, 0.5, -0.20))


def random_packing(seed, n_per=500, diams=(0.008, 0.010, 0.012),
                   lo=(-0.10, -0.10, 0.70), hi=(0.10, 0.10, 0.90), gap=1e-4):
    """Random sequential addition of non-overlapping spheres, wholly inside the
    vertical part of the bin (z in [0.70, 0.90], so every centre is above 0.62 m)."""
    rng = np.random.default_rng(seed)
    d = np.repeat(np.asarray(diams), n_per)
    d = d[np.argsort(-d, kind="stable")]  # place the big ones first
    pos = np.empty((len(d), 3))
    lo = np.asarray(lo)
    hi = np.asarray(hi)
    for i, di in enumerate(d):
        r = 0.5 * di
        for _ in range(100000):
            p = lo + r + gap + rng.random(3) * (hi - lo - 2 * (r + gap))
            if i == 0:
                break
            dist = np.linalg.norm(pos[:i] - p, axis=1)
            if np.all(dist > 0.5 * (d[:i] + di) + gap):
                break
        else:
            raise RuntimeError("packing failed")
        pos[i] = p
    perm = rng.permutation(len(d))
    return d[perm], pos[perm]


B1_BOX = "-0.55 0.55 xlo xhi\n-0.55 0.55 ylo yhi\n-0.30 1.00 zlo zhi"


def write_data(path, d, pos, rho=3602.0, box=B1_BOX):
    with open(path, "w") as f:
        f.write("initial packing (LIGGGHTS atom_style granular)\n\n")
        f.write(f"{len(d)} atoms\n2 atom types\n\n")
        f.write(f"{box}\n\n")
        f.write("Atoms\n\n")
        for i, (di, p) in enumerate(zip(d, pos), start=1):
            f.write(f"{i} 1 {di:.4f} {rho:.1f} {p[0]:.8f} {p[1]:.8f} {p[2]:.8f}\n")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--outdir", default=os.path.dirname(os.path.abspath(__file__)))
    a = ap.parse_args()
    mdir = os.path.join(a.outdir, "meshes")
    os.makedirs(mdir, exist_ok=True)
    for name, fn in [("hopper", hopper_tris), ("valve", valve_tris), ("plate", plate_tris),
                     ("windows", windows_tris), ("floor", floor_tris)]:
        n = write_stl(os.path.join(mdir, name + ".stl"), fn())
        print(f"meshes/{name}.stl: {n} triangles")
    d, pos = random_packing(a.seed)
    out = os.path.join(a.outdir, f"init_seed{a.seed}.data")
    write_data(out, d, pos)
    print(f"{out}: {len(d)} spheres, counts by diameter:",
          {float(k): int(v) for k, v in zip(*np.unique(d, return_counts=True))},
          f"min centre z = {pos[:, 2].min():.4f}")


if __name__ == "__main__":
    main()
