"""Loose fixes with the IMU-GNSS time offset (`vehnav.factors.time_offset`): zero error at
truth, the sign of ``tau`` on an accelerating trajectory (a fix taken ``tau`` earlier on
the IMU's clock), and analytic vs numerical Jacobians."""

import gtsam
import numpy as np
import pytest

from tests.helpers.factor_check import worst_relative_difference
from vehnav import frames
from vehnav.factors import gnss_fix as fgf
from vehnav.factors import time_offset as fto

LEVER = np.array([0.3, -0.8, 1.1])
X0, V0, T0 = gtsam.symbol("x", 0), gtsam.symbol("v", 0), gtsam.symbol("c", 5)


def _state(rng):
    llh = np.array([np.radians(51.0) + 0.01 * rng.standard_normal(), np.radians(-114.0), 1100.0])
    R = frames.R_e_b_from_rpa(llh[0], llh[1], *rng.uniform(-0.3, 0.3, 2), rng.uniform(-np.pi, np.pi))
    return frames.llh_to_ecef(llh), R, rng.normal(0, 10, 3), rng.normal(0, 0.5, 3), rng.normal(0, 2, 3)


def _values(T, v, tau):
    vals = gtsam.Values()
    vals.insert(X0, T)
    vals.insert(V0, np.asarray(v, float))
    vals.insert(T0, np.array([tau]))
    return vals


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_position_zero_at_truth_sign_and_jacobian(seed):
    rng = np.random.default_rng(seed)
    r, R, v, _, a = _state(rng)
    tau = 0.08
    T = gtsam.Pose3(gtsam.Rot3(R), r)
    # the antenna on a constant-acceleration, constant-attitude track at IMU time -tau (the fix's)
    r_fix = r + R @ LEVER - v * tau + 0.5 * a * tau ** 2
    f = fto.position_fix_offset_factor(X0, V0, T0, r_fix, np.eye(3) * 0.01 ** 2, LEVER, None)
    vals = _values(T, v, tau)
    e = f.unwhitenedError(vals)
    assert np.max(np.abs(e + 0.5 * a * tau ** 2)) < 1e-7      # first order in tau: only the a tau^2 / 2 left
    assert np.linalg.norm(e) < 0.02 * np.linalg.norm(v * tau)   # the wrong sign would leave 2 v tau
    # at tau = 0 it is GTSAM's GPSFactorArm
    g = fgf.position_fix_factor(X0, r_fix, np.eye(3) * 0.01 ** 2, LEVER, None)
    np.testing.assert_allclose(f.unwhitenedError(_values(T, v, 0.0)), g.unwhitenedError(_values(T, v, 0.0)),
                               rtol=0, atol=1e-9)
    for vv in (vals, _values(gtsam.Pose3(gtsam.Rot3(R @ frames.R3(0.2)), r + 1.0), v + 0.3, -0.05)):
        assert worst_relative_difference(f, vv, step=1e-3) < 1e-5   # ECEF round-off: a large step


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_velocity_zero_at_truth_and_jacobian(seed):
    rng = np.random.default_rng(seed)
    r, R, v, w, a = _state(rng)
    tau = -0.06
    g_e = frames.normal_gravity_e(r)
    f_b = R.T @ (a - g_e)                                       # the specific force of acceleration a
    v_ant = v + R @ np.cross(w, LEVER) - np.cross(frames.earth_rate_e(), R @ LEVER)
    meas = v_ant - a * tau                                      # the velocity tau earlier
    f = fto.velocity_fix_offset_factor(X0, V0, T0, meas, np.eye(3) * 0.02 ** 2, LEVER, w, f_b, g_e, None)
    vals = _values(gtsam.Pose3(gtsam.Rot3(R), r), v, tau)
    assert np.max(np.abs(f.unwhitenedError(vals))) < 1e-9
    for vv in (vals, _values(gtsam.Pose3(gtsam.Rot3(R @ frames.R3(0.2)), r + 1.0), v + 0.3, 0.1)):
        assert worst_relative_difference(f, vv, step=1e-6) < 1e-6


def test_velocity_east_north_rows_zero_at_truth_and_jacobian():
    """The time-offset velocity factor with two rows (no vertical velocity in the fix)."""
    rng = np.random.default_rng(7)
    r, R, v, w, a = _state(rng)
    tau = 0.04
    g_e = frames.normal_gravity_e(r)
    f_b = R.T @ (a - g_e)
    llh = frames.ecef_to_llh(r)
    E = frames.R_e_n(llh[0], llh[1])
    v_ant = v + R @ np.cross(w, LEVER) - np.cross(frames.earth_rate_e(), R @ LEVER)
    meas = v_ant - a * tau - 3.0 * E[:, 2]                      # a wrong vertical, not seen
    f = fto.velocity_fix_offset_factor(X0, V0, T0, meas, np.eye(2) * 0.05 ** 2, LEVER, w, f_b, g_e, None,
                                       rows_e=E[:, :2].T)
    vals = _values(gtsam.Pose3(gtsam.Rot3(R), r), v, tau)
    assert f.dim() == 2 and np.max(np.abs(f.unwhitenedError(vals))) < 1e-9
    for vv in (vals, _values(gtsam.Pose3(gtsam.Rot3(R @ frames.R3(0.2)), r + 1.0), v + 0.3, 0.1)):
        assert worst_relative_difference(f, vv, step=1e-6) < 1e-6
