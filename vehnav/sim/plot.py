"""``--plot``: the track with the outage windows, and the rear side slip against time (PNG)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vehnav import frames
from vehnav.drive import Drive


def plot_drive(drive: Drive, path: str | Path) -> Path:
    """Write a two-panel PNG: the truth track in ENU (outages in colour) and ``beta_rear``
    over time with the outage windows shaded. Needs matplotlib (the ``plot`` extra)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = drive.truth
    if tr is None:
        raise ValueError("the drive has no truth to plot")
    t_rel = tr.t_gps_s - tr.t_gps_s[0]
    enu = frames.ecef_to_enu(tr.r_e, frames.ecef_to_llh(tr.r_e[0]))
    beta = np.degrees(tr.extras["side_slip_rear_rad"]) if "side_slip_rear_rad" in tr.extras else np.zeros_like(t_rel)
    speed = tr.extras.get("speed_mps", np.linalg.norm(tr.v_e, axis=1))
    beta = np.where(speed > 1.0, beta, np.nan)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5.5), gridspec_kw={"width_ratios": [1, 1.4]})
    ax1.plot(enu[:, 0], enu[:, 1], color="0.6", lw=1.0, label="track")
    ax1.plot(enu[0, 0], enu[0, 1], "ko", ms=5, label="start")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, o in enumerate(drive.config.outages):
        m = (tr.t_gps_s >= o.start_gps_s) & (tr.t_gps_s <= o.end_gps_s)
        c = colors[i % len(colors)]
        ax1.plot(enu[m, 0], enu[m, 1], color=c, lw=2.5, label=o.label or f"outage {i + 1}")
        ax2.axvspan(o.start_gps_s - tr.t_gps_s[0], o.end_gps_s - tr.t_gps_s[0], color=c, alpha=0.2)
        if m.any() and np.isfinite(beta[m]).any():
            k = np.nanargmax(np.abs(np.where(m, beta, np.nan)))
            ax2.annotate(f"{abs(beta[k]):.1f}°", (t_rel[k], beta[k]), textcoords="offset points", xytext=(4, 4))
    ax1.set_xlabel("east [m]")
    ax1.set_ylabel("north [m]")
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.legend(fontsize=7, loc="best")
    ax1.set_title(f"{drive.config.drive.name}: track (GNSS outages in colour)")
    ax2.plot(t_rel, beta, lw=0.8, color="k")
    ax2.set_xlabel("time since start [s]")
    ax2.set_ylabel("rear side slip beta_r [deg] (speed > 1 m/s)")
    ax2.grid(alpha=0.3)
    ax2.set_title("rear-axle side slip, outage windows shaded")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)
    return path
