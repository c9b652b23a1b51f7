"""``jaxdem rsm fit`` inputs: per-KPI term sets, and bad transforms, levels and coded values
refused with a message instead of a traceback."""

import json

import pytest

from calibration import Design, paper, read_table
from jaxdem.cli import main

DESIGN = str(paper.data_path("bbd_design_table_b2.csv"))
RESULTS = str(paper.data_path("dem_results_table_c3.csv"))
MIXTURE = str(paper.data_path("mixture.toml"))
FACTORS = ["x11", "x12", "x13"]


def _fit(*extra):
    return main(["rsm", "fit", "--design", DESIGN, "--results", RESULTS, *extra])


def test_per_kpi_terms_write_the_papers_mixture_models(tmp_path, capsys):
    models = tmp_path / "models.json"
    sets = {k: paper.table7_terms("mixture", k, FACTORS) for k in ("t_d", "m_h")}
    args = [f"--terms={k}={','.join(v[1:])}" for k, v in sets.items()]
    assert _fit("--levels", MIXTURE, "--kpi", "t_d", "--kpi", "m_h", "--select", "none",
                *args, "--out", str(models), "--json") == 0
    doc = json.loads(capsys.readouterr().out)
    assert {m["response"]: m["terms"] for m in doc["models"]} == sets
    assert main(["rsm", "optimise", "--models", str(models), "--targets", MIXTURE,
                 "--json"]) == 0
    # the paper's per-KPI sets (the m_h set for both KPIs gives 0.2595)
    assert json.loads(capsys.readouterr().out)["D"] == pytest.approx(0.3275, abs=5e-4)


def test_per_kpi_terms_with_a_default_for_the_rest(capsys):
    assert _fit("--terms", "linear", "--terms", "m_h=x12,x13,x13^2", "--select", "none",
                "--json") == 0
    terms = {m["response"]: m["terms"] for m in json.loads(capsys.readouterr().out)["models"]}
    assert terms["m_h"] == ["1", "x12", "x13", "x13^2"]
    assert terms["t_d"] == terms["MSE"] == ["1", "x11", "x12", "x13"]


@pytest.mark.parametrize(("args", "message"), [
    (["--terms", "H_c=x12"], "--terms 'H_c=x12': no KPI 'H_c' among the fitted ones"),
    (["--terms", "m_h=x12", "--terms", "m_h=x13"], "KPI 'm_h' given twice"),
    (["--terms", "linear", "--terms", "full"], "a second list for all KPIs"),
    (["--transform", "banana"], "--transform 'banana': expected none, log, boxcox, "
                                "boxcox-raw or a power"),
])
def test_bad_arguments_are_refused_with_a_message(args, message, capsys):
    assert _fit(*args) == 2
    assert message in capsys.readouterr().err


def test_levels_whose_factors_do_not_match_the_design(tmp_path, capsys):
    lv = tmp_path / "levels.csv"
    lv.write_text("factor,parameter,low,mid,high\nx1,e,0.1,0.5,0.9\nx2,mu_r,0,0.45,0.9\n"
                  "x3,mu_s,0.1,0.5,0.9\n")
    assert _fit("--levels", str(lv)) == 2
    err = capsys.readouterr().err
    assert "levels: no factor(s) ['x11', 'x12', 'x13'] (the levels have ['x1', 'x2', 'x3'])" \
        in err and "Traceback" not in err


def test_out_of_range_coded_value_names_coded_and_physical():
    lv = paper.levels("mixture")
    with pytest.raises(ValueError, match=r"row 2, column 'x13' \(mu_s_PS\): coded value 1.5 "
                                         r"\(physical 1.1\) is outside \[-1, 1\] \(physical "
                                         r"\[0.1, 0.9\]\)"):
        Design.from_table(read_table("run,x11,x12,x13\n1,0,0,0\n2,0,0,1.5\n"), levels=lv)


def test_aicc_summary_shows_no_alphas(capsys):
    assert _fit("--kpi", "t_d", "--select", "aicc") == 0
    out = capsys.readouterr().out
    assert "Selection: aicc (minimum AICc" in out and "alpha" not in out


def test_notebook_cites_the_test_folder():
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    text = (root / "experiments/notebooks/response_surfaces.ipynb").read_text()
    cited = re.findall(r"tests/[\w/]+\.py", text)
    assert cited == ["tests/calibration/test_cli_workflow.py",
                     "tests/calibration/test_refine_tiny.py"]
    assert all((root / c).is_file() for c in cited)  # the folder it names exists
