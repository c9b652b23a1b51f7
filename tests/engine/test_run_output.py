"""`jaxdem run`: HDF5 + XDMF output, crash safety, and buffer growth without lost contacts."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import h5py
import numpy as np

from jaxdem.cli import main

TINY = os.path.join(os.path.dirname(__file__), "data", "tiny_box.toml")


def test_run_writes_hdf5_and_xdmf(tmp_path, capsys):
    out = str(tmp_path / "run.h5")
    assert main(["run", TINY, "-o", out, "--replicates", "2", "--json", "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["members"] == 2 and summary["failed_members"] == []
    assert summary["steps"] == 1500
    assert 0.0 < summary["dt_fraction_of_rayleigh"] < 0.3
    with h5py.File(out) as f:
        assert f.attrs["code_version"]
        assert json.loads(f.attrs["scenario"])["simulation"]["seed"] == 3
        t = f["snapshots/t"][:]
        np.testing.assert_allclose(t, [0.0, 0.01, 0.02, 0.03], atol=1e-9)
        pos = f["snapshots/sphere_pos"][:]
        assert pos.shape == (4, 2, 64, 3)
        # the spheres fell under gravity and stayed in the box
        assert np.all(pos[-1, ..., 2].mean(axis=1) < pos[0, ..., 2].mean(axis=1))
        assert np.all(np.abs(pos[-1, ..., :2]) < 0.05)
        assert f["series/max_z"].shape == (7, 2)
        # replicates differ by seed
        assert not np.allclose(pos[0, 0], pos[0, 1])
    tree = ET.parse(str(tmp_path / "run.xdmf"))
    grids = tree.getroot().findall(".//Grid[@GridType='Uniform']")
    assert len(grids) == 2 * 4
    assert "run.h5:/snapshots/sphere_pos" in ET.tostring(tree.getroot(), encoding="unicode")
    assert not os.path.exists(out + ".partial")


CRASH = """
import os, sys
from jaxdem.driver.runner import run_scenario
from jaxdem.setup.scenario import load_scenario
import jaxdem.output.io as io
orig = io.RunWriter.snapshot
count = [0]
def snapshot(self, snap):
    orig(self, snap)
    count[0] += 1
    if count[0] == 3:
        os._exit(17)  # die like a crash: no cleanup, no close
io.RunWriter.snapshot = snapshot
run_scenario(load_scenario(sys.argv[1]), 1, sys.argv[2], progress=False)
"""


def test_crash_keeps_every_snapshot_so_far(tmp_path):
    out = str(tmp_path / "crash.h5")
    proc = subprocess.run([sys.executable, "-c", CRASH, TINY, out], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 17, proc.stderr[-2000:]
    assert not os.path.exists(out)
    with h5py.File(out + ".partial") as f:
        assert f["snapshots/t"].shape == (3,)
        assert np.isfinite(f["snapshots/sphere_pos"][:]).all()


FREE = """
[simulation]
end_time = {end}
dt = 1.0e-3
force_dt = true
gravity = [0.0, 0.0, -9.81]
{extra}

[[materials]]
name = "glass"
density = 2500.0
youngs_modulus = 1.0e7
poisson_ratio = 0.25

[[interactions]]
materials = ["glass", "glass"]
restitution = 0.5
friction = 0.4

[[particles]]
material = "glass"
positions = [[0.0, 0.0, 0.1], [0.05, 0.0, 0.1]]
radii = [0.005, 0.008]
velocities = [[0.3, 0.0, 0.0], [0.0, -0.2, 0.0]]
angular_velocities = [[0.0, 20.0, 5.0], [-7.0, 0.0, 0.0]]

[output]
record_every = 0.01
snapshot_every = 0.01
series = ["max_z"]
"""


def _free(tmp_path, end=0.05, extra=""):
    path = tmp_path / "free.toml"
    path.write_text(FREE.format(end=end, extra=extra))
    return str(path)


def test_snapshots_hold_sphere_velocity_and_angular_velocity(tmp_path):
    # two free spheres in flight: the spin stays at its initial value (no torque), the
    # velocity is v0 + g t
    out = str(tmp_path / "free.h5")
    assert main(["run", _free(tmp_path), "-o", out, "--no-progress"]) == 0
    with h5py.File(out) as f:
        t = f["snapshots/t"][:]
        w, v = f["snapshots/sphere_angvel"][:], f["snapshots/sphere_vel"][:]
    assert w.shape == v.shape == (len(t), 1, 2, 3) and len(t) == 6
    np.testing.assert_allclose(w[:, 0], np.broadcast_to([[0, 20, 5], [-7, 0, 0]], (6, 2, 3)),
                               rtol=1e-5, atol=1e-5)
    v0 = np.array([[0.3, 0.0, 0.0], [0.0, -0.2, 0.0]])
    expected = v0[None] + np.array([0, 0, -9.81])[None, None] * t[:, None, None]
    np.testing.assert_allclose(v[:, 0], expected, atol=1e-5)
    root = ET.parse(str(tmp_path / "free.xdmf")).getroot()
    names = {a.get("Name") for a in root.iter("Attribute")}
    assert names == {"radius", "velocity", "angular_velocity"}


X64 = "import sys; from jaxdem.cli import main; sys.exit(main(sys.argv[1:]))"


def test_float64_scenario_runs_from_the_command(tmp_path):
    # a subprocess: the command turns x64 on for its whole process
    out = str(tmp_path / "x64.h5")
    extra = 'dtype = "float64"\ndomain = { lo = [-1, -1, -1], hi = [1, 1, 1] }'
    proc = subprocess.run([sys.executable, "-c", X64, "run", _free(tmp_path, 0.1, extra),
                           "-o", out, "--no-progress", "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    with h5py.File(out) as f:
        assert f.attrs["dtype"] == "float64"
        t, z = f["series/t"][:], f["series/max_z"][:, 0]
    assert z.dtype == np.float64
    # velocity Verlet is exact under constant gravity: only float64 rounding is left
    np.testing.assert_allclose(z, 0.1 - 0.5 * 9.81 * t**2, rtol=0, atol=1e-13)


def test_unwritable_output_fails_before_compute(tmp_path, capsys, forbid):
    import jaxdem.driver.runner

    forbid(jaxdem.driver.runner, "build")
    missing = str(tmp_path / "missing" / "x.h5")
    assert main(["run", TINY, "-o", missing, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"output {missing!r}: folder {str(tmp_path / 'missing')!r} does not exist" in err
    assert main(["run", TINY, "-o", str(tmp_path), "--no-progress"]) == 2
    assert f"output {str(tmp_path)!r} is a folder, not a file" in capsys.readouterr().err
