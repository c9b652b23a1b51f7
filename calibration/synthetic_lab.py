"""The synthetic lab: "measured" KPIs that are simulations at hidden, known parameters.

* ``lab_measurements``: the lab's replicates at each height -> mean, SD, n per KPI and the
  mean contour (the measured contour for the MSE and the Fig. 22 analogue).
* ``identifiability``: hidden against calibrated parameters, and which parameters the KPIs
  pin down, judged from the solution set (all points with D >= 0.9 max).
* ``analytic_runner``: a stand-in for ``experiments.api.run_replicates`` (same signature): KPIs
  that are smooth known functions of the pellet parameters plus seeded replicate scatter, for
  fast tests of the campaign machinery (batching, store, resume, executors, failures).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from experiments.kpis import Contour, HeapKPIs
from experiments.kpis.registry import KPIContext, added_values, contour_kpis
from experiments.replicate import ReplicateResult
from jaxdem.driver.status import Status

from .store import Record

# The solution set must span less than this share of a factor's level range for the KPIs to
# "identify" the factor: half the range means the KPIs rule out at least half of it.
IDENTIFIED_RANGE = 0.5


def lab_measurements(records: Sequence[Record], kpis: Sequence[str]
                     ) -> dict[float, dict[str, Any]]:
    """Per height [m]: {kpi: (mean, sd, n)} over the usable lab replicates, and 'contour'
    (x (N,), mean height (N,)) when the replicates carry contours."""
    out: dict[float, dict[str, Any]] = {}
    for H in sorted({r.H for r in records}):
        rs = [r for r in records if r.H == H and r.usable]
        row: dict[str, Any] = {}
        for k in kpis:
            if contour_kpis([k]):  # formed against this very contour by the campaign
                continue
            v = np.array([r.kpis.get(k, np.nan) for r in rs], float)
            v = v[np.isfinite(v)]
            if v.size:
                row[k] = (float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0, v.size)
        cs = [r for r in rs if r.contour_h is not None]
        if cs:
            row["contour"] = (cs[0].contour_x, np.mean([r.contour_h for r in cs], axis=0))
        out[H] = row
    return out


def identifiability(hidden: Mapping[str, float], best: Mapping[str, float],
                    spread: Mapping[str, Mapping[str, float]], half_range: Mapping[str, float],
                    sigma: Mapping[str, float] | None = None) -> list[dict[str, Any]]:
    """One row per parameter: hidden, calibrated, error (physical and coded), the solution
    set's min-max and its share of the level range, and whether the KPIs identify it
    (share < IDENTIFIED_RANGE) and whether the hidden value lies inside the set's range.
    ``sigma``: parameter -> the propagated coded 1-sigma uncertainty of its calibrated value
    (see ``campaign.analysis.propagated_sigma``); the recovery is
    'within_3_sigma' when |error| <= 3 sigma + 0.1 (the 21-point grid spacing)."""
    rows = []
    for p, h in hidden.items():
        if p not in best:
            continue
        s = spread[p]
        step = 2 * half_range[p] / 20  # one grid spacing of the 21-point grid
        rows.append(dict(
            parameter=p, hidden=float(h), calibrated=float(best[p]),
            error=float(best[p] - h), error_coded=float((best[p] - h) / half_range[p]),
            set_min=float(s["min"]), set_max=float(s["max"]),
            range_fraction=float(s["range_fraction"]),
            identified=bool(s["range_fraction"] < IDENTIFIED_RANGE),
            hidden_in_set=bool(s["min"] - step <= h <= s["max"] + step)))
        if sigma is not None:
            sg = float(sigma[p])
            rows[-1].update(sigma_coded=sg, within_3_sigma=bool(
                abs(rows[-1]["error_coded"]) <= 3 * sg + 0.1))
    return rows


GRID_CODED = 0.1  # one step of the optimiser's 21-point grid, in coded units


def recovery(row: Mapping, k_sigma: float) -> tuple[bool, bool]:
    """(identified, recovered) of one ``identifiability`` row with its propagated sigma:
    identified when 3 sigma + one grid step < 1 coded unit (narrower than half the level
    range), recovered when also |error| <= k_sigma sigma + one grid step."""
    s = row.get("sigma_coded")
    ident = s is not None and bool(np.isfinite(s)) and 3 * s + GRID_CODED < 1.0
    return ident, bool(ident and abs(row["error_coded"]) <= k_sigma * s + GRID_CODED)


# ---- the analytic stand-in runner ---------------------------------------------------------
@dataclass
class AnalyticSnapshot:
    """The ``HeapSnapshot`` fields the store keeps, for a few spheres."""

    positions: np.ndarray
    velocities: np.ndarray
    sphere_centres: np.ndarray
    sphere_radii: np.ndarray
    sphere_body: np.ndarray

    @classmethod
    def seeded(cls, seed: int, n: int = 4) -> AnalyticSnapshot:
        rng = np.random.default_rng(seed)
        pos = rng.uniform(-0.05, 0.05, (n, 3))
        return cls(pos, rng.normal(0, 1e-3, (n, 3)), pos.copy(), rng.uniform(4e-3, 8e-3, n),
                   np.arange(n))


def analytic_kpis(p: Mapping[str, float], H: float, seed: int, noise: float = 0.01
                  ) -> HeapKPIs:
    """Known smooth functions of the pellet parameters (coded about the paper's levels) with
    seeded scatter of relative size ``noise``. e_PP barely matters (the paper's finding for
    heaps: restitution is hard to calibrate from them), mu_s_PP and mu_r_PP shape the heap,
    mu_s_PW sets the discharge time."""
    e, mr, ms = p.get("e_PP", 0.5), p.get("mu_r_PP", 0.45), p.get("mu_s_PP", 0.5)
    mw = p.get("mu_s_PW", 0.5)
    xe, xr, xs, xw = (e - 0.5) / 0.4, (mr - 0.45) / 0.45, (ms - 0.5) / 0.4, (mw - 0.5) / 0.4
    rng = np.random.default_rng(seed)
    z = rng.normal(size=4) * noise
    h = H / 0.3
    t_d = 0.20 * (1 + 0.12 * xw + 0.04 * xs + 0.02 * xw * xw) * h**0.1 * (1 + z[0])
    m_h = 0.28 * (1 + 0.10 * xs + 0.06 * xr - 0.05 * xs * xs + 0.004 * xe) / h**0.2 * (1 + z[1])
    H_c = 0.022 * (1 + 0.15 * xs + 0.10 * xr - 0.06 * xs * xr) * (1 + z[2])
    phi = 0.40 * (1 + 0.05 * xr + 0.02 * xs) * (1 + z[3])
    x = np.linspace(-0.075, 0.075, 100)
    width = 0.07 * (1 - 0.1 * xs)
    prof = H_c * np.clip(1 - np.abs(x) / width, 0, None)
    k = HeapKPIs(t_d=t_d, t_d_mass=t_d * 1.1, stuck_mass=0.0, m_h=m_h, contour=Contour(x, prof),
                 H_c=H_c, MSE=np.nan, V_h=m_h / 3600 / (1 - phi), rho_b=3600 * (1 - phi),
                 phi_h=phi, alpha=np.nan, n_heap=0, n_moving_on_scale=0, never_discharged=False,
                 never_mass_discharged=False, empty_heap=False)
    added = added_values(KPIContext(AnalyticSnapshot.seeded(seed), None, None, k))
    return dataclasses.replace(k, added=added) if added else k


def analytic_runner(scenario: Any, material: str, H: float | Sequence[float],
                    params: dict | Sequence[dict], seeds: Sequence[int], progress: bool = True,
                    out: Any = None, *, delay: float = 0.0, noise: float = 0.01,
                    fail: Mapping[str, Any] | None = None, log: str | None = None,
                    sharding: Any = None) -> list[ReplicateResult]:
    """``experiments.api.run_replicates``' contract, analytically.

    ``delay`` [s] per call (to let a test kill a campaign mid-batch). ``fail``: members whose
    parameter ``fail['param']`` exceeds ``fail['above']`` fail with ``fail['reason']``
    unless the remedy ``fail['cure']`` ('dt', default, or 'capacity') took effect in the
    scenario the campaign hands over (``ScenarioRef.load``: a dt_fraction below the
    scenario's, or a capacity_multiplier set); ``fail['persistent']``: they
    fail anyway. ``log``: a file that gets one line per call: device(s), dt_fraction,
    capacity_multiplier, then the member seeds. ``sharding``: a batch-axis NamedSharding
    (its devices are logged, comma-separated).
    """
    n = len(seeds)
    Hs = list(H) if isinstance(H, list | tuple) else [H] * n
    ps = list(params) if isinstance(params, list | tuple) else [dict(params or {})] * n
    sim = _effective_simulation(scenario)
    dev = ""
    if sharding is not None:
        dev = ",".join(str(d) for d in sharding.mesh.devices.flat)
    elif "jax" in sys.modules:  # which device ran it
        import jax.numpy as jnp

        dev = str(next(iter(jnp.zeros(()).devices())))
    if log:
        with open(log, "a") as fh:
            fh.write(f"{dev} {sim['dt_fraction']:.6g} {sim['capacity_multiplier']} "
                     f"{' '.join(str(int(s)) for s in seeds)}\n")
    if delay:
        time.sleep(delay)
    cured = False
    if fail:
        base = _effective_simulation(None)
        cured = (sim["capacity_multiplier"] != base["capacity_multiplier"]
                 if fail.get("cure", "dt") == "capacity"
                 else sim["dt_fraction"] < base["dt_fraction"])
    out_ = []
    for h, p, s in zip(Hs, ps, seeds, strict=True):
        p = dict(p)
        message, kpis = Status.OK.label, analytic_kpis(p, float(h), int(s), noise)
        if fail and p.get(fail["param"], 0.0) > fail["above"] and (
                fail.get("persistent") or not cured):
            message, kpis = str(fail.get("reason", Status.NONFINITE.label)), None
        out_.append(ReplicateResult(kpis, Status.parse(message), message, int(s), p, delay, 100,
                                    1000, material=material, H=float(h),
                                    snapshot=AnalyticSnapshot.seeded(int(s))))
    return out_


def _effective_simulation(scenario: Any) -> dict[str, Any]:
    """dt_fraction and capacity_multiplier ('default' where unset) of the scenario the campaign
    hands a runner (a ``ScenarioRef`` with its remedies applied; None: tiny as shipped)."""
    from .campaign.executors import ScenarioRef

    ref = scenario if isinstance(scenario, ScenarioRef) else ScenarioRef("tiny")
    sim = ref.load().simulation
    return dict(dt_fraction=float(sim["dt_fraction"]),
                capacity_multiplier=sim.get("capacity_multiplier", "default"))
