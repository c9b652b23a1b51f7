"""The ``tiny`` scenario end to end: KPIs for pellet, sinter and mixture, trends, seeds.

Two batches (two compiled configurations): the pellets (two drop heights, two seeds, and a
twin of one member) and the clumps (sinter and mixture).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments.api import expand_runs, run_batch
from experiments.scenario import resolve
from jaxdem.driver.status import Status

H_LOW, H_HIGH = 0.15, 0.45


@pytest.fixture(scope="module")
def tiny():
    return resolve("tiny")


@pytest.fixture(scope="module")
def pellets(tiny):
    runs = (expand_runs(tiny, "pellet", H_LOW, None, [1, 1, 2])
            + expand_runs(tiny, "pellet", H_HIGH, None, [1, 2]))
    return run_batch(tiny, runs, progress=False, end_time=0.9)


@pytest.fixture(scope="module")
def clumps(tiny):
    runs = (expand_runs(tiny, "sinter", H_LOW, None, [1])
            + expand_runs(tiny, "mixture", H_LOW, None, [1]))
    return run_batch(tiny, runs, progress=False, end_time=0.8)


def _sensible(r, rho_p):
    k = r.kpis
    assert r.status == Status.OK, r.message
    for name in ("t_d", "t_d_mass", "m_h", "H_c", "phi_h", "V_h", "rho_b"):
        assert math.isfinite(getattr(k, name)), name
    total = r.snapshot.masses.sum()
    assert 0.05 < k.t_d < 0.6  # the tiny hopper empties in a few tenths of a second
    assert k.t_d_mass <= k.t_d + 0.011
    assert k.stuck_mass == 0.0
    assert 0.2 * total < k.m_h <= total
    assert 0.01 < k.H_c < 0.1  # below the window top
    assert np.all(k.contour.height >= 0) and k.contour.height.max() < 0.1
    assert 0.3 < k.phi_h < 0.7
    assert k.rho_b == pytest.approx(k.m_h / k.V_h)
    assert k.rho_b < rho_p


def test_pellet_kpis_are_finite_and_sensible(pellets):
    for r in pellets:
        _sensible(r, 3602.0)
        assert r.n_particles == r.n_spheres and r.steps > 0 and r.wall_seconds > 0


def test_sinter_and_mixture_kpis_are_finite_and_sensible(clumps):
    sinter, mixture = clumps
    _sensible(sinter, 3449.0)
    _sensible(mixture, 3602.0)
    assert sinter.n_spheres == 10 * sinter.n_particles
    assert sinter.n_particles < mixture.n_particles < mixture.n_spheres


def test_heap_mass_falls_as_H_rises(pellets):
    low = np.mean([r.kpis.m_h / r.snapshot.masses.sum() for r in pellets if r.H == H_LOW])
    high = np.mean([r.kpis.m_h / r.snapshot.masses.sum() for r in pellets if r.H == H_HIGH])
    assert high < low


def test_replicates_differ_only_by_seed_and_a_seed_repeats_exactly(pellets):
    a, twin, other = pellets[:3]
    assert a.params == twin.params == other.params and a.H == twin.H == other.H
    assert np.array_equal(a.series["max_z"], twin.series["max_z"])
    assert np.array_equal(a.snapshot.positions, twin.snapshot.positions)
    assert a.kpis.scalars() == twin.kpis.scalars()
    assert not np.array_equal(a.snapshot.positions[:10], other.snapshot.positions[:10])
    assert a.kpis.m_h != other.kpis.m_h or a.kpis.H_c != other.kpis.H_c
