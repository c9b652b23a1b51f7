"""Shape of the heap-contour residual: offset, asymmetry, tilt and toe position.

Input (optional) is a profile CSV ``material,H,r,z_meas,z_sim`` (``#`` comments): one row per
radial position ``r`` [m] of the heap surface, measured and simulated heights [m] at the same
``r``; ``r < 0`` is the left of the heap centre, ``r > 0`` the right (a half profile with
``r >= 0`` only is allowed). The shape numbers are descriptive (one profile per side, no
replicates): they are reported, not tested.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .data import hkey, number, vocabulary

CONTOUR_COLUMNS = ("material", "H", "r", "z_meas", "z_sim")


@dataclass
class Profile:
    """One measured and simulated contour, sorted by ``r``; arrays of shape (m,)."""

    material: str
    H: float
    r: np.ndarray
    z_meas: np.ndarray
    z_sim: np.ndarray
    where: str


def read_contours(path: str | Path) -> list[Profile]:
    """Profiles of a contour CSV, one per (material, H), each with >= 3 points.

    Raises:
        ValueError: wrong header, unknown material, non-finite value, H <= 0, a duplicate
            (material, H, r), or a profile with fewer than 3 points; naming ``file:line``.
    """
    path = Path(path)
    materials, _ = vocabulary()
    rows = [(i, ln) for i, ln in enumerate(path.read_text().splitlines(), 1)
            if ln.strip() and not ln.lstrip().startswith("#")]
    header = [h.strip() for h in next(csv.reader([rows[0][1]]))] if rows else []
    if tuple(header) != CONTOUR_COLUMNS:
        raise ValueError(f"{path}: header must be {','.join(CONTOUR_COLUMNS)}")
    groups: dict[tuple, list] = {}
    seen: dict[tuple, str] = {}
    for (lineno, _), fields in zip(rows[1:], csv.reader(t for _, t in rows[1:])):
        where = f"{path}:{lineno}"
        if len(fields) != len(header):
            raise ValueError(f"{where}: expected {len(header)} fields, got {len(fields)}")
        rec = {k: v.strip() for k, v in zip(header, fields)}
        if rec["material"] not in materials:
            raise ValueError(f"{where}: material={rec['material']!r} is not one of {materials}")
        H, r, zm, zs = (number(where, k, rec[k]) for k in ("H", "r", "z_meas", "z_sim"))
        if H <= 0.0:
            raise ValueError(f"{where}: H={rec['H']!r} must be > 0")
        key = (rec["material"], hkey(H))
        if (key, r) in seen:
            raise ValueError(f"{where}: duplicate r={rec['r']!r} for material="
                             f"{rec['material']!r}, H={H:g} (first at {seen[key, r]})")
        seen[key, r] = where
        groups.setdefault(key, []).append((where, H, r, zm, zs))
    out = []
    for (mat, _), items in groups.items():
        if len(items) < 3:
            raise ValueError(f"{items[0][0]}: the profile of material={mat!r}, H={items[0][1]:g} "
                             f"has {len(items)} points; at least 3 are needed")
        a = np.array([it[2:] for it in items])
        a = a[np.argsort(a[:, 0], kind="stable")]
        out.append(Profile(mat, items[0][1], a[:, 0], a[:, 1], a[:, 2], items[0][0]))
    return out


@dataclass(frozen=True)
class ContourShape:
    """Residual shape of one profile (residual e = z_sim - z_meas, in m).

    offset: mean of e over r (trapezoidal); rmse: root mean square of e (trapezoidal);
    asymmetry: mean e on the right minus on the left (NaN for a half profile);
    tilt: least-squares slope of e against r (m per m);
    toe_meas / toe_sim: outermost |r| where the surface drops through the threshold,
    averaged over the sides where it does; toe_shift = toe_sim - toe_meas (> 0: the
    simulated heap runs out further).
    """

    material: str
    H: float
    offset: float
    rmse: float
    asymmetry: float
    tilt: float
    toe_meas: float
    toe_sim: float
    toe_shift: float
    threshold: float

    def summary(self) -> str:
        return (f"{self.material} H={self.H:g}: offset {self.offset:+.4g} m, rmse "
                f"{self.rmse:.4g} m, asymmetry {self.asymmetry:+.4g} m, tilt {self.tilt:+.3g}, "
                f"toe {self.toe_meas:.4g} -> {self.toe_sim:.4g} m ({self.toe_shift:+.4g} m)")


def _tmean(r: np.ndarray, y: np.ndarray) -> float:
    if r.size < 2 or np.ptp(r) == 0.0:
        return float(np.mean(y)) if y.size else math.nan
    return float(np.trapezoid(y, r) / np.ptp(r))


def toe_radius(r: np.ndarray, z: np.ndarray, threshold: float) -> float:
    """Outermost |r| at which ``z`` (on one side, any order) crosses down through
    ``threshold``, linearly interpolated; NaN when it never rises above or never drops."""
    order = np.argsort(np.abs(r), kind="stable")
    a, h = np.abs(r)[order], z[order]
    above = np.flatnonzero(h >= threshold)
    if above.size == 0 or above[-1] == a.size - 1:
        return math.nan
    j = above[-1]
    f = (h[j] - threshold) / (h[j] - h[j + 1])
    return float(a[j] + f * (a[j + 1] - a[j]))


def contour_shape(profile: Profile, toe_fraction: float = 0.05) -> ContourShape:
    """The residual shape of ``profile``; the toe threshold is ``toe_fraction`` of the
    measured peak height."""
    r, zm, zs = profile.r, profile.z_meas, profile.z_sim
    e = zs - zm
    thr = toe_fraction * float(np.max(zm))
    right, left = r >= 0.0, r <= 0.0
    full = bool(np.any(r < 0.0) and np.any(r > 0.0))
    asym = _tmean(r[right], e[right]) - _tmean(r[left], e[left]) if full else math.nan
    tilt = float(np.polyfit(r, e, 1)[0]) if np.ptp(r) > 0 else math.nan
    toes = []
    for side in (right, left) if full else (right | left,):
        tm, ts = toe_radius(r[side], zm[side], thr), toe_radius(r[side], zs[side], thr)
        if math.isfinite(tm) and math.isfinite(ts):
            toes.append((tm, ts))
    tm = float(np.mean([t[0] for t in toes])) if toes else math.nan
    ts = float(np.mean([t[1] for t in toes])) if toes else math.nan
    return ContourShape(profile.material, profile.H, _tmean(r, e),
                        math.sqrt(max(_tmean(r, e**2), 0.0)), asym, tilt, tm, ts, ts - tm, thr)
