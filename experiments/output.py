"""The experiment's files: HDF5 (settings, series, final state, KPIs per member), an XDMF reader
file for ParaView, a front-view PNG and the heap's alpha shape (STL) per member."""

from __future__ import annotations

import json
from pathlib import Path


def write_hdf5(path, scn, results) -> Path:
    """Settings, series, final state and KPIs of every member (groups /members/<k>)."""
    import h5py

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as f:
        f.attrs["scenario"] = scn.name
        f.attrs["scenario_toml"] = scn.path.read_text() if scn.path else ""
        for k, r in enumerate(results):
            g = f.create_group(f"members/{k}")
            for key in ("material", "H", "seed", "message", "n_particles", "n_spheres",
                        "steps", "wall_seconds", "m_on_plate"):
                g.attrs[key] = getattr(r, key)
            g.attrs["status"], g.attrs["status_code"] = r.status.label, int(r.status)
            g.attrs["params"] = json.dumps(r.params)
            g.attrs["fill"] = json.dumps(r.fill)
            for key, v in r.series.items():
                g[f"series/{key}"] = v
            s = r.snapshot
            for key in ("positions", "velocities", "masses", "sphere_centres", "sphere_radii",
                        "sphere_body"):
                g[f"final/{key}"] = getattr(s, key)
            if r.kpis is not None:
                kg = g.create_group("kpis")
                for key, v in r.kpis.scalars().items():
                    kg.attrs[key] = v
                kg["contour_x"] = r.kpis.contour.x
                kg["contour_height"] = r.kpis.contour.height
    return path


def write_xdmf(path, h5_path, results) -> Path:
    """ParaView reader file: one point grid (sphere centres, radius) per member."""
    from jaxdem.output.io import write_points_xdmf

    return Path(write_points_xdmf(str(path), str(h5_path), [
        (f"member{k}", r.snapshot.sphere_radii.shape[0], f"/members/{k}/final/sphere_centres",
         f"/members/{k}/final/sphere_radii") for k, r in enumerate(results)]))


def write_front_png(path, scn, r) -> Path:
    """Front view (x-z) of one member: spheres near the plate, heap contour, rig outline."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    b = scn.rig.bench
    s = r.snapshot
    c, rad = s.sphere_centres, s.sphere_radii
    near = (c[:, 2] > b.floor_z - 0.05) & (c[:, 2] < b.window_height * 1.5)
    fig, ax = plt.subplots(figsize=(8, 4), dpi=120)
    ax.add_collection(PatchCollection([Circle((x, z), q) for (x, _, z), q in
                                       zip(c[near], rad[near])], facecolor="0.45",
                                      edgecolor="none"))
    ax.plot(b.plate_x, [0, 0], "k-", lw=2, label="plate")
    for x in b.window_x:
        ax.axvline(x, color="tab:brown", lw=1)
    if r.kpis is not None:
        ax.plot(r.kpis.contour.x, r.kpis.contour.height, "r-", lw=1.5,
                label=f"contour, H_c = {r.kpis.H_c:.4g} m")
    x0, x1 = b.window_x[0] - 0.1 * b.window_height, b.window_x[1] + 0.1 * b.window_height
    ax.set(xlim=(x0, x1), ylim=(b.floor_z, 1.5 * b.window_height), aspect="equal",
           xlabel="x [m]", ylabel="z [m]",
           title=f"{scn.name} {r.material} H = {r.H:g} m seed {r.seed}: {r.message}")
    ax.legend(loc="upper right", fontsize=8)
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def write_outputs(out, scn, results) -> list[Path]:
    out = Path(out)
    files = [write_hdf5(out, scn, results)]
    files.append(write_xdmf(out.with_suffix(".xdmf"), out, results))
    for k, r in enumerate(results):
        files.append(write_front_png(out.with_name(f"{out.stem}_m{k}.png"), scn, r))
        if r.kpis is not None and r.kpis.heap_shape is not None:
            stl = out.with_name(f"{out.stem}_m{k}.stl")
            r.kpis.heap_shape.export_stl(str(stl))
            files.append(stl)
    return files
