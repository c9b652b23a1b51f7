"""A fast stand-in world for the attribution: analytic KPIs and a test world that hides an
effect.

KPIs t_d [s], m_h [kg], H_c [m], phi_h [-] of one material at drop heights H, as analytic
functions of three base parameters (mu_s, mu_r, e; quadratic in them, no H interaction), the
candidates' parameters and H, with normal replicate scatter. Signatures:

* ``wall_asperities`` (asperity): widens the spread of t_d;
* ``breakage`` (breakage_rate): porosity falls with H;
* ``air_drag`` (drag): discharge time up, more so at large H;
* ``moisture`` (water): heap mass and height up, more so at large H.

The decoy ``cohesion`` (not a candidate) raises m_h, H_c, phi_h and t_d in proportion to 1/H;
breakage reproduces its porosity part and no candidate the rest. :func:`draw_case` hides one
case (a candidate, the decoy, a base shift, or nothing), :func:`run_pipeline` attributes it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .attribution import Attribution, Candidate, Condition, Param, attribute
from .data import KPIRecord, KPITable, hkey
from .emulator import Key

KPIS = ("t_d", "m_h", "H_c", "phi_h")
HEIGHTS = (1.0, 3.0, 4.665)
CALIBRATION = (1.0, 3.0)  # fitted; 4.665 (the rig's height) is held out
MATERIAL = "pellet"

BASE = (Param("mu_s", 0.2, 0.8, 0.5), Param("mu_r", 0.05, 0.45, 0.25), Param("e", 0.2, 0.8, 0.5))
CANDIDATES = (
    Candidate("wall_asperities", (Param("asperity", 0.0, 1.0, 0.0),)),
    Candidate("breakage", (Param("breakage_rate", 0.0, 1.0, 0.0),)),
    Candidate("air_drag", (Param("drag", 0.0, 1.0, 0.0),)),
    Candidate("moisture", (Param("water", 0.0, 1.0, 0.0),)),
)
DECOY = "cohesion"
DEFAULTS = {**{p.name: p.default for p in BASE},
            **{q.name: q.default for c in CANDIDATES for q in c.params}, DECOY: 0.0}
MEASUREMENT_SD = {"t_d": 0.03, "m_h": 0.1, "H_c": 0.001, "phi_h": 0.001}
# magnitudes [low, high] drawn for each hidden effect: low is the detection threshold, the
# smallest magnitude whose measured power (right cause, parameter within 3 se) reached 95 %
# over 30 cases (seeds 20000-20029, ``detection_power``; calibration/README.md)
DETECTABLE = {"asperity": (0.8, 1.0), "breakage_rate": (0.5, 1.0), "drag": (0.8, 1.0),
              "water": (0.8, 1.0), DECOY: (0.8, 1.5)}


def kpis(p: Mapping[str, np.ndarray], H: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per kpi (mean, sd), arrays of the parameters' shape (N,); a parameter missing from
    ``p`` takes its calibrated (base) or neutral (candidate, decoy) value."""
    def g(name):
        return np.asarray(p.get(name, DEFAULTS[name]), float)

    us = (g("mu_s") - 0.5) / 0.3
    ur = (g("mu_r") - 0.25) / 0.2
    ue = (g("e") - 0.5) / 0.3
    a, b, c, w, k = (g(n) for n in ("asperity", "breakage_rate", "drag", "water", DECOY))
    t_d = (4.6 + 0.30 * us + 0.10 * ur + 0.03 * ue + 0.05 * us**2 + 0.08 * (H - 3.0)
           + c * (0.10 + 0.25 * (H - 1.0)) + 0.02 * a + 0.15 * k / H)
    m_h = (41.0 + 1.5 * ur + 0.8 * us - 0.3 * ue + 0.2 * ur * us - 0.3 * (H - 3.0)
           + w * (0.3 + 0.6 * H) + 1.2 * k / H)
    H_c = (0.20 + 0.015 * ur + 0.010 * us - 0.002 * ue + 0.002 * (H - 3.0) + 0.004 * w * H
           + 0.010 * k / H)
    phi = (0.45 - 0.008 * us + 0.006 * ue + 0.003 * ur + 0.002 * (H - 3.0)
           - 0.010 * b * (H - 1.0) + 0.008 * k / H)
    one = np.ones_like(us)
    return {"t_d": (t_d, 0.10 * np.exp(0.05 * us + 1.6 * a)),
            "m_h": (m_h, 0.40 * np.exp(0.05 * ur) * one),
            "H_c": (H_c * one, 0.004 * one), "phi_h": (phi * one, 0.004 * one)}


class StandIn:
    """The stand-in simulator (:class:`~.attribution.Simulator`, with a vectorised
    ``run_batch``); ``hidden`` parameters (the truth the pipeline never sees) are added to
    every run."""

    def __init__(self, hidden: Mapping[str, float] | None = None) -> None:
        self.hidden = dict(hidden or {})

    def run_batch(self, points: list[dict[str, float]], conditions: list[Condition],
                  replicates: int, seed: int) -> list[dict[Key, np.ndarray]]:
        rng = np.random.default_rng(seed)
        full = [{**DEFAULTS, **self.hidden, **pt} for pt in points]
        arr = {n: np.array([f[n] for f in full], float) for n in DEFAULTS}
        out: list[dict[Key, np.ndarray]] = [{} for _ in points]
        for c in conditions:
            for kpi, (mu, sd) in kpis(arr, c.H).items():
                vals = mu[:, None] + sd[:, None] * rng.standard_normal((len(points), replicates))
                for o, v in zip(out, vals):
                    o[(c.material, hkey(c.H), kpi)] = v
        return out

    def run(self, params: dict[str, float], conditions: list[Condition], replicates: int,
            seed: int) -> dict[Key, np.ndarray]:
        return self.run_batch([params], conditions, replicates, seed)[0]


@dataclass
class Case:
    """A hidden truth and the measured data it produced. ``kind``: 'candidate', 'decoy',
    'base' or 'none'; ``cause``/``param``/``magnitude``: the candidate (or decoy) switched on;
    ``base``: the true base parameters."""

    seed: int
    kind: str
    cause: str | None
    param: str | None
    magnitude: float
    base: dict[str, float]
    measured: KPITable

    @property
    def hidden(self) -> dict[str, float]:
        h = dict(self.base)
        if self.param is not None:
            h[self.param] = self.magnitude
        return h


def measure(hidden: Mapping[str, float], seed: int, n: Sequence[int] | None = None,
            heights: Sequence[float] = HEIGHTS) -> KPITable:
    """Lab data of the world ``hidden``: per height n replicates (3..6 drawn when not given)
    of every kpi, each with the measurement noise of :data:`MEASUREMENT_SD`."""
    rng = np.random.default_rng([seed, 1])
    conds = []
    for i, H in enumerate(heights):
        m = int(rng.integers(3, 7)) if n is None else int(n[i])
        for kpi, (mu, sd) in kpis({k: np.array([v]) for k, v in hidden.items()}, H).items():
            v = (mu[0] + sd[0] * rng.standard_normal(m)
                 + MEASUREMENT_SD[kpi] * rng.standard_normal(m))
            conds.append(KPIRecord(MATERIAL, H, kpi, float(v.mean()), float(v.std(ddof=1)), m,
                                   f"lab:{len(conds) + 1}", values=v))
    return KPITable("stand-in lab", "replicate", conds)


def draw_case(seed: int, kind: str | None = None, cause: str | None = None,
              magnitude: float | None = None) -> Case:
    """Draw a hidden truth from ``seed`` (kind uniform over candidate / decoy / base / none,
    the candidate uniform, its magnitude uniform over :data:`DETECTABLE`) unless given, and
    its measured data."""
    rng = np.random.default_rng([seed, 0])
    kind = kind or str(rng.choice(["candidate", "decoy", "base", "none"]))
    base = {p.name: p.default for p in BASE}
    param = None
    if kind == "candidate":
        cand = next(c for c in CANDIDATES if c.name == cause) if cause else \
            CANDIDATES[int(rng.integers(len(CANDIDATES)))]
        cause, param = cand.name, cand.params[0].name
    elif kind == "decoy":
        cause = param = DECOY
    elif kind == "base":
        # one to three base parameters shifted by 0.25 to 0.6 of the half-range
        for j in rng.choice(len(BASE), int(rng.integers(1, 4)), replace=False):
            p = BASE[j]
            base[p.name] = p.default + rng.choice([-1, 1]) * rng.uniform(0.25, 0.6) * (
                p.high - p.low) / 2
    elif kind != "none":
        raise ValueError(f"kind={kind!r}")
    mag = 0.0
    if param is not None:
        lo, hi = DETECTABLE[param]
        mag = float(rng.uniform(lo, hi)) if magnitude is None else float(magnitude)
    case = Case(seed, kind, cause, param, mag, base, KPITable("", "replicate", []))
    case.measured = measure(case.hidden, seed)
    return case


def run_pipeline(measured: KPITable, world: StandIn | None = None,
                 candidates: Sequence[Candidate] = CANDIDATES,
                 base: Sequence[Param] = BASE, *, seed: int = 0, replicates: int = 24,
                 **kw) -> Attribution:
    """:func:`~.attribution.attribute` on the stand-in (calibration heights
    :data:`CALIBRATION`, the lab's measurement noise known). Runs are cheap here, so the
    emulator designs get ``replicates`` per point: with few, the emulator's own noise makes
    the LRT anti-conservative (a candidate absorbs it)."""
    return attribute(measured, world or StandIn(), candidates, base, calibration=CALIBRATION,
                     measurement_sd=MEASUREMENT_SD, seed=seed, replicates=replicates, **kw)


@dataclass
class Outcome:
    """One drawn case against its attribution."""

    case: Case
    status: str
    cause: str | None
    value: float  # the fitted value of the true cause's parameter (NaN if not attributed)
    se: float

    @property
    def right(self) -> bool:
        """The expected verdict: the cause and its parameter within 3 se for a candidate,
        'unexplained' for the decoy, 'none' for a base shift or nothing."""
        if self.case.kind == "candidate":
            return (self.status == "explained" and self.cause == self.case.cause
                    and abs(self.value - self.case.magnitude) <= 3.0 * self.se)
        return self.status == ("unexplained" if self.case.kind == "decoy" else "none")

    @property
    def false_attribution(self) -> bool:
        return self.status == "explained" and self.cause != self.case.cause


def evaluate(case: Case, **kw) -> Outcome:
    att = run_pipeline(case.measured, seed=case.seed, **kw)
    v = att.verdict
    val = se = float("nan")
    if v["status"] == "explained" and case.param in v["params"]:
        val, se = v["params"][case.param]["value"], v["params"][case.param]["se"]
    return Outcome(case, v["status"], v["cause"], val, se)


def rates(seeds: Sequence[int], **kw) -> dict[str, float | int]:
    """Over the cases drawn from ``seeds``: right-cause rate for candidates, right-verdict
    rates per kind, false-attribution rate on decoy and no-effect cases, and counts."""
    outs = [evaluate(draw_case(s), **kw) for s in seeds]
    res: dict[str, float | int] = {"cases": len(outs)}
    for kind in ("candidate", "decoy", "base", "none"):
        o = [x for x in outs if x.case.kind == kind]
        res[f"n_{kind}"] = len(o)
        res[f"right_{kind}"] = float(np.mean([x.right for x in o])) if o else float("nan")
        res[f"false_{kind}"] = float(np.mean([x.false_attribution for x in o])) if o else \
            float("nan")
    return res


def detection_power(cause: str, magnitudes: Sequence[float], seeds: Sequence[int],
                    **kw) -> np.ndarray:
    """Rate of the right cause (and parameter within 3 se) against magnitude (k,), each over
    the cases drawn from ``seeds`` with that candidate switched on at that magnitude."""
    return np.array([np.mean([evaluate(draw_case(s, "candidate", cause, m), **kw).right
                              for s in seeds]) for m in magnitudes])


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m calibration.discrepancy.standin [N]``: the rates over seeds 0..N-1 (300)
    and the detection power of each candidate over magnitudes (20 seeds each)."""
    import sys

    args = list(sys.argv[1:] if argv is None else argv)
    n = int(args[0]) if args else 300
    for k, v in rates(range(n)).items():
        print(f"{k:>16} {v}")
    mags = np.linspace(0.0, 1.0, 6)
    for c in CANDIDATES:
        pw = detection_power(c.name, mags, range(10_000, 10_020))
        print(f"{c.name:>16} " + " ".join(f"{m:.1f}:{p:.2f}" for m, p in zip(mags, pw)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
