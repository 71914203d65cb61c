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


def plot_outages(errors: dict[str, Errors], truth: Truth | None, outages, path: str | Path, margin_s: float = 10.0) -> Path:
    """One column per outage: horizontal error of each labelled solution (top) and the true
    rear side slip (bottom, when the truth has it). Writes a PNG and returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    slip_key = find_slip_column(truth) if truth is not None else None   # None: a real drive against its fixes
    n = max(1, len(outages))
    fig, axes = plt.subplots(2 if slip_key else 1, n, figsize=(4.2 * n, 6 if slip_key else 3.4), squeeze=False,
                             sharex="col")
    styles = ["-", "--", ":", "-."]
    modes = list(dict.fromkeys(label.split()[0] for label in errors))
    colors = plt.get_cmap("tab10").colors
    for j, o in enumerate(outages):
        ax = axes[0, j]
        t0 = o.start_gps_s
        for i, (label, e) in enumerate(errors.items()):
            m = (e.t_gps_s >= t0 - margin_s) & (e.t_gps_s <= o.end_gps_s + margin_s)
            mode = label.split()[0]
            # one line style per mode, one colour per strategy ("ekf S2"), else per line
            strat = label.split()[-1]
            c = colors[int(strat[1:]) % 10] if strat[:1] == "S" and strat[1:].isdigit() else colors[i % 10]
            ax.plot(e.t_gps_s[m] - t0, e.horizontal_m[m], label=label, lw=1.3, color=c,
                    ls=styles[modes.index(mode) % len(styles)])
        ax.axvspan(0.0, o.end_gps_s - t0, color="0.9", zorder=0)
        title = o.label or f"outage {j + 1}"
        ax.set_title(title if title.lower().startswith("outage") else f"outage {title}", fontsize=9)
        ax.set_ylabel("horizontal error [m]")
        ax.grid(alpha=0.3)
        if j == 0:
            ax.legend(fontsize=8)
        if slip_key:
            axs = axes[1, j]
            m = (truth.t_gps_s >= t0 - margin_s) & (truth.t_gps_s <= o.end_gps_s + margin_s)
            slip = np.degrees(truth.extras[slip_key][m])
            # the slip angle is undefined at standstill (atan2 of ~0/0): not drawn below 0.5 m/s
            slip[np.linalg.norm(truth.v_e[m], axis=1) < 0.5] = np.nan
            axs.plot(truth.t_gps_s[m] - t0, slip, color="k", lw=1.0)
            axs.axvspan(0.0, o.end_gps_s - t0, color="0.9", zorder=0)
            axs.set_ylabel("rear side slip [deg]")
            axs.grid(alpha=0.3)
        axes[-1, j].set_xlabel("time since outage start [s]")
    fig.tight_layout()
    from vehnav.io.output_dir import replace_file

    replace_file(path, lambda p: fig.savefig(p, dpi=110, format="png"))
    plt.close(fig)
    return Path(path)
