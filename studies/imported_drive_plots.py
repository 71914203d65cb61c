"""Do imported real drives look right? The GNSS track and the IMU's heading (the gyro
integrated about the vertical measured at rest) against the GNSS heading.

Run: ``.venv/bin/python studies/imported_drive_plots.py DRIVE_DIR OUT.png`` on a directory
written by ``vehnav import``. Found (2026-12-21, docs/importers.md): on drive 0708 the
gyro, its bias (+0.166 deg/s) removed over the 32 s at rest, follows the GNSS heading
through 549 s and ~750 deg of turns (IMU - GNSS median -2.1 deg, 95 % within 3.4 deg,
max 5.6 deg); on the RAV4 segment (straight north, no rest, no bias removed) the integrated
gyro drifts 2 deg in 60 s against the u-blox heading (median -1.2 deg, max 2.1 deg), a
residual bias of ~0.03 deg/s. No axis, sign or time-base slip on either drive.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from vehnav import frames
from vehnav.io.csvtable import read_table
from vehnav.io.drive_dir import read_imu
from vehnav.io.importers.checks import Track
from vehnav.io.importers.fixes import REQUIRED

MOVING_MPS = 3.0


def heading_curves(root: Path):
    """(t_gnss, gnss heading [deg], t_imu, IMU heading [deg], track, quality, bias [rad/s], rest blocks)."""
    imu = read_imu(root / "imu.csv")
    fx = read_table(root / "gnss_fix.csv", REQUIRED, allow_extra=True)
    track = Track.from_llh_deg(fx["t_gps_s"], fx["lat_deg"], fx["lon_deg"], fx["h_m"])
    tv, v = track.velocity(1.0)
    speed = np.hypot(v[:, 0], v[:, 1])
    psi_gnss = np.degrees(np.unwrap(np.arctan2(v[:, 0], v[:, 1])))
    t, w, f = imu.t_gps_s, imu.gyro_radps, imu.acc_mps2
    n = int(round(1.0 / np.median(np.diff(t))))
    blocks = (t.size // n)
    fb = f[:blocks * n].reshape(blocks, n, 3)
    wb = w[:blocks * n].reshape(blocks, n, 3)
    rest = np.all(fb.std(axis=1) < 0.02 * 9.8, axis=1) & np.all(wb.std(axis=1) < 0.02, axis=1)
    up = (fb[rest].mean(axis=(0, 1)) if rest.any() else f.mean(axis=0))
    up /= np.linalg.norm(up)
    bias = float((wb[rest].mean(axis=(0, 1)) @ up)) if rest.any() else 0.0
    w_up = w @ up - bias                                   # counter-clockwise about the vertical
    yaw = np.concatenate([[0.0], np.cumsum(0.5 * (w_up[1:] + w_up[:-1]) * np.diff(t))])
    k0 = int(np.nonzero(speed > MOVING_MPS)[0][0])
    psi_imu = -np.degrees(yaw - np.interp(tv[k0], t, yaw)) + psi_gnss[k0]   # clockwise from north
    gm = speed > MOVING_MPS
    return tv[gm], psi_gnss[gm], t, psi_imu, track, fx.get("quality"), bias, int(rest.sum())


def plot(root: Path, png: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tg, pg, ti, pi, track, q, bias, nrest = heading_curves(root)
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 5))
    e, nn = track.enu_m[:, 0], track.enu_m[:, 1]
    if q is not None and np.unique(q).size > 1:
        for val, c in ((1, "tab:green"), (2, "tab:orange"), (5, "tab:red")):
            m = q == val
            a.plot(e[m], nn[m], ".", ms=2, color=c, label={1: "fixed", 2: "float", 5: "single"}[val] + f" ({m.sum()})")
        a.legend()
    else:
        a.plot(e, nn, ".", ms=2)
    span = np.ptp(track.enu_m[:, :2], axis=0)
    a.set(xlabel="east [m]", ylabel="north [m]", title=f"{root.name}: GNSS fixes",
          aspect="equal" if max(span) < 5 * max(min(span), 1.0) else "auto")
    t0 = tg[0]
    pi_at = np.interp(tg, ti, pi)
    d = (pi_at - pg + 180.0) % 360.0 - 180.0
    b.plot(tg - t0, pg, ".", ms=2, label="GNSS heading (1-s chords, speed > 3 m/s)")
    b.plot(ti - t0, pi, "-", lw=0.8, label=f"gyro integrated about the vertical (bias {np.degrees(bias):+.3f} deg/s removed)")
    b.set(xlabel=f"s after GPS {t0:.1f}", ylabel="heading [deg, clockwise from north]",
          title=f"heading: IMU - GNSS median {np.median(d):+.1f} deg, 95 % |d| < {np.percentile(abs(d), 95):.1f} deg")
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    return f"{root}: IMU - GNSS heading median {np.median(d):+.2f} deg, |d| 95th percentile {np.percentile(abs(d), 95):.2f} deg, " \
           f"max {abs(d).max():.2f} deg over {tg.size} moving epochs; rest blocks {nrest}"


if __name__ == "__main__":
    print(plot(Path(sys.argv[1]), Path(sys.argv[2])))
