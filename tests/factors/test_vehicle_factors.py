"""WSS (eqs (22)/(24)) and GL/YRS (eqs (16)/(17)) factors: zero at truth, Jacobians."""

import gtsam
import numpy as np
import pytest

from factor_check import worst_relative_difference
from vehnav import frames
from vehnav.factors import glyrs as fgl
from vehnav.factors import wss as fwss
from vehnav.graph.keys import G, M_BGY, M_BV, S, V, X
from vehnav.models import wss as mwss

LLH = np.array([np.radians(51.08), np.radians(-114.13), 1100.0])
LEVER_RA = np.array([0.0, -1.3, -1.5])


def _wss_truth(seed):
    rng = np.random.default_rng(seed)
    R = frames.R_e_b_from_rpa(LLH[0], LLH[1], *rng.normal(0, 0.05, 2), rng.uniform(0, 6))
    v_e = R @ np.array([0.3, 12.0, 0.05]) + rng.normal(0, 0.1, 3)
    ang = rng.normal(0, 0.02, 3)
    scale = 1.0 + rng.normal(0, 0.01)
    gyro = rng.normal(0, 0.2, 3)
    w_eb = gyro - R.T @ frames.earth_rate_e()
    pred = frames.misalignment_dcm(*ang) @ (R.T @ v_e + np.cross(w_eb, LEVER_RA))   # independent of models
    return R, v_e, ang, scale, gyro, pred / scale


def _wss_values(R, v_e, ang, scale):
    vals = gtsam.Values()
    vals.insert(X(0), gtsam.Pose3(gtsam.Rot3(R), frames.llh_to_ecef(LLH)))
    vals.insert(V(0), v_e)
    vals.insert(S, scale)
    vals.insert(M_BV, ang)
    return vals


@pytest.mark.parametrize("form", ["divided", "paper"])
def test_wss_factor_zero_at_truth(form):
    R, v_e, ang, scale, gyro, V_WSS = _wss_truth(1)
    f = fwss.wss_factor(X(0), V(0), S, M_BV, V_WSS, [0.05**2, 0.05**2, 0.05**2], LEVER_RA, gyro, form=form)
    e = f.unwhitenedError(_wss_values(R, v_e, ang, scale))
    assert np.max(np.abs(e)) < 1e-12
    # the lever-arm term is real: without it the residual is tenths of m/s at 0.2 rad/s
    f0 = fwss.wss_factor(X(0), V(0), S, M_BV, V_WSS, [0.05**2] * 3, form=form)
    assert np.max(np.abs(f0.unwhitenedError(_wss_values(R, v_e, ang, scale)))) > 0.1


@pytest.mark.parametrize("seed", [2, 3, 4])
def test_wss_factor_jacobians(seed):
    R, v_e, ang, scale, gyro, V_WSS = _wss_truth(seed)
    rng = np.random.default_rng(seed + 10)
    cov = np.diag([0.1, 0.05, 0.1]) ** 2
    for form in ("divided", "paper"):
        f = fwss.wss_factor(X(0), V(0), S, M_BV, V_WSS + rng.normal(0, 0.05, 3), cov, LEVER_RA, gyro, form=form)
        vals = _wss_values(R @ gtsam.Rot3.Expmap(rng.normal(0, 0.02, 3)).matrix(), v_e + rng.normal(0, 0.3, 3),
                           ang + rng.normal(0, 0.01, 3), scale + 0.01)
        d = worst_relative_difference(f, vals, step=1e-6)
        print(f"\nWSS factor ({form}) Jacobians vs central differences: {d:.1e}")
        assert d < 1e-6


def _glyrs_truth(b_gl=(0.0, 0.0), d_yaw=0.0):
    """Level, constant yaw rate and speed (as the models' consistency test), biased sensors."""
    r0 = frames.llh_to_ecef(LLH)
    speed, gam, T, n = 10.0, 0.2, 1.0, 20
    R0 = frames.R_e_b_from_rpa(LLH[0], LLH[1], 0.0, 0.0, 0.3)
    R1 = frames.R_e_b_from_rpa(LLH[0], LLH[1], 0.0, 0.0, 0.3 + gam * T)
    v0, v1 = R0 @ [0.0, speed, 0.0], R1 @ [0.0, speed, 0.0]
    f = np.tile([speed * gam + b_gl[0], b_gl[1], 0.0], (n, 1))
    gamma = np.full(n, gam + d_yaw)
    vals = gtsam.Values()
    vals.insert(X(0), gtsam.Pose3(gtsam.Rot3(R0), r0))
    vals.insert(V(0), v0)
    vals.insert(X(1), gtsam.Pose3(gtsam.Rot3(R1), r0))
    vals.insert(V(1), v1)
    vals.insert(G(0), np.array([b_gl[0], b_gl[1], d_yaw]))
    vals.insert(M_BGY, np.zeros(3))
    return vals, f, gamma, T


def test_glyrs_factor_zero_at_truth_with_biases():
    vals, f, gamma, T = _glyrs_truth(b_gl=(0.04, -0.03), d_yaw=0.003)
    cov = np.diag([0.07**2, 0.07**2, 0.01**2])
    fac = fgl.glyrs_factor(X(0), V(0), X(1), V(1), G(0), M_BGY, f, gamma, T, cov)
    e = fac.unwhitenedError(vals)
    print(f"\nGL/YRS factor at truth: |e| {np.linalg.norm(e):.1e} m/s")
    assert np.linalg.norm(e) < 2e-5
    # the biases are estimated, not ignored: the same data with zero biases in G is off
    vals.update(G(0), np.zeros(3))
    assert np.linalg.norm(fac.unwhitenedError(vals)) > 0.02


@pytest.mark.parametrize("seed", [5, 6])
def test_glyrs_factor_jacobians(seed):
    rng = np.random.default_rng(seed)
    vals, f, gamma, T = _glyrs_truth()
    cov = np.diag([0.07**2, 0.07**2, 0.01**2])
    gyro0, gyro1 = rng.normal(0, 0.2, 3), rng.normal(0, 0.2, 3)
    for lever in (None, np.array([0.0, 0.3, -1.2])):
        kw = {} if lever is None else dict(lever_b=lever, gyro_i_radps=gyro0, gyro_j_radps=gyro1)
        fac = fgl.glyrs_factor(X(0), V(0), X(1), V(1), G(0), M_BGY, f + rng.normal(0, 0.05, f.shape), gamma,
                               T, cov, **kw)
        p = gtsam.Values()
        for k in (0, 1):
            p.insert(X(k), vals.atPose3(X(k)).retract(np.r_[rng.normal(0, 0.02, 3), rng.normal(0, 1.0, 3)]))
            p.insert(V(k), vals.atVector(V(k)) + rng.normal(0, 0.3, 3))
        p.insert(G(0), rng.normal(0, [0.05, 0.05, 0.003]))
        p.insert(M_BGY, rng.normal(0, 0.02, 3))
        d = worst_relative_difference(fac, p, step=1e-5)
        print(f"\nGL/YRS factor (lever {lever is not None}) Jacobians vs central differences: {d:.1e}")
        assert d < 1e-5


def test_wss_factor_calls_the_shared_model():
    # the factor's residual is the model's eq (24) residual (no second copy of the physics)
    R, v_e, ang, scale, gyro, V_WSS = _wss_truth(9)
    Vm = V_WSS + 0.05
    f = fwss.wss_factor(X(0), V(0), S, M_BV, Vm, [1.0, 1.0, 1.0], LEVER_RA, gyro)
    z, _ = mwss.wss_residual(scale, Vm, ang, R, v_e, mwss.omega_eb_b(gyro, R), LEVER_RA, form="divided")
    np.testing.assert_allclose(f.unwhitenedError(_wss_values(R, v_e, ang, scale)), z, rtol=0, atol=1e-14)


@pytest.mark.parametrize("seed", [7, 8])
def test_preintegrated_glyrs_factor_equals_the_model_residual_and_jacobians(seed):
    from vehnav.models import glyrs as mgl

    rng = np.random.default_rng(seed)
    vals, f, gamma, T = _glyrs_truth(b_gl=(0.03, -0.02), d_yaw=0.002)
    f = f + rng.normal(0, 0.05, f.shape)
    lever = np.array([0.1, 0.3, -1.2])
    gyro0, gyro1 = rng.normal(0, 0.2, 3), rng.normal(0, 0.2, 3)
    cov = np.diag([0.07**2, 0.07**2, 0.01**2])
    # a point off the truth: expansion there, then evaluation a little further off
    p = gtsam.Values()
    for k in (0, 1):
        p.insert(X(k), vals.atPose3(X(k)).retract(np.r_[rng.normal(0, 0.01, 3), rng.normal(0, 0.5, 3)]))
        p.insert(V(k), vals.atVector(V(k)) + rng.normal(0, 0.2, 3))
    p.insert(G(0), np.array([0.03, -0.02, 0.002]) + rng.normal(0, [0.01, 0.01, 1e-3]))
    p.insert(M_BGY, rng.normal(0, 0.01, 3))
    R0 = p.atPose3(X(0)).rotation().matrix()
    r0, r1 = np.asarray(p.atPose3(X(0)).translation()), np.asarray(p.atPose3(X(1)).translation())
    ge0, ge1 = frames.normal_gravity_e(r0), frames.normal_gravity_e(r1)
    ang = p.atVector(M_BGY)
    w0 = mwss.omega_eb_b(gyro0, R0)
    V0 = mgl.predicted_velocity_gy(ang, R0, p.atVector(V(0)), w0, lever)
    g_hat = 0.5 * (mgl.gravity_gy(ang, R0, ge0) + mgl.gravity_gy(ang, p.atPose3(X(1)).rotation().matrix(), ge1))
    gb = p.atVector(G(0))
    prop = fgl.GlyrsPropagation(f, gamma, T, V0, gb[:2], gb[2], g_hat)
    fac = fgl.glyrs_factor_preintegrated(X(0), V(0), X(1), V(1), G(0), M_BGY, prop, ge0, ge1, cov, lever, gyro0, gyro1)
    ref = fgl.glyrs_factor(X(0), V(0), X(1), V(1), G(0), M_BGY, f, gamma, T, cov, lever, gyro0, gyro1)
    # at the expansion point: the same residual as the sample-by-sample model
    np.testing.assert_allclose(fac.unwhitenedError(p), ref.unwhitenedError(p), atol=1e-9)
    # away from it the difference is second order (d_Yaw x V0 cross term): ~2.5e-4 m/s at
    # 0.2 m/s, 10 mrad and 1e-3 rad/s -- 1.5 % of the 1-s GL noise (0.016 m/s) -- and a
    # quarter of that at half the distance
    def moved(scale):
        q = gtsam.Values(p)
        q.update(V(0), p.atVector(V(0)) + scale * np.array([0.2, -0.1, 0.05]))
        q.update(X(0), p.atPose3(X(0)).retract(scale * np.r_[0.01, -0.01, 0.01, 0, 0, 0]))
        q.update(G(0), gb + scale * np.array([0.01, 0.01, 1e-3]))
        return q, float(np.max(np.abs(fac.unwhitenedError(q) - ref.unwhitenedError(q))))
    q, d = moved(1.0)
    _, d_half = moved(0.5)
    print(f"\npreintegrated GL/YRS vs sample-by-sample model away from the expansion point: {d:.1e} m/s "
          f"(half the distance: {d_half:.1e})")
    assert d < 5e-4 and d_half < 0.3 * d
    j = worst_relative_difference(fac, q, step=1e-5)
    print(f"preintegrated GL/YRS Jacobians vs central differences: {j:.1e}")
    assert j < 1e-5


@pytest.mark.parametrize("case", [2, 3])
def test_wss_gy_factor_equals_fixed_measurement_at_build_angles_and_jacobians(case):
    R, v_e, ang, scale, gyro, V_WSS = _wss_truth(12)
    rng = np.random.default_rng(case)
    V_GY = np.array([0.4, 11.5, 0.05])
    ang_gy = np.array([0.01, -0.02, 0.03])
    gam, L_r, v = 0.15, 1.6, 11.3
    cov = np.diag([0.1, 0.05, 0.1]) ** 2
    f = fwss.wss_factor_gy(X(0), V(0), S, M_BV, case, v, V_GY, ang_gy, gam, L_r, cov, LEVER_RA, gyro)
    vals = _wss_values(R, v_e, ang, scale)
    # with M_BV at the value a fixed measurement would be built with, the same residual
    V_v = mwss.gy_velocity_in_v(V_GY, ang, ang_gy)
    if case == 2:
        W = mwss.wss_vector_case2(v, V_v[0] - L_r * gam)
    else:
        W = mwss.wss_vector_case3(v, mwss.rear_side_slip(V_v, gam, L_r))
    f_fixed = fwss.wss_factor(X(0), V(0), S, M_BV, W, cov, LEVER_RA, gyro)
    e_gy, e_fixed = f.unwhitenedError(vals), f_fixed.unwhitenedError(vals)
    if case == 2:
        # case II's lateral is the GL/YRS velocity: not divided by S (models.wss_residual,
        # lateral_from_wheels=False); the wheel rows are the fixed-measurement factor's
        np.testing.assert_allclose(e_gy[1:], e_fixed[1:], atol=1e-12)
        pred = mwss.predicted_velocity_v(ang, R, v_e, mwss.omega_eb_b(gyro, R), LEVER_RA)
        np.testing.assert_allclose(e_gy[0], W[0] - pred[0], atol=1e-12)
        assert abs(e_gy[0] - e_fixed[0]) > 1e-4
    else:
        np.testing.assert_allclose(e_gy, e_fixed, atol=1e-12)
    vals2 = _wss_values(R @ gtsam.Rot3.Expmap(rng.normal(0, 0.02, 3)).matrix(), v_e + rng.normal(0, 0.3, 3),
                        ang + rng.normal(0, 0.02, 3), scale + 0.01)
    d = worst_relative_difference(f, vals2, step=1e-6)
    print(f"\nWSS case {case} (V_WSS from GL/YRS, M_BV variable) Jacobians vs central differences: {d:.1e}")
    assert d < 1e-6
