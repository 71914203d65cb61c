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
``wss_scale``, ``bv_{alpha,beta,gamma}_rad``, ``bgy_{alpha,beta,gamma}_rad`` (and where
estimated the slip compliances, ``iono_*`` and ``imu_time_offset_s``, the time to add to the
IMU stamps beyond drive.toml's) repeated per row. Each with ``calibration_sigma`` of the same name.
"""

from __future__ import annotations

import gtsam
import numpy as np

from vehnav import frames
from vehnav.factors import keys as K
from vehnav.solution import SLIP_COLUMNS, Solution


def _enu_rot(r_e):
    llh = frames.ecef_to_llh(r_e)
    return frames.R_e_n(llh[0], llh[1])


def solution_from_values(t_nodes, values: gtsam.Values, marginals=None, label: str = "batch",
                         status: dict | None = None) -> Solution:
    """The graph's estimate (and with ``marginals`` its sigmas) as a `Solution`; all nodes
    at once (poses and vectors read in one call, `vehnav.factors.values_read`; the
    per-node formulas of the module docstring as batched matrix products)."""
    from vehnav.factors.values_read import read_poses, read_vectors

    n = len(t_nodes)
    cal: dict[str, np.ndarray] = {}
    cal_s: dict[str, np.ndarray] = {}
    names_b = [f"acc_bias_{c}_mps2" for c in "xyz"] + [f"gyro_bias_{c}_radps" for c in "xyz"]
    R, r = read_poses(values, [K.X(k) for k in range(n)])
    v = read_vectors(values, [K.V(k) for k in range(n)], 3)
    q = frames.quat_from_dcm(R) if n else np.zeros((0, 4))
    bias = np.array([values.atConstantBias(K.B(k)).vector() for k in range(n)]).reshape(n, 6)
    for i, nm in enumerate(names_b):
        cal[nm] = bias[:, i].copy()
    has_g = values.exists(K.G(0))
    names_g = ["gl1_bias_mps2", "gl2_bias_mps2", "yrs_bias_radps"]
    if has_g:
        g = read_vectors(values, [K.G(k) for k in range(n)], 3)
        cal["gl1_bias_mps2"], cal["gl2_bias_mps2"], cal["yrs_bias_radps"] = g[:, 0].copy(), g[:, 1].copy(), -g[:, 2]
    s_pos = s_vel = s_att = None
    if marginals is not None:
        llh = frames.ecef_to_llh(r)
        Ren = frames.R_e_n(llh[:, 0], llh[:, 1])                       # (n, 3, 3)
        RenT = np.swapaxes(Ren, 1, 2)
        P = np.array([marginals.cov(K.X(k)) for k in range(n)]).reshape(n, 6, 6)
        Pv = np.array([marginals.cov(K.V(k)) for k in range(n)]).reshape(n, 3, 3)
        R_nb = RenT @ R
        # position: Ren^T R Sigma_tt R^T Ren; velocity: Ren^T Sigma_v Ren
        Pt = R_nb @ P[:, 3:, 3:] @ np.swapaxes(R_nb, 1, 2)
        s_pos = np.sqrt(np.diagonal(Pt, axis1=1, axis2=2))
        s_vel = np.sqrt(np.diagonal(RenT @ Pv @ Ren, axis1=1, axis2=2))
        Pa = R_nb @ P[:, :3, :3] @ np.swapaxes(R_nb, 1, 2)
        xh = np.concatenate((R_nb[:, :2, 0], np.zeros((n, 1))), axis=1)
        yh = np.concatenate((R_nb[:, :2, 1], np.zeros((n, 1))), axis=1)
        xh /= np.maximum(np.linalg.norm(xh, axis=1), 1e-12)[:, None]
        yh /= np.maximum(np.linalg.norm(yh, axis=1), 1e-12)[:, None]
        quad = lambda u: np.einsum("ni,nij,nj->n", u, Pa, u)          # noqa: E731
        s_att = np.sqrt(np.stack((quad(yh), quad(xh), Pa[:, 2, 2]), axis=1))   # roll about Y, pitch about X
        sb = np.array([marginals.sigma(K.B(k)) for k in range(n)]).reshape(n, 6)
        for i, nm in enumerate(names_b):
            cal_s[nm] = sb[:, i].copy()
        if has_g:
            sg = np.array([marginals.sigma(K.G(k)) for k in range(n)]).reshape(n, 3)
            for i, nm in enumerate(names_g):
                cal_s[nm] = sg[:, i].copy()
    else:
        for nm in names_b + (names_g if has_g else []):
            cal_s[nm] = np.full(n, np.nan)
    consts = []
    if values.exists(K.S):
        consts.append(("wss_scale", K.S, [None]))
    if values.exists(K.M_BV):
        consts.append(("bv", K.M_BV, ["alpha_rad", "beta_rad", "gamma_rad"]))
    if values.exists(K.M_BGY):
        consts.append(("bgy", K.M_BGY, ["alpha_rad", "beta_rad", "gamma_rad"]))
    if values.exists(K.SLIP):                  # strategy 5's slip compliances
        consts.append(("slip", K.SLIP, [c[len("slip_"):] for c in SLIP_COLUMNS]))
    if values.exists(K.IONO):                  # the batch smoother's residual ionosphere
        consts.append(("iono", K.IONO, ["zenith_l1_m", "gradient_east_ppm", "gradient_north_ppm"]))
    if values.exists(K.TAU):                   # the loose batch smoother's IMU-GNSS time offset
        consts.append(("imu_time_offset_s", K.TAU, [None]))
    for base, key, comps in consts:
        val = np.atleast_1d(values.atDouble(key) if key == K.S else values.atVector(key))
        sig = marginals.sigma(key) if marginals is not None else np.full(val.size, np.nan)
        for i, c in enumerate(comps):
            nm = base if c is None else f"{base}_{c}"
            cal[nm] = np.full(n, val[i])
            cal_s[nm] = np.full(n, sig[i])
    return Solution(t_gps_s=np.asarray(t_nodes, float), r_e=r, v_e=v, q_e_b=q,
                    sigma_pos_enu_m=s_pos, sigma_vel_enu_mps=s_vel, sigma_rpa_rad=s_att,
                    calibration=cal, calibration_sigma=cal_s if marginals is not None else {},
                    status=status or {}, label=label)
