"""Constraint factors of the strategies ``"nhc"``, ``"nhc+wheels"``, ``"nhc+speed"`` (`vehnav.strategies`).

* `nhc_factor` on ``X(k), V(k), B(k), M_BV[, S]``: the rows of
  `vehnav.models.constraints.nhc_residual` (divided form: the noise of the speed row is
  the wheels'), ``w_eb_b = w_ib_b - b_g - R_b_e w_ie`` with the raw gyro sample at the node.
  Jacobians (Pose3 tangent ``(theta_b, t_b)``, `vehnav.models` conventions)::

      d/d theta = J_eps R - J_omega [R_b_e w_ie x],   d/d t = 0,   d/d v = J_v,
      d/d b_g = -J_omega,   d/d angles_bv = J_angles,   d/d S = J_S

* `zupt_factor`: GTSAM's ``PriorFactorVector`` on ``V(k)`` at zero;
* `zaru_factor` on ``B(k)``: ``w_mean - b_g - R_b_e w_ie`` with ``R_e_b`` of the node's
  initial value (a 1-deg attitude error moves ``R_b_e w_ie`` by 1.3e-6 rad/s: below a
  MEMS gyro's noise over a second).
"""

from __future__ import annotations

import gtsam
import numpy as np

from vehnav import frames
from vehnav.models import constraints as C
from vehnav.models import wss as W

_W_IE = frames.earth_rate_e()


def nhc_error(T: gtsam.Pose3, v_e, gyro_bias, angles_bv, S: float, w_ib_raw, lever_b, v_fwd, want_jac: bool):
    """Residual (rows x, [y,] z) and, with ``want_jac``, the Jacobian blocks
    ``(pose 6, v 3, bias 6, angles 3, S 1)`` of `nhc_factor`."""
    R = T.rotation().matrix()
    w_eb = W.omega_eb_b(np.asarray(w_ib_raw, float) - np.asarray(gyro_bias, float), R)
    z, J, _ = C.nhc_residual(angles_bv, R, v_e, w_eb, lever_b, S, v_fwd, form="divided")
    if not want_jac:
        return z, None
    m = z.size
    Jp = np.zeros((m, 6))
    Jp[:, :3] = J["eps_e"] @ R - J["omega_eb_b"] @ frames.skew(R.T @ _W_IE)
    Jb = np.zeros((m, 6))
    Jb[:, 3:] = -J["omega_eb_b"]
    return z, (Jp, J["v_e"], Jb, J["angles_bv"], J["S"].reshape(m, 1))


def nhc_factor(x_key, v_key, b_key, bv_key, s_key, w_ib_raw, lever_b, v_fwd, sigmas) -> gtsam.CustomFactor:
    """NHC (and with ``v_fwd`` the speed row) at a node; ``s_key`` None without wheels
    (``S`` = 1, no speed row)."""
    w = np.asarray(w_ib_raw, float).copy()
    lever = np.asarray(lever_b, float).copy()
    keys = [x_key, v_key, b_key, bv_key] + ([s_key] if s_key is not None else [])

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians):
        ks = this.keys()
        T = values.atPose3(ks[0])
        S = values.atDouble(ks[4]) if len(ks) > 4 else 1.0
        z, Js = nhc_error(T, values.atVector(ks[1]), values.atConstantBias(ks[2]).gyroscope(),
                          values.atVector(ks[3]), S, w, lever, v_fwd, jacobians is not None)
        if jacobians is not None:
            for i in range(len(ks)):
                jacobians[i] = Js[i]
        return z

    return gtsam.CustomFactor(gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigmas, float)), keys, error)


def zupt_factor(v_key, sigma_mps: float, huber_k: float | None = None) -> gtsam.NonlinearFactor:
    """Zero velocity of the IMU at a standstill (GTSAM's prior on ``V(k)``)."""
    noise = gtsam.noiseModel.Isotropic.Sigma(3, sigma_mps)
    if huber_k is not None:
        noise = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(huber_k), noise)
    return gtsam.PriorFactorVector(v_key, np.zeros(3), noise)


def zaru_factor(b_key, gyro_mean_radps, R_e_b, sigma_radps: float) -> gtsam.CustomFactor:
    """Zero angular rate at a standstill: the gyro bias is the mean rate minus the Earth rate."""
    target = np.asarray(gyro_mean_radps, float) - np.asarray(R_e_b, float).T @ _W_IE
    J = np.zeros((3, 6))
    J[:, 3:] = -np.eye(3)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians):
        if jacobians is not None:
            jacobians[0] = J
        return target - values.atConstantBias(this.keys()[0]).gyroscope()

    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(3, sigma_radps), [b_key], error)
