"""The registry's laws and effects against impact theory, in the damped regime users run.

Three batches (one compile each), float64, each member with its own dt = t_c / N_C:

* ``liggghts``: oblique gross-sliding impacts (sphere on plane, sphere on sphere) at
  e in {0.1, 0.5, 0.9}, mu_s = 0.4, and normal impacts at five speeds over a decade;
* ``strict``: the same oblique impacts with the strict Coulomb law;
* ``vdr``: the liggghts batch again with velocity-dependent restitution selected: k_e = 0 on
  the oblique members (which must then equal the liggghts batch bit for bit) and k_e > 0 on
  the normal impacts (whose rebound ratios must follow e(v)).

Rigid-body impact theory in gross sliding (the contact point slides throughout): the
tangential impulse is mu_s times the normal impulse.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import vhelpers as vh

from jaxdem.setup.materials import Interaction
from jaxdem.setup.particles import pellets
from jaxdem.stepping.rollout import rollout
from jaxdem.walls import primitives as pr
from jaxdem.walls.geometry import Wall

N_C = 400  # steps per elastic contact duration
N_PRE = 5
N_STEPS = N_PRE + int(1.7 * N_C) + 20  # damped contacts last up to ~1.5 t_c
R = 0.005
MAT = vh.GLASS
MU = 0.4
RESTITUTIONS = (0.1, 0.5, 0.9)
SPEEDS = tuple(np.geomspace(0.2, 2.0, 5))  # approach speeds [m/s], a decade
E0, K_E, V_REF = 0.6, 0.25, 0.8
VDR = "velocity_restitution"
SKIN = 2e-6  # far below the contact's travel: the lists rebuild every few steps in contact


def _cases():
    cases = []
    for kind in ("pw", "pp"):
        for e in RESTITUTIONS:  # tan(theta) = 4 vs 7/2 mu (1 + e) <= 2.66: gross sliding
            cases.append(dict(kind=kind, e=e, mu=MU, v_app=1.0, vt=4.0, k=0.0, tag="oblique"))
        for v in SPEEDS:
            cases.append(dict(kind=kind, e=E0, mu=0.0, v_app=v, vt=0.0, k=K_E, tag="speed"))
    for c in cases:
        m = vh.sphere_mass(MAT, R)
        if c["kind"] == "pp":
            c.update(m_eff=m / 2, r_eff=R / 2, es=vh.e_star(MAT, MAT))
        else:
            c.update(m_eff=m, r_eff=R, es=vh.e_star(MAT, vh.RIGID))
        c["dt"] = vh.hertz_duration(c["m_eff"], c["r_eff"], c["es"], c["v_app"]) / N_C
    return cases


CASES = _cases()


def _member(c):
    gap = N_PRE * c["dt"] * c["v_app"]
    if c["kind"] == "pp":  # along x, tangential velocities +-vt / 2 along y
        x, v, w = 0.5 * gap + R, 0.5 * c["v_app"], 0.5 * c["vt"] * c["v_app"]
        return pellets([[-x, 0, 1.0], [x, 0, 1.0]], R, "ball",
                       velocities=[[v, w, 0], [-v, -w, 0]])
    return pellets([[0, 0, R + gap]], R, "ball",
                   velocities=[[c["vt"] * c["v_app"], 0, -c["v_app"]]])


def _batch(tangential="liggghts", effects=()):
    mats = {"ball": MAT, "wall": vh.RIGID}
    base = {("ball", "ball"): vh.inter(1.0, 0.0), ("ball", "wall"): vh.inter(1.0, 0.0)}
    mp = []
    for c in CASES:
        extra = {VDR: {"k_e": c["k"], "v_ref": V_REF}} if effects else {}
        it = Interaction(c["e"], c["mu"], 0.05, 0.3, effects=extra)
        mp.append(vh.params(mats, {("ball", "ball"): it, ("ball", "wall"): it}, effects))
    plate = Wall("plane", pr.plate_z((-0.5, 0.5), (-0.5, 0.5), 0.0), "wall")
    return vh.make_batch(mats, base, [plate], [_member(c) for c in CASES], mp,
                         dt_build=1e-9, dts=[c["dt"] for c in CASES], skin=SKIN,
                         caps=(8, 4, 4), tangential=tangential, effects=effects)


@pytest.fixture(scope="module")
def runs():
    out = {}
    for name, kw in (("liggghts", {}), ("strict", {"tangential": "strict"}),
                     ("vdr", {"effects": (VDR,)})):
        batch = _batch(**kw)
        out[name] = (batch, *vh.run_trace(batch, N_STEPS))
    return out


def _impulses(c, tr, b):
    """(normal, tangential) impulse per unit mass on the first sphere.

    On the plane, from its velocity change. Between two spheres, from the force along the
    line of centres at each step: in a grazing impact the spheres slide past each other while
    they touch, the normal turns (by ~0.015 rad here) and a fixed axis would mix the two."""
    if c["kind"] == "pw":
        dv = tr["vel"][-1, b, 0] - tr["vel"][0, b, 0]
        return abs(dv[2]), np.hypot(dv[0], dv[1])
    pos, f = tr["pos"][:, b], tr["force"][:, b, 0]
    n = pos[:, 1] - pos[:, 0]
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    f_n = -np.sum(f * n, axis=1)  # > 0 pushes sphere 0 away from sphere 1
    f_t = np.linalg.norm(f + f_n[:, None] * n, axis=1)
    m = vh.sphere_mass(MAT, R)
    return c["dt"] * f_n.sum() / m, c["dt"] * f_t.sum() / m


def _members(tag):
    return [(b, c) for b, c in enumerate(CASES) if c["tag"] == tag]


def test_strict_law_meets_gross_sliding_theory(runs):
    """Strict law, e in {0.1, 0.5, 0.9}: J_t / J_n = mu_s within 1 % on the plane and between
    two spheres; on the plane the rebound is (1 + e) v_n (restitution e with no tension), so
    v_t' = v_t - mu_s (1 + e) v_n. (Between the spheres the turning normal also couples the
    tangential speed into the normal motion, a finite-duration effect outside rigid-body
    theory; their restitution is checked head-on below.)"""
    _, _, tr = runs["strict"]
    for b, c in _members("oblique"):
        jn, jt = _impulses(c, tr, b)
        assert jt / jn == pytest.approx(MU, rel=1e-2), (c["kind"], c["e"], jt / jn)
        if c["kind"] == "pw":
            assert jn == pytest.approx((1 + c["e"]) * c["v_app"], rel=1e-2), c["e"]
            assert jt == pytest.approx(MU * (1 + c["e"]) * c["v_app"], rel=1e-2), c["e"]


def test_liggghts_law_exceeds_coulomb_under_damping(runs):
    """The LIGGGHTS-compatible law (the limit on the damped |F_n|, sticking steps uncapped)
    gives J_t / J_n above mu_s, the more so the lower e: the documented departure
    (docs/physics.md). Near-elastic contacts stay within a few percent."""
    _, _, tr = runs["liggghts"]
    ratio = {}
    for b, c in _members("oblique"):
        jn, jt = _impulses(c, tr, b)
        ratio[c["kind"], c["e"]] = jt / jn
    for kind in ("pw", "pp"):
        assert ratio[kind, 0.1] > 1.5 * MU
        assert ratio[kind, 0.1] > ratio[kind, 0.5] > ratio[kind, 0.9] >= MU * (1 - 1e-3)
        assert ratio[kind, 0.9] < 1.1 * MU


def test_velocity_restitution_neutral_is_the_base_law_bitwise(runs):
    """k_e = 0 (the effect selected, its history kept) gives the base law bit for bit."""
    _, _, base = runs["liggghts"]
    _, _, vdr = runs["vdr"]
    for b, _c in _members("oblique"):
        for k in ("pos", "vel", "omega", "force"):
            np.testing.assert_array_equal(vdr[k][:, b], base[k][:, b], err_msg=k)


def test_velocity_restitution_follows_impact_speed(runs):
    """Normal impacts at five speeds over a decade: the rebound ratio equals
    e(v) = e0 (v / v_ref)^(-k_e) within 1 %, sphere on plane and sphere on sphere, with the
    lists rebuilt many times during each contact (the stored impact speed survives them)."""
    _, final, tr = runs["vdr"]
    for b, c in _members("speed"):
        v0, v1 = tr["vel"][0, b], tr["vel"][-1, b]
        if c["kind"] == "pp":
            ratio = (v1[1, 0] - v1[0, 0]) / (v0[0, 0] - v0[1, 0])
        else:
            ratio = v1[0, 2] / -v0[0, 2]
        expect = E0 * (c["v_app"] / V_REF) ** -K_E
        assert ratio == pytest.approx(expect, rel=1e-2), (c["kind"], c["v_app"], ratio, expect)
    # every member's lists were rebuilt far more often than once per contact
    assert int(np.min(np.asarray(final.n_rebuilds))) > 50


def test_velocity_restitution_without_history_would_fail(runs):
    """The check above can fail: the base law at e0 (no speed dependence) misses e(v) by far
    more than 1 % at the ends of the speed range."""
    _, _, tr = runs["liggghts"]
    b, c = _members("speed")[0]
    ratio = tr["vel"][-1, b, 0, 2] / -tr["vel"][0, b, 0, 2]
    assert abs(ratio / (E0 * (c["v_app"] / V_REF) ** -K_E) - 1) > 0.1


def test_velocity_restitution_gradient_matches_finite_differences(runs):
    """d(rebound speed)/d(k_e) of a plane impact by reverse mode through the rollout equals
    central finite differences (float64), and the analytic -e v ln(v / v_ref)."""
    batch, _, _ = runs["vdr"]
    (b, c), = [(b, c) for b, c in _members("speed") if c["kind"] == "pw"
               and c["v_app"] == SPEEDS[1]]
    model, state, fns = batch.model, batch.state, batch.nl_fns
    k_leaf = model.params.effects[VDR]["k_e"]
    pair = np.zeros(k_leaf.shape)
    pair[b, 0, 1] = pair[b, 1, 0] = 1.0  # ball-wall, both entries of the symmetric table

    def rebound(dk):
        k = k_leaf + dk * jnp.asarray(pair)
        effects = {VDR: dict(model.params.effects[VDR], k_e=k)}
        m = dataclasses.replace(model, params=dataclasses.replace(model.params, effects=effects))
        final, _ = rollout(m, state, fns, N_STEPS, lambda mm, s: 0.0)
        return final.vel[b, 0, 2]

    f = jax.jit(rebound)
    grad = float(jax.jit(jax.grad(rebound))(0.0))
    h = 1e-4
    fd = (float(f(h)) - float(f(-h))) / (2 * h)
    assert grad == pytest.approx(fd, rel=1e-4)
    # the analytic slope of e(v) v: the discrete map's own slope wanders around it by +-3 %
    # (d(rebound)/de measured by central differences at e = 0.70, 0.73, 0.76: 0.98, 1.03,
    # 0.99 v; the contact's end falls between steps), hence 5 %
    v = c["v_app"]
    analytic = -E0 * (v / V_REF) ** -K_E * v * np.log(v / V_REF)
    assert grad == pytest.approx(analytic, rel=5e-2)
