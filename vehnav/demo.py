"""``vehnav demo``: for now, write a tiny synthetic drive directory, read it back and print
what was read. (The full demo, simulate + estimators + outage table, comes with issue 7.)"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

import numpy as np


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", "-o", default=None, help="directory for the demo drive (default: a temporary one)")


def tiny_static_drive(duration_s: float = 10.0):
    """A noise-free stationary drive near Calgary: the IMU senses -gravity and Earth rate."""
    from vehnav import frames, gpstime
    from vehnav.config import Sensors, paper_config
    from vehnav.drive import Drive, GlyrsStream, ImuStream, Truth, WheelStream
    import datetime as dt

    t0 = gpstime.t_gps_s_from_datetime(dt.datetime(2010, 7, 1, 18, 0, 0))
    llh = np.array([np.radians(51.08), np.radians(-114.13), 1100.0])
    r_e = frames.llh_to_ecef(llh)
    R_e_b = frames.R_e_b_from_rpa(llh[0], llh[1], 0.0, 0.0, np.radians(180.0))
    f_b = -R_e_b.T @ frames.normal_gravity_e(r_e)
    w_b = R_e_b.T @ frames.earth_rate_e()
    t100 = t0 + np.arange(1, int(duration_s * 100) + 1) * 0.01
    t20 = t0 + np.arange(1, int(duration_s * 20) + 1) * 0.05
    n, m = t100.size, t20.size
    cfg = dataclasses.replace(paper_config(), sensors=Sensors(imu=True, wheels=True, glyrs=True))
    return Drive(
        config=dataclasses.replace(cfg, drive=dataclasses.replace(cfg.drive, name="demo-static")),
        imu=ImuStream(t100, np.tile(w_b, (n, 1)), np.tile(f_b, (n, 1))),
        wheels=WheelStream(t20, np.zeros((m, 4))),
        glyrs=GlyrsStream(t20, np.zeros(m), np.zeros(m), np.zeros(m)),
        truth=Truth(t100, np.tile(r_e, (n, 1)), np.zeros((n, 3)), np.tile(frames.quat_from_dcm(R_e_b), (n, 1))),
    )


def run(args: argparse.Namespace) -> int:
    from vehnav.io.drive_dir import read_drive, write_drive

    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="vehnav-demo-"))
    drive = tiny_static_drive()
    write_drive(drive, out)
    back = read_drive(out)
    print(f"wrote and re-read a drive directory: {out}")
    print(back.summary())
    f = np.linalg.norm(back.imu.acc_mps2[0])
    w = np.linalg.norm(back.imu.gyro_radps[0])
    print(f"  stationary IMU: |f| = {f:.10f} m/s^2, |w| = {w:.6e} rad/s")
    print("The full demo (simulated paper drive, estimators, outage table) is not implemented yet (issue 7).")
    return 0
