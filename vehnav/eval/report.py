"""Plots for people: horizontal error vs time around each outage, side slip underneath
(the paper's Figures 9/12/15/18 style). matplotlib is imported here only (``plot`` extra)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vehnav.drive import Truth
from vehnav.eval.metrics import Errors


def find_slip_column(truth: Truth) -> str | None:
    """The truth extra holding the rear side-slip angle [rad], if the drive has one."""
    cands = [k for k in truth.extras if "slip" in k and k.endswith("_rad")]
    rear = [k for k in cands if "rear" in k or k.endswith("_r_rad")]
    return (rear or cands or [None])[0]


def plot_outages(errors: dict[str, Errors], truth: Truth, outages, path: str | Path, margin_s: float = 10.0) -> Path:
    """One column per outage: horizontal error of each labelled solution (top) and the true
    rear side slip (bottom, when the truth has it). Writes a PNG and returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    slip_key = find_slip_column(truth)
    n = max(1, len(outages))
    fig, axes = plt.subplots(2 if slip_key else 1, n, figsize=(4.2 * n, 6 if slip_key else 3.4), squeeze=False,
                             sharex="col")
    for j, o in enumerate(outages):
        ax = axes[0, j]
        t0 = o.start_gps_s
        for label, e in errors.items():
            m = (e.t_gps_s >= t0 - margin_s) & (e.t_gps_s <= o.end_gps_s + margin_s)
            ax.plot(e.t_gps_s[m] - t0, e.horizontal_m[m], label=label, lw=1.3)
        ax.axvspan(0.0, o.end_gps_s - t0, color="0.9", zorder=0)
        ax.set_title(f"outage {o.label or j + 1}")
        ax.set_ylabel("horizontal error [m]")
        ax.grid(alpha=0.3)
        if j == 0:
            ax.legend(fontsize=8)
        if slip_key:
            axs = axes[1, j]
            m = (truth.t_gps_s >= t0 - margin_s) & (truth.t_gps_s <= o.end_gps_s + margin_s)
            axs.plot(truth.t_gps_s[m] - t0, np.degrees(truth.extras[slip_key][m]), color="k", lw=1.0)
            axs.axvspan(0.0, o.end_gps_s - t0, color="0.9", zorder=0)
            axs.set_ylabel("rear side slip [deg]")
            axs.grid(alpha=0.3)
        axes[-1, j].set_xlabel("time since outage start [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
