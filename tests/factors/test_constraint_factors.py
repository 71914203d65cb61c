"""Constraint strategies' models: the graph's NHC / ZARU factors (zero at truth, analytic vs
numerical Jacobians) and the filter's design matrices against ``h(retract(x, dx))``."""

import gtsam
import numpy as np
import pytest

from tests.helpers.factor_check import worst_relative_difference
from vehnav import frames
from vehnav.config import paper_config
from vehnav.ekf import state as S
from vehnav.ekf.constraint_updates import ConstraintUpdater, filled_config
from vehnav.ekf.filter import ErrorStateEKF
from vehnav.factors import constraints as fc
from vehnav.ins.strapdown import NavState
from vehnav.models import misalignment as MIS

X0, V0, B0, M, SK = (gtsam.symbol(c, 0) for c in "xvbmc")
LEVER = np.array([0.1, -1.4, -0.9])


def _truth(rng, angles):
    """A pose, velocity and gyro rate whose rear-axle velocity in v is purely forward."""
    llh = np.array([np.radians(45.0), np.radians(7.0), 300.0])
    R = frames.R_e_b_from_rpa(llh[0], llh[1], *rng.uniform(-0.1, 0.1, 2), rng.uniform(-np.pi, np.pi))
    w_ib = rng.normal(0, 0.2, 3)
    w_eb = w_ib - R.T @ frames.earth_rate_e()
    v_fwd = 12.0
    x_b = MIS.dcm(angles).T @ np.array([0.0, v_fwd, 0.0]) - np.cross(w_eb, LEVER)
    return gtsam.Pose3(gtsam.Rot3(R), frames.llh_to_ecef(llh)), R @ x_b, w_ib, v_fwd


@pytest.mark.parametrize("seed, wheels", [(1, False), (2, True), (3, True)])
def test_nhc_factor_zero_at_truth_and_jacobians(seed, wheels):
    rng = np.random.default_rng(seed)
    angles = rng.normal(0, 0.03, 3)
    T, v, w, v_fwd = _truth(rng, angles)
    bias = gtsam.imuBias.ConstantBias(np.zeros(3), rng.normal(0, 1e-3, 3))
    s = 0.97
    f = fc.nhc_factor(X0, V0, B0, M, SK if wheels else None, w + bias.gyroscope(), LEVER,
                      v_fwd / s if wheels else None, [0.1, 0.05, 0.1] if wheels else [0.1, 0.1])   # S V_wheels = v
    vals = gtsam.Values()
    vals.insert(X0, T)
    vals.insert(V0, v)
    vals.insert(B0, bias)
    vals.insert(M, angles)
    if wheels:
        vals.insert(SK, s)
    assert np.max(np.abs(f.unwhitenedError(vals))) < 1e-9
    moved = gtsam.Values(vals)
    moved.update(X0, T.compose(gtsam.Pose3(gtsam.Rot3.Rz(0.05), np.array([0.3, 0.0, 0.0]))))
    moved.update(V0, v + 0.4)
    for vv in (vals, moved):
        assert worst_relative_difference(f, vv, step=1e-6) < 1e-6


def test_zaru_factor_jacobian():
    R = frames.R_e_b_from_rpa(0.7, 0.2, 0.01, -0.02, 1.0)
    f = fc.zaru_factor(B0, np.array([1e-3, -2e-3, 5e-4]), R, 1e-4)
    vals = gtsam.Values()
    vals.insert(B0, gtsam.imuBias.ConstantBias(np.zeros(3), np.array([1e-3, -2e-3, 5e-4]) - R.T @ frames.earth_rate_e()))
    assert np.max(np.abs(f.unwhitenedError(vals))) < 1e-15
    assert worst_relative_difference(f, vals) < 1e-9


class _Imu:
    t_gps_s = np.arange(10) * 0.01
    gyro_radps = np.zeros((10, 3))
    acc_mps2 = np.zeros((10, 3))


@pytest.mark.parametrize("seed, v_fwd", [(4, None), (5, 11.5)])
def test_filter_nhc_design_matches_numerical(seed, v_fwd):
    """``H = d z(retract(x, dx)) / d dx`` at dx = 0 (the filter's ``z = y - h = H dx``)."""
    rng = np.random.default_rng(seed)
    cfg = filled_config(paper_config())
    angles = rng.normal(0, 0.03, 3)
    T, v, w, _ = _truth(rng, angles)
    est = S.Estimate(NavState(0.0, T.rotation().matrix(), v + rng.normal(0, 0.3, 3), T.translation()))
    est.bv_rad, est.wss_scale = angles + rng.normal(0, 0.01, 3), 1.02
    est.gyro_bias_radps = rng.normal(0, 1e-3, 3)
    kf = ErrorStateEKF(cfg, 2, est, np.ones(S.N_VEHICLE))
    up = ConstraintUpdater(kf, cfg, _Imu(), None)
    up.lever_b = LEVER
    w_mean = w + est.gyro_bias_radps
    for design in (lambda e: up.nhc_design(e, w, v_fwd), lambda e: up.zaru_design(e, w_mean)):
        _, H = design(est)
        num = np.zeros_like(H)
        for j in range(S.N_VEHICLE):
            d = np.zeros(S.N_VEHICLE)
            d[j] = 1e-6
            # z(true state) - z(estimate) = -(h(true) - h(est)) for z = y - h with the same y
            num[:, j] = -(design(S.retract(est, d, S.N_VEHICLE))[0] - design(S.retract(est, -d, S.N_VEHICLE))[0]) / 2e-6
        assert np.max(np.abs(num - H)) < 1e-5, np.max(np.abs(num - H))
