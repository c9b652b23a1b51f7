"""``jaxdem rsm fit`` / ``rsm optimise`` end to end, the three-step workflow, the notebook."""

import json
from pathlib import Path

import numpy as np
import pytest

from calibration import paper, workflow
from jaxdem.cli import main

ROOT = Path(__file__).resolve().parents[2]


def test_rsm_fit_and_optimise_json(tmp_path, capsys):
    models = tmp_path / "models.json"
    rc = main(["rsm", "fit", "--design", str(paper.data_path("bbd_design_table_b2.csv")),
               "--results", str(paper.data_path("dem_results_table_c3.csv")),
               "--levels", str(paper.data_path("mixture.toml")), "--kpi", "t_d", "--kpi", "m_h",
               "--terms", "x12,x13,x12:x13,x13^2", "--select", "none", "--out", str(models),
               "--plots", str(tmp_path / "plots"), "--json"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    td = doc["models"][0]
    assert td["response"] == "t_d" and td["terms"] == ["1", "x12", "x13", "x12:x13", "x13^2"]
    assert td["coefficients"]["x13"]["coef"] == pytest.approx(0.515, abs=5e-4)
    assert td["coefficients"]["x13"]["letter"] == "D"
    assert 0 <= td["lack_of_fit_p"] <= 1 and td["r2_adj"] > 0.97
    assert (tmp_path / "plots" / "contour_t_d.png").stat().st_size > 1000
    assert (tmp_path / "plots" / "predicted_vs_observed.png").exists()

    rc = main(["rsm", "optimise", "--models", str(models),
               "--targets", str(paper.data_path("mixture.toml")), "--json",
               "--plots", str(tmp_path / "plots")])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["best"]) == {"e_PS", "mu_r_PS", "mu_s_PS"}
    assert 0 < out["D"] <= 1 and set(out["d"]) == {"t_d", "m_h"}
    assert out["solution_set"]["size"] > 0 and "e_PS" in out["solution_set"]["spread"]
    assert (tmp_path / "plots" / "desirability.png").exists()

    # readable tables without --json
    assert main(["rsm", "fit", "--design", str(paper.data_path("bbd_design_table_b2.csv")),
                 "--results", str(paper.data_path("dem_results_table_c3.csv")),
                 "--kpi", "t_d"]) == 0
    assert "Lack of fit" in capsys.readouterr().out


def test_cli_reports_bad_input(tmp_path, capsys):
    res = tmp_path / "r.csv"
    res.write_text("run,t_d\n1,4.0\n99,4.1\n")
    rc = main(["rsm", "fit", "--design", str(paper.data_path("bbd_design_table_b2.csv")),
               "--results", str(res)])
    assert rc == 2
    assert "column 'run': run id 99 is not in the design" in capsys.readouterr().err


def test_three_step_workflow():
    out = workflow.run_workflow(n_starts=4, steps=150)
    assert list(out) == ["pellet", "sinter", "mixture"]
    for name, step in out.items():
        assert step["result"].D >= step["at_table9"]["D"], name
    # the mixture step carries the calibrated pellet and sinter parameters as fixed
    assert {"e_PP", "mu_s_SW"} <= set(out["mixture"]["fixed"])
    cfg = workflow.load_step("mixture")
    assert cfg.fixed["mu_s_PW"] == 0.86 and [k.name for k in cfg.kpis] == ["t_d", "m_h"]


def test_notebook_executes():
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    path = ROOT / "experiments" / "notebooks" / "response_surfaces.ipynb"
    nb = nbformat.read(path, as_version=4)
    nbclient.NotebookClient(nb, timeout=120, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}}).execute()
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                   for o in c.get("outputs", []))
    assert "Response surface model: t_d" in text and "Overall desirability" in text
    assert np.isfinite(float(text.split("D_mixture=")[1].split()[0]))
    assert "refinement of step pellet: spsa" in text and "fresh replicates" in text


def test_calibrate_output_that_cannot_be_written_fails_before_the_campaign(tmp_path, capsys,
                                                                           forbid):
    import calibration.campaign

    forbid(calibration.campaign, "run_campaign")
    blocker = tmp_path / "file"
    blocker.write_text("")
    config = ROOT / "calibration" / "data" / "campaign_tiny.toml"
    assert main(["calibrate", str(config), "-o", str(blocker / "out"), "--no-progress"]) == 2
    assert f"folder {str(blocker)!r} does not exist" in capsys.readouterr().err
