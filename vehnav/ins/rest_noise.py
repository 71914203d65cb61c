"""The IMU's white noise as the data show it at standstills, against drive.toml's.

A MEMS IMU in a car with its engine running vibrates: on drive 0708 the gyro's scatter at
rest is 0.05 rad/s per 100-Hz sample, and the means of quarter seconds scatter by 0.0014
rad/s, about 10x what the data sheet's ARW (0.0038 deg/s/sqrt(Hz)) predicts. Estimators
that believe the data sheet weight the IMU 100x too much against the GNSS.

`measured_white_noise` takes every 1-s window the standstill test accepts
(`vehnav.models.constraints.is_static`), and the scatter of its quarter-window means
``s`` gives the root PSD ``s * sqrt(T_quarter)`` (gyro [rad/s/sqrt(Hz)], accelerometer
[m/s^2/sqrt(Hz)], the median over windows and axes). `with_rest_noise` raises drive.toml's
ARW / VRW to the measured values when these exceed them by ``AlignmentOptions.rest_noise_factor``
(2: the sampling scatter of the estimate over 10 s of rest is ~10 %; a tactical-grade IMU,
as the simulator's, keeps its declared values), with a logged warning.
"""

from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger(__name__)

MIN_REST_S = 10.0      # at least this much standstill to measure the noise


def measured_white_noise(imu, gyro_std_radps: float, acc_std_mps2: float, window_s: float = 1.0, parts: int = 4):
    """``(gyro root PSD [rad/s/sqrt(Hz)], acc root PSD [m/s^2/sqrt(Hz)], rest seconds)`` from
    the standstill windows (module docstring); NaNs with less than `MIN_REST_S` of rest."""
    from vehnav.models.constraints import is_static

    t = imu.t_gps_s
    edges = np.searchsorted(t, np.arange(t[0], t[-1], window_s))
    g_s, a_s = [], []
    for i0, i1 in zip(edges[:-1], edges[1:]):
        g, a = imu.gyro_radps[i0:i1], imu.acc_mps2[i0:i1]
        n = (i1 - i0) // parts
        if n < 2 or not is_static(g, a, gyro_std_radps, acc_std_mps2, parts=parts):
            continue
        tq = (t[i1 - 1] - t[i0]) / parts
        g_s.append(g[:n * parts].reshape(parts, n, 3).mean(axis=1).std(axis=0, ddof=1) * np.sqrt(tq))
        a_s.append(a[:n * parts].reshape(parts, n, 3).mean(axis=1).std(axis=0, ddof=1) * np.sqrt(tq))
    rest_s = len(g_s) * window_s
    if rest_s < MIN_REST_S:
        return float("nan"), float("nan"), rest_s
    return float(np.median(g_s)), float(np.median(a_s)), rest_s


def with_rest_noise(drive, options):
    """``drive`` with its [imu] ARW / VRW raised to the measured noise where that exceeds the
    declared by ``options.alignment.rest_noise_factor`` (module docstring); unchanged otherwise."""
    al, co = options.alignment, options.constraints
    if not al.imu_noise_from_rest or drive.imu is None or drive.config.imu is None:
        return drive
    spec = drive.config.imu
    arw, vrw, rest_s = measured_white_noise(drive.imu, co.zupt_gyro_std_radps, co.zupt_acc_std_mps2)
    changes = {}
    if np.isfinite(arw) and arw > al.rest_noise_factor * spec.gyro_arw_rad_per_sqrt_s:
        changes["gyro_arw_rad_per_sqrt_s"] = arw
    if np.isfinite(vrw) and vrw > al.rest_noise_factor * spec.acc_vrw_mps_per_sqrt_s:
        changes["acc_vrw_mps_per_sqrt_s"] = vrw
    if not changes:
        return drive
    log.warning("IMU noise at rest (%.0f s of standstill) exceeds drive.toml's: %s", rest_s, ", ".join(
        f"{k} {getattr(spec, k):.3g} -> {v:.3g}" for k, v in changes.items()))
    return drive.with_imu_spec(**changes)
