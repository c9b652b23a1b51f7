"""The traffic benchmark's machinery (``benchmarks.traffic``) on a tiny settling bed: every
stage compiles, its cost analysis gives positive bytes and flops per sphere, and the stages
of the step add up to the whole step within the stated tolerance."""

from __future__ import annotations

import math

from benchmarks import traffic

# integration + forces + bookkeeping, each compiled alone (state donated), against the whole
# step: each stage program reads the state it needs and writes what it makes, which the fused
# step partly does not (measured: 1.006 here; 1.11-1.15 before the state was donated, when
# a stage's pass-through buffers were counted as copies)
STAGE_SUM_TOLERANCE = 0.05


def test_tiny_bed_stages_add_up_to_the_step():
    from benchmarks.throughput import bed_case
    from jaxdem.driver.run import Simulation

    sim = Simulation(*bed_case(200, 1))
    # the stages the sum and the amortised figure need (the others compile the same way)
    only = ("forces", "integration", "bookkeeping", "step", "rebuild")
    out = traffic.measure(sim, 0, run=False, time_stages=False, only=only, chunk=False)
    out = {**out, **traffic.summarise(out, rebuild_fraction=0.02)}
    assert out["n_spheres"] == 200 and out["batch"] == 1
    for name in only:
        st = out["stages"][name]
        assert st["bytes_per_sphere"] > 0 and st["flops_per_sphere"] > 0, (name, st)
    for key in ("bytes_per_sphere_step", "forces_bytes_per_sphere_step",
                "rebuild_bytes_per_sphere", "flops_per_sphere_step", "step_bytes_per_sphere_step",
                "h100_bound_sphere_steps_per_s"):
        assert math.isfinite(out[key]) and out[key] > 0, (key, out[key])
    assert abs(out["stage_sum_ratio"] - 1.0) <= STAGE_SUM_TOLERANCE, out["stage_sum_ratio"]
    # the forces stage is most of the step, and a rebuild moves more than a step
    assert out["forces_bytes_per_sphere_step"] < out["step_bytes_per_sphere_step"]
    assert out["rebuild_added_bytes_per_sphere"] > out["step_bytes_per_sphere_step"]
    # amortised: the step plus the rebuild fraction of what a rebuild adds (without the
    # step_rebuild program, the rebuild alone)
    assert math.isclose(out["bytes_per_sphere_step"], out["step_bytes_per_sphere_step"]
                        + 0.02 * out["rebuild_added_bytes_per_sphere"], rel_tol=1e-9)
    bufs = out["buffers"]
    assert set(bufs) >= {"pairs", "contacts", "wall_rows", "wall_slots"}
    assert all(need <= size for need, size in (bufs[k] for k in ("pairs", "contacts")))


def test_the_stored_b1_state_is_b1_discharging():
    """``b1_dense`` (the GPU check's dense case) builds B1 from a stored state: it must fit
    B1's layout and be the discharging hopper, about one touching pair per sphere, not a
    loose fill."""
    import numpy as np
    from scipy.spatial import cKDTree

    model, body, _ = traffic.b1_dense_build()
    assert abs(float(body["t"][0]) - 0.9) < 1e-4 and int(body["step"][0]) == 90000
    pos = np.asarray(body["pos"])[0]
    radius = np.asarray(model.particles.radius)[0]
    pairs = cKDTree(pos).query_pairs(2 * radius.max(), output_type="ndarray")
    touching = np.linalg.norm(pos[pairs[:, 0]] - pos[pairs[:, 1]], axis=1) < radius[
        pairs[:, 0]] + radius[pairs[:, 1]]
    assert 0.7 * len(pos) < touching.sum() < 2 * len(pos), touching.sum()
    # the valve is gone and the hopper is emptying: spheres below the outlet (z = 0.60 m)
    assert (pos[:, 2] < 0.6).sum() > 100
