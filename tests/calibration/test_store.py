"""The HDF5 results store: round trip, atomic commits, damage detection, plan mismatch."""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest

from calibration.store import Record, Store, StoreError
from jaxdem.driver.status import Status

PLAN = {"scenario_hash": "abc", "steps": [{"name": "pellet", "levels": [1, 2], "design": [[0]]}]}


def rec(key: str, m_h: float, status: str = "ok", final: bool = True) -> Record:
    return Record(key=key, step="pellet", kind="design", run=1, replicate=1, H=0.3,
                  material="pellet", seed=7, coded=np.array([1.0, -1.0, 0.0]),
                  params={"e_PP": 0.5}, input_hash="h-" + key, scenario_hash="abc",
                  status=Status.parse(status), message=status,
                  kpis={"m_h": m_h, "H_c": float("nan")},
                  contour_x=np.linspace(0, 1, 5), contour_h=np.arange(5.0), final=final,
                  reasons=[] if final else [status])


def test_round_trip_keeps_every_field(tmp_path):
    s = Store(tmp_path / "c.h5", PLAN)
    s.commit("b1", [rec("a", 0.25), rec("b", 0.3, "non-finite state", final=False)], 1.5)
    t = Store(tmp_path / "c.h5", PLAN)
    a, b = t.get("a"), t.get("b")
    assert a.kpis["m_h"] == 0.25 and np.isnan(a.kpis["H_c"])
    np.testing.assert_array_equal(a.contour_h, np.arange(5.0))
    np.testing.assert_array_equal(a.coded, [1.0, -1.0, 0.0])
    assert a.usable and not b.usable and b.reasons == ["non-finite state"]
    assert t.done("a", "h-a") is a and t.done("a", "other-inputs") is None
    assert t.done("b", "h-b") is None  # first attempt failed: its retry is still to run
    assert a.code_version  # the code version travels with every record
    assert t.batches["b1"]["members"] == ["a", "b"]


def test_status_round_trips_as_the_enum_and_text_only_files_still_read(tmp_path):
    """New files keep the status code; a file written with the text form alone (and the
    contour KPI spelt 'mse') reads back as the same Status, and its digest still checks."""
    s = Store(tmp_path / "c.h5", PLAN)
    s.commit("b1", [rec("a", 0.25, "runner error: RuntimeError: neighbour buffers could not be "
                        "grown enough", final=False),
                    rec("b", 0.3, "flagged: empty_heap")], 1.0)
    t = Store(tmp_path / "c.h5", PLAN)
    assert t.get("a").status is Status.NEIGHBOR_OVERFLOW and not t.get("a").usable
    assert t.get("a").status.remedy == {"capacity_scale": 2.0}
    assert t.get("b").status is Status.FLAGGED and t.get("b").usable
    assert t.get("b").message == "flagged: empty_heap"
    old = rec("c", 0.2, "overlap beyond limit at t = 0.1 s (body 3)", final=False)
    old.kpis = {"m_h": 0.2, "mse": 1e-4}
    s.commit("b2", [old], 1.0)
    with h5py.File(tmp_path / "c.h5", "r+") as f:  # as a file of the text-only form
        for g in f["members"].values():
            del g.attrs["status_code"]
    t = Store(tmp_path / "c.h5", PLAN)
    assert t.get("c").status is Status.OVERLAP and t.get("c").status.remedy == {"dt_scale": 0.5}
    assert t.get("c").message == "overlap beyond limit at t = 0.1 s (body 3)"
    assert t.get("c").kpis == {"m_h": 0.2, "MSE": 1e-4}
    assert t.get("b").status is Status.FLAGGED


def test_a_later_commit_replaces_a_member_without_duplicating_it(tmp_path):
    s = Store(tmp_path / "c.h5", PLAN)
    s.commit("b1", [rec("a", 0.25, "overlap beyond limit", final=False)], 1.0)
    s.commit("b2", [rec("a", 0.26)], 1.0)
    with h5py.File(tmp_path / "c.h5", "r") as f:
        assert list(f["members"]) == ["a"]
    assert Store(tmp_path / "c.h5", PLAN).get("a").kpis["m_h"] == 0.26


def test_interrupted_commit_leaves_the_previous_store_intact(tmp_path, monkeypatch):
    s = Store(tmp_path / "c.h5", PLAN)
    s.commit("b1", [rec("a", 0.25)], 1.0)

    def killed(*a, **k):  # the process dies between writing the copy and renaming it
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        s.commit("b2", [rec("b", 0.3)], 1.0)
    monkeypatch.undo()
    assert (tmp_path / "c.h5.tmp").exists()
    t = Store(tmp_path / "c.h5", PLAN)
    assert sorted(t.records) == ["a"] and "b2" not in t.batches
    assert not (tmp_path / "c.h5.tmp").exists()  # the torn copy is discarded on open


def test_damaged_record_is_an_error_not_a_number(tmp_path):
    Store(tmp_path / "c.h5", PLAN).commit("b1", [rec("a", 0.25)], 1.0)
    with h5py.File(tmp_path / "c.h5", "a") as f:
        f["members/a/contour_h"][2] = 99.0
    with pytest.raises(StoreError, match="'a' is damaged"):
        Store(tmp_path / "c.h5", PLAN)


def test_store_of_another_plan_refuses_then_restart_or_mix(tmp_path):
    Store(tmp_path / "c.h5", PLAN).commit("b1", [rec("a", 0.25)], 1.0)
    other = {**PLAN, "steps": [{"name": "pellet", "levels": [1, 3], "design": [[0]]}]}
    with pytest.raises(StoreError, match="step 'pellet': levels differs"):
        Store(tmp_path / "c.h5", other)
    other_scn = {**PLAN, "scenario_hash": "xyz"}
    with pytest.raises(StoreError, match="scenario hash abc vs xyz"):
        Store(tmp_path / "c.h5", other_scn)
    mixed = Store(tmp_path / "c.h5", other, on_mismatch="mix")
    assert sorted(mixed.records) == ["a"]
    assert Store(tmp_path / "c.h5", other).records  # the store now holds the new plan
    fresh = Store(tmp_path / "c.h5", PLAN, on_mismatch="restart")
    assert fresh.records == {}
    assert len(list(tmp_path.glob("c.h5.*.bak"))) == 1


def test_not_a_store(tmp_path):
    with h5py.File(tmp_path / "x.h5", "w") as f:
        f.attrs["format"] = "something else"
    with pytest.raises(StoreError, match="not a campaign store"):
        Store(tmp_path / "x.h5", PLAN)


def test_final_state_round_trip_and_damage(tmp_path):
    from calibration.synthetic_lab import AnalyticSnapshot

    snap = AnalyticSnapshot.seeded(3)
    state = {k: getattr(snap, k) for k in ("positions", "velocities", "sphere_centres",
                                           "sphere_radii", "sphere_body")}
    r = rec("a", 0.25)
    r.state = state
    Store(tmp_path / "c.h5", PLAN).commit("b1", [r, rec("b", 0.3)], 1.0)
    t = Store(tmp_path / "c.h5", PLAN)
    assert t.get("b").state is None
    got = t.get("a").state
    assert sorted(got) == sorted(state)
    for k, v in state.items():
        np.testing.assert_array_equal(got[k], v)
        assert got[k].dtype == v.dtype
    with h5py.File(tmp_path / "c.h5", "a") as f:  # the digest covers the state too
        f["members/a/state/positions"][0, 0] += 1e-3
    with pytest.raises(StoreError, match="'a' is damaged"):
        Store(tmp_path / "c.h5", PLAN)
