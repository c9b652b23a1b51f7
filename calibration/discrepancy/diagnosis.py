"""``diagnose``: bias, spread and trend of simulated against measured KPIs, Holm-corrected.

The family of tests (one Holm correction over all of them): per matched (material, H, kpi)
one Welch bias test and one F variance-ratio test, per (material, kpi) with >= 2 heights one
trend test of the residual against H, and per kpi with >= 2 conditions one pooled bias and
one pooled spread test (Stouffer's signed combination over materials and heights: a
departure in the same direction everywhere, each too small to pass the correction alone,
adds up). Brown-Forsythe (replicate data on both sides) is
reported beside the F test as a robustness check and is not in the family, so that giving
replicates does not change the number of tests. A condition is flagged when a test's
adjusted p is below ``alpha``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .contours import ContourShape, Profile, contour_shape, read_contours
from .data import KPIRecord, KPITable, match_conditions, read_kpi_table, require_spread
from .statistics import (
    BiasTest,
    PooledTest,
    SpreadTest,
    TrendTest,
    bias_lower_tail,
    brown_forsythe,
    holm,
    spread_lower_tail,
    stouffer,
    variance_ratio,
    welch,
    welch_slope,
    wls_slope,
)
from .table import Finding, bias_text, fmt, pooled_text, rank, spread_text, trend_text

NAN = float("nan")


@dataclass
class ConditionRow:
    """Bias and spread at one (material, H, kpi)."""

    meas: KPIRecord
    sim: KPIRecord
    bias: BiasTest
    spread: SpreadTest | None  # None when spread tests are skipped
    W_bf: float = NAN
    p_bf: float = NAN  # Brown-Forsythe, replicate data on both sides only
    p_bias_adj: float = NAN
    p_sd_adj: float = NAN
    flagged_bias: bool = False
    flagged_spread: bool = False
    note: str = ""

    material = property(lambda self: self.meas.material)
    H = property(lambda self: self.meas.H)
    kpi = property(lambda self: self.meas.kpi)

    @property
    def flagged(self) -> bool:
        return self.flagged_bias or self.flagged_spread

    def to_dict(self) -> dict:
        b, s = self.bias, self.spread
        return dict(
            material=self.material, H=self.H, kpi=self.kpi,
            n_meas=self.meas.n, n_sim=self.sim.n,
            mean_meas=self.meas.mean, mean_sim=self.sim.mean,
            sd_meas=self.meas.sd, sd_sim=self.sim.sd,
            bias=b.bias, se=b.se, df=b.df, bias_z=b.t, ci_low=b.ci_low, ci_high=b.ci_high,
            p_bias=b.p, p_bias_adj=self.p_bias_adj, rel_bias=b.rel_bias, hedges_g=b.hedges_g,
            sd_ratio=NAN if s is None else s.sd_ratio, F=NAN if s is None else s.F,
            p_sd=NAN if s is None else s.p, p_sd_adj=self.p_sd_adj,
            W_bf=self.W_bf, p_bf=self.p_bf,
            flagged_bias=self.flagged_bias, flagged_spread=self.flagged_spread,
            flagged=self.flagged, note=self.note,
        )


@dataclass
class TrendRow:
    """The residual r(H) = mean_sim - mean_meas of one (material, kpi) against H; arrays
    (k,) in ascending H."""

    material: str
    kpi: str
    H: np.ndarray
    residual: np.ndarray
    se: np.ndarray
    mean_meas: np.ndarray
    mean_sim: np.ndarray
    test: TrendTest | None  # None: not testable (see note)
    p_adj: float = NAN
    flagged: bool = False
    note: str = ""

    def to_dict(self) -> dict:
        t = self.test
        get = (lambda k: NAN) if t is None else (lambda k: getattr(t, k))
        return dict(
            material=self.material, kpi=self.kpi, k=int(self.H.size), H=self.H.tolist(),
            residual=self.residual.tolist(), se=self.se.tolist(),
            slope=get("slope"), slope_se=get("se"), ci_low=get("ci_low"),
            ci_high=get("ci_high"), df=get("df"), p=get("p"), p_adj=self.p_adj,
            method=None if t is None else t.method, p_known_se=get("p_known_se"),
            flagged=self.flagged, note=self.note,
        )


@dataclass
class PooledRow:
    """One kpi's bias or spread tests pooled over its matched conditions (Stouffer)."""

    kind: str  # 'bias' | 'spread'
    kpi: str
    conditions: list[tuple[str, float]]  # (material, H) pooled
    test: PooledTest
    values: list[float]  # the per-condition biases or sd ratios, for the words
    p_adj: float = NAN
    flagged: bool = False

    def to_dict(self) -> dict:
        return dict(kind=self.kind, kpi=self.kpi, m=self.test.m,
                    conditions=[dict(material=m, H=h) for m, h in self.conditions],
                    Z=self.test.Z, p=self.test.p, p_adj=self.p_adj, flagged=self.flagged)


@dataclass
class Diagnosis:
    """Result of :func:`diagnose`; ``findings`` is the ranked table."""

    rows: list[ConditionRow]
    trends: list[TrendRow]
    pooled: list[PooledRow]
    findings: list[Finding]
    contours: list[ContourShape]
    only_measured: list[KPIRecord]
    only_simulated: list[KPIRecord]
    alpha: float
    spread_tested: bool
    measured_path: str = ""
    simulated_path: str = ""
    n_tests: int = 0
    notes: list[str] = field(default_factory=list)
    contour_profiles: list[Profile] = field(default_factory=list)

    @property
    def flagged(self) -> list[Finding]:
        return [f for f in self.findings if f.flagged]

    def summary(self) -> str:
        w = 100
        lines = [
            " Model discrepancy: what the simulation gets wrong ".center(w, "="),
            f"measured:  {self.measured_path}",
            f"simulated: {self.simulated_path}",
            f"{len(self.rows)} matched conditions, {len(self.trends)} trends, "
            f"{len(self.pooled)} pooled, {self.n_tests} "
            f"tests; Holm-adjusted alpha {self.alpha:g}; {len(self.flagged)} flagged",
            "-" * w,
            f"{'':2}{'test':<14}{'material':<9}{'H':>7} {'kpi':<6}{'p':>10}{'p adj':>10}"
            f"{'effect':>8}  what",
        ]
        for f in self.findings:
            H = "all" if f.H is None else f"{f.H:g}"
            mat = "all" if f.material is None else f.material
            lines.append(f"{'*' if f.flagged else ' ':2}{f.kind:<14}{mat:<9}{H:>7} "
                         f"{f.kpi:<6}{_p(f.p):>10}{_p(f.p_adj):>10}{fmt(f.effect):>8}  {f.text}")
        for c in self.contours:
            lines.append(f"contour {c.summary()}")
        for side, conds in (("measured", self.only_measured), ("simulated", self.only_simulated)):
            for c in conds:
                lines.append(f"unmatched ({side} only): {c.material} H={c.H:g} {c.kpi} "
                             f"({c.where})")
        lines += self.notes
        return "\n".join(lines)


def _p(p: float) -> str:
    return "n/a" if not math.isfinite(p) else f"{p:.2e}" if p < 1e-3 else f"{p:.4f}"


def _as_table(t: KPITable | str | Path) -> KPITable:
    return t if isinstance(t, KPITable) else read_kpi_table(t)


def diagnose(measured: KPITable | str | Path, simulated: KPITable | str | Path, *,
             alpha: float = 0.05, spread: bool = True, pooled: bool = True,
             contours: Sequence[Profile] | str | Path | None = None,
             toe_fraction: float = 0.05, trend: str = "welch") -> Diagnosis:
    """Diagnose ``simulated`` against ``measured`` (tables or CSV paths, either layout).

    ``trend``: 'welch' (:func:`~.statistics.welch_slope`, the within-condition variances,
    Satterthwaite df) or 'wls' (:func:`~.statistics.wls_slope`, weights 1/se^2, scale on
    k-2 df; with three heights that leaves 1 df and almost no power).

    Raises:
        ValueError: bad input (see :func:`~calibration.discrepancy.data.read_kpi_table`),
            no condition in common, or n < 2 at a matched condition while ``spread`` is on.
    """
    if trend not in ("welch", "wls"):
        raise ValueError(f"trend={trend!r} must be 'welch' or 'wls'")
    mt, st = _as_table(measured), _as_table(simulated)
    matched = match_conditions(mt, st)
    if spread:
        require_spread(matched.pairs)
    profiles = read_contours(contours) if isinstance(contours, str | Path) else contours or []

    rows = []
    for m, s in matched.pairs:
        b = welch(m.mean, m.sd, m.n, s.mean, s.sd, s.n)
        row = ConditionRow(m, s, b, variance_ratio(m.sd, m.n, s.sd, s.n) if spread else None)
        if b.se == 0.0:
            row.note = "both SDs are 0: no bias test"
        if spread and m.values is not None and s.values is not None:
            row.W_bf, row.p_bf = brown_forsythe(m.values, s.values)
        rows.append(row)

    trends = []
    groups: dict[tuple[str, str], list[ConditionRow]] = {}
    for row in rows:
        groups.setdefault((row.material, row.kpi), []).append(row)
    for (mat, kpi), rs in groups.items():
        if len(rs) < 2:
            continue
        rs = sorted(rs, key=lambda r: r.H)
        H = np.array([r.H for r in rs])
        res = np.array([r.bias.bias for r in rs])
        se = np.array([r.bias.se for r in rs])
        tr = TrendRow(mat, kpi, H, res, se, np.array([r.meas.mean for r in rs]),
                      np.array([r.sim.mean for r in rs]), None)
        if trend == "welch":
            if np.all(se == 0.0):
                tr.note = "every SD is 0: no trend test"
            else:
                tr.test = welch_slope(H, res, [r.meas.sd**2 / r.meas.n for r in rs],
                                      [r.meas.n for r in rs],
                                      [r.sim.sd**2 / r.sim.n for r in rs], [r.sim.n for r in rs])
        elif np.any(se == 0.0):
            tr.note = "a condition has se = 0 (both SDs 0): no weighted trend"
        else:
            tr.test = wls_slope(H, res, se)
            if tr.test.method == "z-2points":
                tr.note = "2 heights: line through both points, z test from their se"
        trends.append(tr)

    pools = []
    by_kpi: dict[str, list[ConditionRow]] = {}
    for row in rows:
        by_kpi.setdefault(row.kpi, []).append(row)
    for kpi, rs in by_kpi.items() if pooled else ():
        kinds = [("bias", lambda r: bias_lower_tail(r.bias), lambda r: r.bias.bias)]
        if spread:
            kinds.append(("spread", lambda r: spread_lower_tail(r.spread),
                          lambda r: r.spread.sd_ratio))
        for kind, tail, value in kinds:
            use = [r for r in rs if math.isfinite(tail(r))]
            if len(use) >= 2:
                pools.append(PooledRow(kind, kpi, [(r.material, r.H) for r in use],
                                       stouffer([tail(r) for r in use]),
                                       [value(r) for r in use]))

    # one Holm family over every test that could be run
    slots = [(r, "bias", r.bias.p) for r in rows]
    slots += [(r, "spread", r.spread.p) for r in rows if r.spread is not None]
    slots += [(t, "trend", t.test.p) for t in trends if t.test is not None]
    slots += [(pr, "pooled", pr.test.p) for pr in pools]
    adj = holm([p for _, _, p in slots])
    findings = []
    for (obj, kind, p), pa in zip(slots, adj):
        flag = bool(np.isfinite(pa) and pa < alpha)
        if kind == "bias":
            obj.p_bias_adj, obj.flagged_bias = float(pa), flag
            effect = abs(obj.bias.hedges_g)
            text = bias_text(obj.kpi, obj.meas.mean, obj.sim.mean, obj.bias.rel_bias)
            findings.append(Finding(kind, obj.material, obj.H, obj.kpi, p, float(pa),
                                    effect, flag, text))
        elif kind == "spread":
            obj.p_sd_adj, obj.flagged_spread = float(pa), flag
            ratio = obj.spread.sd_ratio
            effect = abs(math.log(ratio)) if 0.0 < ratio < math.inf else (
                math.inf if ratio in (0.0, math.inf) else NAN)
            text = spread_text(obj.kpi, obj.meas.sd, obj.sim.sd)
            if math.isfinite(obj.p_bf):
                text += f"; Brown-Forsythe p {_p(obj.p_bf)}"
            findings.append(Finding(kind, obj.material, obj.H, obj.kpi, p, float(pa),
                                    effect, flag, text))
        elif kind == "pooled":
            obj.p_adj, obj.flagged = float(pa), flag
            findings.append(Finding(f"pooled {obj.kind}", None, None, obj.kpi, p, float(pa),
                                    abs(obj.test.Z) / math.sqrt(obj.test.m), flag,
                                    pooled_text(obj.kind, obj.kpi, obj.test.Z, obj.values)))
        else:
            obj.p_adj, obj.flagged = float(pa), flag
            t = obj.test
            effect = abs(t.slope * float(np.ptp(obj.H))) / float(np.mean(obj.se))
            text = trend_text(obj.kpi, obj.H.tolist(), obj.mean_meas.tolist(),
                              obj.mean_sim.tolist(), t.slope, (t.ci_low, t.ci_high))
            findings.append(Finding(kind, obj.material, None, obj.kpi, p, float(pa),
                                    effect, flag, text))
    notes = []
    if not spread:
        notes.append("spread tests skipped (spread=False)")
    return Diagnosis(
        rows=rows, trends=trends, pooled=pools, findings=rank(findings),
        contours=[contour_shape(p, toe_fraction) for p in profiles],
        only_measured=matched.only_measured, only_simulated=matched.only_simulated,
        alpha=alpha, spread_tested=spread, measured_path=mt.path, simulated_path=st.path,
        n_tests=int(np.isfinite(adj).sum()), notes=notes, contour_profiles=list(profiles),
    )
