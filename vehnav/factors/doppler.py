"""Multi-row double-difference Doppler factor (velocity), one per epoch and frequency.

Doppler with the RINEX sign: range rate ``rho_dot = -lambda D`` [m/s]. For a receiver at
``r`` moving with ``v_r`` and a satellite at ``s`` (ECEF frame of transmission) moving
with ``v_s``, the rate of the Sagnac-corrected range of `vehnav.factors.gnss_dd` is::

    rho_dot = u . (v_s - v_r) + omega/c (vx_s y_r + x_s vy_r - vy_s x_r - y_s vx_r),
    u = (s - r) / |s - r|

The base is static. The rover antenna moves with ``v_ant_e = v_e + R_e_b (w_eb_b x
lever_b)``, ``w_eb_b = w_ib_b - R_e_b^T w_ie_e``; the gyro sample at the epoch gives
``w_ib_b`` (a constant of the factor: its noise, ~1e-4 rad/s, is negligible against the
Doppler noise for a lever arm of decimetres). Residual, one row per DD [m/s]::

    e = D (rho_dot_rover - rho_dot_base) - (-lambda DD_doppler_hz),   Sigma = lambda^2 Sigma_D

Keys ``[X(k), V(k)]``. Jacobians: velocity ``D G_v`` with ``G_v`` rows
``-u + omega/c (-y_s, x_s, 0)``; pose through the antenna position (``u`` and the Sagnac
rate depend on it) and through the lever-arm velocity (``d(R a)/d omega = -R [a x]``).
"""

from __future__ import annotations

import gtsam
import numpy as np

from vehnav import frames
from vehnav.factors.gnss_dd import dd_operator

_W = frames.OMEGA_IE_RADPS
_W_OVER_C = _W / frames.C_MPS
_W_IE_E = frames.earth_rate_e()


def range_rates(sat_e, v_sat_e, r_rx_e, v_rx_e):
    """``rho_dot`` (n,), ``d rho_dot / d r_rx`` (n, 3), ``d rho_dot / d v_rx`` (n, 3)."""
    s = np.asarray(sat_e, dtype=float)
    vs = np.asarray(v_sat_e, dtype=float)
    r = np.asarray(r_rx_e, dtype=float)
    vr = np.asarray(v_rx_e, dtype=float)
    d = s - r
    L = np.sqrt(np.einsum("ij,ij->i", d, d))[:, None]
    u = d / L
    dv = vs - vr
    udv = np.einsum("ij,ij->i", u, dv)[:, None]
    rate = udv[:, 0] + _W_OVER_C * (vs[:, 0] * r[1] + s[:, 0] * vr[1] - vs[:, 1] * r[0] - s[:, 1] * vr[0])
    G_r = (udv * u - dv) / L                                # -dv^T (I - u u^T) / L
    G_r[:, 0] += -_W_OVER_C * vs[:, 1]
    G_r[:, 1] += _W_OVER_C * vs[:, 0]
    G_v = -u.copy()
    G_v[:, 0] += -_W_OVER_C * s[:, 1]
    G_v[:, 1] += _W_OVER_C * s[:, 0]
    return rate, G_r, G_v


def dd_doppler_factor(pose_key: int, vel_key: int, sat_rover_e, v_sat_rover_e, sat_base_e, v_sat_base_e,
                      base_e, dd_doppler_hz, cov_hz2, wavelength_m, lever_b, w_ib_b,
                      D=None) -> gtsam.CustomFactor:
    """All DD Dopplers of one epoch; satellites ``[ref, targets...]``.

    One frequency: ``dd_doppler_hz`` (m,), ``cov_hz2`` (m, m) or (m,), ``wavelength_m`` a
    number. Several frequencies in one factor (one callback per epoch: the range rates are
    the same for all): sequences of those, one per frequency; the rows are stacked in that
    order and the covariance is block diagonal."""
    sat_r = np.asarray(sat_rover_e, dtype=float)
    vs_r = np.asarray(v_sat_rover_e, dtype=float)
    sat_b = np.asarray(sat_base_e, dtype=float)
    vs_b = np.asarray(v_sat_base_e, dtype=float)
    n = sat_r.shape[0]
    D = dd_operator(n) if D is None else np.asarray(D, dtype=float)
    m = D.shape[0]
    if np.ndim(wavelength_m) == 0:
        dd_doppler_hz, cov_hz2, wavelength_m = [dd_doppler_hz], [cov_hz2], [wavelength_m]
    n_f = len(wavelength_m)
    obs_mps = np.concatenate([-float(lam) * np.asarray(d, dtype=float) for lam, d in zip(wavelength_m, dd_doppler_hz)])
    cov = np.zeros((m * n_f, m * n_f))
    for i, (lam, c) in enumerate(zip(wavelength_m, cov_hz2)):
        c = np.asarray(c, dtype=float)
        cov[i * m:(i + 1) * m, i * m:(i + 1) * m] = (np.diag(c) if c.ndim == 1 else c) * float(lam) ** 2
    noise = gtsam.noiseModel.Gaussian.Covariance(cov) if n_f > 1 or np.asarray(cov_hz2[0]).ndim == 2 else \
        gtsam.noiseModel.Diagonal.Variances(np.diag(cov))
    lever_b = np.asarray(lever_b, dtype=float).reshape(3)
    w_ib_b = np.asarray(w_ib_b, dtype=float).reshape(3)
    base_e = np.asarray(base_e, dtype=float).reshape(3)
    rate_b, _, _ = range_rates(sat_b, vs_b, base_e, np.zeros(3))
    dd_base = D @ rate_b
    S_lever = frames.skew(lever_b)

    def error(this, values, H):
        T = values.atPose3(pose_key)
        v_e = values.atVector(vel_key)
        R = T.rotation().matrix()
        r_ant = np.asarray(T.translation(), dtype=float) + R @ lever_b
        RtW = R.T @ _W_IE_E
        w_eb_b = w_ib_b - RtW
        a_b = S_lever.T @ w_eb_b                                    # w_eb x lever (np.cross: 10x slower)
        v_ant = v_e + R @ a_b
        rate, G_r, G_v = range_rates(sat_r, vs_r, r_ant, v_ant)
        if H is not None:
            # d r_ant / d(omega, v) = [-R [l x], R]; d v_ant / d omega = -R [a x] + R da/domega
            # with a = w_eb x lever = -[lever x] w_eb, w_eb = w_ib - R^T W, d(R^T W)/d omega =
            # [R^T W x]: da/domega = [lever x][R^T W x]
            GrR, GvR = G_r @ R, G_v @ R
            H_rot = -GrR @ S_lever - GvR @ frames.skew(a_b) + GvR @ (S_lever @ frames.skew(RtW))
            H[0] = np.tile(D @ np.hstack([H_rot, GrR]), (n_f, 1))
            H[1] = np.tile(D @ G_v, (n_f, 1))
        return np.tile(D @ rate - dd_base, n_f) - obs_mps

    return gtsam.CustomFactor(noise, [pose_key, vel_key], error)


def doppler_factor_from_epoch(ep, freq, pose_key: int, vel_key: int, base_e, lever_b, w_ib_b):
    """`dd_doppler_factor` for a `vehnav.gnss.dd.DDEpoch`, one frequency (a name) or several
    (a sequence of names; those without Doppler skipped; None if none has it). Base
    satellite velocities are taken equal to the rover's (same satellites, epochs within
    milliseconds)."""
    freqs = [freq] if isinstance(freq, str) else [f for f in freq if f in ep.dd_doppler_hz]
    if not freqs:
        return None
    return dd_doppler_factor(pose_key, vel_key, ep.r_sat_rover_e_tx, ep.v_sat_rover_e_tx, ep.r_sat_base_e_tx,
                             ep.v_sat_rover_e_tx, base_e, [ep.dd_doppler_hz[f] for f in freqs],
                             [ep.cov_doppler_hz2[f] for f in freqs], [ep.wavelength_m[f] for f in freqs],
                             lever_b, w_ib_b, ep.D)
