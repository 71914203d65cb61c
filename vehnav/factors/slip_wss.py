"""Strategy 5's constraint factor: case I (eq (12)) with the slip compliances, gated rows.

A unary factor at node k on ``[X(k), V(k), S, M_BV, SLIP]``: the rows of
`vehnav.models.slip_compliance` that passed the violation test (``rows``, a subset of
0 lateral, 1 forward, 2 vertical), with the rear-axle centre's predicted velocity
``pred = R_v_b (R_e_b^T v_e + w_eb_b x lever_b)`` of eq (22)::

    z_x = k_lat f_x pred_y - pred_x
    z_y = v_WSS - (1 + kappa) pred_y / S       kappa = k_drive max(g, 0) + k_brake min(g, 0)
    z_z = - pred_z

with ``g = f_y + road_load`` and ``f^v = R_v_b f^b`` (`vehnav.models.slip_compliance`).

The forward row is eq (24)'s "divided" form (`vehnav.factors.wss`: its noise is exactly
the wheel speed's); ``f^b`` (the bias-corrected specific force in b, rotated by the
``M_BV`` variable and differentiated with it, as the filter) and ``w_ib_b`` are constants
of the factor. Jacobians by the explicit 3x3 arithmetic of `vehnav.factors.wss._RearAxle`
(GTSAM's tangents: pose ``(theta_b, t)``, no translation dependence), tested against
numerical derivatives; zero at the truth in the linear tyre range.
"""

from __future__ import annotations

import gtsam
import numpy as np

from vehnav.factors.glyrs import misalignment_dcm
from vehnav.factors.wss import _RearAxle
from vehnav.models import slip_compliance as SC


def slip_wss_factor(pose_key: int, vel_key: int, scale_key: int, mount_key: int, slip_key: int, v_wss_mps: float,
                    f_b_mps2, var_rows, rows=(0, 1, 2), lever_b=None, gyro_radps=None,
                    robust_k: float | None = None, road_load_mps2: float = 0.0,
                    given_slip: tuple[float, float] | None = None) -> gtsam.CustomFactor:
    """The factor of the module docstring. ``var_rows`` (3,): the rows' variances (NHC,
    wheel speed, NHC) [m^2/s^2]; ``rows``: the rows kept (at least one); ``robust_k``: a
    Cauchy kernel at this many sigmas on the whitened rows (GTSAM's `mEstimator.Cauchy`);
    ``given_slip``: ``(tan beta_r, kappa)`` in place of the compliances' ``A k`` (the
    ceiling benchmark's true slip, `benchmarks/slip_ceiling.py`; the SLIP key then has a
    zero Jacobian)."""
    rows = np.asarray(sorted(rows), dtype=int)
    if rows.size == 0:
        raise ValueError("slip_wss_factor: no row to keep")
    noise = gtsam.noiseModel.Diagonal.Variances(np.asarray(var_rows, dtype=float)[rows])
    if robust_k is not None:
        noise = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Cauchy.Create(float(robust_k)), noise)
    f_b = np.asarray(f_b_mps2, dtype=float)
    v = float(v_wss_mps)
    # the rear-axle point in the paper form with V_WSS = 0 and no wheel row: z = -pred
    ra = _RearAxle(lever_b, gyro_radps, "paper", lateral_from_wheels=False, vertical_from_wheels=False)
    zero3 = np.zeros(3)

    def error(this, values, H):
        R, v_e = values.atPose3(pose_key).rotation().matrix(), values.atVector(vel_key)
        S, ang, k = values.atDouble(scale_key), values.atVector(mount_key), values.atVector(slip_key)
        Rv, dRv = misalignment_dcm(ang)
        mz, J = ra.residual(R, v_e, 1.0, Rv, dRv, zero3, H is not None)
        p = -mz
        f_v = Rv @ f_b
        A = SC.regressors(f_v, road_load_mps2)
        beta, kappa = A @ k if given_slip is None else given_slip
        z = np.array([beta * p[1] - p[0], v - (1.0 + kappa) * p[1] / S, -p[2]])
        if H is not None:
            D = np.array([[-1.0, beta, 0.0], [0.0, -(1.0 + kappa) / S, 0.0], [0.0, 0.0, -1.0]])   # dz/dpred
            Dm = -D            # J = d(-pred)/d(.)
            dth, dv, dang = Dm @ J[0], Dm @ J[1], Dm @ J[3]
            if given_slip is None:          # the slip's own b-v dependence, through f^v = R_v_b f^b
                ds = SC.slip_force_derivatives(f_v, k, road_load_mps2) @ (dRv @ f_b).T
                dang = dang + np.vstack([p[1] * ds[0], -p[1] / S * ds[1], np.zeros(3)])
            dS = np.array([0.0, (1.0 + kappa) * p[1] / (S * S), 0.0])
            dk = np.vstack([p[1] * A[0], -p[1] / S * A[1], np.zeros(3)]) if given_slip is None else np.zeros((3, 3))
            H[0] = np.concatenate((dth, np.zeros((3, 3))), axis=1)[rows]
            H[1] = dv[rows]
            H[2] = dS[rows].reshape(-1, 1)
            H[3] = dang[rows]
            H[4] = dk[rows]
        return z[rows]

    return gtsam.CustomFactor(noise, [pose_key, vel_key, scale_key, mount_key, slip_key], error)


def slip_wss_linearized(R_e_b, v_e, S, angles_bv, k, v_wss_mps, f_b_mps2, lever_b, gyro_radps,
                        road_load_mps2: float = 0.0, given_slip=None):
    """``(z (3,), J (3, 16))`` of all three rows at a point, ``J`` over the tangents
    ``[X (6), V (3), S (1), M_BV (3), SLIP (3)]``: the violation test's inputs."""
    keys = [1, 2, 3, 4, 5]
    f = slip_wss_factor(*keys, v_wss_mps, f_b_mps2, np.ones(3), (0, 1, 2), lever_b, gyro_radps,
                        road_load_mps2=road_load_mps2, given_slip=given_slip)
    vals = gtsam.Values()
    vals.insert(1, gtsam.Pose3(gtsam.Rot3(np.asarray(R_e_b, float)), np.zeros(3)))
    vals.insert(2, np.asarray(v_e, float))
    vals.insert(3, float(S))
    vals.insert(4, np.asarray(angles_bv, float))
    vals.insert(5, np.asarray(k, float))
    z = np.asarray(f.unwhitenedError(vals))
    lin = f.linearize(vals)
    Ab = np.asarray(lin.augmentedJacobian())          # unit noise: A = H, b = -z
    return z, Ab[:, :-1]
