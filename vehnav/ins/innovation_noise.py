"""The IMU's white noise as the loose GNSS innovations show it while driving.

At standstills a vibrating MEMS IMU shows 3-4x its data sheet (`vehnav.ins.rest_noise`);
driving adds road and engine vibration, so an estimator that believes the rest value still
weights the IMU too much against the fixes. The filter tells: the normalized innovation
squared (NIS) of its loose position fixes is chi-square with 3 dof when its predicted
covariance is right; the ratio used here is their median NIS/dof over that distribution's
(0.789; the median, robust to blunders, over every fix, gated or not: a gate that rejects
the large ones would bias a mean), 1 when consistent.

`with_innovation_noise` (loose GNSS only; the drive's ``[[outage]]`` windows stay dropped):
runs the loose filter, strategy 1, with drive.toml's ARW / VRW (after `rest_noise`); when
its NIS ratio exceeds ``AlignmentOptions.innovation_nis_trigger`` (1.25: a quarter
above consistency, far beyond the sampling scatter of a median over hundreds of fixes),
again with ARW and VRW times 2, 4, 8, ... until the ratio is at most 1, and scales them by
the factor interpolated to 1 (`noise_scale`, at most ``max_innovation_noise_scale``);
logged. The fixes' sigmas are taken as given (the NIS cannot tell a too-small R from a
too-small Q: raising Q makes the estimators follow the fixes, the cautious side; a NIS
that more IMU noise does not lower is reported and left). Cost: one filter run, and 2-4
more when triggered (drive 0708: 3).
"""

from __future__ import annotations

import logging
import math

from scipy.stats import chi2

log = logging.getLogger(__name__)


def _scaled(drive, k: float):
    spec = drive.config.imu
    return drive.with_imu_spec(gyro_arw_rad_per_sqrt_s=spec.gyro_arw_rad_per_sqrt_s * k,
                               acc_vrw_mps_per_sqrt_s=spec.acc_vrw_mps_per_sqrt_s * k)


CHI2_3_MEDIAN_PER_DOF = float(chi2.median(3) / 3.0)    # 0.789: the median NIS/dof of a consistent filter


def nis_ratio(drive, options) -> float:
    """The filter's NIS/dof ratio of its loose position fixes: their median NIS/dof (robust
    to blunders, gated or not) over a consistent filter's, 1 when consistent."""
    from vehnav.ekf.run import run_ekf

    _, info = run_ekf(drive, 1, options=options)
    return float(info["nis_per_dof"]["pos"]["median"]) / CHI2_3_MEDIAN_PER_DOF


def noise_scale(nis_at, max_scale: float) -> tuple[float, dict]:
    """The ARW/VRW factor ``k`` in ``[1, max_scale]`` with mean NIS/dof 1: ``nis_at(k)`` is
    evaluated at k = 2, 4, 8, ... until it is at most 1 (or ``max_scale`` is reached), then
    ``log NIS`` is interpolated linearly in ``log k`` between the last two. Returns ``(k,
    {k: NIS/dof})``; 1 when the NIS does not fall with the noise."""
    seen = {1.0: nis_at(1.0)}
    prev = 1.0
    while seen[prev] > 1.0 and prev < max_scale:
        k = min(2.0 * prev, max_scale)
        seen[k] = nis_at(k)
        if seen[k] <= 1.0:
            a, b = math.log(seen[prev]), math.log(seen[k])
            if a <= b:
                return 1.0, seen
            x = math.log(prev) + (math.log(k) - math.log(prev)) * a / (a - b)
            return float(min(max(math.exp(x), 1.0), max_scale)), seen
        if seen[k] >= seen[prev] and len(seen) > 2:
            return 1.0, seen                   # the NIS does not fall with the noise: not the IMU's
        prev = k
    return (prev, seen) if seen[prev] < seen[1.0] else (1.0, seen)


def with_innovation_noise(drive, options):
    """``(drive, report)``: the drive with its [imu] ARW / VRW scaled as the module docstring
    says (unchanged, and report None, when not triggered or not loose GNSS)."""
    from vehnav.gnss.loose import coupling

    al = options.alignment
    if (not al.imu_noise_from_innovations or drive.imu is None or drive.config.imu is None
            or drive.gnss_fix is None or coupling(drive, options) != "loose"):
        return drive, None
    nis_1 = nis_ratio(drive, options)
    if not nis_1 > al.innovation_nis_trigger:
        return drive, None
    k, seen = noise_scale(lambda f: nis_1 if f == 1.0 else nis_ratio(_scaled(drive, f), options),
                          al.max_innovation_noise_scale)
    report = {"nis_per_dof": {f"{f:g}": v for f, v in seen.items()}, "scale": k}
    if k <= 1.0:
        log.warning("loose GNSS innovations: NIS/dof %.2f with drive.toml's IMU noise, not brought to 1 by more "
                    "IMU noise (%s): the fixes' sigmas may be too small", nis_1, report["nis_per_dof"])
        return drive, report
    log.warning("loose GNSS innovations (NIS/dof %s at these IMU noise factors) call for %.2fx drive.toml's IMU white "
                "noise while driving: gyro ARW %.3g -> %.3g rad/sqrt(s), acc VRW %.3g -> %.3g m/s/sqrt(s)",
                ", ".join(f"{v:.2f} at {f:g}" for f, v in seen.items()), k, drive.config.imu.gyro_arw_rad_per_sqrt_s,
                drive.config.imu.gyro_arw_rad_per_sqrt_s * k, drive.config.imu.acc_vrw_mps_per_sqrt_s,
                drive.config.imu.acc_vrw_mps_per_sqrt_s * k)
    return _scaled(drive, k), report
