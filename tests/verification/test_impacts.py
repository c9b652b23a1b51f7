"""Chung & Ooi (2011) tests 1-4 as one batch: normal and oblique impacts.

Members (one compile, one rollout):
  * test 1: two glass spheres (R = 10 mm) at +-10 m/s, e = 1;
  * test 3 (particle-particle): the same pair at +-1 m/s with e in {0.1, 0.3, 0.5, 0.7, 0.9};
  * test 2: an aluminium-alloy sphere (R = 0.1 m) at 0.2 m/s on a rigid plane, e = 1;
  * test 3 (particle-wall): an alumina sphere (R = 2.5 mm) at 3.9 m/s on the plane, e as above;
  * test 4: the alumina sphere at a resultant 3.9 m/s and incident angles 5..85 deg from the
    normal, e = 0.98, mu = 0.092 (Chung & Ooi's alumina values).
Each member gets its own dt = t_c / N_C (t_c its Hertz contact time), so every contact is
resolved by the same number of steps and all members finish in one rollout of N steps.
The plane is a two-triangle mesh wall; the "rigid" wall has E = 1e24 Pa (E* = E/(1-nu^2)).
"""

from __future__ import annotations

import numpy as np
import pytest
import vhelpers as vh

from jaxdem.setup.particles import pellets
from jaxdem.walls import primitives as pr
from jaxdem.walls.geometry import Wall

N_C = 400  # steps per elastic contact duration
N_PRE = 5  # steps of free flight before contact
# the damped contact lasts longer (1.51 t_c at e = 0.1: the tensile end of the unclipped
# damping force), so the rollout covers 1.6 t_c
N_STEPS = N_PRE + int(1.6 * N_C) + 20
RESTITUTIONS = (0.1, 0.3, 0.5, 0.7, 0.9)
ANGLES = (5.0, 10.0, 20.0, 30.0, 45.0, 60.0, 75.0, 85.0)  # incident, from the normal
MU_T4, E_T4, V_T4 = 0.092, 0.98, 3.9
R_GLASS, R_AL, R_ALU = 0.010, 0.10, 0.0025


def _cases():
    cases = [dict(kind="pp", mat=vh.GLASS, r=R_GLASS, vn=10.0, vt=0.0, e=1.0, mu=0.0, tag="t1")]
    cases += [dict(kind="pp", mat=vh.GLASS, r=R_GLASS, vn=1.0, vt=0.0, e=e, mu=0.0, tag="t3pp")
              for e in RESTITUTIONS]
    cases += [dict(kind="pw", mat=vh.AL_ALLOY, r=R_AL, vn=0.2, vt=0.0, e=1.0, mu=0.0, tag="t2")]
    cases += [dict(kind="pw", mat=vh.ALUMINA, r=R_ALU, vn=V_T4, vt=0.0, e=e, mu=0.0, tag="t3pw")
              for e in RESTITUTIONS]
    for a in ANGLES:
        th = np.radians(a)
        cases.append(dict(kind="pw", mat=vh.ALUMINA, r=R_ALU, vn=V_T4 * np.cos(th),
                          vt=V_T4 * np.sin(th), e=E_T4, mu=MU_T4, tag="t4", angle=a))
    for c in cases:
        if c["kind"] == "pp":  # each sphere at vn: approach speed 2 vn
            m = vh.sphere_mass(c["mat"], c["r"])
            c.update(m_eff=m / 2, r_eff=c["r"] / 2, es=vh.e_star(c["mat"], c["mat"]),
                     v_app=2 * c["vn"])
        else:
            c.update(m_eff=vh.sphere_mass(c["mat"], c["r"]), r_eff=c["r"],
                     es=vh.e_star(c["mat"], vh.RIGID), v_app=c["vn"])
        c["tc"] = vh.hertz_duration(c["m_eff"], c["r_eff"], c["es"], c["v_app"])
        c["dmax"] = vh.hertz_max_overlap(c["m_eff"], c["r_eff"], c["es"], c["v_app"])
        c["dt"] = c["tc"] / N_C
    return cases


CASES = _cases()


def _member(c):
    gap = N_PRE * c["dt"] * c["v_app"]
    r = c["r"]
    if c["kind"] == "pp":  # along x, far above the plane
        x = 0.5 * gap + r
        return pellets([[-x, 0, 1.0], [x, 0, 1.0]], r, "ball",
                       velocities=[[c["vn"], 0, 0], [-c["vn"], 0, 0]])
    return pellets([[0, 0, r + gap]], r, "ball", velocities=[[c["vt"], 0, -c["vn"]]])


@pytest.fixture(scope="module")
def impacts():
    mats = {"ball": vh.GLASS, "wall": vh.RIGID}
    base = {("ball", "ball"): vh.inter(1.0, 0.0), ("ball", "wall"): vh.inter(1.0, 0.0)}
    mp = []
    for c in CASES:
        it = vh.inter(c["e"], c["mu"])
        mp.append(vh.params({"ball": c["mat"], "wall": vh.RIGID},
                            {("ball", "ball"): it, ("ball", "wall"): it}))
    plate = Wall("plane", pr.plate_z((-0.5, 0.5), (-0.5, 0.5), 0.0), "wall")
    batch = vh.make_batch(mats, base, [plate], [_member(c) for c in CASES], mp,
                          dt_build=1e-9, dts=[c["dt"] for c in CASES], skin=1e-3,
                          caps=(8, 4, 4))
    final, tr = vh.run_trace(batch, N_STEPS)
    return final, tr


def _overlap(c, tr, b):
    pos = tr["pos"][:, b]
    if c["kind"] == "pp":
        return 2 * c["r"] - np.linalg.norm(pos[:, 1] - pos[:, 0], axis=1)
    return c["r"] - pos[:, 0, 2]


def _members(tag):
    return [(b, c) for b, c in enumerate(CASES) if c["tag"] == tag]


@pytest.mark.parametrize("tag", ["t1", "t2"])
def test_elastic_normal_impact_hertz(impacts, tag):
    """Tests 1 and 2: max overlap and contact duration within 1 % of Hertz theory."""
    _, tr = impacts
    (b, c), = _members(tag)
    dmax, tc = vh.contact_window(_overlap(c, tr, b), tr["t"][:, b])
    assert dmax == pytest.approx(c["dmax"], rel=1e-2)
    assert tc == pytest.approx(c["tc"], rel=1e-2)
    # elastic: the rebound speed equals the impact speed
    v_after = tr["vel"][-1, b, 0, 0] if c["kind"] == "pp" else tr["vel"][-1, b, 0, 2]
    assert abs(v_after) == pytest.approx(c["vn"], rel=1e-6)


@pytest.mark.parametrize("tag", ["t3pp", "t3pw"])
def test_damped_normal_impact_restitution(impacts, tag):
    """Test 3: measured restitution equals the input e within 1 %."""
    _, tr = impacts
    for b, c in _members(tag):
        if c["kind"] == "pp":
            v1 = tr["vel"][-1, b, 1, 0] - tr["vel"][-1, b, 0, 0]
            e = v1 / c["v_app"]
        else:
            e = tr["vel"][-1, b, 0, 2] / c["vn"]
        assert e == pytest.approx(c["e"], rel=1e-2), (c["e"], e)


def twin_oblique(c, dt, n_steps, gap_steps_dt):
    """Brute-force twin of one oblique wall impact, written independently in 2-D (x, z, spin
    about y) from the documented contact law and the engine's velocity-Verlet order.

    Returns (vx, vz, omega_y) after the run."""
    r, m = c["r"], vh.sphere_mass(c["mat"], c["r"])
    inertia = 0.4 * m * r * r
    es, gs = c["es"], vh.g_star(c["mat"], vh.RIGID)
    le = np.log(c["e"])
    beta = le / np.sqrt(le * le + np.pi**2)
    z, vz, vx, lz = r + c["vn"] * gap_steps_dt, -c["vn"], c["vt"], 0.0
    xi, fx, fz, ty = 0.0, 0.0, 0.0, 0.0

    def forces(z, vx, vz, lz, xi):
        d = r - z
        if d <= 0:
            return 0.0, 0.0, 0.0, 0.0
        sq = np.sqrt(r * d)
        kn, sn, st = 4 / 3 * es * sq, 2 * es * sq, 8 * gs * sq
        gn = -2 * np.sqrt(5 / 6) * beta * np.sqrt(sn * m)
        gt = -2 * np.sqrt(5 / 6) * beta * np.sqrt(st * m)
        vt = vx - lz / inertia * z  # contact point on the plane, lever z below the centre
        fn = kn * d + gn * (-vz)
        xi = xi + vt * dt
        fs = -st * xi
        lim = c["mu"] * abs(fn)
        if abs(fs) > lim:
            ft = np.sign(fs) * lim
            xi = -ft / st
        else:
            ft = fs - gt * vt
        return ft, fn, -z * ft, xi

    for _ in range(n_steps):
        vx += 0.5 * dt * fx / m
        vz += 0.5 * dt * fz / m
        lz += 0.5 * dt * ty
        z += dt * vz
        fx, fz, ty, xi = forces(z, vx, vz, lz, xi)
        vx += 0.5 * dt * fx / m
        vz += 0.5 * dt * fz / m
        lz += 0.5 * dt * ty
    return vx, vz, lz / inertia


def _rebound(tr, b):
    v = tr["vel"][-1, b, 0]
    return v[0], v[2], tr["omega"][-1, b, 0, 1]


def test_oblique_impact_gross_sliding_exact(impacts):
    """Tests 4/5, gross sliding (tan(theta) well above 7/2 mu (1 + e)): the tangential impulse
    is mu times the normal impulse at every step, so v_t' = v_t - mu (1 + e) v_n and
    omega' = 5 mu (1 + e) v_n / (2 R) (rigid-body impulse theory). Two known departures of the
    continuous model, both bounded: the first contact steps stick (the spring force
    8 G* sqrt(R d) xi grows like d^0.5 while mu F_n, dominated by damping, grows like d^0.25),
    worth < 1e-4 of v_t; and the plane contact's lever is R - d, not R (d/R < 0.4 %)."""
    _, tr = impacts
    limit = 3.5 * MU_T4 * (1 + E_T4)
    n = 0
    for b, c in _members("t4"):
        if np.tan(np.radians(c["angle"])) < 1.4 * limit:
            continue
        n += 1
        vx, vz, w = _rebound(tr, b)
        jn = vz + c["vn"]  # normal impulse / m, measured
        assert vx == pytest.approx(c["vt"] - MU_T4 * jn, rel=1e-4)
        assert vz == pytest.approx(E_T4 * c["vn"], rel=1e-4)
        assert w == pytest.approx(2.5 * MU_T4 * (1 + E_T4) * c["vn"] / c["r"], rel=4e-3)
    assert n >= 3


def test_oblique_impact_stick_regime_vs_twin(impacts):
    """Tests 4/5 in the stick / partial-slip regime: no closed form for the continuous
    Mindlin-Coulomb contact, so the reference is a brute-force twin (independent 2-D code of
    the same contact law) run with a 10x smaller step, i.e. the converged continuous solution.
    Tolerance: the engine's time-discretisation error, O(dt) at the stick-slip switches, at
    N_C = 400 steps per contact: < 1e-3 of the incident speed (measured: 3e-5). The twin at the
    engine's own dt agrees with the engine to 1e-9 (measured 1e-14), which checks the 3-D
    implementation against the 2-D derivation of the law.
    Theory trend (Maw, Barber & Fawcett 1976; Thornton & Yin 1991): tangential compliance
    makes the contact point rebound backwards (negative rebound angle) at intermediate
    incident angles, which a rigid Coulomb sticking model cannot give (it stops the contact
    point: v_x' = omega' R); the spin stays below the gross-sliding line."""
    _, tr = impacts
    for b, c in _members("t4"):
        vx, _vz, w = _rebound(tr, b)
        same = twin_oblique(c, c["dt"], N_STEPS, N_PRE * c["dt"])
        fine = twin_oblique(c, c["dt"] / 10, 10 * N_STEPS, N_PRE * c["dt"])
        scale = V_T4
        assert abs(vx - same[0]) < 1e-9 * scale and abs(w - same[2]) * c["r"] < 1e-9 * scale
        assert abs(vx - fine[0]) < 1e-3 * scale, (c["angle"], vx, fine[0])
        assert abs(w - fine[2]) * c["r"] < 1e-3 * scale, (c["angle"], w, fine[2])
        sliding_spin = 2.5 * MU_T4 * (1 + E_T4) * c["vn"] / c["r"]
        assert w <= sliding_spin * (1 + 4e-3)
    for angle in (10.0, 20.0):
        (b, c), = [(b, c) for b, c in _members("t4") if c["angle"] == angle]
        vx, _, w = _rebound(tr, b)
        assert vx - w * c["r"] < -0.02 * c["vt"]  # contact point rebounds backwards
