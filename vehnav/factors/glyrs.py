"""GL/YRS between-factor: eqs (16)/(17) between nodes k and k+1.

The GY velocity of node k (eq (17) at state k) propagated over the interval with the
G-sensor / yaw-rate samples (eq (16)) must equal the GY velocity at node k+1 (eq (17) at
state k+1); the physics is `vehnav.models.glyrs.glyrs_between_residual` (trapezoid
propagation sample by sample, gravity at the mean of both attitudes, vertical row held).
In the graph ``V0`` is a variable, so the noise is the sensor noise integrated over the
interval only (`vehnav.models.variances.glyrs_velocity_cov_graph`, eq (26) without the
``sigma_V0`` and bias terms), evaluated at the initial estimate of ``V0``.

Keys ``[X(k), V(k), X(k+1), V(k+1), G(k), M_BGY]``; ``G(k) = (b_GL1, b_GL2, d_Yaw)`` holds
over the interval. Optional lever arm (IMU -> GL/YRS unit, in b) with the gyro samples at
both nodes (``w_ib_b``, constants of the factor).

Jacobians from the model, converted to GTSAM's tangents: pose ``(theta_b, v)`` with
``d/dtheta_b = J_eps R_e_b`` and ``d/dv = J_r R_e_b`` (``t -> t + R v``).
"""

from __future__ import annotations

import gtsam
import numpy as np

from vehnav import frames
from vehnav.models import glyrs as mgl
from vehnav.models import misalignment
from vehnav.models import wss as mwss

_W_IE_E = frames.earth_rate_e()


def glyrs_factor(X_i: int, V_i: int, X_j: int, V_j: int, G_i: int, mount_key: int, f_gy, gamma_radps,
                 dt_s: float, cov_mps2, lever_b=None, gyro_i_radps=None, gyro_j_radps=None,
                 vertical: str = "hold", method: str = "trapezoid") -> gtsam.CustomFactor:
    """Eqs (16)(17) over ``dt_s``: ``f_gy`` (n, 3) from eq (4) and ``gamma_radps`` (n,)
    (clockwise-positive yaw rate) are the interval's sample averages. ``cov_mps2`` is the
    3x3 (or (3,)) covariance of the residual [m^2/s^2]."""
    f_gy = np.atleast_2d(np.asarray(f_gy, dtype=float))
    gamma = np.asarray(gamma_radps, dtype=float).reshape(-1)
    cov = np.asarray(cov_mps2, dtype=float)
    noise = gtsam.noiseModel.Diagonal.Variances(cov) if cov.ndim == 1 else gtsam.noiseModel.Gaussian.Covariance(cov)
    use_lever = lever_b is not None
    if use_lever and (gyro_i_radps is None or gyro_j_radps is None):
        raise ValueError("a GL/YRS lever arm needs the gyro samples at both nodes")
    lever = np.asarray(lever_b, dtype=float).reshape(3) if use_lever else None
    g_i = None if not use_lever else np.asarray(gyro_i_radps, dtype=float).reshape(3)
    g_j = None if not use_lever else np.asarray(gyro_j_radps, dtype=float).reshape(3)

    def error(this, values, H):
        T0, T1 = values.atPose3(X_i), values.atPose3(X_j)
        R0, R1 = T0.rotation().matrix(), T1.rotation().matrix()
        bias = values.atVector(G_i)
        ang = values.atVector(mount_key)
        w0 = mwss.omega_eb_b(g_i, R0) if use_lever else None
        w1 = mwss.omega_eb_b(g_j, R1) if use_lever else None
        z, J = mgl.glyrs_between_residual(
            R0, values.atVector(V_i), np.asarray(T0.translation()), R1, values.atVector(V_j),
            np.asarray(T1.translation()), f_gy, gamma, bias[:2], bias[2], ang, dt_s, method=method,
            vertical=vertical, gravity_at="mean", omega_eb_b_0=w0, omega_eb_b_1=w1, lever_b_m=lever)
        if H is not None:
            d0, d1 = J["eps_e_0"] @ R0, J["eps_e_1"] @ R1
            if use_lever:
                # w_eb_b = w_ib_b - R^T w_ie: d/dtheta_b = -[R^T w_ie x]
                d0 = d0 - J["omega_eb_b_0"] @ frames.skew(R0.T @ _W_IE_E)
                d1 = d1 - J["omega_eb_b_1"] @ frames.skew(R1.T @ _W_IE_E)
            H[0] = np.hstack([d0, J["r_e_0"] @ R0])
            H[1] = J["v_e_0"]
            H[2] = np.hstack([d1, J["r_e_1"] @ R1])
            H[3] = J["v_e_1"]
            H[4] = np.hstack([J["b_gl"], np.asarray(J["d_yaw"]).reshape(3, 1)])
            H[5] = J["angles_bGY"]
        return z

    return gtsam.CustomFactor(noise, [X_i, V_i, X_j, V_j, G_i, mount_key], error)


class GlyrsPropagation:
    """Eq (16) over one interval, expanded about an estimate: "GL/YRS preintegration".

    For fixed ``d_Yaw`` eq (16) is affine in ``V0``, ``b_GL`` and ``g^GY`` (trapezoid
    integration of a linear ODE), so one call of `vehnav.models.glyrs.propagate_velocity_gy`
    with its Jacobians at the estimate gives it exactly in those; in ``d_Yaw`` it is
    first order (cross terms ~ dt |dd_Yaw| |dV0|: 1e-4 m/s at 1e-3 rad/s and 0.1 m/s).
    The factor then costs a few matrix products instead of the sample loop, like IMU
    preintegration with its bias Jacobians; `refresh` re-expands about a new estimate.
    """

    def __init__(self, f_gy, gamma_radps, dt_s, V0_hat, b_hat, d_hat, g_hat, method="trapezoid",
                 vertical="hold"):
        self.f, self.gamma, self.dt = np.atleast_2d(f_gy), np.asarray(gamma_radps, float), float(dt_s)
        self.method, self.vertical = method, vertical
        self.expand(V0_hat, b_hat, d_hat, g_hat)

    def expand(self, V0_hat, b_hat, d_hat, g_hat) -> None:
        self.V0_hat = np.asarray(V0_hat, float)
        self.b_hat = np.asarray(b_hat, float)
        self.d_hat = float(d_hat)
        self.g_hat = np.asarray(g_hat, float)
        self.V_hat, self.J = mgl.propagate_velocity_gy(self.V0_hat, self.f, self.gamma, self.b_hat, self.d_hat,
                                                       self.g_hat, self.dt, self.method, self.vertical,
                                                       jacobians=True)

    def __call__(self, V0, b, d, g):
        J = self.J
        return (self.V_hat + J["V0_GY"] @ (V0 - self.V0_hat) + J["b_gl"] @ (b - self.b_hat)
                + J["d_yaw"] * (d - self.d_hat) + J["g_gy"] @ (g - self.g_hat))


def glyrs_factor_preintegrated(X_i: int, V_i: int, X_j: int, V_j: int, G_i: int, mount_key: int,
                               prop: GlyrsPropagation, g_e_i, g_e_j, cov_mps2, lever_b=None,
                               gyro_i_radps=None, gyro_j_radps=None) -> gtsam.CustomFactor:
    """Eqs (16)(17) between nodes with the propagation `GlyrsPropagation`; the same
    residual as `glyrs_factor` (``gravity_at="mean"``; gravity vectors ``g_e_i/j`` of the
    node positions held fixed: their gradient, 1.5e-6 s^-2 per metre, is dropped)."""
    cov = np.asarray(cov_mps2, dtype=float)
    noise = gtsam.noiseModel.Diagonal.Variances(cov) if cov.ndim == 1 else gtsam.noiseModel.Gaussian.Covariance(cov)
    use_lever = lever_b is not None
    lever = np.asarray(lever_b, dtype=float).reshape(3) if use_lever else None
    g_i = np.asarray(gyro_i_radps, float) if use_lever else None
    g_j = np.asarray(gyro_j_radps, float) if use_lever else None
    ge_i, ge_j = np.asarray(g_e_i, float), np.asarray(g_e_j, float)
    zeros33 = np.zeros((3, 3))

    S_lever = frames.skew(lever) if use_lever else None

    def error(this, values, H):
        # eq (17) at both nodes and eq (6) (as `vehnav.models.glyrs.predicted_velocity_gy` /
        # `gravity_gy`, composed here once per call from `models.misalignment`: the
        # models' functions rebuild the DCM for every term, 10x slower; the tests check
        # this equals `glyrs_factor`, the models' between residual, to 1e-9)
        T0, T1 = values.atPose3(X_i), values.atPose3(X_j)
        R0, R1 = T0.rotation().matrix(), T1.rotation().matrix()
        v0, v1 = values.atVector(V_i), values.atVector(V_j)
        bias = values.atVector(G_i)
        ang = values.atVector(mount_key)
        Rg = misalignment.dcm(ang)
        u0, u1 = R0.T @ v0, R1.T @ v1
        x0, x1 = u0.copy(), u1.copy()
        if use_lever:
            W0, W1 = R0.T @ _W_IE_E, R1.T @ _W_IE_E
            x0 += np.cross(g_i - W0, lever)
            x1 += np.cross(g_j - W1, lever)
        gb0, gb1 = R0.T @ ge_i, R1.T @ ge_j
        V0 = Rg @ x0
        g_gy = 0.5 * (Rg @ (gb0 + gb1))
        V16 = prop(V0, bias[:2], bias[2], g_gy)
        V17 = Rg @ x1
        if H is not None:
            J = prop.J
            JV, Jg = J["V0_GY"], J["g_gy"]
            dRg = misalignment.dcm_jacobian(ang)
            dx0, dx1 = frames.skew(u0), frames.skew(u1)          # d(R^T v)/dtheta_b
            if use_lever:
                dx0 = dx0 + S_lever @ frames.skew(W0)          # d(w_eb x l)/dtheta_b
                dx1 = dx1 + S_lever @ frames.skew(W1)
            H[0] = np.hstack([JV @ Rg @ dx0 + 0.5 * Jg @ Rg @ frames.skew(gb0), zeros33])
            H[1] = JV @ Rg @ R0.T
            H[2] = np.hstack([0.5 * Jg @ Rg @ frames.skew(gb1) - Rg @ dx1, zeros33])
            H[3] = -Rg @ R1.T
            H[4] = np.hstack([J["b_gl"], np.asarray(J["d_yaw"]).reshape(3, 1)])
            H[5] = (JV @ np.einsum("ijk,j->ik", dRg, x0) + 0.5 * Jg @ np.einsum("ijk,j->ik", dRg, gb0 + gb1)
                    - np.einsum("ijk,j->ik", dRg, x1))
        return V16 - V17

    return gtsam.CustomFactor(noise, [X_i, V_i, X_j, V_j, G_i, mount_key], error)
