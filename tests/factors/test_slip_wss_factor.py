"""Strategy 5's slip-compliant case I factor: zero at the truth, Jacobians against central
differences, the kept rows, and equality with the model the filter uses."""

import gtsam
import numpy as np
import pytest

from tests.helpers.factor_check import worst_relative_difference
from vehnav import frames
from vehnav.factors import slip_wss as fsw
from vehnav.factors.keys import M_BV, S, SLIP, V, X
from vehnav.models import slip_compliance as SC

LLH = np.array([np.radians(51.08), np.radians(-114.13), 1100.0])
LEVER_RA = np.array([0.0, -1.3, -1.5])


def _truth(seed, f_y=1.5):
    """A rear axle that slides out by k_lat f_x v and wheels that slip by kappa (independent
    of the module: the velocity is built from the slip, then the wheel speed from it)."""
    rng = np.random.default_rng(seed)
    R = frames.R_e_b_from_rpa(LLH[0], LLH[1], *rng.normal(0, 0.05, 2), rng.uniform(0, 6))
    ang = rng.normal(0, 0.02, 3)
    k = np.array([-0.005, 0.012, 0.004]) + rng.normal(0, 0.001, 3)
    f_v = np.array([rng.normal(0, 3.0), f_y, 9.7])
    gyro = rng.normal(0, 0.2, 3)
    w_eb = gyro - R.T @ frames.earth_rate_e()
    speed = 12.0
    kappa = k[1] * max(f_v[1], 0) + k[2] * min(f_v[1], 0)
    rear_v = np.array([k[0] * f_v[0] * speed, speed, 0.0])            # rear-axle velocity in v
    R_v_b = frames.misalignment_dcm(*ang)
    v_b = R_v_b.T @ rear_v - np.cross(w_eb, LEVER_RA)
    v_e = R @ v_b
    scale = 1.0 + rng.normal(0, 0.01)
    v_wss = speed * (1 + kappa) / scale
    return R, v_e, ang, scale, k, R_v_b.T @ f_v, gyro, v_wss          # the factor's input: f^b


def _values(R, v_e, ang, scale, k):
    vals = gtsam.Values()
    vals.insert(X(0), gtsam.Pose3(gtsam.Rot3(R), frames.llh_to_ecef(LLH)))
    vals.insert(V(0), np.asarray(v_e, float))
    vals.insert(S, float(scale))
    vals.insert(M_BV, np.asarray(ang, float))
    vals.insert(SLIP, np.asarray(k, float))
    return vals


@pytest.mark.parametrize("f_y", [1.5, -2.0])
def test_zero_at_truth_in_traction_and_braking(f_y):
    R, v_e, ang, scale, k, f_b, gyro, v_wss = _truth(1, f_y)
    f = fsw.slip_wss_factor(X(0), V(0), S, M_BV, SLIP, v_wss, f_b, [0.01, 0.001, 0.01], (0, 1, 2), LEVER_RA, gyro)
    e = f.unwhitenedError(_values(R, v_e, ang, scale, k))
    assert np.max(np.abs(e)) < 1e-12
    # without the compliances the same truth violates case I by centimetres per second
    e0 = f.unwhitenedError(_values(R, v_e, ang, scale, np.zeros(3)))
    assert np.max(np.abs(e0)) > 0.02


@pytest.mark.parametrize("seed", [2, 3, 4])
@pytest.mark.parametrize("rows", [(0, 1, 2), (1,), (0, 2)])
def test_jacobians_against_central_differences(seed, rows):
    R, v_e, ang, scale, k, f_b, gyro, v_wss = _truth(seed, 1.0 if seed % 2 else -1.0)
    rng = np.random.default_rng(seed + 10)
    f = fsw.slip_wss_factor(X(0), V(0), S, M_BV, SLIP, v_wss + 0.03, f_b, [0.01, 0.0013, 0.01], rows, LEVER_RA, gyro,
                            road_load_mps2=0.15)
    vals = _values(R @ gtsam.Rot3.Expmap(rng.normal(0, 0.02, 3)).matrix(), v_e + rng.normal(0, 0.3, 3),
                   ang + rng.normal(0, 0.01, 3), scale + 0.01, k + rng.normal(0, 0.002, 3))
    assert f.dim() == len(rows)
    d = worst_relative_difference(f, vals, step=1e-6)
    assert d < 1e-6


def test_factor_equals_the_filters_model():
    """The factor's rows are the model's (`vehnav.models.slip_compliance`, the filter's)
    with the forward row divided by S (eq (24)'s divided form)."""
    R, v_e, ang, scale, k, f_b, gyro, v_wss = _truth(5)
    k = k + 0.003
    w_eb = gyro - R.T @ frames.earth_rate_e()
    z_m, _ = SC.compliant_residual(scale, v_wss, k, f_b, ang, R, v_e, w_eb, LEVER_RA, road_load_mps2=0.15)
    f = fsw.slip_wss_factor(X(0), V(0), S, M_BV, SLIP, v_wss, f_b, np.ones(3), (0, 1, 2), LEVER_RA, gyro,
                            road_load_mps2=0.15)
    z_f = np.asarray(f.unwhitenedError(_values(R, v_e, ang, scale, k)))
    np.testing.assert_allclose(z_f[[0, 2]], z_m[[0, 2]], atol=1e-12)
    np.testing.assert_allclose(z_f[1], z_m[1] / scale, atol=1e-12)
    z_l, J_l = fsw.slip_wss_linearized(R, v_e, scale, ang, k, v_wss, f_b, LEVER_RA, gyro, 0.15)
    np.testing.assert_allclose(z_l, z_f, atol=1e-12)
    assert J_l.shape == (3, 16)


def _true_slip(k, f_v):
    """The truth's (tan beta_r, kappa) of `_truth` (its rear axle slides by k_lat f_x v)."""
    return k[0] * f_v[0], k[1] * max(f_v[1], 0) + k[2] * min(f_v[1], 0)


@pytest.mark.parametrize("seed", [2, 3])
def test_given_slip_zero_at_truth_and_jacobians(seed):
    """The ceiling's form (`given_slip`: the true slip in place of A k): zero at the truth
    whatever the compliance variable holds, no Jacobian on it, the others against central
    differences, and equal to the filter's `given_slip_residual`."""
    R, v_e, ang, scale, k, f_b, gyro, v_wss = _truth(seed, 1.0 if seed % 2 else -1.0)
    given = _true_slip(k, frames.misalignment_dcm(*ang) @ f_b)
    f = fsw.slip_wss_factor(X(0), V(0), S, M_BV, SLIP, v_wss, f_b, [0.01, 0.0013, 0.01], (0, 1, 2), LEVER_RA, gyro,
                            given_slip=given)
    assert np.max(np.abs(f.unwhitenedError(_values(R, v_e, ang, scale, np.zeros(3))))) < 1e-12
    rng = np.random.default_rng(seed + 20)
    vals = _values(R @ gtsam.Rot3.Expmap(rng.normal(0, 0.02, 3)).matrix(), v_e + rng.normal(0, 0.3, 3),
                   ang + rng.normal(0, 0.01, 3), scale + 0.01, k + rng.normal(0, 0.002, 3))
    assert worst_relative_difference(f, vals, step=1e-6) < 1e-6
    z_l, J_l = fsw.slip_wss_linearized(R, v_e, scale, ang, k, v_wss + 0.02, f_b, LEVER_RA, gyro, 0.0, given)
    assert np.all(J_l[:, 13:] == 0.0)
    w_eb = gyro - R.T @ frames.earth_rate_e()
    z_m, _ = SC.given_slip_residual(scale, v_wss + 0.02, given[0], given[1], ang, R, v_e, w_eb, LEVER_RA)
    np.testing.assert_allclose(z_l[[0, 2]], z_m[[0, 2]], atol=1e-12)
    np.testing.assert_allclose(z_l[1], z_m[1] / scale, atol=1e-12)
