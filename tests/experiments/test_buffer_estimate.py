"""Buffer sizes from the scenario alone (``jaxdem.setup.sizing``,
``experiments.procedure.member_hint``)
and the memory check before any compute.

Every batch of a material gets the same padded shapes and buffer sizes, whatever its seeds,
heights and width, so that a campaign compiles one program; a batch whose estimate exceeds
the device's memory is refused with the estimate and the memory named.
"""

from __future__ import annotations

import jax
import pytest

import experiments.api
from experiments.api import expand_runs
from experiments.procedure import member_hint, prepare_batch
from experiments.scenario import ScenarioError, parse_scenario, resolve
from jaxdem.cli import main
from jaxdem.setup.build import build


def _layout(scn, seeds, H, heights):
    kwargs, _ = prepare_batch(scn, expand_runs(scn, "pellet", H, None, seeds), heights)
    model, state, info = build(**kwargs)
    return (jax.tree.structure(model), [x.shape for x in jax.tree.leaves(model)],
            [x.shape for x in jax.tree.leaves(state)], info.list_sizes, info.cutoff)


def test_every_batch_of_a_material_gets_one_layout():
    scn = resolve("tiny")
    a = _layout(scn, [1, 2], 0.3, [0.3, 0.45])
    b = _layout(scn, [7, 8], [0.45, 0.3], [0.3, 0.45])  # other seeds, other heights order
    assert a == b
    hint = member_hint(scn, "pellet")
    # the fills of these seeds hold fewer bodies than the bound the batch is padded to
    fills = prepare_batch(scn, expand_runs(scn, "pellet", 0.3, None, [1, 2, 7, 8]))[1].fills
    assert all(f["n_bodies"] <= hint.n_bodies for f in fills)
    assert member_hint(scn, "pellet") is hint  # computed once per scenario and material


def test_a_batch_mixing_materials_is_sized_for_each_of_them():
    """Sinter and mixture members in one batch: sized from the union of the two materials'
    hints, so every buffer is at least what a batch of either material alone gets (a batch
    sized from its packing instead grew its buffers six times and compiled 12 programs)."""
    import dataclasses

    from jaxdem.setup.sizing import union

    scn = resolve("tiny")

    def sizes(materials):
        runs = [r for m in materials for r in expand_runs(scn, m, 0.15, None, [1])]
        kwargs, _ = prepare_batch(scn, runs)
        model, _, info = build(**kwargs)
        return dataclasses.asdict(model.capacities), info.list_sizes, model.particles.n_spheres

    both = sizes(["sinter", "mixture"])
    for one in (sizes(["sinter"]), sizes(["mixture"])):
        assert all(both[0][k] >= v for k, v in one[0].items()), (both[0], one[0])
        assert both[1][0] >= one[1][0] and both[2] >= one[2]
    hints = [member_hint(scn, m) for m in ("sinter", "mixture")]
    u = union(hints)
    assert u.n_spheres == max(h.n_spheres for h in hints)
    assert u.r_min == min(h.r_min for h in hints) and u.r_max == max(h.r_max for h in hints)
    assert sum(u.weights) == pytest.approx(1.0)
    assert union(hints[:1]) is hints[0]


def test_a_batch_over_the_device_memory_is_refused_before_compute(monkeypatch, forbid, capsys):
    forbid(experiments.api, "run_batch")
    monkeypatch.setenv("JAXDEM_HOST_MEMORY", str(2**20))  # a 1 MiB host
    assert main(["experiment", "tiny", "--material", "pellet", "--replicates", "3",
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "memory: 3 members of tiny pellet: the scenario's estimate is" in err, err
    assert "MiB of" in err, err


def test_unknown_buffers_mode_is_named():
    scn = resolve("tiny")
    raw = {**scn.raw, "simulation": {**scn.raw.get("simulation", {}), "buffers": "guess"}}
    with pytest.raises(ScenarioError, match=r"simulation\.buffers = 'guess': must be one of"):
        parse_scenario(raw, scn.path)
