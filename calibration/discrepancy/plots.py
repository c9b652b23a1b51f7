"""Matplotlib figures (Agg) of a diagnosis: measured against simulated over H with error
bars, and contour residuals."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .contours import Profile
from .data import unit
from .diagnosis import Diagnosis


def measured_vs_simulated(diag: Diagnosis, kpi: str):
    """One panel per material: mean +- SD over H, measured and simulated; flagged
    conditions are ringed."""
    rows = [r for r in diag.rows if r.kpi == kpi]
    mats = list(dict.fromkeys(r.material for r in rows))
    fig, axes = plt.subplots(1, len(mats), figsize=(3.6 * len(mats), 3.2), squeeze=False)
    for ax, mat in zip(axes.ravel(), mats):
        rs = sorted((r for r in rows if r.material == mat), key=lambda r: r.H)
        H = np.array([r.H for r in rs])
        dx = 0.02 * max(float(np.ptp(H)), 1.0)  # side by side, so the bars do not overlap
        ax.errorbar(H - dx, [r.meas.mean for r in rs], yerr=[r.meas.sd for r in rs],
                    fmt="o-", capsize=3, color="k", label="measured")
        ax.errorbar(H + dx, [r.sim.mean for r in rs], yerr=[r.sim.sd for r in rs],
                    fmt="s--", capsize=3, color="tab:red", label="simulated")
        bad = [r for r in rs if r.flagged]
        if bad:
            ax.scatter([r.H + dx for r in bad], [r.sim.mean for r in bad], s=160,
                       facecolors="none", edgecolors="tab:orange", label="flagged")
        ax.set_title(mat)
        ax.set_xlabel("H [m]")
        u = unit(kpi)
        ax.set_ylabel(f"{kpi} [{u}]" if u else kpi)
        ax.legend(fontsize=7)
    fig.suptitle(f"{kpi}: measured vs simulated (mean +- SD)")
    fig.tight_layout()
    return fig


def contour_residuals(profiles: Sequence[Profile]):
    """Per profile: measured and simulated surface (top) and their residual (bottom)."""
    fig, axes = plt.subplots(2, len(profiles), figsize=(3.8 * len(profiles), 5),
                             squeeze=False, sharex="col")
    for j, p in enumerate(profiles):
        axes[0, j].plot(p.r, p.z_meas, "k-", label="measured")
        axes[0, j].plot(p.r, p.z_sim, "r--", label="simulated")
        axes[0, j].set_title(f"{p.material} H={p.H:g} m")
        axes[0, j].legend(fontsize=7)
        axes[1, j].plot(p.r, p.z_sim - p.z_meas, "b-")
        axes[1, j].axhline(0.0, color="0.6", lw=0.8)
        axes[1, j].set_xlabel("r [m]")
    axes[0, 0].set_ylabel("z [m]")
    axes[1, 0].set_ylabel("z_sim - z_meas [m]")
    fig.tight_layout()
    return fig
