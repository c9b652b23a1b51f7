"""``jaxdem experiment``: one short tiny run with every output file, dry runs, bad input."""

from __future__ import annotations

import json
import math

import h5py
import pytest

from experiments.kpis import KPI, registered, select_heap
from jaxdem.cli import main


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    measured = d / "measured.csv"
    measured.write_text("material,H,kpi,mean,sd,n,source\n"
                        "pellet,0.15,m_h,0.30,0.01,3,made up\n"
                        "pellet,0.15,t_d,0.25,0.02,3,made up\n"
                        "pellet,0.15,plate_bodies,150,10,3,made up\n")
    params = d / "params.json"
    params.write_text(json.dumps({"mu_s_PP": 0.57, "e_PW": 0.64}))
    return d, measured, params


# a KPI added from this file through the registry alone: the bodies in the heap, counted from
# the final snapshot (a test of the registry's path, checked against the built-in n_heap)
PLATE_BODIES = KPI("plate_bodies", "-", "bodies resting in the heap", extract=lambda ctx: float(
    select_heap(ctx.snapshot.positions, ctx.snapshot.velocities, ctx.snapshot.masses,
                ctx.setup.scale, ctx.setup.rest_speed).n_heap))


def test_run_writes_json_hdf5_png_stl_xdmf_and_table_10(run, capsys):
    d, measured, params = run
    out = d / "out.h5"
    with registered(PLATE_BODIES):
        rc = main(["experiment", "tiny", "--material", "pellet", "--H", "0.15", "--replicates",
                   "1", "--end-time", "0.9", "--params", str(params), "--compare",
                   str(measured), "-o", str(out), "--json", "--no-progress"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    (member,) = doc["members"]
    assert member["status"] == "ok" and member["params"]["mu_s_PP"] == 0.57
    k = member["kpis"]
    assert all(math.isfinite(k[n]) for n in ("t_d", "m_h", "H_c", "phi_h"))
    s = doc["summary"]["0.15"]["m_h"]
    assert s["values"] == [k["m_h"]] and s["mean"] == k["m_h"] and s["sd"] is None
    assert k["plate_bodies"] == k["n_heap"] > 0  # the added KPI, in the JSON
    assert doc["summary"]["0.15"]["plate_bodies"]["values"] == [k["plate_bodies"]]
    rows = {r["kpi"]: r for r in doc["compare"]}
    assert set(rows) == {"m_h", "t_d", "plate_bodies"}
    assert rows["m_h"]["difference_pct"] == pytest.approx(100 * (k["m_h"] - 0.30) / 0.30)
    for suffix in (".h5", ".xdmf", "_m0.png", "_m0.stl"):
        path = d / f"out{suffix}"
        assert path.is_file() and path.stat().st_size > 0, suffix
    with h5py.File(out) as f:
        g = f["members/0"]
        assert g.attrs["status"] == "ok"
        assert g["kpis"].attrs["m_h"] == pytest.approx(k["m_h"])
        assert g["kpis"].attrs["plate_bodies"] == k["plate_bodies"]
        assert g["kpis/contour_height"].shape == (100,)
        assert g["series/max_z"].shape == g["series/t"].shape
    assert "members/0/final/sphere_centres" in (d / "out.xdmf").read_text()


def test_dry_run_of_full_prints_counts_fill_level_and_memory(capsys):
    assert main(["experiment", "full", "--material", "pellet", "--dry-run",
                 "--replicates", "3"]) == 0
    text = capsys.readouterr().out
    assert "bodies" in text and "settled level" in text and "MiB per replicate" in text
    assert main(["experiment", "tiny", "--material", "sinter", "--dry-run", "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)["dry_run"]
    assert row["n_spheres"] == 10 * row["n_bodies"] and row["memory_bytes_per_replicate"] > 0
    assert row["loose_top_z"] <= row["bin_top_z"]


@pytest.mark.parametrize("argv, match", [
    (["--H", "0.05"], "H = 0.05 m puts the outlet inside the heap rig"),
    (["--params", "missing.toml"], "--params: file not found"),
    (["--replicates", "0"], "--replicates must be >= 1"),
])
def test_bad_input_exits_2_with_a_message(argv, match, capsys):
    rc = main(["experiment", "tiny", "--material", "pellet", "--dry-run", *argv])
    err = capsys.readouterr().err
    assert rc == 2 and match in err


def test_unknown_parameter_in_params_file_is_named(tmp_path, capsys):
    p = tmp_path / "p.toml"
    p.write_text("[parameters]\nmu_s_XY = 0.3\n")
    rc = main(["experiment", "tiny", "--material", "pellet", "--params", str(p)])
    assert rc == 2 and "params.mu_s_XY: unknown parameter" in capsys.readouterr().err


def test_unwritable_output_and_missing_compare_fail_before_the_run(tmp_path, capsys, forbid):
    import experiments.api

    forbid(experiments.api, "run_batch")
    blocker = tmp_path / "file"
    blocker.write_text("")
    out = str(blocker / "sub" / "out.h5")  # its folder would have to be made inside a file
    base = ["experiment", "tiny", "--material", "pellet", "--replicates", "1"]
    assert main([*base, "-o", out]) == 2
    assert f"-o {out!r}: folder {str(blocker)!r} does not exist" in capsys.readouterr().err
    assert main([*base, "--compare", str(tmp_path / "none.csv")]) == 2
    err = capsys.readouterr().err
    assert "--compare:" in err and "none.csv" in err


def test_kpi_csv_is_the_measured_layout_and_equals_the_json(run, capsys):
    """--kpi-csv: one row per member and finite scalar KPI, replicate = the seed; it reads
    back through experiments.measured (what ``jaxdem discrepancy --measured`` reads)."""
    from experiments.measured import read_kpi_table

    d, _, params = run
    csv_path = d / "kpis" / "sub" / "kpis.csv"  # folders are made
    rc = main(["experiment", "tiny", "--material", "pellet", "--H", "0.15", "--seeds", "5",
               "--end-time", "0.9", "--params", str(params), "--kpi-csv", str(csv_path),
               "--json", "--no-progress"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    (member,) = doc["members"]
    assert member["status"] == "ok" and str(csv_path) in doc["files"]
    table = read_kpi_table(csv_path)
    assert table.layout == "replicate"
    got = {c.kpi: c for c in table.conditions}
    from experiments.kpis.registry import scalar_names

    # the registered scalar KPIs of the JSON (which also carries diagnostics such as n_heap)
    want = {k: v for k, v in member["kpis"].items()
            if k in scalar_names() and v is not None and math.isfinite(v)}
    assert set(got) == set(want) and "t_d" in got and "MSE" not in got  # MSE: no reference
    for kpi, v in want.items():
        c = got[kpi]
        assert (c.material, c.H, c.n) == ("pellet", 0.15, 1)
        assert c.values.tolist() == [v]
    lines = [ln for ln in csv_path.read_text().splitlines() if not ln.startswith("#")]
    assert lines[0] == "material,H,kpi,replicate,value"
    assert {ln.split(",")[3] for ln in lines[1:]} == {"5"}  # replicate = seed


def test_kpi_csv_refuses_repeated_seeds_before_the_run(tmp_path, capsys, forbid):
    import experiments.api

    forbid(experiments.api, "run_batch")
    rc = main(["experiment", "tiny", "--material", "pellet", "--seeds", "3", "3",
               "--kpi-csv", str(tmp_path / "k.csv")])
    assert rc == 2 and "--seeds [3, 3]: repeated seeds" in capsys.readouterr().err
