"""Fixtures of the importer tests: a short simulated drive written as a sensor's CSV in its
own axes and units with an RTKLIB .pos of its antenna track, and the cuts of the real drives."""

from __future__ import annotations

import datetime as _dt
from pathlib import Path

import numpy as np
import pytest

from vehnav import frames
from vehnav.gpstime import datetime_from_t_gps_s

DATA = Path(__file__).parent / "data"
POS_HEADER = ("%  GPST                  latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)   sde(m)   sdu(m)  "
              "sdne(m)  sdeu(m)  sdun(m) age(s)  ratio    vn(m/s)    ve(m/s)    vu(m/s)      sdvn     sdve     sdvu    "
              "sdvne    sdveu    sdvun")


@pytest.fixture(scope="session")
def sim_drive(tmp_path_factory):
    """A 60-s simulated figure eight (turns and speed changes; no GNSS observables), read with truth."""
    from vehnav.io.drive_dir import read_drive
    from vehnav.sim.simulate import simulate

    out = tmp_path_factory.mktemp("sim") / "drive"
    simulate(out, "figure_eight", seed=11, duration_s=60.0, gnss=False)
    return read_drive(out)


def pos_text(t_gps_s, llh_rad, q=1, sigma_m=(0.01, 0.01, 0.02), vel_enu=None, time_system="GPST",
             time_format="date") -> str:
    """An RTKLIB .pos text (llh form) of the given epochs."""
    lines = ["% program   : test writer", POS_HEADER.replace("GPST", time_system, 1)]
    for k, t in enumerate(t_gps_s):
        if time_system == "UTC":
            stamp = datetime_from_t_gps_s(t - 18.0)
        elif time_system == "JST":
            stamp = datetime_from_t_gps_s(t - 18.0) + _dt.timedelta(hours=9)
        else:
            stamp = datetime_from_t_gps_s(t)
        if time_format == "date":
            ts = stamp.strftime("%Y/%m/%d %H:%M:%S.") + f"{stamp.microsecond // 1000:03d}"
        else:
            ts = f"{int(t // 604800)} {t % 604800:.3f}"
        la, lo, h = np.degrees(llh_rad[k, 0]), np.degrees(llh_rad[k, 1]), llh_rad[k, 2]
        row = f"{ts} {la:14.9f} {lo:14.9f} {h:10.4f} {q:3d} {12:3d} {sigma_m[1]:8.4f} {sigma_m[0]:8.4f} {sigma_m[2]:8.4f}" \
              f" {0.0:8.4f} {0.0:8.4f} {0.0:8.4f} {0.0:6.2f} {0.0:6.1f}"
        if vel_enu is not None:
            ve, vn, vu = vel_enu[k]
            row += f" {vn:10.5f} {ve:10.5f} {vu:10.5f} {0.05:9.5f} {0.05:9.5f} {0.08:9.5f} {0:8.5f} {0:8.5f} {0:8.5f}"
        lines.append(row)
    return "\n".join(lines) + "\n"


def truth_pos(drive, rate_hz=5.0):
    """(t, llh) of the drive's truth at ``rate_hz`` (IMU point; the tests' antenna lever is 0)."""
    tr = drive.truth
    step = int(round(1.0 / rate_hz / np.median(np.diff(tr.t_gps_s))))
    t = tr.t_gps_s[::step]
    return t, frames.ecef_to_llh(tr.r_e[::step])


def sensor_csv(path: Path, drive, R_b_s: np.ndarray, acc_per_unit=1.0, gyro_per_unit=1.0, time_values=None,
               header=True, gyro_sign=1.0) -> Path:
    """The drive's IMU as a sensor CSV: specific force and rate in the sensor's axes
    (``R_b_s`` maps them into b) and units (SI value per unit), columns t, ax, ay, az, gx, gy, gz."""
    imu = drive.imu
    acc_s = imu.acc_mps2 @ R_b_s / acc_per_unit            # (R_b_s^T f_b) per row
    gyro_s = gyro_sign * imu.gyro_radps @ R_b_s / gyro_per_unit
    t = imu.t_gps_s if time_values is None else time_values
    rows = [",".join(repr(float(x)) for x in (t[k], *acc_s[k], *gyro_s[k])) for k in range(t.size)]
    head = ["time,ax,ay,az,gx,gy,gz"] if header else []
    path.write_text("\n".join(head + rows) + "\n")
    return path


def settings_text(axes="RFU", acc="m/s^2", gyro="rad/s", base="gpst", extra="", pos_file="track.pos") -> str:
    return f"""
[csv]
header = true
[columns]
time = "time"
acc_x = "ax"
acc_y = "ay"
acc_z = "az"
gyro_x = "gx"
gyro_y = "gy"
gyro_z = "gz"
[units]
acc = "{acc}"
gyro = "{gyro}"
[axes]
convention = "{axes}"
[time]
base = "{base}"
{extra}
[gnss]
pos_file = "{pos_file}"
"""
