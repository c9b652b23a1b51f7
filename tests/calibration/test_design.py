"""Designs against the paper's Tables B.1/B.2 and the Box-Behnken / CCD / LHS definitions."""

import itertools

import numpy as np
import pytest

from calibration import Design, box_behnken, central_composite, latin_hypercube, ols, paper
from calibration.terms import full_quadratic, model_matrix


@pytest.mark.parametrize(
    "k,table", [(5, "bbd_design_table_b1.csv"), (3, "bbd_design_table_b2.csv")])
def test_box_behnken_reproduces_paper_tables_run_by_run(k, table):
    ref = paper.table(table, allow_empty=False)
    d = box_behnken(k)  # default: k centre points, as the paper
    assert d.n_runs == len(ref)
    np.testing.assert_array_equal(d.runs, ref.col("run"))
    np.testing.assert_array_equal(d.x, ref.data[:, 1:])


@pytest.mark.parametrize("k,n_edge", [(3, 12), (4, 24), (5, 40), (6, 48), (7, 56)])
def test_box_behnken_structure(k, n_edge):
    d = box_behnken(k, n_center=2)
    assert d.n_runs == n_edge + 2
    edge = d.x[:n_edge]
    # Each edge run sets 2 (k <= 5) or 3 (k = 6, 7) factors to +-1 and the rest to 0.
    assert set(np.count_nonzero(edge, axis=1)) == {2 if k <= 5 else 3}
    # Every factor is balanced: as many -1 as +1.
    np.testing.assert_array_equal((edge == 1).sum(0), (edge == -1).sum(0))
    # The full quadratic is estimable.
    ols(model_matrix(d.x, full_quadratic(k)), np.arange(d.n_runs, dtype=float))


def test_box_behnken_7_uses_a_balanced_incomplete_block_design():
    edge = box_behnken(7, n_center=0).x
    for i, j in itertools.combinations(range(7), 2):
        both = np.count_nonzero(edge[:, i] * edge[:, j])
        assert both == 8, (i, j)  # each pair shares exactly one block (a 2^3 factorial)


def test_randomised_order_is_a_seeded_permutation():
    d = box_behnken(5)
    a, b, c = d.randomised(1), d.randomised(1), d.randomised(2)
    np.testing.assert_array_equal(a.runs, b.runs)
    assert not np.array_equal(a.runs, c.runs)
    assert sorted(a.runs) == list(d.runs)
    np.testing.assert_array_equal(a.x, d.x[a.runs - 1])  # run ids travel with their points
    runs, rep = d.replicated(3)
    assert runs.size == 135 and set(rep) == {1, 2, 3}


def test_coded_physical_conversion_from_table3():
    lv = paper.levels("sinter")
    assert lv.names == ["x6", "x7", "x8", "x9", "x10"]
    np.testing.assert_allclose(lv.to_physical([-1, 0, 1, -1, 1]), [0.1, 0.45, 0.9, 0.0, 0.9])
    p = paper.table9_point("sinter")  # 0.5, 0.06, 0.49, 0.09, 0.54
    np.testing.assert_allclose(lv.to_coded(p)[0], [0, -0.39 / 0.45, -0.025, -0.8, 0.1])
    np.testing.assert_allclose(lv.to_physical(lv.to_coded(p)), p[None])
    phys = box_behnken(5).physical(lv)
    assert set(np.unique(phys[:, 1])) == {0.0, 0.45, 0.9}


def test_central_composite_and_latin_hypercube():
    d = central_composite(3, n_center=6)
    assert d.n_runs == 8 + 6 + 6
    assert np.isclose(d.bound, 8 ** 0.25) and np.isclose(np.abs(d.x).max(), 8 ** 0.25)
    face = central_composite(2, alpha="face")
    assert np.abs(face.x).max() == 1.0
    lhs = latin_hypercube(4, 20, seed=3)
    assert lhs.x.shape == (20, 4) and np.all(np.abs(lhs.x) <= 1)
    strata = np.floor((lhs.x + 1) / 2 * 20).astype(int)
    for c in range(4):  # one point in each of the 20 strata of every factor
        assert sorted(strata[:, c]) == list(range(20))


def test_design_csv_round_trip():
    from calibration import read_table

    d = box_behnken(3)
    back = Design.from_table(read_table(d.to_csv()))
    np.testing.assert_array_equal(back.x, d.x)
