"""The shipped KPI data files against the paper's printed tables (experiments.measured)."""

from __future__ import annotations

import pytest

from experiments import measured

# Table 10 / 11 "Difference" column of the paper, (sim - exp) / exp in %, for (material, H, kpi).
PRINTED_DIFFERENCE = {
    ("pellet", 4.665, "t_d"): -5.53,
    ("sinter", 4.665, "t_d"): +0.65,
    ("mixture", 4.665, "t_d"): +4.09,
    ("pellet", 4.665, "m_h"): -4.92,
    ("sinter", 4.665, "m_h"): -2.07,
    ("mixture", 4.665, "m_h"): -1.50,
    ("pellet", 4.665, "H_c"): -1.47,
    ("sinter", 4.665, "H_c"): +0.02,
    ("mixture", 4.665, "H_c"): +3.47,
    ("pellet", 4.665, "phi_h"): -4.04,
    ("sinter", 4.665, "phi_h"): +0.85,
    ("pellet", 1.0, "m_h"): -5.73,
    ("sinter", 1.0, "m_h"): -2.75,
    ("pellet", 3.0, "m_h"): -5.27,
    ("sinter", 3.0, "m_h"): -2.16,
    ("pellet", 1.0, "H_c"): -2.38,
    ("sinter", 1.0, "H_c"): +0.08,
    ("pellet", 3.0, "H_c"): -4.10,
    ("sinter", 3.0, "H_c"): +1.10,
    ("pellet", 1.0, "phi_h"): +8.43,
    ("sinter", 1.0, "phi_h"): +0.21,
    ("pellet", 3.0, "phi_h"): +2.97,
    ("sinter", 3.0, "phi_h"): +2.79,
}


def test_files_load_as_typed_records():
    exp, sim = measured.load_measured(), measured.load_paper_simulated()
    assert len(exp) == len(sim) == 23
    r = measured.lookup(exp, "pellet", 4.665, "t_d")  # Table 4: 5.24 +- 0.28 s, N = 5
    assert (r.mean, r.sd, r.n, r.source) == (5.24, 0.28, 5, "Table 4")
    assert isinstance(r.H, float) and isinstance(r.n, int)
    assert measured.lookup(exp, "sinter", 1.0, "H_c").mean == 0.2426  # Table 5: 24.26 cm
    assert measured.lookup(sim, "pellet", 4.665, "m_h").mean == 38.63  # Table 10
    for path in (measured.MEASURED_CSV, measured.PAPER_SIMULATED_CSV):
        assert path.read_text().startswith("# Source: ")


@pytest.mark.parametrize(("key", "printed"), PRINTED_DIFFERENCE.items(), ids=str)
def test_files_reproduce_the_papers_difference_column(key, printed):
    exp = measured.lookup(measured.load_measured(), *key)
    sim = measured.lookup(measured.load_paper_simulated(), *key)
    # The paper computed its differences from unrounded means (e.g. sinter H_c: equal printed
    # means, +0.02 %), and pellet H_c at 4.665 m uses Table 10's 16.32 cm where the file keeps
    # Table 5's 16.31 cm: 0.1 percentage point covers both.
    assert 100 * (sim.mean - exp.mean) / exp.mean == pytest.approx(printed, abs=0.1)


def test_lookup_of_a_missing_record_names_it():
    with pytest.raises(KeyError, match=r"material='mixture', H=1\.0, kpi='phi_h'"):
        measured.lookup(measured.load_measured(), "mixture", 1.0, "phi_h")


HEADER = "material,H,kpi,mean,sd,n,source\n"


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ("granite,1.0,m_h,1,0.1,3,x\n", r"material='granite' is not one of"),
        ("pellet,1.0,mass,1,0.1,3,x\n", r"kpi='mass' is not one of"),
        ("pellet,1.0,m_h,1,-0.1,3,x\n", r"kpis\.csv:3: sd='-0\.1' must be >= 0"),
        ("pellet,1.0,m_h,1,0.1,0,x\n", r"n='0' must be >= 1"),
        ("pellet,1.0,m_h,abc,0.1,3,x\n", r"mean='abc' is not a number"),
        ("pellet,1.0,m_h,1,0.1,3,x\npellet,1.0,m_h,2,0.1,3,y\n", "duplicate"),
    ],
)
def test_bad_table_rows_name_the_key_and_value(tmp_path, body, match):
    path = tmp_path / "kpis.csv"
    path.write_text("# comment\n" + HEADER + body)
    with pytest.raises(ValueError, match=match):
        measured.load_kpi_table(path)


def test_bad_header_is_an_error(tmp_path):
    path = tmp_path / "kpis.csv"
    path.write_text("material,H,kpi,mean\npellet,1.0,m_h,1\n")
    with pytest.raises(ValueError, match=r"kpis\.csv:1: header 'material,H,kpi,mean' is neither"):
        measured.load_kpi_table(path)
