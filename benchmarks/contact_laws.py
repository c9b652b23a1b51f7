"""The tangential laws and the restitution's time-step error, measured on single impacts.

    python -m benchmarks.contact_laws --json

float64, glass spheres (R = 5 mm) on a rigid plane and on each other. Prints JSON lines:

* ``case = "coulomb"``: the tangential-to-normal impulse ratio of a gross-sliding oblique impact
  (tangential speed 4x the normal one, mu_s = 0.4) for each tangential law and e in
  {0.1, 0.5, 0.9}; theory: exactly mu_s;
* ``case = "restitution"``: the measured restitution of a normal plane impact against the
  input e, for dt = t_c / n (t_c the elastic Hertz contact time) over n in ``--steps``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys

GLASS = dict(density=2800.0, youngs_modulus=4.8e10, poisson_ratio=0.20)
RIGID = dict(density=7800.0, youngs_modulus=1.0e24, poisson_ratio=0.30)
R, MU = 0.005, 0.4


def _impacts(cases, tangential: str):
    """Run every case (dict: kind, e, mu, vn, vt, dt) as one member; returns per member the
    (normal, tangential) impulse per unit mass on the first sphere. On the plane from its
    velocity change; between two spheres from the force along the line of centres at each step
    (the spheres slide past each other while they touch, so a fixed axis would mix the two)."""
    import jax
    import numpy as np

    from jaxdem.driver.run import Simulation
    from jaxdem.model import Capacities
    from jaxdem.setup.build import SimConfig, build
    from jaxdem.setup.materials import Interaction, Material, build_contact_params
    from jaxdem.setup.particles import pellets
    from jaxdem.stepping.rollout import check_no_overflow, rollout
    from jaxdem.walls import primitives as pr
    from jaxdem.walls.geometry import Wall

    mats = [Material("ball", **GLASS), Material("wall", **RIGID)]
    members, params = [], []
    for c in cases:
        gap = 5 * c["dt"] * c["vn"]
        if c["kind"] == "pp":
            x = 0.5 * gap + R
            members.append(pellets([[-x, 0, 1.0], [x, 0, 1.0]], R, "ball",
                                   velocities=[[c["vn"] / 2, c["vt"] / 2, 0],
                                               [-c["vn"] / 2, -c["vt"] / 2, 0]]))
        else:
            members.append(pellets([[0, 0, R + gap]], R, "ball",
                                   velocities=[[c["vt"], 0, -c["vn"]]]))
        it = Interaction(c["e"], c["mu"])
        params.append(build_contact_params(mats, {("ball", "ball"): it, ("ball", "wall"): it}))
    plate = Wall("plane", pr.plate_z((-0.5, 0.5), (-0.5, 0.5), 0.0), "wall")
    cfg = SimConfig(dt=1e-9, gravity=(0.0, 0.0, 0.0), skin=1e-3, dtype="float64",
                    capacities=Capacities(8, 4, 4), tangential=tangential, max_overlap=0.2)
    base = {("ball", "ball"): Interaction(1.0, 0.0), ("ball", "wall"): Interaction(1.0, 0.0)}
    model, body, info = build(mats, base, [plate], members, cfg, member_params=params)
    sim = Simulation(model, body, info)
    m = dataclasses.replace(sim.model, dt=jax.numpy.asarray([c["dt"] for c in cases]))
    n = max(c["n_steps"] for c in cases)
    final, tr = jax.jit(lambda mm, s: rollout(mm, s, sim.nl_fns, n,
                                              lambda a, b: (b.pos, b.force)))(m, sim.state)
    check_no_overflow(final)
    pos, force = np.asarray(tr[0]), np.asarray(tr[1])
    mass = GLASS["density"] * 4 / 3 * math.pi * R**3
    out = []
    for b, c in enumerate(cases):
        if c["kind"] == "pw":
            dv = np.asarray(final.vel[b, 0]) - np.asarray(sim.state.vel[b, 0])
            out.append((abs(dv[2]), math.hypot(dv[0], dv[1])))
            continue
        nrm = pos[:, b, 1] - pos[:, b, 0]
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        f = force[:, b, 0]
        f_n = -np.sum(f * nrm, axis=1)
        f_t = np.linalg.norm(f + f_n[:, None] * nrm, axis=1)
        out.append((c["dt"] * f_n.sum() / mass, c["dt"] * f_t.sum() / mass))
    return out


def _hertz_tc(kind: str, v: float) -> float:
    m = GLASS["density"] * 4 / 3 * math.pi * R**3
    e = lambda a, b: 1 / ((1 - a["poisson_ratio"] ** 2) / a["youngs_modulus"]  # noqa: E731
                          + (1 - b["poisson_ratio"] ** 2) / b["youngs_modulus"])
    m_eff, r_eff, es = (m / 2, R / 2, e(GLASS, GLASS)) if kind == "pp" else (m, R, e(GLASS, RIGID))
    return 2.868 * (m_eff**2 / (r_eff * es**2 * v)) ** 0.2


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, nargs="+", default=[12, 25, 50, 100, 200, 400, 800])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    out = []
    cases = [dict(kind=k, e=e, mu=MU, vn=1.0, vt=4.0) for k in ("pw", "pp")
             for e in (0.1, 0.5, 0.9)]
    for c in cases:
        c["dt"] = _hertz_tc(c["kind"], c["vn"]) / 400
        c["n_steps"] = 5 + int(1.7 * 400) + 20
    for law in ("liggghts", "strict"):
        for c, (jn, jt) in zip(cases, _impacts(cases, law)):
            out.append(dict(case="coulomb", law=law, contact=c["kind"], e=c["e"], mu=MU,
                            steps_per_contact=400, impulse_ratio=jt / jn,
                            ratio_over_mu=jt / jn / MU, dtype="float64",
                            device=str(jax.devices()[0])))
    rest = [dict(kind="pw", e=e, mu=0.0, vn=1.0, vt=0.0, n=n) for e in (0.1, 0.5, 0.9)
            for n in args.steps]
    for c in rest:
        c["dt"] = _hertz_tc("pw", 1.0) / c["n"]
        c["n_steps"] = int(1.7 * c["n"]) + 30
    for c, (jn, _) in zip(rest, _impacts(rest, "liggghts")):
        e = jn / c["vn"] - 1.0
        out.append(dict(case="restitution", e_input=c["e"], dt_over_tc=1.0 / c["n"],
                        steps_per_contact=c["n"], e_measured=e, relative_error=e / c["e"] - 1,
                        dtype="float64", device=str(jax.devices()[0])))
    for o in out:
        print(json.dumps(o) if args.json else o)
    return 0


if __name__ == "__main__":
    sys.exit(main())
