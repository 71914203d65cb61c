"""Loose GNSS fixes with an estimated IMU-GNSS time offset (not the paper's).

The drive-wide ``TAU`` (1-vector [s]) is the time to add to the IMU stamps (beyond
drive.toml's ``[imu] time_offset_s``) so that they are GNSS time: the fix taken at GNSS
time ``t`` sees the trajectory at IMU time ``t - tau``. With the node ``k`` at the fix's
stamp, to first order in ``tau``::

    position:  e = t + R l - v tau - r_fix                                  [m]
    velocity:  e = v_ant(T, v) - (R f + g_e) tau - v_fix                    [m/s]

``l``: IMU -> antenna lever arm in b; ``v_ant``: `vehnav.factors.gnss_fix.antenna_velocity`;
``f``: the specific force at the node (IMU sample) and ``g_e`` normal gravity there
(constants of the factor); ``R f + g_e`` is the acceleration (Coriolis, ~1e-3 m/s^2,
left out). Jacobians (Pose3 tangent ``(theta_b, t_b)``, ``R -> R Exp(theta)``,
``t -> t + R dt``)::

    position:  d/dtheta = -R [l x],  d/dt_b = R,  d/dv = -tau I,  d/dtau = -v
    velocity:  d/dtheta = J_ant + tau R [f x],  d/dv = I,  d/dtau = -(R f + g_e)

Observable from the fixes wherever the vehicle moves (the position rows, along-track) and
accelerates (the velocity rows). Why vehnav's own factor: GTSAM's ``GPSFactorArm`` has no
time offset. Noise: the fix's covariance inside the same Huber kernel as
`vehnav.factors.gnss_fix`.
"""

from __future__ import annotations

import gtsam
import numpy as np

from vehnav import frames
from vehnav.factors.gnss_fix import antenna_velocity, fix_noise


def position_fix_offset_factor(pose_key: int, vel_key: int, tau_key: int, r_ant_e, cov_e_m2, lever_b,
                               k: float | None) -> gtsam.CustomFactor:
    """The antenna of ``X(k)`` at the fix, ``tau`` earlier on the IMU's clock (module docstring)."""
    meas = np.asarray(r_ant_e, float).copy()
    lever = np.asarray(lever_b, float).copy()
    L = frames.skew(lever)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians):
        T = values.atPose3(this.keys()[0])
        v = values.atVector(this.keys()[1])
        tau = float(values.atVector(this.keys()[2])[0])
        R = T.rotation().matrix()
        if jacobians is not None:
            J = np.zeros((3, 6))
            J[:, :3] = -R @ L
            J[:, 3:] = R
            jacobians[0] = J
            jacobians[1] = -tau * np.eye(3)
            jacobians[2] = -np.asarray(v, float).reshape(3, 1)
        return T.translation() + R @ lever - v * tau - meas

    return gtsam.CustomFactor(fix_noise(cov_e_m2, k), [pose_key, vel_key, tau_key], error)


def velocity_fix_offset_factor(pose_key: int, vel_key: int, tau_key: int, v_ant_e, cov_v_e, lever_b, w_ib_b,
                               f_ib_b, g_e, k: float | None, rows_e=None) -> gtsam.CustomFactor:
    """The antenna velocity of ``X(k), V(k)`` at the fix, ``tau`` earlier (module docstring;
    ``g_e``: normal gravity at the node, a constant of the factor; ``rows_e``: as
    `vehnav.factors.gnss_fix.velocity_fix_factor`'s, the east and north rows only)."""
    P = np.eye(3) if rows_e is None else np.asarray(rows_e, float).copy()
    meas = np.asarray(v_ant_e, float).copy()
    lever = np.asarray(lever_b, float).copy()
    w = np.asarray(w_ib_b, float).copy()
    f = np.asarray(f_ib_b, float).copy()
    F = frames.skew(f)
    g = np.asarray(g_e, float).copy()

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians):
        T = values.atPose3(this.keys()[0])
        v = values.atVector(this.keys()[1])
        tau = float(values.atVector(this.keys()[2])[0])
        R = T.rotation().matrix()
        pred, J_theta = antenna_velocity(T, v, lever, w)
        acc_e = R @ f + g
        if jacobians is not None:
            J = np.zeros((3, 6))
            J[:, :3] = J_theta + tau * R @ F
            jacobians[0] = P @ J
            jacobians[1] = P.copy()
            jacobians[2] = -(P @ acc_e).reshape(-1, 1)
        return P @ (pred - acc_e * tau - meas)

    return gtsam.CustomFactor(fix_noise(cov_v_e, k), [pose_key, vel_key, tau_key], error)
