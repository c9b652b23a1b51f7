"""The ranked table "what the simulation gets wrong": one finding per test, in words."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from .data import unit

EFFECT_KINDS = {
    "bias": "|Hedges g|",
    "spread": "|ln(sd_sim / sd_meas)|",
    "trend": "|slope x H range| / mean se",
    "pooled bias": "|mean z|",
    "pooled spread": "|mean z|",
}


@dataclass(frozen=True)
class Finding:
    """One test of the diagnosis. ``H`` is None for a trend or a pooled test (they span the
    heights), ``material`` None for a pooled test."""

    kind: str  # 'bias' | 'spread' | 'trend' | 'pooled bias' | 'pooled spread'
    material: str | None
    H: float | None
    kpi: str
    p: float
    p_adj: float  # Holm over every test of the diagnosis
    effect: float  # unitless, see EFFECT_KINDS[kind]
    flagged: bool
    text: str

    def to_dict(self) -> dict:
        return asdict(self) | {"effect_kind": EFFECT_KINDS[self.kind]}


def rank(findings: list[Finding]) -> list[Finding]:
    """Flagged first, then by adjusted p (untestable last), then by larger effect."""
    def key(f: Finding):
        p = f.p_adj if math.isfinite(f.p_adj) else math.inf
        e = f.effect if math.isfinite(f.effect) else -math.inf
        return (not f.flagged, p, -e)

    return sorted(findings, key=key)


def unit_suffix(kpi: str) -> str:
    u = unit(kpi)
    return f" {u}" if u else ""


def fmt(v: float) -> str:
    return f"{v:.4g}" if math.isfinite(v) else "n/a"


def bias_text(kpi: str, mean_m: float, mean_s: float, rel: float) -> str:
    u = unit_suffix(kpi)
    word = "too high" if mean_s > mean_m else "too low" if mean_s < mean_m else "equal"
    pct = f" ({100 * rel:+.1f} %)" if math.isfinite(rel) else ""
    return (f"mean {word} by {fmt(abs(mean_s - mean_m))}{u}{pct}: simulated {fmt(mean_s)}{u} "
            f"vs measured {fmt(mean_m)}{u}")


def spread_text(kpi: str, sd_m: float, sd_s: float) -> str:
    u = unit_suffix(kpi)
    word = "too small" if sd_s < sd_m else "too large" if sd_s > sd_m else "equal"
    ratio = fmt(sd_s / sd_m) if sd_m > 0 else "inf"
    return (f"spread {word}: simulated SD {fmt(sd_s)}{u} vs measured {fmt(sd_m)}{u} "
            f"(ratio {ratio})")


def trend_text(kpi: str, H: list[float], meas: list[float], sim: list[float], slope: float,
               ci: tuple[float, float]) -> str:
    u = unit_suffix(kpi)
    word = "rises" if slope > 0 else "falls" if slope < 0 else "is flat"
    return (f"residual {word} with H: {fmt(slope)}{u} per m (95% CI [{fmt(ci[0])}, "
            f"{fmt(ci[1])}]); over H {fmt(H[0])}-{fmt(H[-1])} m measured {fmt(meas[0])} -> "
            f"{fmt(meas[-1])}{u}, simulated {fmt(sim[0])} -> {fmt(sim[-1])}{u}")


def pooled_text(kind: str, kpi: str, Z: float, values: list[float]) -> str:
    u = unit_suffix(kpi) if kind == "bias" else ""
    what = "mean" if kind == "bias" else "spread"
    word = ("too low" if kind == "bias" else "too small") if Z < 0 else (
        "too high" if kind == "bias" else "too large")
    name = "bias" if kind == "bias" else "sd ratio"
    return (f"{what} {word} across {len(values)} conditions (Stouffer Z {Z:+.3g}): "
            f"{name} {fmt(min(values))} to {fmt(max(values))}{u}")
