"""Loose GNSS factors (`vehnav.factors.gnss_fix`) and the filter's loose design matrices
(`vehnav.ekf.loose_updates`): zero error at truth, analytic vs numerical Jacobians, and
the Huber kernel that leaves an inlier exactly Gaussian and down-weights a blunder."""

import gtsam
import numpy as np
import pytest

from tests.helpers.factor_check import worst_relative_difference
from vehnav import frames
from vehnav.ekf import state as S
from vehnav.ekf.loose_updates import position_model, velocity_model
from vehnav.factors import gnss_fix as fgf
from vehnav.ins.strapdown import NavState

LEVER = np.array([0.3, -0.8, 1.1])
X0, V0 = gtsam.symbol("x", 0), gtsam.symbol("v", 0)


def _state(rng):
    llh = np.array([np.radians(51.0) + 0.01 * rng.standard_normal(), np.radians(-114.0), 1100.0])
    R = frames.R_e_b_from_rpa(llh[0], llh[1], *rng.uniform(-0.3, 0.3, 2), rng.uniform(-np.pi, np.pi))
    return frames.llh_to_ecef(llh), R, rng.normal(0, 10, 3), rng.normal(0, 0.5, 3)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_position_factor_zero_at_truth_and_jacobian(seed):
    rng = np.random.default_rng(seed)
    r, R, _, _ = _state(rng)
    T = gtsam.Pose3(gtsam.Rot3(R), r)
    cov = np.diag([0.02, 0.03, 0.05]) ** 2
    f = fgf.position_fix_factor(X0, r + R @ LEVER, cov, LEVER, fgf.huber_k(0.9999))
    vals = gtsam.Values()
    vals.insert(X0, T)
    assert np.max(np.abs(f.unwhitenedError(vals))) < 1e-7
    assert worst_relative_difference(f, vals, step=1e-3) < 1e-5   # ECEF round-off: a large step


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_velocity_factor_zero_at_truth_and_jacobian(seed):
    rng = np.random.default_rng(seed)
    r, R, v, w = _state(rng)
    v_ant = v + R @ np.cross(w, LEVER) - np.cross(frames.earth_rate_e(), R @ LEVER)
    f = fgf.velocity_fix_factor(X0, V0, v_ant, np.eye(3) * 0.02 ** 2, LEVER, w, None)
    vals = gtsam.Values()
    vals.insert(X0, gtsam.Pose3(gtsam.Rot3(R), r))
    vals.insert(V0, v)
    assert np.max(np.abs(f.unwhitenedError(vals))) < 1e-9
    vals2 = gtsam.Values()
    vals2.insert(X0, gtsam.Pose3(gtsam.Rot3(R @ frames.R3(0.2)), r + 1.0))
    vals2.insert(V0, v + 0.3)
    for vv in (vals, vals2):
        assert worst_relative_difference(f, vv, step=1e-6) < 1e-6


def test_huber_is_gaussian_inside_the_gate_and_downweights_a_blunder():
    r = np.array([-1.6e6, -3.66e6, 4.94e6])
    cov = np.eye(3) * 0.01 ** 2
    k = fgf.huber_k(0.9999)
    assert 4.5 < k < 4.7          # sqrt(chi2(0.9999, 3)) = sqrt(21.1)
    gauss = fgf.position_fix_factor(X0, r, cov, np.zeros(3), None)
    robust = fgf.position_fix_factor(X0, r, cov, np.zeros(3), k)

    def err(f, d):
        vals = gtsam.Values()
        vals.insert(X0, gtsam.Pose3(gtsam.Rot3(), r + d))
        return f.error(vals)
    inlier = np.array([0.02, -0.02, 0.01])          # 3 sigma in the norm: inside the gate
    assert err(robust, inlier) == pytest.approx(err(gauss, inlier), rel=1e-12)
    blunder = np.array([5.0, 0.0, 0.0])             # 500 sigma
    assert err(robust, blunder) < 0.02 * err(gauss, blunder)


def _est(rng):
    r, R, v, w = _state(rng)
    nav = NavState(0.0, R, v, r)
    est = S.Estimate(nav)
    est.gyro_bias_radps = rng.normal(0, 1e-3, 3)
    return est, w


@pytest.mark.parametrize("seed", [4, 5])
def test_filter_loose_design_matches_numerical(seed):
    """``H = d h(retract(x, dx)) / d dx`` at dx = 0 for the position (with dt) and the
    velocity models (`vehnav.ekf.state.retract`'s conventions)."""
    rng = np.random.default_rng(seed)
    est, w_raw = _est(rng)
    nb = S.N_INS
    dt = 0.02

    def h_pos(e):
        return position_model(e, LEVER, nb, dt)[0]

    def h_vel(e):
        return velocity_model(e, LEVER, w_raw, nb)[0]
    for h, H in ((h_pos, position_model(est, LEVER, nb, dt)[1]), (h_vel, velocity_model(est, LEVER, w_raw, nb)[1])):
        num = np.zeros((3, nb))
        for j in range(nb):
            d = np.zeros(nb)
            step = 1e-3          # ECEF metres: round-off of 6e6 m / 1e-6 would be 6e-4
            d[j] = step
            num[:, j] = (h(S.retract(est, d, nb)) - h(S.retract(est, -d, nb))) / (2 * step)
        assert np.max(np.abs(num - H)) < 1e-5, np.max(np.abs(num - H))


@pytest.mark.parametrize("seed", [1, 2])
def test_velocity_factor_east_north_rows(seed):
    """A fix without vertical velocity: the factor has the two rows P = (E, N) in e, zero at
    truth whatever the missing vertical, analytic == numerical Jacobians, and its error is
    the 3-row factor's east and north components; the Huber threshold of the same gate."""
    rng = np.random.default_rng(seed)
    r, R, v, w = _state(rng)
    llh = frames.ecef_to_llh(r)
    P = frames.R_e_n(llh[0], llh[1])[:, :2].T
    v_ant = v + R @ np.cross(w, LEVER) - np.cross(frames.earth_rate_e(), R @ LEVER)
    up = frames.R_e_n(llh[0], llh[1])[:, 2]
    meas = v_ant + 5.0 * up                                      # a wrong vertical: not seen by the two rows
    f2 = fgf.velocity_fix_factor(X0, V0, meas, np.eye(2) * 0.05 ** 2, LEVER, w, None, rows_e=P)
    vals = gtsam.Values()
    vals.insert(X0, gtsam.Pose3(gtsam.Rot3(R), r))
    vals.insert(V0, v)
    assert f2.dim() == 2 and np.max(np.abs(f2.unwhitenedError(vals))) < 1e-9
    vals2 = gtsam.Values()
    vals2.insert(X0, gtsam.Pose3(gtsam.Rot3(R @ frames.R3(0.2)), r + 1.0))
    vals2.insert(V0, v + 0.3)
    f3 = fgf.velocity_fix_factor(X0, V0, meas, np.eye(3) * 0.05 ** 2, LEVER, w, None)
    np.testing.assert_allclose(f2.unwhitenedError(vals2), P @ f3.unwhitenedError(vals2), atol=1e-12)
    assert worst_relative_difference(f2, vals2, step=1e-6) < 1e-6
    from scipy.stats import chi2
    k2 = fgf.huber_k(0.999, 2)                                   # the builder's threshold for two rows
    assert chi2.cdf(k2 ** 2, 2) == pytest.approx(0.999) and k2 < fgf.huber_k(0.999)
