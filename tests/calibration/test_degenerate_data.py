"""Degenerate data is refused or reported as such: a constant response, repeated result rows,
lack of fit without pure-error variance."""

import json

import numpy as np
import pytest

from calibration import box_behnken, fit_rsm, paper, workflow
from calibration.tables import align_results, read_table
from jaxdem.cli import main


@pytest.mark.parametrize("select", [None, "stepwise", "backward", "aicc"])
@pytest.mark.parametrize("transform", ["none", "boxcox", "log"])
def test_constant_response_is_refused_naming_the_kpi(select, transform):
    x = box_behnken(3).x
    with pytest.raises(ValueError, match=r"response 'H_c': all 15 values equal 0.2; a constant"):
        fit_rsm(x, np.full(15, 0.2), response="H_c", select=select, transform=transform)


def test_constant_kpi_on_the_command_line(tmp_path, capsys):
    res = tmp_path / "r.csv"
    res.write_text("run,t_d,H_c\n" + "".join(f"{r},{4 + 0.01 * r},0.2\n" for r in range(1, 16)))
    rc = main(["rsm", "fit", "--design", str(paper.data_path("bbd_design_table_b2.csv")),
               "--results", str(res), "--transform", "boxcox"])
    assert rc == 2
    assert "response 'H_c': all 15 values equal 0.2" in capsys.readouterr().err


DESIGN = "run,x1,x2,x3\n1,-1,-1,0\n2,1,-1,0\n3,-1,1,0\n4,1,1,0\n5,0,0,0\n"


def test_repeated_run_without_replicate_column_is_refused():
    runs = read_table(DESIGN).col("run")
    res = read_table("run,t_d\n1,4.0\n2,4.1\n3,4.2\n4,4.2\n5,4.3\n2,4.4\n")
    with pytest.raises(ValueError, match=r"run 2 \(no 'replicate' column, so one row per run\) "
                                         r"appears twice, rows 2 \(line 3\) and 6 \(line 7\)"):
        align_results(runs, res)


def test_repeated_run_and_replicate_pair_is_refused():
    runs = read_table(DESIGN).col("run")
    rows = "".join(f"{r},{k},4.{r}{k}\n" for r in range(1, 6) for k in (1, 2))
    ok = align_results(runs, read_table("run,replicate,t_d\n" + rows))
    assert ok.run_index.tolist() == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]
    res = read_table("run,replicate,t_d\n" + rows + "4,2,4.5\n")
    with pytest.raises(ValueError, match=r"run 4, replicate 2 appears twice, rows 8 \(line 9\) "
                                         r"and 11 \(line 12\)"):
        align_results(runs, res)


def test_lack_of_fit_without_pure_error_variance_is_not_testable():
    cfg = workflow.load_step("mixture")
    m = workflow.fit_step(cfg, terms="paper", kpis=["MSE"])["MSE"]
    lof = m.lack_of_fit()
    assert lof["pe_df"] == 2 and lof["pe_ss"] == 0.0 and lof["df"] > 0
    assert not lof["testable"] and np.isnan(lof["p"])
    assert m.to_dict()["lack_of_fit_p"] is None
    assert "Lack-of-fit p: not testable" in m.summary()
    json.dumps(m.to_dict(), allow_nan=False)


def test_lack_of_fit_of_an_exact_model_is_not_testable():
    x = box_behnken(3).x
    m = fit_rsm(x, 1 + x[:, 0], terms="linear")
    assert m.fit.sse < 1e-20
    assert not m.lack_of_fit()["testable"]
    assert "Lack-of-fit p: not testable" in m.summary()
    # with real pure error the test is made as before
    rng = np.random.default_rng(0)
    m = fit_rsm(x, 1 + x[:, 0] + rng.normal(0, 0.1, 15), terms="linear")
    assert m.lack_of_fit()["testable"] and 0 < m.lack_of_fit()["p"] < 1
