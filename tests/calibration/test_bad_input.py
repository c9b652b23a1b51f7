"""Bad input fails before any compute, with the row and column named."""

import numpy as np
import pytest

from calibration import Design, Desirability, align_results, fit_rsm, paper, read_table

DESIGN = "run,x1,x2,x3\n1,-1,-1,0\n2,1,-1,0\n3,-1,1,0\n4,1,1,0\n5,0,0,0\n"


def test_missing_runs():
    d = Design.from_table(read_table(DESIGN))
    res = read_table("run,t_d\n1,4.0\n2,4.1\n4,4.2\n5,4.3\n")
    with pytest.raises(ValueError, match=r"column 'run'.*without results: 3"):
        align_results(d.runs, res)


def test_nan_response():
    d = Design.from_table(read_table(DESIGN))
    res = read_table("run,t_d,m_h\n1,4.0,40\n2,4.1,nan\n3,4.2,41\n4,4.2,41\n5,4.3,42\n",
                     allow_empty=True)
    with pytest.raises(ValueError, match=r"row 2, run 2\), column 'm_h': response is NaN"):
        align_results(d.runs, res)
    with pytest.raises(ValueError, match=r"line 3 \(row 2\), column 'm_h': missing or NaN"):
        read_table("run,t_d,m_h\n1,4.0,40\n2,4.1,\n")


def test_mismatched_run_ids():
    d = Design.from_table(read_table(DESIGN))
    res = read_table("run,t_d\n1,4.0\n2,4.1\n3,4.2\n4,4.2\n5,4.3\n9,4.4\n")
    with pytest.raises(ValueError, match=r"row 6\), column 'run': run id 9 is not in the design"):
        align_results(d.runs, res)


def test_factor_outside_levels():
    lv = paper.levels("mixture")
    phys = "run,x11,x12,x13\n1,0.1,0.0,0.5\n2,0.9,0.95,0.5\n"
    with pytest.raises(ValueError, match=r"row 2, column 'x12' \(mu_r_PS\): value 0.95 is "
                                         r"outside its levels \[0, 0.9\]"):
        Design.from_table(read_table(phys), levels=lv, physical=True)
    coded = "run,x11,x12,x13\n1,0,0,0\n2,0,0,1.5\n"
    with pytest.raises(ValueError, match=r"row 2, column 'x13'"):
        Design.from_table(read_table(coded), levels=lv)


@pytest.mark.parametrize("target", [0.0, -1.0, None])
def test_non_positive_target_for_relative_deviation(target):
    with pytest.raises(ValueError, match=r"'MSE', column 'target': .*positive target"):
        Desirability("MSE", kind="target", target=target)
    with pytest.raises(ValueError, match=r"kpi entry 2: .*'m_h', column 'target'"):
        Desirability.from_mapping(dict(name="m_h", target=target), row=2)


def test_singular_design_names_the_terms():
    x = np.array([[-1, 0], [1, 0], [0, 0], [-1, 0], [1, 0]], dtype=float)  # x2 never varies
    with pytest.raises(ValueError, match=r"singular design: column 'x2' is identically zero"):
        fit_rsm(x, np.arange(5.0), terms=["x1", "x2"])
    x = np.array([[-1, -1], [1, 1], [0, 0], [-1, -1], [1, 1]], dtype=float)  # x2 == x1
    with pytest.raises(ValueError, match=r"singular design: column\(s\) 'x2'"):
        fit_rsm(x, np.arange(5.0), terms=["x1", "x2"])


def test_nan_factor_and_non_positive_response_for_transform():
    x = np.array([[0.0], [np.nan], [1.0]])
    with pytest.raises(ValueError, match=r"row 2, column 'x1': NaN factor"):
        fit_rsm(x, np.ones(3), terms="linear")
    x = np.array([[-1.0], [0.0], [1.0], [0.0]])
    with pytest.raises(ValueError, match=r"row 2, column 'MSE': log transform needs positive"):
        fit_rsm(x, np.array([1.0, 0.0, 2.0, 1.0]), terms="linear", response="MSE",
                transform="log")
