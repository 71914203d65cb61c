"""Graph solution -> `vehnav.solution.Solution` (trajectory, calibration, sigmas).

Sigmas come from per-key marginal covariances (`vehnav.graph.batch.MarginalCovariances`,
Bayes tree; no dense inverse). GTSAM's Pose3 tangent is ``(theta_b, t_b)`` (both in
the body frame), so the position covariance in e is ``R Sigma_tt R^T`` and in ENU
``R_n_e R Sigma_tt R^T R_e_n``. Attitude sigmas are the small-angle ones: the body
rotation covariance expressed in ENU, azimuth from its up component, pitch and roll from
the horizontal directions of the body X and Y axes.

Calibration columns (SI names, `vehnav.solution`): IMU biases ``acc_bias_{x,y,z}_mps2``,
``gyro_bias_{x,y,z}_radps`` per node; GL/YRS biases ``gl1_bias_mps2``, ``gl2_bias_mps2``
and ``yrs_bias_radps`` (the bias of the drive directory's right-handed yaw rate, i.e.
minus the paper's ``d_Yaw``, `vehnav.models.glyrs.paper_gamma`); drive-wide
``wss_scale``, ``bv_{alpha,beta,gamma}_rad``, ``bgy_{alpha,beta,gamma}_rad`` repeated per
row. Each with ``calibration_sigma`` of the same name.
"""

from __future__ import annotations

import gtsam
import numpy as np

from vehnav import frames
from vehnav.graph import keys as K
from vehnav.solution import Solution


def _enu_rot(r_e):
    llh = frames.ecef_to_llh(r_e)
    return frames.R_e_n(llh[0], llh[1])


def solution_from_values(t_nodes, values: gtsam.Values, marginals=None, label: str = "batch",
                         status: dict | None = None) -> Solution:
    n = len(t_nodes)
    r = np.empty((n, 3))
    v = np.empty((n, 3))
    q = np.empty((n, 4))
    s_pos = np.full((n, 3), np.nan)
    s_vel = np.full((n, 3), np.nan)
    s_att = np.full((n, 3), np.nan)
    cal: dict[str, np.ndarray] = {}
    cal_s: dict[str, np.ndarray] = {}
    names_b = [f"acc_bias_{c}_mps2" for c in "xyz"] + [f"gyro_bias_{c}_radps" for c in "xyz"]
    for nm in names_b:
        cal[nm], cal_s[nm] = np.full(n, np.nan), np.full(n, np.nan)
    has_g = values.exists(K.G(0))
    names_g = ["gl1_bias_mps2", "gl2_bias_mps2", "yrs_bias_radps"]
    if has_g:
        for nm in names_g:
            cal[nm], cal_s[nm] = np.full(n, np.nan), np.full(n, np.nan)
    for k in range(n):
        T = values.atPose3(K.X(k))
        R = T.rotation().matrix()
        r[k] = T.translation()
        v[k] = values.atVector(K.V(k))
        q[k] = frames.quat_from_dcm(R)
        b = values.atConstantBias(K.B(k)).vector()
        for i, nm in enumerate(names_b):
            cal[nm][k] = b[i]
        if has_g:
            g = values.atVector(K.G(k))
            cal["gl1_bias_mps2"][k], cal["gl2_bias_mps2"][k], cal["yrs_bias_radps"][k] = g[0], g[1], -g[2]
        if marginals is not None:
            Ren = _enu_rot(r[k])
            P = marginals.cov(K.X(k))
            Pt = Ren.T @ R @ P[3:, 3:] @ R.T @ Ren
            s_pos[k] = np.sqrt(np.diag(Pt))
            s_vel[k] = np.sqrt(np.diag(Ren.T @ marginals.cov(K.V(k)) @ Ren))
            R_nb = Ren.T @ R
            Pa = R_nb @ P[:3, :3] @ R_nb.T
            xh = np.r_[R_nb[:2, 0], 0.0]
            yh = np.r_[R_nb[:2, 1], 0.0]
            xh /= max(np.linalg.norm(xh), 1e-12)
            yh /= max(np.linalg.norm(yh), 1e-12)
            s_att[k] = np.sqrt([yh @ Pa @ yh, xh @ Pa @ xh, Pa[2, 2]])   # roll about Y, pitch about X
            sb = marginals.sigma(K.B(k))
            for i, nm in enumerate(names_b):
                cal_s[nm][k] = sb[i]
            if has_g:
                sg = marginals.sigma(K.G(k))
                for i, nm in enumerate(names_g):
                    cal_s[nm][k] = sg[i]
    consts = []
    if values.exists(K.S):
        consts.append(("wss_scale", K.S, [None]))
    if values.exists(K.M_BV):
        consts.append(("bv", K.M_BV, ["alpha", "beta", "gamma"]))
    if values.exists(K.M_BGY):
        consts.append(("bgy", K.M_BGY, ["alpha", "beta", "gamma"]))
    for base, key, comps in consts:
        val = np.atleast_1d(values.atDouble(key) if key == K.S else values.atVector(key))
        sig = marginals.sigma(key) if marginals is not None else np.full(val.size, np.nan)
        for i, c in enumerate(comps):
            nm = base if c is None else f"{base}_{c}_rad"
            cal[nm] = np.full(n, val[i])
            cal_s[nm] = np.full(n, sig[i])
    return Solution(t_gps_s=np.asarray(t_nodes, float), r_e=r, v_e=v, q_e_b=q,
                    sigma_pos_enu_m=None if marginals is None else s_pos,
                    sigma_vel_enu_mps=None if marginals is None else s_vel,
                    sigma_rpa_rad=None if marginals is None else s_att,
                    calibration=cal, calibration_sigma=cal_s if marginals is not None else {},
                    status=status or {}, label=label)
