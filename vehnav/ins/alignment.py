"""Alignment from IMU data at rest: the static span, coarse leveling and gyrocompassing.

* `static_span`: the length of the static span at the start of the IMU data, per 1 s
  window (gyro and accelerometer scatter below thresholds);
* `level_and_gyrocompass`: ``R_n_b`` from the mean specific force (``f_b = R_b_n [0, 0, g]``:
  the up axis in b) and the mean angular rate (``w_b = R_b_n [0, W cos(lat), W sin(lat)]``:
  north = the horizontal part of ``w_b``).

Pure functions of the data, shared by the filter's initialization (`vehnav.ekf.init`) and
any other estimator that needs a start.
"""

from __future__ import annotations

import numpy as np


def static_span(t_s, gyro_radps, acc_mps2, max_s: float = 300.0, window_s: float = 1.0,
                gyro_std_radps: float = 2e-3, acc_std_mps2: float = 0.05) -> float:
    """Length [s] of the static span at the start of the IMU data (0 if moving)."""
    t = np.asarray(t_s)
    t0 = t[0]
    end = t0
    while end - t0 < max_s:
        sel = (t > end) & (t <= end + window_s)
        if sel.sum() < 5:
            break
        if np.max(np.std(gyro_radps[sel], axis=0)) > gyro_std_radps or np.max(np.std(acc_mps2[sel], axis=0)) > acc_std_mps2:
            break
        end += window_s
    return float(end - t0)


def static_span_means(t_s, gyro_radps, acc_mps2, max_s: float = 300.0, window_s: float = 1.0,
                      gyro_std_radps: float = 3e-3, acc_std_mps2: float = 0.03) -> float:
    """`static_span` for a vibrating IMU (a car with its engine running: per-sample scatter
    0.05 rad/s at rest): the scatter of each window's quarter means
    (`vehnav.models.constraints.is_static`) instead of the samples'."""
    from vehnav.models.constraints import is_static

    t = np.asarray(t_s)
    t0 = end = t[0]
    while end - t0 < max_s:
        sel = (t > end) & (t <= end + window_s)
        if sel.sum() < 8 or not is_static(gyro_radps[sel], acc_mps2[sel], gyro_std_radps, acc_std_mps2):
            break
        end += window_s
    return float(end - t0)


def level_and_gyrocompass(gyro_mean_b, acc_mean_b, lat_rad) -> np.ndarray:
    """``R_n_b`` from mean static gyro and accelerometer outputs (leveling + gyrocompassing)."""
    u_b = acc_mean_b / np.linalg.norm(acc_mean_b)
    w_h = gyro_mean_b - (gyro_mean_b @ u_b) * u_b
    n_b = w_h / np.linalg.norm(w_h)
    e_b = np.cross(n_b, u_b)
    del lat_rad
    return np.vstack([e_b, n_b, u_b])   # rows: n axes in b, i.e. R_n_b
