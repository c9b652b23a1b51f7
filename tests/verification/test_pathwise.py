"""Pathwise derivatives of smooth KPIs through a `tiny` rollout (``experiments.pathwise``),
against central finite differences, in float64.

Six pellet replicates from the valve opening, 50 steps: the smooth hopper mass (the twin of
the stuck mass) is the KPI that moves in that time. Each member's forward-mode derivative
with respect to e_PP and mu_s_PP is compared with the central difference at +-1e-5 of the
same member from the same start state. Granular contacts open and close: a member whose
contact set changes between theta - h and theta + h has a difference that is not its
derivative (at 100 steps, one member of four was far off while the others agreed closely;
``benchmarks.gradient_horizon`` measures where this takes over). So the replicate means are
compared within 3 standard errors of the members' paired differences, plus 1e-3 relative:
one such member among six moves the mean difference by one SE of itself, and only most
members jumping the same way would fail it. Within 50 steps of the opening restitution acts
(pellets bouncing at the outlet) and a pathwise e_PP derivative a few per cent off fails the
check; sliding friction barely acts yet (its differences are at float64 rounding), so its
column checks the second tangent of the batched Jacobian with little power.
"""

from __future__ import annotations

import dataclasses
import re

import jax
import numpy as np
import pytest

from experiments.pathwise import TWINS, Pathwise, parameter_tangents
from experiments.procedure import material_list
from experiments.scenario import ScenarioError, resolve

BASE = dict(e_PP=0.3, mu_r_PP=0.25, mu_s_PP=0.6)
NAMES = ["e_PP", "mu_s_PP"]
H_STEP = 1e-5


@pytest.fixture(scope="module")
def problem():
    with jax.enable_x64(True):
        scn = resolve("tiny")
        scn = dataclasses.replace(scn, simulation={**scn.simulation, "dtype": "float64"})
        pw = Pathwise(scn, "pellet", 0.3, BASE, NAMES, list(range(1, 7)), steps=50)
        jac = pw.jacobian()
        fd = {}
        for i, _ in enumerate(NAMES):
            d = np.zeros(len(NAMES))
            d[i] = H_STEP
            up, down = pw.values(d), pw.values(-d)
            fd[i] = {k: (up[k] - down[k]) / (2 * H_STEP) for k in up}
        yield pw, jac, fd


@pytest.mark.parametrize("i", [0, 1], ids=NAMES)
def test_replicate_mean_derivative_matches_central_differences(problem, i):
    pw, jac, fd = problem
    assert pw.steps == 50 and pw.start.pos.dtype == np.float64
    g, f = jac.jacobian["stuck_mass"][:, i], fd[i]["stuck_mass"]
    assert np.all(np.isfinite(g)) and np.abs(f).mean() > 0  # the KPI moves in 50 steps
    diff = g - f
    se = diff.std(ddof=1) / np.sqrt(diff.size)
    assert abs(diff.mean()) <= 3 * se + 1e-3 * abs(f.mean()), (g, f)
    # the values are the undisturbed rollout's
    for k, v in pw.values(np.zeros(len(NAMES))).items():
        np.testing.assert_allclose(jac.values[k], v, rtol=1e-12, atol=1e-15)


def test_tangents_are_the_table_entries_each_parameter_sets():
    scn = resolve("tiny")
    params = scn.parameters | BASE
    e, mu_w = parameter_tangents(scn, params, ["e_PP", "mu_s_PW"])
    names = [m.name for m in material_list(scn)[0]]
    p = names.index("pellet")
    rest = np.asarray(e.restitution)
    assert rest[p, p] == pytest.approx(1.0) and np.count_nonzero(rest) == 1
    assert not np.any(np.asarray(e.friction))
    fric = np.asarray(mu_w.friction)
    walls = [k for k, n in enumerate(names) if n not in ("pellet", "sinter")]
    assert walls and all(fric[p, w] == pytest.approx(1.0) for w in walls)
    assert np.count_nonzero(fric) == 2 * len(walls)  # symmetric: (p, w) and (w, p)
    assert set(TWINS) >= {"t_d", "m_h", "H_c", "phi_h"}


@pytest.mark.parametrize("name, message", [
    ("valve_t", "no gradient path (it sets no entry of the contact tables"),
    ("psd_shift", "no gradient path (it sets no entry of the contact tables"),
    ("asperity_seed_PW", "a seed (an integer) has no gradient path"),
    ("e_PQ", "not a parameter of this run"),
])
def test_a_parameter_without_a_gradient_path_is_refused_by_name(name, message):
    scn = resolve("tiny")
    params = scn.parameters | BASE | ({} if name == "e_PQ" else {name: 0.05})
    with pytest.raises(ScenarioError, match=rf"parameters\.{name}.*{re.escape(message)}"):
        parameter_tangents(scn, params, [name])
