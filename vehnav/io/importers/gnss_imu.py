"""``vehnav import gnss-imu DIR OUT``: the GNSS_IMU layout of rtklibexplorer (drive_0708).

``DIR`` holds ``imu_NNNN.csv`` (no header: acc x y z [g], gyro x y z [deg/s], a millisecond
tick counter), its RTKLIB TIMETAG file ``imu_NNNN.csv.tag`` and an RTKLIB solution
``gnss_NNNN_sf.pos`` (or one other ``.pos``). This is `imu_csv` with the layout's settings
(`layout_settings`): axes x back, y right, z up (``"BRU"``), ticks mapped through the tag
file, the publisher's logging delay of -0.125 s, the publisher's IMU noise (converted
below) and lever arm; the ``.pos`` becomes gnss_fix.csv. There is no truth.csv: the RTK
fixes are the reference. ``--settings`` overrides any key (``import.toml`` of an earlier
import is a complete one).
"""

from __future__ import annotations

import math
from pathlib import Path

from vehnav import frames
from vehnav.io.importers import imu_csv
from vehnav.io.importers.errors import ImportInputError
from vehnav.io.importers.write import ImportedDrive

# The publisher's configuration of drive_0708 (GNSS_IMU src/drive_config.py; shared/data/real/README.md)
GYRO_NOISE_DEGPS_PER_SQRT_HZ = 0.0038
ACC_NOISE_UG_PER_SQRT_HZ = 70.0
ACC_BIAS_RW_UG_PER_SQRT_HZ = 7.0          # accelerometer bias random walk
GYRO_BIAS_RW_DEGPS2_PER_SQRT_HZ = 3.8e-5  # gyro bias random walk
ACC_BIAS_INIT_MPS2 = 0.1                  # the publisher's initial bias uncertainties
GYRO_BIAS_INIT_DEGPS = 0.1
LOGGING_DELAY_S = -0.125


def _gm_tau_s(sigma: float, rw: float) -> float:
    """Time constant of a first-order Gauss-Markov process with steady-state ``sigma`` whose
    short-term growth equals a random walk of root PSD ``rw`` (2 sigma^2 / tau = rw^2)."""
    return float(f"{2.0 * sigma ** 2 / rw ** 2:.3g}")


def layout_settings(src: Path) -> dict:
    """The imu-csv settings of a GNSS_IMU drive directory (module docstring)."""
    imus = sorted(p for p in src.glob("imu_*.csv"))
    if len(imus) != 1:
        raise ImportInputError(src, None, f"expected one imu_NNNN.csv in the GNSS_IMU directory, found "
                               f"{len(imus)} ({', '.join(p.name for p in imus) or 'none'})")
    imu = imus[0]
    pos = sorted(src.glob("*_sf.pos")) or sorted(src.glob("*.pos"))
    if len(pos) != 1:
        raise ImportInputError(src, None, f"expected one RTKLIB .pos file (gnss_NNNN_sf.pos), found {len(pos)}")
    g = frames.G0_MPS2
    acc_bias_mg = ACC_BIAS_INIT_MPS2 / g * 1e3
    src_note = "publisher's configuration (GNSS_IMU drive_config.py; TDK ICM-45686)"
    return {
        "csv": {"header": False, "skip_rows": 0, "delimiter": ","},
        "columns": {"time": 7, "acc_x": 1, "acc_y": 2, "acc_z": 3, "gyro_x": 4, "gyro_y": 5, "gyro_z": 6},
        "units": {"acc": "g", "gyro": "deg/s", "time": "ms"},
        "axes": {"convention": "BRU"},
        "time": {"base": "ticks", "timetag_file": imu.name + ".tag", "tick_hz": 1000.0, "delay_s": LOGGING_DELAY_S},
        "imu": {"gyro_arw_deg_per_sqrt_h": float(f"{GYRO_NOISE_DEGPS_PER_SQRT_HZ * 60.0:.4g}"),
                "acc_vrw_mps_per_sqrt_h": float(f"{ACC_NOISE_UG_PER_SQRT_HZ * 1e-6 * g * 60.0:.4g}"),
                "gyro_bias_sigma_deg_per_h": GYRO_BIAS_INIT_DEGPS * 3600.0,
                "gyro_bias_tau_s": _gm_tau_s(GYRO_BIAS_INIT_DEGPS, GYRO_BIAS_RW_DEGPS2_PER_SQRT_HZ),
                "acc_bias_sigma_mg": float(f"{acc_bias_mg:.4g}"),
                "acc_bias_tau_s": _gm_tau_s(ACC_BIAS_INIT_MPS2, ACC_BIAS_RW_UG_PER_SQRT_HZ * 1e-6 * g),
                "source": src_note + ": white noise from the noise PSDs; bias sigma = the initial uncertainty, tau "
                          "from the bias random-walk PSDs (2 sigma^2 / tau = PSD^2)"},
        "gnss": {"pos_file": pos[0].name, "antenna_lever_b_m": [-0.05, 0.0, 0.0],
                 "lever_source": "publisher's IMU (0, 0, -0.65) and antenna (0, -0.05, -0.65) m forward/right/down: "
                                 "0.05 m to the left, in b ignoring the few-degree mounting (< 1 cm)"},
        "drive": {"name": f"gnss-imu {src.name}"},
    }


def run(src: str | Path, settings_path: str | Path | None = None) -> ImportedDrive:
    """Import a GNSS_IMU drive directory."""
    src = Path(src)
    if not src.is_dir():
        raise ImportInputError(src, None, "not a directory (expected the GNSS_IMU drive folder with imu_NNNN.csv, "
                               "its .tag and the .pos)")
    base = layout_settings(src)
    imu_path = src / base["time"]["timetag_file"][:-len(".tag")]
    imp = imu_csv.run(imu_path, settings_path, base=base, fmt="gnss-imu")
    imp.source = src
    imp.assumptions += [
        "IMU -> vehicle mounting not applied: the publisher's misalignment is roll/pitch/yaw 0, -6.79, +5.35 deg "
        "(forward-right-down); estimate it or enter it where the estimator takes a b-v mounting",
        "no truth.csv: the RTK fixes are the reference (drop them in windows to measure outage drift)",
        f"antenna sigmas as the .pos file gives them",
    ]
    return imp
