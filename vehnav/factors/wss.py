"""Wheel-speed-sensor factor: eqs (22)/(24), cases I/II/III, rear-axle lever arm.

A unary factor at node k on ``[X(k), V(k), S, M_BV]``; the physics is
`vehnav.models.wss.wss_residual` (not repeated here). The measurement is the eqs
(12)-(14) vector ``V_WSS`` in v, built by the caller from the rear-wheel average (eq (9))
and, for cases II/III, the lateral velocity / rear side-slip angle from GL/YRS (eqs
(10)(11)), with its covariance (`vehnav.models.variances.wss_measurement_cov`, eqs (27)-
(29)). The predicted velocity is that of the rear-axle centre,
``R_v_b (R_e_b^T v_e + w_eb_b x lever_b)``, with ``w_eb_b`` from the gyro sample at the
epoch (bias-corrected by the caller; a constant of the factor).

Residual form ``"divided"`` by default, ``z = V_WSS - pred / S``: its noise is exactly
that of ``V_WSS`` (the paper's ``S V_WSS - pred`` with a fixed sigma biases ``S`` toward
zero when the wheel speeds scatter; NOTES-gtsam.md, "modelling trap"). ``form="paper"``
is available. Both vanish at the truth.

Jacobians from the model, converted to GTSAM's tangents: pose ``(theta_b, v)`` with
``d/dtheta_b = J_eps R_e_b`` (the model's attitude perturbation is left, in e) and no
translation dependence; ``S`` is a ``double`` key; ``M_BV`` a 3-vector (alpha, beta,
gamma) of eq (1).
"""

from __future__ import annotations

import gtsam
import numpy as np

from vehnav import frames
from vehnav.models import wss as mwss

_W_IE_E = frames.earth_rate_e()


def _noise(cov):
    """Diagonal variances (3,) or a full covariance (3, 3) -> a GTSAM noise model."""
    return gtsam.noiseModel.Diagonal.Variances(cov) if cov.ndim == 1 else gtsam.noiseModel.Gaussian.Covariance(cov)


def _state(values, pose_key, vel_key, scale_key, mount_key):
    """(R_e_b, v_e, S, M_bv angles) of one WSS factor's variables."""
    return (values.atPose3(pose_key).rotation().matrix(), values.atVector(vel_key), values.atDouble(scale_key),
            values.atVector(mount_key))


def wss_factor(pose_key: int, vel_key: int, scale_key: int, mount_key: int, V_WSS, cov_V_WSS,
               lever_b=None, gyro_radps=None, form: str = "divided") -> gtsam.CustomFactor:
    """Eq (24) at one epoch. ``V_WSS`` (3,) [m/s] in v, ``cov_V_WSS`` (3,) or (3, 3);
    ``lever_b`` IMU -> rear-axle centre in b [m] and ``gyro_radps`` (``w_ib_b``) together,
    or neither (the paper's IMU-point form)."""
    V_WSS = np.asarray(V_WSS, dtype=float).reshape(3)
    cov = np.asarray(cov_V_WSS, dtype=float)
    noise = _noise(cov)
    if (lever_b is None) != (gyro_radps is None):
        raise ValueError("give both lever_b and gyro_radps, or neither")
    lever = None if lever_b is None else np.asarray(lever_b, dtype=float).reshape(3)
    gyro = None if gyro_radps is None else np.asarray(gyro_radps, dtype=float).reshape(3)
    zeros33 = np.zeros((3, 3))

    def error(this, values, H):
        R, v_e, S, ang = _state(values, pose_key, vel_key, scale_key, mount_key)
        w = None if gyro is None else mwss.omega_eb_b(gyro, R)
        z, J = mwss.wss_residual(S, V_WSS, ang, R, v_e, w, lever, form=form)
        if H is not None:
            d_rot = J["eps_e"] @ R
            if w is not None:
                # w_eb_b = w_ib_b - R^T w_ie: d/dtheta_b = -[R^T w_ie x] (the model treats w as an input)
                d_rot = d_rot - J["omega_eb_b"] @ frames.skew(R.T @ _W_IE_E)
            H[0] = np.hstack([d_rot, zeros33])
            H[1] = J["v_e"]
            H[2] = J["S"].reshape(3, 1)
            H[3] = J["angles_bv"]
        return z

    return gtsam.CustomFactor(noise, [pose_key, vel_key, scale_key, mount_key], error)


def wss_factor_gy(pose_key: int, vel_key: int, scale_key: int, mount_key: int, case: int, v_wss_mps: float,
                  V_GY, angles_bGY_rad, gamma_radps: float, L_r_m: float, cov_V_WSS, lever_b, gyro_radps,
                  form: str = "divided") -> gtsam.CustomFactor:
    """Eq (24) for cases II (eq (13)) and III (eq (14)) with ``V_WSS`` a function of the
    ``M_BV`` variable: the GL/YRS velocity ``V_GY`` (eq (16), a measurement) is taken into
    v by eq (10) with the *current* ``M_BV`` (and the given b->GY angles), so the lateral
    velocity / side slip do not carry the ``M_BV`` of the estimate they were built from
    (which would tie ``M_BV`` to that estimate). Lateral at the rear axle
    ``(V_GY^v)_x - L_r gamma`` (case II; eq (11)'s numerator) or ``beta_r`` of eq (11)
    (case III). Keys as `wss_factor`."""
    if case not in (2, 3):
        raise ValueError("wss_factor_gy is for cases 2 and 3")
    V_GY = np.asarray(V_GY, dtype=float).reshape(3)
    ang_gy = np.asarray(angles_bGY_rad, dtype=float).reshape(3)
    cov = np.asarray(cov_V_WSS, dtype=float)
    noise = _noise(cov)
    lever = np.asarray(lever_b, dtype=float).reshape(3)
    gyro = np.asarray(gyro_radps, dtype=float).reshape(3)
    gam, L_r, v = float(gamma_radps), float(L_r_m), float(v_wss_mps)
    zeros33 = np.zeros((3, 3))

    def error(this, values, H):
        R, v_e, S, ang = _state(values, pose_key, vel_key, scale_key, mount_key)
        V_v = mwss.gy_velocity_in_v(V_GY, ang, ang_gy)                       # eq (10)
        dVv = mwss.gy_velocity_in_v_jacobians(V_GY, ang, ang_gy)["angles_bv"] if H is not None else None
        if case == 2:
            V_WSS = mwss.wss_vector_case2(v, V_v[0] - L_r * gam)              # eq (13)
            dW = np.zeros((3, 3))
            if H is not None:
                dW[0] = dVv[0]
        else:
            beta = float(mwss.rear_side_slip(V_v, gam, L_r))                   # eq (11)
            V_WSS = mwss.wss_vector_case3(v, beta)                             # eq (14)
            if H is not None:
                bx, by, _ = mwss.rear_side_slip_partials(V_v, gam, L_r)
                dbeta = bx * dVv[0] + by * dVv[1]
                dW = np.outer(mwss.wss_vector_case3_jacobians(v, beta)["beta_r"], dbeta)
        w = mwss.omega_eb_b(gyro, R)
        z, J = mwss.wss_residual(S, V_WSS, ang, R, v_e, w, lever, form=form, lateral_from_wheels=(case != 2))
        if H is not None:
            d_rot = J["eps_e"] @ R - J["omega_eb_b"] @ frames.skew(R.T @ _W_IE_E)
            H[0] = np.hstack([d_rot, zeros33])
            H[1] = J["v_e"]
            H[2] = J["S"].reshape(3, 1)
            H[3] = J["angles_bv"] + J["V_WSS"] @ dW
        return z

    return gtsam.CustomFactor(noise, [pose_key, vel_key, scale_key, mount_key], error)
