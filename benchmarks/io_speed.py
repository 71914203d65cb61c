"""Benchmark: read a 1-hour drive directory (100 Hz imu.csv = 360,000 rows; 20 Hz wheels
and GL/YRS = 72,000 rows each). Target: under 2 s on the project's 2-core machine.

    python benchmarks/io_speed.py [--keep DIR]

Prints the seconds and writes benchmarks/results/io_speed.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from vehnav.config import Sensors, paper_config
from vehnav.drive import Drive, GlyrsStream, ImuStream, WheelStream
from vehnav.io.drive_dir import read_drive, write_drive
from vehnav.io.output_dir import write_text  # a temporary name, renamed when complete

TARGET_S = 2.0


def one_hour_drive(seed: int = 0) -> Drive:
    """Full-precision random values (the worst case for the parser: 17 significant digits),
    physically plausible enough for the load-time checks (`vehnav.io.plausibility`): the
    accelerometer reads gravity plus noise, the gyro 0.1 rad/s of noise."""
    rng = np.random.default_rng(seed)
    t0 = 961977600.0
    t100 = t0 + np.arange(1, 360_001) * 0.01
    t20 = t0 + np.arange(1, 72_001) * 0.05
    cfg = paper_config(sensors=Sensors(imu=True, wheels=True, glyrs=True))
    return Drive(config=cfg,
                 imu=ImuStream(t100, rng.normal(size=(t100.size, 3)) * 0.1, rng.normal(size=(t100.size, 3)) * 0.1 + [0.0, 0.0, 9.8]),
                 wheels=WheelStream(t20, rng.uniform(0, 30, size=(t20.size, 4))),
                 glyrs=GlyrsStream(t20, rng.normal(size=t20.size), rng.normal(size=t20.size), rng.normal(size=t20.size)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", help="write the drive here instead of a temporary directory")
    args = ap.parse_args()
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="vehnav-io-bench-"))
    drive = one_hour_drive()
    t = time.perf_counter()
    write_drive(drive, root)
    t_write = time.perf_counter() - t
    times = []
    for _ in range(3):
        t = time.perf_counter()
        back = read_drive(root)
        times.append(time.perf_counter() - t)
    assert np.array_equal(back.imu.acc_mps2, drive.imu.acc_mps2)
    t_read = min(times)
    mb = sum(p.stat().st_size for p in root.glob("*.csv")) / 1e6
    print(f"io_speed: read 1 h drive ({back.imu.t_gps_s.size} IMU + {back.wheels.t_gps_s.size} wheel + "
          f"{back.glyrs.t_gps_s.size} GL/YRS rows, {mb:.1f} MB) in {t_read:.3f} s (best of 3; target < {TARGET_S} s) "
          f"-> {'PASS' if t_read < TARGET_S else 'FAIL'}; write took {t_write:.2f} s")
    out = Path(__file__).resolve().parent / "results"
    out.mkdir(exist_ok=True)
    write_text((out / "io_speed.json"), json.dumps({
        "read_s": t_read, "read_runs_s": times, "write_s": t_write, "megabytes": mb, "target_s": TARGET_S,
        "pass": t_read < TARGET_S, "machine": platform.platform(), "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }, indent=2))
    return 0 if t_read < TARGET_S else 1


if __name__ == "__main__":
    raise SystemExit(main())
