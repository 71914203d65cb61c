"""Initialization from the data (never from truth).

Static start (the paper's drive starts parked): the first seconds whose IMU data are
static (per 1 s window, `static_span`; at most ``max_align_s``, ending ``outage_margin_s``
before the first outage) give

* coarse leveling from the mean specific force (``f_b = R_b_n [0, 0, g]``): the up axis
  in b; roll/pitch sigma = accelerometer bias sigma / g (+ noise of the mean);
* gyrocompassing from the mean angular rate (``w_b = R_b_n [0, W cos(lat), W sin(lat)]``):
  north = the horizontal part of ``w_b``; heading sigma = (gyro bias sigma + ARW /
  sqrt(T)) / (W cos(lat)) (~6 deg for an HG1700 over 60 s at 51 deg N).

Otherwise (moving at the start, or a static span shorter than ``min_static_s``): in-motion
alignment at the first GNSS epoch pair whose code positions give a horizontal speed above
``min_speed_mps``: heading = course over ground (b's Y axis forward, no side slip), roll =
pitch = 0 with a 2 deg sigma, velocity from the position difference.

Position: the GNSS code position (SPP) of the rover antenna nearest the start, minus the
lever arm, sigma 10 m (the first DD code update brings it to decimetres).

MEMS IMUs (``AlignmentOptions.heading``): a consumer gyro's bias (degrees per second
against the Earth's 15 deg/h) makes gyrocompassing meaningless. With ``heading = "gnss"``,
or ``"auto"`` when the gyrocompass sigma above would exceed ``max_gyrocompass_sigma_deg``,
a static start gives roll and pitch from gravity (levelling over the static span) and the
heading waits for the in-motion alignment: the GNSS velocity (the fixes' own velocity where
the file has one, else position differences) once faster than ``min_speed_mps``, roll and
pitch kept from the levelling (sigma: accelerometer bias / g, at least 0.5 deg for the
vehicle's change of attitude since).
"""

from __future__ import annotations

import numpy as np

from vehnav import frames
from vehnav.config import DriveConfig
from vehnav.ekf import state as S
from vehnav.ins.alignment import level_and_gyrocompass, static_span, static_span_means
from vehnav.ins.strapdown import NavState



def initial_covariance(config: DriveConfig, strategy: int, sig_pos_m, sig_vel_mps, sig_att_rad) -> np.ndarray:
    """Initial variances of the base states."""
    nb = S.n_base(strategy)
    P = np.zeros(nb)
    P[S.R_] = np.broadcast_to(sig_pos_m, 3) ** 2
    P[S.V_] = np.broadcast_to(sig_vel_mps, 3) ** 2
    P[S.EPS] = np.broadcast_to(sig_att_rad, 3) ** 2
    P[S.BA] = config.imu.acc_bias_sigma_mps2 ** 2
    P[S.BG] = config.imu.gyro_bias_sigma_radps ** 2
    if nb >= S.N_VEHICLE:
        w, g = config.wheels, config.glyrs
        P[S.S_] = w.scale_sigma ** 2
        P[S.BV] = np.asarray(w.mount_sigma_rad) ** 2
        P[S.DYAW] = g.yrs_bias_sigma_radps ** 2
        P[S.BGL] = g.gl_bias_sigma_mps2 ** 2
        P[S.BGY] = np.asarray(g.mount_sigma_rad) ** 2
    if nb == S.N_ADAPTIVE:
        P[S.SLIP] = np.asarray(config.wheels.slip_compliance_sigma()) ** 2
    return P


def coarse_level(acc_mean_b, llh) -> np.ndarray:
    """``R_e_b`` with roll and pitch from the mean specific force at rest (``f_b = R_b_n
    [0, 0, g]``: ``f_y = g sin(pitch)``, ``f_x = -g cos(pitch) sin(roll)``) and azimuth 0."""
    f = np.asarray(acc_mean_b, float)
    g = np.linalg.norm(f)
    pitch = np.arcsin(np.clip(f[1] / g, -1.0, 1.0))
    roll = np.arctan2(-f[0], f[2])
    return frames.R_e_b_from_rpa(llh[0], llh[1], roll, pitch, 0.0)


def _att_cov_e(R_e_n, sig_level_rad, sig_heading_rad):
    """Attitude-error covariance in e from level (E, N axes) and heading (U axis) sigmas."""
    C_n = np.diag([sig_level_rad ** 2, sig_level_rad ** 2, sig_heading_rad ** 2])
    return R_e_n @ C_n @ R_e_n.T


def _gyrocompass_sigma(imu_spec, T_static: float, lat_rad: float) -> float:
    """Predicted heading sigma [rad] of gyrocompassing over ``T_static`` (module docstring)."""
    return (imu_spec.gyro_bias_sigma_radps + imu_spec.gyro_arw_rad_per_sqrt_s / np.sqrt(T_static)) / (
        frames.OMEGA_IE_RADPS * np.cos(lat_rad))


def _gnss_velocity_n(gt, gr, gv):
    """Horizontal-capable antenna velocities in ENU at the fixes ``k >= 1``: the fixes' own
    (``gv``) or the difference to the previous fix; and the index offset of row 0."""
    llh_all = frames.ecef_to_llh(gr)
    Ren = frames.R_e_n(llh_all[:, 0], llh_all[:, 1])
    if gv is not None:
        vel = gv[1:]
    else:
        vel = np.diff(gr, axis=0) / np.diff(gt)[:, None]
    return vel, np.einsum("nji,nj->ni", Ren[1:], vel)


def initialize(config: DriveConfig, strategy: int, imu, gnss_t_s, gnss_r_ant_e, options=None, gnss_v_ant_e=None):
    """Alignment from the data. ``gnss_t_s`` / ``gnss_r_ant_e``: GNSS code (SPP) antenna
    positions (NaN rows allowed; those inside the drive's outage windows are not used).
    Returns ``(i0, Estimate, P0 (nb, nb), info)``: the filter starts at IMU sample ``i0``.

    Causal: the static alignment averages the first ``min(static span, max_align_s)``
    seconds, ending at least ``outage_margin_s`` before the first outage, so that the
    filter has GNSS between alignment and outage. ``options``:
    `vehnav.options.AlignmentOptions` (default: its defaults); ``gnss_v_ant_e``: the fixes'
    antenna velocities in e (rows of ``gnss_r_ant_e``) when the GNSS solutions have them."""
    from vehnav.options import AlignmentOptions

    opt = options or AlignmentOptions()
    t, w, f = imu.t_gps_s, imu.gyro_radps, imu.acc_mps2
    lever = np.asarray(config.gnss.antenna_lever_b_m, float)
    gt = np.asarray(gnss_t_s, float)
    ok = np.all(np.isfinite(gnss_r_ant_e), axis=1)
    for o in config.outages:
        ok &= ~((gt >= o.start_gps_s) & (gt < o.end_gps_s))
    gt, gr = gt[ok], np.asarray(gnss_r_ant_e)[ok]
    gv = None if gnss_v_ant_e is None else np.asarray(gnss_v_ant_e, float)[ok]
    if gt.size < 2:
        raise ValueError("initialization needs at least two GNSS code positions outside the outages")
    T_static = static_span(t, w, f)
    if T_static < opt.min_static_s:
        # a vibrating (engine-running) IMU at rest; a smooth drive at constant velocity looks
        # as still to it, so the GNSS must agree: under 0.5 m/s over the span
        T_means = static_span_means(t, w, f)
        span = (gt >= t[0]) & (gt <= t[0] + T_means)
        if T_means >= opt.min_static_s and span.sum() >= 2:
            moved = np.linalg.norm(gr[span][-1] - gr[span][0]) / max(gt[span][-1] - gt[span][0], 1e-3)
            T_static = T_means if moved < 0.5 else T_static
    T_align = min(T_static, opt.max_align_s)
    if config.outages:
        T_align = min(T_align, min(o.start_gps_s for o in config.outages) - t[0] - opt.outage_margin_s)
    imu_spec = config.imu
    level = None                            # roll, pitch [rad] from a static span, for a GNSS heading
    if T_align >= opt.min_static_s and opt.heading != "gyrocompass":
        lat0 = frames.ecef_to_llh(gr[0])[0]
        if opt.heading == "gnss" or _gyrocompass_sigma(imu_spec, T_align, lat0) > np.radians(opt.max_gyrocompass_sigma_deg):
            sel = t <= t[0] + T_align
            R_lev = coarse_level(f[sel].mean(0), frames.ecef_to_llh(gr[0]))
            level = frames.rpa_from_R_e_b(R_lev, gr[0])[:2]
            T_align = 0.0                    # heading from the GNSS velocity: in-motion below
    if T_align >= opt.min_static_s:
        T_static = T_align
        sel = t <= t[0] + T_static
        i0 = int(np.nonzero(sel)[0][-1])
        k = int(np.argmin(np.abs(gt - t[i0])))
        r_ant = gr[k]
        llh = frames.ecef_to_llh(r_ant)
        R_n_b = level_and_gyrocompass(w[sel].mean(0), f[sel].mean(0), llh[0])
        R_e_n = frames.R_e_n(llh[0], llh[1])
        R_e_b = R_e_n @ R_n_b
        v_e = np.zeros(3)
        g = frames.normal_gravity_magnitude(llh[0], llh[2])
        sig_level = imu_spec.acc_bias_sigma_mps2 / g + 1e-3
        sig_head = (imu_spec.gyro_bias_sigma_radps + imu_spec.gyro_arw_rad_per_sqrt_s / np.sqrt(T_static)) / (
            frames.OMEGA_IE_RADPS * np.cos(llh[0]))
        sig_head = float(np.clip(sig_head, np.radians(1.0), np.radians(30.0)))
        sig_vel = 0.05
        mode = "static"
    else:
        vel, v_n = _gnss_velocity_n(gt, gr, gv)
        fast = np.nonzero((np.hypot(v_n[:, 0], v_n[:, 1]) > opt.min_speed_mps) & (np.diff(gt) < 1.5))[0]
        if fast.size == 0:
            raise ValueError("in-motion alignment: the GNSS positions never show motion")
        k = int(fast[0]) + 1
        i0 = int(np.argmin(np.abs(t - gt[k])))
        r_ant = gr[k]
        llh = frames.ecef_to_llh(r_ant)
        az = np.arctan2(v_n[k - 1, 0], v_n[k - 1, 1])
        R_e_n = frames.R_e_n(llh[0], llh[1])
        roll, pitch = (0.0, 0.0) if level is None else level
        R_e_b = frames.R_e_b_from_rpa(llh[0], llh[1], roll, pitch, az)
        v_e = vel[k - 1]
        sig_level, sig_head, sig_vel = np.radians(2.0), np.radians(5.0), 1.0
        mode = "in-motion"
        if level is not None:
            g = frames.normal_gravity_magnitude(llh[0], llh[2])
            sig_level = max(imu_spec.acc_bias_sigma_mps2 / g, np.radians(0.5))
            mode = "levelled, heading from the GNSS velocity"
    r_e = r_ant - R_e_b @ lever
    nav = NavState(float(t[i0]), R_e_b, v_e, r_e)
    h0 = t[i0] - t[i0 - 1] if i0 > 0 else t[1] - t[0]
    nav.prev_dtheta_b, nav.prev_dv_b = w[i0] * h0, f[i0] * h0
    est = S.Estimate(nav)
    if strategy != 1:
        est.wss_scale = config.wheels.scale_prior
        est.bv_rad = np.asarray(config.wheels.mount_rad, float)
        est.bgy_rad = np.asarray(config.glyrs.mount_rad, float)
    if strategy == 5:
        est.slip_k = np.asarray(config.wheels.slip_compliance_prior(), float)
    P = np.diag(initial_covariance(config, strategy, opt.pos_sigma_m, sig_vel, 0.0))
    P[S.EPS, S.EPS] = _att_cov_e(R_e_n, sig_level, sig_head)
    info = {"mode": mode, "align_s": T_static, "t0_gps_s": float(t[i0]),
            "sigma_heading_deg": float(np.degrees(sig_head))}
    return i0, est, P, info
