"""Loose GNSS factors: a receiver's position (and velocity) fix at a node.

Position: GTSAM's own ``GPSFactorArm`` on ``X(k)``, error ``t + R l - r_fix`` (antenna
position in e, lever arm ``l`` = IMU -> antenna in b), with the fix's full covariance in e.

Velocity (vehnav's, no GTSAM factor has the lever-arm velocity), on ``X(k), V(k)``::

    e = v_e + R (w_ib_b x l) - w_ie x (R l) - v_fix                       [m/s]

``w_ib_b``: the bias-corrected gyro sample at the node (a constant of the factor, as in
`vehnav.factors.doppler`). Jacobians (Pose3 tangent ``(theta_b, t_b)``, ``R -> R Exp(theta)``)::

    d e / d theta = -R [(w x l) x] + [w_ie x] R [l x],   d e / d t = 0,   d e / d v = I

A fix without vertical velocity (speed and course) has two rows: ``P e`` and ``P J`` with
``P`` the east and north axes in e (`vehnav.gnss.loose.LooseFix.velocity_rows`).

Blunders: both noise models are GTSAM's Huber M-estimator over the fix's covariance, with
the threshold ``k = sqrt(chi2(loose_gate_prob, m))`` on the whitened error norm (``m`` the
factor's rows: 3, or 2 for an east/north velocity): inside
the filter's gate the factor is exactly Gaussian, beyond it its weight falls as ``k / |e|``
(why Huber and not a hard gate: the batch smoother has no prediction to gate against, and
a convex kernel cannot trap LM in a wrong minimum; `docs/design.md`).
"""

from __future__ import annotations

import gtsam
import numpy as np
from scipy.stats import chi2

from vehnav import frames

_W_IE = frames.earth_rate_e()
_OMEGA = frames.skew(_W_IE)


def huber_k(gate_prob: float, dof: int = 3) -> float:
    """The Huber threshold on the whitened error norm matching a chi-square gate."""
    return float(np.sqrt(chi2.ppf(gate_prob, dof)))


def fix_noise(cov, k: float | None):
    """Gaussian noise with covariance ``cov`` (3x3 or 2x2), inside a Huber kernel unless ``k`` is None."""
    base = gtsam.noiseModel.Gaussian.Covariance(0.5 * (np.asarray(cov, float) + np.asarray(cov, float).T))
    if k is None:
        return base
    return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(k), base)


def position_fix_factor(pose_key: int, r_ant_e, cov_e_m2, lever_b, k: float | None) -> gtsam.NonlinearFactor:
    """``GPSFactorArm``: the antenna of ``X(k)`` at the fix ``r_ant_e`` (covariance in e)."""
    return gtsam.GPSFactorArm(pose_key, np.asarray(r_ant_e, float), np.asarray(lever_b, float), fix_noise(cov_e_m2, k))


def antenna_velocity(T_e_b: gtsam.Pose3, v_e, lever_b, w_ib_b):
    """Antenna velocity in e and its Jacobians w.r.t. the pose's rotation tangent and ``v_e``."""
    R = T_e_b.rotation().matrix()
    l = np.asarray(lever_b, float)
    wl = np.cross(np.asarray(w_ib_b, float), l)
    Rl = R @ l
    v_ant = np.asarray(v_e, float) + R @ wl - np.cross(_W_IE, Rl)
    J_theta = -R @ frames.skew(wl) + _OMEGA @ R @ frames.skew(l)
    return v_ant, J_theta


def velocity_fix_factor(pose_key: int, vel_key: int, v_ant_e, cov_v_e, lever_b, w_ib_b,
                        k: float | None, rows_e=None) -> gtsam.CustomFactor:
    """The antenna velocity of ``X(k), V(k)`` at the fix ``v_ant_e`` (module docstring);
    ``rows_e``: the (2, 3) east and north rows ``P`` (``cov_v_e`` then 2x2), None: all three."""
    P = np.eye(3) if rows_e is None else np.asarray(rows_e, float).copy()
    meas = np.asarray(v_ant_e, float).copy()
    lever = np.asarray(lever_b, float).copy()
    w = np.asarray(w_ib_b, float).copy()

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians):
        T = values.atPose3(this.keys()[0])
        v = values.atVector(this.keys()[1])
        pred, J_theta = antenna_velocity(T, v, lever, w)
        if jacobians is not None:
            J = np.zeros((3, 6))
            J[:, :3] = J_theta
            jacobians[0] = P @ J
            jacobians[1] = P.copy()
        return P @ (pred - meas)

    return gtsam.CustomFactor(fix_noise(cov_v_e, k), [pose_key, vel_key], error)
