"""Write the cuts of the two real drives used by the importer tests and by the solve tests
that run without ../shared (run once from the repository root:
``python tests/io/importers/data/make_cuts.py``). The sources are in
../shared/data/real (licences MIT and BSD-3, copied beside each cut)."""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import numpy as np

REAL = Path(__file__).resolve().parents[5] / "shared" / "data" / "real"
HERE = Path(__file__).resolve().parent


def cut_gnss_imu(n_imu: int = 300, n_pos: int = 40, name: str = "gnss-imu-cut") -> None:
    src, out = REAL / "gnss-imu-drive-0708", HERE / name
    out.mkdir(exist_ok=True)
    shutil.copyfile(src / "LICENSE", out / "LICENSE")
    lines = (src / "imu_1934.csv").read_text().splitlines(keepends=True)[:n_imu]
    (out / "imu_0001.csv").write_text("".join(lines))
    tag = (src / "imu_1934.csv.tag").read_bytes()
    ticks = [int(l.split(",")[6]) for l in lines]
    span_ms = ticks[-1] - ticks[0]
    # header and start time of the real tag file, then one record: the last tick of the cut
    (out / "imu_0001.csv.tag").write_bytes(tag[:76] + struct.pack("<II", span_ms, sum(map(len, lines))))
    pos = (src / "gnss_1934_sf.pos").read_text().splitlines(keepends=True)
    (out / "gnss_0001_sf.pos").write_text("".join(pos[:1 + n_pos]))


def cut_comma(t0: float = 10.0, t1: float = 13.0, name: str = "comma2k19-cut") -> None:
    src, out = REAL / "comma2k19-rav4-seg40", HERE / name
    shutil.copyfile(src / "LICENSE", (out.mkdir(exist_ok=True), out / "LICENSE")[1])
    start = float(np.load(src / "global_pose/frame_times")[0])
    for d in ("processed_log/IMU/accelerometer", "processed_log/IMU/gyro", "processed_log/CAN/wheel_speed",
              "processed_log/GNSS/live_gnss_ublox"):
        t, v = np.load(src / d / "t"), np.load(src / d / "value")
        m = (t >= start + t0) & (t < start + t1)
        (out / d).mkdir(parents=True, exist_ok=True)
        for name, a in (("t", t[m]), ("value", v[m])):
            with open(out / d / name, "wb") as fh:
                np.save(fh, a)
    ft = np.load(src / "global_pose/frame_times")
    m = (ft >= start + t0) & (ft < start + t1)
    (out / "global_pose").mkdir(parents=True, exist_ok=True)
    for name in ("frame_times", "frame_gps_times", "frame_positions", "frame_velocities", "frame_orientations"):
        with open(out / "global_pose" / name, "wb") as fh:
            np.save(fh, np.load(src / "global_pose" / name)[m])


if __name__ == "__main__":
    cut_gnss_imu()
    cut_comma()
    # long enough to solve (tests/e2e/test_real_cuts.py): drive 0708's first 100 s (53 s at rest,
    # then residential streets), the RAV4 segment's first 30 s
    cut_gnss_imu(n_imu=10000, n_pos=400, name="gnss-imu-100s")
    cut_comma(0.0, 30.0, name="comma2k19-30s")
